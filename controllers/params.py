"""Parameter sets of the three laws, and the rules they must obey.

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

Named sets: `paper` (Table 3, beta = 2.5 since the paper only says beta > 2) and
`equal-gain` (the proposed law's switching gain B raised to the baselines' qbar + B = 13.1).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, fields, replace
from typing import Any, ClassVar


class ParameterError(ValueError):
    """A parameter value that makes the law meaningless; the message names it and the rule."""


class ParameterWarning(UserWarning):
    """A parameter value outside a sufficient condition of the paper (e.g. Eq. 28)."""


@dataclass(frozen=True)
class Rule:
    kind: str
    names: tuple[str, ...]  # field names the rule reads (per-joint fields apply per joint)
    lo: float = 0.0
    hi: float = 0.0
    text: str = ""

    def describe(self) -> str:
        return self.text


def _sym(kind: str, *names: str, lo: float = 0.0, hi: float = 0.0, text: str) -> Rule:
    return Rule(kind, tuple(names), lo, hi, text)


def eq28_holds(kappa1: float, kappa2: float, lam: float) -> bool:
    """Eq. 28: (kappa1, kappa2) with 0 < kappa1 <= 2 sqrt(lam) and
    kappa2 > kappa1^2/4 + 4 lam^2/kappa1^2, or kappa1 > 2 sqrt(lam) and kappa2 > 2 lam."""
    if kappa1 <= 0.0:
        return False
    if kappa1 <= 2.0 * math.sqrt(lam):
        return kappa2 > kappa1**2 / 4.0 + 4.0 * lam**2 / kappa1**2
    return kappa2 > 2.0 * lam


class LawParams:
    """Mixin: flattening, naming and rule checking for the parameter dataclasses."""

    law: ClassVar[str]
    rules: ClassVar[tuple[Rule, ...]]
    per_joint: ClassVar[tuple[str, ...]]
    units: ClassVar[dict[str, str]]
    descriptions: ClassVar[dict[str, str]]

    # -- shape ---------------------------------------------------------------------------
    @property
    def n_dof(self) -> int:
        return len(getattr(self, self.per_joint[0])) if self.per_joint else 0

    def for_n_dof(self, n: int):
        """The same values with every per-joint field broadcast from its first entry to n."""
        changes = {}
        for name in self.per_joint:
            vals = getattr(self, name)
            if len(set(vals)) != 1:
                raise ParameterError(
                    f"{name} = {vals} differs per joint; cannot broadcast it to {n} joints"
                )
            changes[name] = (vals[0],) * n
        return replace(self, **changes)

    def names(self) -> list[str]:
        out = []
        for f in fields(self):  # type: ignore[arg-type]
            if f.name in self.per_joint:
                out += [f"{f.name}[{i + 1}]" for i in range(self.n_dof)]
            else:
                out.append(f.name)
        return out

    def to_vector(self) -> list[float]:
        out: list[float] = []
        for f in fields(self):  # type: ignore[arg-type]
            v = getattr(self, f.name)
            out += [float(x) for x in v] if f.name in self.per_joint else [float(v)]
        return out

    def as_dict(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self)}  # type: ignore[arg-type]

    @classmethod
    def from_vector(cls, values, n_dof: int):
        values = list(values)
        kwargs, i = {}, 0
        for f in fields(cls):  # type: ignore[arg-type]
            if f.name in cls.per_joint:
                kwargs[f.name] = tuple(values[i:i + n_dof])
                i += n_dof
            else:
                kwargs[f.name] = values[i]
                i += 1
        if i != len(values):
            raise ParameterError(f"{cls.law}: {len(values)} values given, {i} expected")
        return cls(**kwargs)

    # -- checking ------------------------------------------------------------------------
    def _normalise(self) -> None:
        n = None
        for f in fields(self):  # type: ignore[arg-type]
            v = getattr(self, f.name)
            if f.name in self.per_joint:
                if isinstance(v, int | float):
                    raise ParameterError(
                        f"{self.law}.{f.name} must be one value per joint (a tuple), got {v!r}"
                    )
                vals = tuple(_number(self.law, f.name, x) for x in v)
                if n is None:
                    n = len(vals)
                if len(vals) != n or n == 0:
                    raise ParameterError(
                        f"{self.law}.{f.name} has {len(vals)} entries; every per-joint "
                        f"parameter needs the same number (>= 1), here {n}"
                    )
                object.__setattr__(self, f.name, vals)
            else:
                object.__setattr__(self, f.name, _number(self.law, f.name, v))

    def check(self) -> list[str]:
        """Validate; raise ParameterError for the first error, return warning texts."""
        self._normalise()
        problems, warns = violations(self)
        if problems:
            raise ParameterError(problems[0] if len(problems) == 1 else
                                 "; ".join(problems))
        for w in warns:
            warnings.warn(w, ParameterWarning, stacklevel=3)
        return warns


def _number(law: str, name: str, x) -> float:
    if isinstance(x, bool):
        raise ParameterError(f"{law}.{name} must be a number, got {x!r}")
    try:
        v = float(x)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"{law}.{name} must be a number, got {x!r}") from exc
    if not math.isfinite(v):
        raise ParameterError(f"{law}.{name} must be finite, got {v}")
    return v


def _values(p: LawParams, name: str) -> list[tuple[str, float]]:
    v = getattr(p, name)
    if name in p.per_joint:
        return [(f"{name}[{i + 1}]", float(x)) for i, x in enumerate(v)]
    return [(name, float(v))]


def violations(p: LawParams) -> tuple[list[str], list[str]]:
    """All (errors, warnings) of a parameter set, one message per problem."""
    errors: list[str] = []
    warns: list[str] = []
    for r in p.rules:
        if r.kind in ("positive", "greater", "interval", "scale", "odd"):
            for label, x in _values(p, r.names[0]):
                ok = {
                    "positive": lambda x: x > 0.0,
                    "greater": lambda x, r=r: x > r.lo,
                    "interval": lambda x, r=r: r.lo < x < r.hi,
                    "scale": lambda x: 0.0 <= x < 1.0,
                    "odd": lambda x: x > 0.0 and x == math.floor(x) and int(x) % 2 == 1,
                }[r.kind](x)
                if not ok:
                    errors.append(f"{p.law}.{label} = {x:g} violates the rule: {r.text}")
        elif r.kind == "ratio":
            num, den = float(getattr(p, r.names[0])), float(getattr(p, r.names[1]))
            ratio = num / den if den != 0.0 else math.inf
            if not (r.lo < ratio < r.hi):
                errors.append(
                    f"{p.law}.{r.names[0]}/{r.names[1]} = {num:g}/{den:g} violates the rule: "
                    f"{r.text}"
                )
        elif r.kind == "eq28":
            lam = float(getattr(p, r.names[2]))
            if lam <= 0.0:
                continue  # lambda's own rule (positive) reports it; Eq. 28 needs lambda > 0
            k1s, k2s = _values(p, r.names[0]), _values(p, r.names[1])
            for (l1, k1), (l2, k2) in zip(k1s, k2s, strict=True):
                if not eq28_holds(k1, k2, lam):
                    warns.append(
                        f"{p.law}: ({l1}, {l2}) = ({k1:g}, {k2:g}) lies outside the set of "
                        f"Eq. 28 for lambda = {lam:g} ({r.text}); the observer's fixed-time "
                        f"convergence is not guaranteed"
                    )
        else:  # pragma: no cover - a rule table typo
            raise AssertionError(f"unknown rule kind {r.kind}")
    return errors, warns


# ---------------------------------------------------------------------------------------
# The three parameter sets. Field order = theta order = FMU parameter order.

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


PARAM_CLASSES: dict[str, type[LawParams]] = {
    "FxNTSMC": FxNTSMCParams,
    "NFTSMC1": NFTSMC1Params,
    "NFTSMC2": NFTSMC2Params,
}
LAWS = tuple(PARAM_CLASSES)  # ("FxNTSMC", "NFTSMC1", "NFTSMC2"): the one list of the laws
PARAM_SETS = ("paper", "equal-gain")  # the one list of the named parameter sets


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
    return replace(base, **overrides) if overrides else base
