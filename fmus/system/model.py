"""A co-simulation system of FMI 2.0 co-simulation FMUs, as data, checked against the FMUs.

    spec = SystemSpec(
        name="FxNTSMC",
        components=[Component("reference", "Reference.fmu"), Component("law", "FxNTSMC.fmu"),
                    Component("plant", "Plant.fmu")],
        connections=array_connections("plant", "q", "law", "q", 3) + ...,
        parameters={"law.beta": 2.5, "plant.q0[1]": -1.6},
        outputs=["plant.q[1]", ...],          # unconnected outputs to expose / record
        stop_time_s=20.0, step_s=1e-3)
    system = resolve(spec)                    # SystemSpecError naming the first bad element

Names: a variable of a component is addressed as "<component>.<FMU variable name>", e.g.
"law.tau[1]" (the FMU's structured names, one scalar per array element). Connections go
from an output to an input; every input is fed at most once; a bound parameter is a variable
of causality parameter, or an input that no connection feeds (then it is the input's
constant value). The component order is the stepping order of the system FMU.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

from plant.trajectory import PAPER_DURATION_S, PAPER_STEP_S

# fmpy's SSP simulation matches parameters to components by name prefix ("law" would also
# claim "law2.beta"), and a dot would split a name: plain identifiers, none a prefix of
# another, are the names every importer accepts.
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


class SystemSpecError(ValueError):
    """A system that cannot be written or run; the message names the element."""


@dataclass(frozen=True)
class Component:
    name: str
    fmu: Path | str


@dataclass(frozen=True)
class SystemSpec:
    name: str
    components: list[Component]
    connections: list[tuple[str, str]] = field(default_factory=list)  # ("a.y[1]", "b.u[1]")
    parameters: dict[str, float | int | bool | str] = field(default_factory=dict)
    outputs: list[str] = field(default_factory=list)
    start_time_s: float = 0.0
    stop_time_s: float = PAPER_DURATION_S
    step_s: float = PAPER_STEP_S
    description: str = ""


def array_connections(src: str, src_base: str, dst: str, dst_base: str,
                      n: int) -> list[tuple[str, str]]:
    """src.src_base[i] -> dst.dst_base[i] for i = 1..n (one connection per element)."""
    return [(f"{src}.{src_base}[{i}]", f"{dst}.{dst_base}[{i}]") for i in range(1, n + 1)]


@dataclass
class ResolvedComponent:
    name: str
    fmu: Path
    model_description: object                 # fmpy.model_description.ModelDescription
    variables: dict[str, object]              # name -> fmpy ModelVariable

    @property
    def source(self) -> str:
        """The FMU's path inside the archive."""
        return f"resources/{self.fmu.name}"


@dataclass
class ResolvedSystem:
    spec: SystemSpec
    components: list[ResolvedComponent]

    def component(self, name: str) -> ResolvedComponent:
        return next(c for c in self.components if c.name == name)

    def variable(self, path: str):
        comp, var = path.split(".", 1)
        return self.component(comp).variables[var]

    def connectors(self, comp: str) -> list[tuple[str, str]]:
        """(variable, kind) of the component's connectors in the SSD, model order."""
        used: dict[str, str] = {}
        for a, b in self.spec.connections:
            used[a] = "output"
            used[b] = "input"
        for o in self.spec.outputs:
            used[o] = "output"
        for p in self.spec.parameters:
            if self.variable(p).causality == "parameter":
                used[p] = "parameter"
        c = self.component(comp)
        return [(v, used[f"{comp}.{v}"]) for v in c.variables if f"{comp}.{v}" in used]


def _split(path: str, what: str, components: dict[str, ResolvedComponent]):
    comp, dot, var = path.partition(".")
    if not dot or not var:
        raise SystemSpecError(f"{what} {path!r}: expected <component>.<variable>")
    if comp not in components:
        raise SystemSpecError(f"{what} {path!r}: no component {comp!r} "
                          f"(components: {', '.join(components)})")
    variables = components[comp].variables
    if var not in variables:
        raise SystemSpecError(f"{what} {path!r}: {comp} ({components[comp].fmu.name}) has no "
                          f"variable {var!r}")
    return variables[var]


def _check_name(name: str, names: list[str]) -> None:
    if not _NAME.fullmatch(name):
        raise SystemSpecError(f"component {name!r}: the name must be an identifier "
                          f"(letters, digits, _)")
    clash = [o for o in names if o != name and o.startswith(name)]
    if clash:
        raise SystemSpecError(f"component {name!r}: a prefix of component {clash[0]!r} "
                          f"(fmpy's SSP simulation would confuse their parameters)")


def resolve(spec: SystemSpec) -> ResolvedSystem:
    """Check `spec` against its FMUs; SystemSpecError names the first bad element."""
    from fmpy import read_model_description

    if not _NAME.fullmatch(spec.name):
        raise SystemSpecError(f"system name {spec.name!r}: must be an identifier")
    for what, v in (("start_time_s", spec.start_time_s), ("stop_time_s", spec.stop_time_s),
                    ("step_s", spec.step_s)):
        if not (isinstance(v, int | float) and math.isfinite(v)):
            raise SystemSpecError(f"{what} = {v!r}: must be a finite number")
    if not spec.step_s > 0 or not spec.stop_time_s > spec.start_time_s:
        raise SystemSpecError(f"experiment [{spec.start_time_s}, {spec.stop_time_s}] s with step "
                          f"{spec.step_s} s: need step > 0 and stop > start")
    if not spec.components:
        raise SystemSpecError(f"system {spec.name}: no components")
    names = [c.name for c in spec.components]
    if len(set(names)) != len(names):
        dup = next(n for n in names if names.count(n) > 1)
        raise SystemSpecError(f"component {dup!r}: the name is used twice")
    components: dict[str, ResolvedComponent] = {}
    sources: dict[str, Path] = {}
    for c in spec.components:
        _check_name(c.name, names)
        path = Path(c.fmu)
        if not path.is_file():
            raise SystemSpecError(f"component {c.name!r}: FMU {path} does not exist")
        other = sources.get(path.name)
        if other is not None and other.resolve() != path.resolve():
            raise SystemSpecError(f"component {c.name!r}: FMU {path} has the same file name as "
                              f"{other}, a different file")
        sources[path.name] = path
        try:
            md = read_model_description(str(path), validate=True)
        except Exception as exc:
            raise SystemSpecError(f"component {c.name!r}: {path} is not a valid FMU: "
                              f"{str(exc).splitlines()[0]}") from None
        if md.fmiVersion != "2.0" or md.coSimulation is None:
            raise SystemSpecError(f"component {c.name!r}: {path} is not an FMI 2.0 "
                              f"co-simulation FMU")
        components[c.name] = ResolvedComponent(c.name, path, md,
                                               {v.name: v for v in md.modelVariables})

    fed: dict[str, str] = {}
    for a, b in spec.connections:
        what = f"connection {a} -> {b}:"
        va = _split(a, f"{what} start", components)
        vb = _split(b, f"{what} end", components)
        if va.causality != "output":
            raise SystemSpecError(f"{what} {a} is a {va.causality}, not an output")
        if vb.causality != "input":
            raise SystemSpecError(f"{what} {b} is a {vb.causality}, not an input")
        if va.type != vb.type:
            raise SystemSpecError(f"{what} types differ ({va.type} -> {vb.type})")
        if b in fed:
            raise SystemSpecError(f"{what} {b} is already fed by {fed[b]}")
        fed[b] = a
    for o in spec.outputs:
        v = _split(o, "output", components)
        if v.causality != "output":
            raise SystemSpecError(f"output {o}: is a {v.causality}, not an output")
    for p, value in spec.parameters.items():
        v = _split(p, "parameter", components)
        if v.causality not in ("parameter", "input"):
            raise SystemSpecError(f"parameter {p}: is a {v.causality}; only parameters and "
                              f"unconnected inputs can be bound")
        if p in fed:
            raise SystemSpecError(f"parameter {p}: the input is fed by the connection from "
                              f"{fed[p]}; it cannot also be bound")
        if v.variability == "constant":
            raise SystemSpecError(f"parameter {p}: is a constant")
        _check_value(p, v.type, value)
    return ResolvedSystem(spec, [components[n] for n in names])


def _check_value(path: str, vtype: str, value) -> None:
    ok = {"Real": isinstance(value, int | float) and not isinstance(value, bool)
          and math.isfinite(value),
          "Integer": isinstance(value, int) and not isinstance(value, bool),
          "Enumeration": isinstance(value, int) and not isinstance(value, bool),
          "Boolean": isinstance(value, bool),
          "String": isinstance(value, str)}.get(vtype, False)
    if not ok:
        raise SystemSpecError(f"parameter {path} = {value!r}: not a valid {vtype} value")


def literal(vtype: str, value) -> str:
    """The XML literal of a parameter value (Real: round-trips exactly)."""
    if vtype == "Real":
        return repr(float(value))
    if vtype == "Boolean":
        return "true" if value else "false"
    return str(value)
