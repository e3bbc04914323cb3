"""What an FMU of a control law exposes: its variables, units, value references, structure.

Derived from two sources only, so the FMU cannot drift from the Python law:
- the law's CasADi functions (`controllers.LawFunctions`): sizes, diagnostic names, and the
  structural dependencies of the outputs on inputs and parameters (Jacobian sparsity);
- the parameter dataclass (`controllers.params`): names, theta order, units, descriptions,
  start values (the chosen set) and the rules the C code checks.

Variables, in value-reference order (vr = position in the instance's value array):

    inputs      q[i] (rad), dq[i] (rad/s), q_d[i] (rad), dq_d[i] (rad/s), ddq_d[i] (rad/s2)
    outputs     tau[i] (N.m), then the law's diagnostics in `LawFunctions.diag_names` order:
                s[i], (FxNTSMC: v2_hat[i] (rad/s), delta_hat[i] (rad/s2)), a_cmd[i] (rad/s2)
    parameters  the dataclass fields in theta order (Gamma[i] for per-joint fields)

Parameter names are the Python names except where they would clash with a signal under
the structured naming convention: FxNTSMC's exponent `q` (Eq. 12) is `q_exp` in the FMU,
because `q[1]` is the joint-position input.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as cs

from controllers.common import STEP_INPUTS, LawFunctions
from controllers.params import LawParams
from fmus.units import UNIT_DEFINITIONS  # also fmus.spec.UNIT_DEFINITIONS
from plant.trajectory import PAPER_DURATION_S, PAPER_STEP_S

# Bumped whenever the generated C, the glue or the model description changes meaning;
# part of the FMU cache key (cosim/master.py) and of generationTool.
CODEGEN_VERSION = "2"

DEFAULT_START_S = 0.0
# the defaultExperiment of every FMU: the paper's experiment (one source, plant.trajectory)
DEFAULT_STOP_S = PAPER_DURATION_S
DEFAULT_STEP_S = PAPER_STEP_S

INPUT_SIGNALS: tuple[tuple[str, str, str], ...] = (
    ("q", "rad", "measured position of joint {i}"),
    ("dq", "rad/s", "measured velocity of joint {i}"),
    ("q_d", "rad", "reference position of joint {i}"),
    ("dq_d", "rad/s", "reference velocity of joint {i}"),
    ("ddq_d", "rad/s2", "reference acceleration of joint {i}"),
)
OUTPUT_UNITS: dict[str, str | None] = {
    "tau": "N.m", "s": None, "v2_hat": "rad/s", "delta_hat": "rad/s2", "a_cmd": "rad/s2",
}
OUTPUT_DESCRIPTIONS: dict[str, str] = {
    "tau": "joint torque {i}, computed from the inputs at this communication point and to be "
           "held until the next one",
    "s": "sliding variable s_{i} at this communication point",
    "v2_hat": "observer estimate of the velocity of joint {i} (Eq. 24), used for tau",
    "delta_hat": "observer estimate of the lumped uncertainty of joint {i} (Eq. 24), used "
                 "for tau",
    "a_cmd": "nominal acceleration commanded for joint {i} (Z u + A)",
}
# Discrete outputs change only at fmi2DoStep (observer states); the others follow the inputs.
DISCRETE_OUTPUTS = frozenset({"v2_hat", "delta_hat"})

# The units (their definitions and how they are written): fmus.units

# Parameter fields whose Python name is also a signal name (structured-name clash).
PARAMETER_RENAMES = {"q": "q_exp"}


def fmu_parameter_name(python_name: str) -> str:
    """The FMU variable of a parameter: `Gamma[2]` -> `Gamma[2]`, `q` -> `q_exp`."""
    base, bracket, rest = python_name.partition("[")
    return PARAMETER_RENAMES.get(base, base) + bracket + rest

LOG_CATEGORIES: tuple[tuple[str, str], ...] = (
    ("logStatusError", "refused calls: invalid parameters, non-finite inputs or outputs, "
                       "calls in the wrong state (always sent)"),
    ("logStatusDiscard", "status queries of a kind this FMU does not provide (always sent)"),
    ("logStatusWarning", "parameters outside a sufficient condition of the paper (Eq. 28)"),
    ("logCalls", "every FMI call (debug logging)"),
)


class FMUSpecError(ValueError):
    """A law/parameter combination that cannot be turned into an FMU."""


@dataclass(frozen=True)
class Variable:
    name: str
    vr: int
    causality: str            # input | output | parameter
    variability: str          # continuous | discrete | tunable
    unit: str | None
    description: str
    start: float | None = None
    initial: str | None = None
    field: str | None = None  # parameters: the dataclass field (Python name)
    base: str = ""            # signal or parameter base name (FMU spelling)
    type: str = "Real"        # Real | Integer | Enumeration (held as an exact double in C)
    declared_type: str | None = None  # Enumeration: its type in FMUSpec.enumerations
    min_max: tuple[int, int] | None = None  # an Integer's declared min and max

    @property
    def flags(self) -> int:
        """fx_var_flags of the glue: 1 an Integer/Enumeration, 2 a fixed parameter, 4 an
        Enumeration."""
        return ((1 if self.type != "Real" else 0) | (2 if self.variability == "fixed" else 0)
                | (4 if self.type == "Enumeration" else 0))


@dataclass(frozen=True)
class FMUSpec:
    law: str
    model_identifier: str
    robot_name: str
    n_dof: int
    nx: int
    params: LawParams | None  # laws only
    variables: tuple[Variable, ...]
    state_names: tuple[str, ...]
    diag_names: tuple[str, ...]
    # structure: vr -> vrs it depends on (structurally)
    output_dependencies: dict[int, tuple[int, ...]] = field(default_factory=dict)
    initial_dependencies: dict[int, tuple[int, ...]] = field(default_factory=dict)
    kind: str = "law"         # law | plant | reference: what the glue calls it in messages
    description: str = ""     # modelDescription's description (laws: written from `law`)
    enumerations: dict[str, tuple[str, ...]] = field(default_factory=dict)  # name -> items
    convention: str = ""      # documentation/index.html: how to drive it (HTML)

    def of(self, causality: str) -> tuple[Variable, ...]:
        return tuple(v for v in self.variables if v.causality == causality)

    @property
    def inputs(self) -> tuple[Variable, ...]:
        return self.of("input")

    @property
    def outputs(self) -> tuple[Variable, ...]:
        return self.of("output")

    @property
    def parameters(self) -> tuple[Variable, ...]:
        return self.of("parameter")

    def by_name(self) -> dict[str, Variable]:
        return {v.name: v for v in self.variables}

    def fmu_param_name(self, python_name: str) -> str:
        """`Gamma[2]` -> `Gamma[2]`, `q` -> `q_exp` (see PARAMETER_RENAMES)."""
        return fmu_parameter_name(python_name)


def _index_label(name: str) -> str:
    return name.partition("[")[2].rstrip("]")


def make_spec(functions: LawFunctions, params: LawParams, robot_name: str) -> FMUSpec:
    """The FMU's variables and structure for `functions` with start values `params`."""
    n = functions.n_dof
    if tuple(params.names()) != tuple(functions.param_names):
        raise FMUSpecError(
            f"{functions.law}: the parameter set has {params.names()} but the law for "
            f"{n} joints takes {list(functions.param_names)}")
    variables: list[Variable] = []

    def add(**kw) -> None:
        variables.append(Variable(vr=len(variables), **kw))

    for base, unit, text in INPUT_SIGNALS:
        for i in range(1, n + 1):
            add(name=f"{base}[{i}]", causality="input", variability="continuous", unit=unit,
                description=text.format(i=i), start=0.0, base=base)
    out_names = [f"tau[{i}]" for i in range(1, n + 1)] + list(functions.diag_names)
    for name in out_names:
        base = name.partition("[")[0]
        if base not in OUTPUT_UNITS:
            raise FMUSpecError(f"{functions.law}: no unit/description for output {name} (the "
                               f"FMUs know the diagnostics {', '.join(OUTPUT_UNITS)})")
        add(name=name, causality="output",
            variability="discrete" if base in DISCRETE_OUTPUTS else "continuous",
            unit=OUTPUT_UNITS[base], initial="calculated", base=base,
            description=OUTPUT_DESCRIPTIONS[base].format(i=_index_label(name)))
    signal_bases = {b for b, _, _ in INPUT_SIGNALS} | set(OUTPUT_UNITS)
    cls = type(params)
    per_joint = set(cls.per_joint)
    unknown = {f: u for f, u in cls.units.items() if u is not None and u not in UNIT_DEFINITIONS}
    if unknown:  # a law from outside the project: its units must be ours (fmus/units.py)
        raise FMUSpecError(
            f"{functions.law}: " + ", ".join(f"parameter {f} has unit {u!r}"
                                              for f, u in unknown.items())
            + f", not one of the FMUs' units ({', '.join(UNIT_DEFINITIONS)})")
    for py_name, value in zip(params.names(), params.to_vector(), strict=True):
        fld = py_name.partition("[")[0]
        base = PARAMETER_RENAMES.get(fld, fld)
        if base in signal_bases:
            raise FMUSpecError(f"{functions.law}: parameter {fld} clashes with a signal name")
        text = cls.descriptions.get(fld, fld)
        if fld in per_joint:
            text += f", joint {_index_label(py_name)}"
        if base != fld:
            text += f" (Python field {cls.__name__}.{fld})"
        add(name=base + py_name[len(fld):], causality="parameter", variability="tunable",
            unit=cls.units.get(fld), description=text, start=float(value), initial="exact",
            field=fld, base=base)

    out_dep, init_dep = _dependencies(functions, variables)
    return FMUSpec(
        law=functions.law, model_identifier=functions.law, robot_name=robot_name, n_dof=n,
        nx=functions.nx, params=params, variables=tuple(variables),
        state_names=tuple(functions.state_names), diag_names=tuple(functions.diag_names),
        output_dependencies=out_dep, initial_dependencies=init_dep,
    )


def _dependencies(functions: LawFunctions, variables: list[Variable]):
    """Structural dependencies from the Jacobian sparsity of the step function.

    Outputs (step mode): y = g(x, u; theta) on the inputs u only (FMI lists no parameters
    there). InitialUnknowns: y at x = init(q, dq; theta), on the inputs and parameters.
    Also checks what the C glue relies on: the outputs do not depend on t or h, so they can
    be evaluated before fmi2DoStep has told the FMU the step size.
    """
    step, init = functions.step, functions.init
    syms = [cs.SX.sym(name, step.size1_in(i), step.size2_in(i))
            for i, name in enumerate(STEP_INPUTS)]
    x, q, dq, q_d, dq_d, ddq_d, t, h, theta = syms
    _, tau, diag = step(*syms)
    y = cs.vertcat(tau, diag)
    u = cs.vertcat(q, dq, q_d, dq_d, ddq_d)
    if cs.jacobian_sparsity(y, cs.vertcat(t, h)).nnz():
        raise FMUSpecError(f"{functions.law}: tau/diag depend on t or h; the glue evaluates "
                           "the outputs before it knows the step size")
    x0 = init(q, dq, theta)
    _, tau0, diag0 = step(x0, q, dq, q_d, dq_d, ddq_d, t, h, theta)
    y0 = cs.vertcat(tau0, diag0)
    inputs = [v.vr for v in variables if v.causality == "input"]
    outputs = [v.vr for v in variables if v.causality == "output"]
    params = [v.vr for v in variables if v.causality == "parameter"]

    def table(sp: cs.Sparsity, knowns: list[int]) -> dict[int, tuple[int, ...]]:
        rows, cols = sp.get_triplet()
        deps: dict[int, set[int]] = {vr: set() for vr in outputs}
        for r, c in zip(rows, cols, strict=True):
            deps[outputs[r]].add(knowns[c])
        return {vr: tuple(sorted(d)) for vr, d in deps.items()}

    return (table(cs.jacobian_sparsity(y, u), inputs),
            table(cs.jacobian_sparsity(y0, cs.vertcat(u, theta)), inputs + params))
