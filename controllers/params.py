"""Parameter sets of the registered laws, and the rules they must obey.

A parameter set is a frozen dataclass whose fields are scalars or per-joint tuples. It
flattens to a vector `theta` (the last input of every step function) with names such as
`Gamma[2]`, the FMI structured names. The rules are data (`Rule` objects), so the Python
dataclasses and the FMU's C code (`fmus/`) check exactly the same conditions:

    kind            meaning                                            on violation
    finite          every value is a finite number                     error
    positive        x > 0                                              error
    greater         x > bound                                          error
    interval        lo < x < hi (open)                                 error
    scale           0 <= x < 1 (the uncertainty scale s)               error
    odd             x is a positive odd integer                        error
    ratio           lo < num / den < hi                                error
    eq28            (kappa1, kappa2) in the set of Eq. 28 for lambda   warning

The fourth law, CTC (computed-torque control), is not in the paper; see CTCParams.

Named sets: `paper` (Table 3, beta = 2.5 since the paper only says beta > 2) and
`equal-gain` (the proposed law's switching gain B raised to the baselines' qbar + B = 13.1).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, replace
from typing import ClassVar

from controllers.rules import (  # noqa: F401 - the rule machinery's names, imported from here
    LawParams,
    ParameterError,
    ParameterWarning,
    Rule,
    _number,
    _sym,
    _values,
    eq28_holds,
    violations,
)

# ---------------------------------------------------------------------------------------
# The laws' parameter classes. Field order = theta order = FMU parameter order.

_POS = "must be > 0"


def _p3(x: float) -> tuple[float, float, float]:
    return (x, x, x)


_SCALE_RULE = _sym("scale", "uncertainty_scale", text="0 <= s < 1 (nominal model (1 - s) M)")
_SCALE_TEXT = "uncertainty scale s: nominal model = (1 - s) x Table 2 model"


def _switching_rules(eq: int, omega: str) -> tuple[Rule, ...]:
    """The rules both baselines share: qbar, B, e_min (of |e|^(omega - 1)) and s."""
    return (
        _sym("positive", "qbar", text=f"qbar {_POS} (Eq. {eq})"),
        _sym("positive", "B", text=f"B {_POS} (Eq. {eq})"),
        _sym("positive", "e_min", text=f"e_min {_POS} (regularisation of |e|^({omega}-1))"),
        _SCALE_RULE,
    )


def _switching_descriptions(eq: int, omega: str) -> dict[str, str]:
    return {
        "qbar": f"switching gain part qbar of (qbar + B) sign(s) (Eq. {eq})",
        "B": f"switching gain part B of (qbar + B) sign(s) (Eq. {eq})",
        "e_min": f"floor on |e| in |e|^({omega}-1) (not in the paper: keeps the law finite)",
        "uncertainty_scale": _SCALE_TEXT,
    }


@dataclass(frozen=True)
class FxNTSMCParams(LawParams):
    """Proposed law (Eqs. 11, 12, 30) and its observer (Eqs. 24, 25); Table 3 values."""

    q: float = 3.0                    # odd integer exponent of Eq. 12
    eta: float = 5.0                  # odd integer exponent of Eq. 12
    Gamma: tuple[float, ...] = _p3(0.4)
    K: float = 5.0                    # reaching gain of K |s|^beta sign(s)
    B: float = 0.1                    # switching gain of B sign(Phi s)
    beta: float = 2.5                 # not given in the paper (only beta > 2)
    kappa1: tuple[float, ...] = _p3(18.0)
    kappa2: tuple[float, ...] = _p3(180.0)
    omega: tuple[float, ...] = _p3(2.0)   # URED weight of Eq. 25 (Table 3's omega)
    lam: float = 13.0                 # lambda of Eq. 28 (bound on |d delta/dt|); the paper's
    #                                   qbar = 13 of Table 3. Used only to check kappa1, kappa2.
    uncertainty_scale: float = 0.2    # s: nominal model = (1 - s) * true model

    law: ClassVar[str] = "FxNTSMC"
    module: ClassVar[str] = "controllers.fxntsmc"
    per_joint: ClassVar[tuple[str, ...]] = ("Gamma", "kappa1", "kappa2", "omega")
    rules: ClassVar[tuple[Rule, ...]] = (
        _sym("odd", "q", text="q must be a positive odd integer (Eq. 12)"),
        _sym("odd", "eta", text="eta must be a positive odd integer (Eq. 12)"),
        _sym("ratio", "eta", "q", lo=1.0, hi=2.0, text="1 < eta/q < 2 (Eq. 12)"),
        _sym("positive", "Gamma", text=f"Gamma {_POS} (Eq. 11)"),
        _sym("positive", "K", text=f"K {_POS} (Eq. 30)"),
        _sym("positive", "B", text=f"B {_POS} (Eq. 30)"),
        _sym("greater", "beta", lo=2.0, text="beta > 2 (Eq. 30)"),
        _sym("positive", "kappa1", text=f"kappa1 {_POS} (Eq. 24)"),
        _sym("positive", "kappa2", text=f"kappa2 {_POS} (Eq. 24)"),
        _sym("positive", "omega", text=f"omega {_POS} (Eq. 25)"),
        _sym("positive", "lam", text=f"lambda {_POS} (Eq. 28)"),
        _SCALE_RULE,
        _sym("eq28", "kappa1", "kappa2", "lam", text="Eq. 28"),
    )
    units: ClassVar[dict[str, str]] = {"lam": "rad/s3"}
    descriptions: ClassVar[dict[str, str]] = {
        "q": "odd integer q of gamma in {q/eta, eta/q} (Eq. 12)",
        "eta": "odd integer eta of gamma in {q/eta, eta/q} (Eq. 12)",
        "Gamma": "sliding-surface gain Gamma_i (Eq. 11)",
        "K": "reaching gain K of K|s|^beta sign(s) (Eq. 30)",
        "B": "switching gain B of B sign(Phi s) (Eq. 30)",
        "beta": "reaching exponent beta > 2 (Eq. 30)",
        "kappa1": "observer gain kappa1_i (Eq. 24)",
        "kappa2": "observer gain kappa2_i (Eq. 24)",
        "omega": "URED weight omega_i (Eq. 25)",
        "lam": "lambda of Eq. 28: assumed bound on |d delta_i/dt|; checked, not used by the law",
        "uncertainty_scale": _SCALE_TEXT,
    }

    def __post_init__(self) -> None:
        self.check()


@dataclass(frozen=True)
class NFTSMC1Params(LawParams):
    """Baseline NFTSMC1 (Eq. 37); Table 3 values."""

    varphi1: float = 5.0
    phi1: float = 5.0
    omega1: float = 0.8
    K1: float = 5.0
    qbar: float = 13.0
    B: float = 0.1
    e_min: float = 1e-9               # rad; |e|^(omega1 - 1) is evaluated at max(|e|, e_min)
    uncertainty_scale: float = 0.2

    law: ClassVar[str] = "NFTSMC1"
    module: ClassVar[str] = "controllers.nftsmc1"
    per_joint: ClassVar[tuple[str, ...]] = ()
    rules: ClassVar[tuple[Rule, ...]] = (
        _sym("positive", "varphi1", text=f"varphi1 {_POS} (Eq. 37)"),
        _sym("positive", "phi1", text=f"phi1 {_POS} (Eq. 37)"),
        _sym("interval", "omega1", lo=0.0, hi=1.0, text="0 < omega1 < 1 (Eq. 37)"),
        _sym("positive", "K1", text=f"K1 {_POS} (Eq. 37)"),
        *_switching_rules(37, "omega1"),
    )
    units: ClassVar[dict[str, str]] = {"e_min": "rad"}
    descriptions: ClassVar[dict[str, str]] = {
        "varphi1": "linear surface gain varphi1 (Eq. 37)",
        "phi1": "power surface gain phi1 (Eq. 37)",
        "omega1": "surface exponent 0 < omega1 < 1 (Eq. 37)",
        "K1": "proportional reaching gain K1 (Eq. 37)",
        **_switching_descriptions(37, "omega1"),
    }

    def __post_init__(self) -> None:
        self.check()


@dataclass(frozen=True)
class NFTSMC2Params(LawParams):
    """Baseline NFTSMC2 (Eq. 38); Table 3 values. epsilon2 = (phi2/varphi2)^(1/(1-omega2))."""

    varphi2: float = 5.0
    phi2: float = 5.0
    theta2: float = 0.9
    sigma2: float = 1.2
    omega2: float = 0.8
    K2: float = 5.0
    qbar: float = 13.0
    B: float = 0.1
    e_min: float = 1e-9
    uncertainty_scale: float = 0.2

    law: ClassVar[str] = "NFTSMC2"
    module: ClassVar[str] = "controllers.nftsmc2"
    per_joint: ClassVar[tuple[str, ...]] = ()
    rules: ClassVar[tuple[Rule, ...]] = (
        _sym("positive", "varphi2", text=f"varphi2 {_POS} (Eq. 38)"),
        _sym("positive", "phi2", text=f"phi2 {_POS} (Eq. 38)"),
        _sym("positive", "theta2", text=f"theta2 {_POS} (Eq. 38)"),
        _sym("positive", "sigma2", text=f"sigma2 {_POS} (Eq. 38)"),
        _sym("interval", "omega2", lo=0.0, hi=1.0, text="0 < omega2 < 1 (Eq. 38)"),
        _sym("positive", "K2", text=f"K2 {_POS} (Eq. 38)"),
        *_switching_rules(38, "omega2"),
    )
    units: ClassVar[dict[str, str]] = {"e_min": "rad"}
    descriptions: ClassVar[dict[str, str]] = {
        "varphi2": "linear surface gain varphi2 (Eq. 38)",
        "phi2": "power surface gain phi2 (Eq. 38)",
        "theta2": "steepness theta2 of the linear term's sigmoid (Eq. 38)",
        "sigma2": "steepness sigma2 of the power term's sigmoid (Eq. 38)",
        "omega2": "surface exponent 0 < omega2 < 1 (Eq. 38)",
        "K2": "proportional reaching gain K2 (Eq. 38)",
        **_switching_descriptions(38, "omega2"),
    }

    def __post_init__(self) -> None:
        self.check()


# CTC is not in the paper: the classical reference every robotics course teaches. Its two
# sets keep the pipeline's set names (every study runs each law under `paper` and
# `equal-gain`) with their own meaning, both critically damped (K_p = w^2, K_d = 2 w, so
# e(t) = (e0 + (de0 + w e0) t) exp(-w t) on the nominal plant): `paper` has w matched to the
# baselines' convergence in the paper case, `equal-gain` w matched to their peak torque.
# The measurements behind both are in reports/deviations.py.
CTC_OMEGA = {"paper": 16.0, "equal-gain": 8.0}  # rad/s (16.15 and 8.07 measured, rounded)


@dataclass(frozen=True)
class CTCParams(LawParams):
    """Computed-torque control (not in the paper): a_cmd = ddq_d - K_d e2 - K_p e1."""

    Kp: float = CTC_OMEGA["paper"] ** 2   # 1/s^2
    Kd: float = 2.0 * CTC_OMEGA["paper"]  # 1/s
    uncertainty_scale: float = 0.2

    law: ClassVar[str] = "CTC"
    module: ClassVar[str] = "controllers.ctc"
    per_joint: ClassVar[tuple[str, ...]] = ()
    rules: ClassVar[tuple[Rule, ...]] = (
        _sym("positive", "Kp", text=f"K_p {_POS} (a stable error dynamics)"),
        _sym("positive", "Kd", text=f"K_d {_POS} (a stable error dynamics)"),
        _SCALE_RULE,
    )
    units: ClassVar[dict[str, str]] = {"Kp": "1/s2", "Kd": "1/s"}
    descriptions: ClassVar[dict[str, str]] = {
        "Kp": "position gain K_p of dde + K_d de + K_p e = 0 (not in the paper)",
        "Kd": "velocity gain K_d of dde + K_d de + K_p e = 0 (not in the paper)",
        "uncertainty_scale": _SCALE_TEXT,
    }

    def __post_init__(self) -> None:
        self.check()


# The registry: the one list of the laws. Everything that names the laws (the command
# line's choices, the FMU builder, the workflow's schema, the report's styles and tables)
# reads it; a law's class names the module whose `build(nominal)` gives its functions.
PARAM_CLASSES: dict[str, type[LawParams]] = {
    "FxNTSMC": FxNTSMCParams,
    "NFTSMC1": NFTSMC1Params,
    "NFTSMC2": NFTSMC2Params,
    "CTC": CTCParams,
}
LAWS = tuple(PARAM_CLASSES)  # ("FxNTSMC", "NFTSMC1", "NFTSMC2", "CTC")
PARAM_SETS = ("paper", "equal-gain")  # the one list of the named parameter sets
PAPER_LAWS = ("FxNTSMC", "NFTSMC1", "NFTSMC2")  # the laws of the paper (Table 4's values)


def register_law(cls: type[LawParams]) -> None:
    """Add a law to the registry (its parameter class names the law and its module), at any
    time: no module of the project copies LAWS at import (they read `controllers.LAWS` or
    this module's LAWS when they use it; tests/test_law_registry.py), so a law registered
    after they were imported is listed too. A parser built before the call keeps its
    choices (fxsmc.cli builds its parser at each main())."""
    global LAWS
    if not (isinstance(cls.law, str) and re.fullmatch(r"[A-Za-z][A-Za-z0-9]*", cls.law)):
        # it names files, the FMU's model identifier and the workflow's {law} wildcard
        raise ParameterError(f"{cls.__module__}.{cls.__qualname__}: law name {cls.law!r} is "
                             f"not letters and digits starting with a letter (e.g. 'MyPD')")
    PARAM_CLASSES[cls.law] = cls
    LAWS = tuple(PARAM_CLASSES)


ENTRY_POINT_GROUP = "fxsmc.laws"  # a user's law: an installed package's entry point


def _register_installed_laws() -> None:
    """Register every law an installed package declares in the entry-point group
    `fxsmc.laws` (name = the law, value = its LawParams subclass, e.g.
    `PD = "my_pkg.params:PDParams"`); the class's `module` names its build(nominal).
    An entry point that gives no law (its module missing, not a LawParams subclass, another
    name, a name already registered) is left out with one warning line naming it: the other
    laws, and every command, still work; a config or `--law` naming it is refused as an
    unknown law, or gets the law registered first (the project's own)."""
    import warnings
    from importlib.metadata import entry_points

    for ep in entry_points(group=ENTRY_POINT_GROUP):
        try:
            cls = ep.load()
            if PARAM_CLASSES.get(ep.name) is cls:
                continue  # the same package seen twice
            if ep.name in PARAM_CLASSES:  # the project's law (or another's) keeps the name
                old = PARAM_CLASSES[ep.name]
                raise ParameterError(f"a law of that name is registered already "
                                     f"({old.__module__}.{old.__qualname__})")
            if not (isinstance(cls, type) and issubclass(cls, LawParams)) or cls.law != ep.name:
                raise ParameterError(f"not a LawParams subclass whose law is {ep.name!r}")
            register_law(cls)
        except Exception as exc:  # noqa: BLE001 - whatever the user's package raises
            text = str(exc).splitlines()[0] if str(exc) else ""
            why = text if isinstance(exc, ParameterError) else f"{type(exc).__name__}: {text}"
            # filename: the group, not a file, so that the warning is this one line
            warnings.warn_explicit(f"entry point {ep.name} = {ep.value}: {why}; left out of "
                                   f"the laws", ParameterWarning, ENTRY_POINT_GROUP, 1)


def named_params(law: str, name: str = "paper", n_dof: int = 3, **overrides) -> LawParams:
    """The named parameter set of `law` for an n-DOF arm, with optional field overrides."""
    if law not in PARAM_CLASSES:
        raise ParameterError(f"unknown law {law!r}; choose one of {sorted(PARAM_CLASSES)}")
    if name not in PARAM_SETS:
        raise ParameterError(f"unknown parameter set {name!r}; choose one of {list(PARAM_SETS)}")
    base = PARAM_CLASSES[law]()
    if base.per_joint and n_dof != base.n_dof:
        base = base.for_n_dof(n_dof)
    if name == "equal-gain" and law == "FxNTSMC":
        # the baselines switch with qbar + B = 13 + 0.1; give the proposed law the same
        nf = NFTSMC1Params()
        base = replace(base, B=nf.qbar + nf.B)
    if law == "CTC":
        w = CTC_OMEGA[name]
        base = replace(base, Kp=w * w, Kd=2.0 * w)
    return replace(base, **overrides) if overrides else base


_register_installed_laws()  # last: a plug-in's class may import this module's names
