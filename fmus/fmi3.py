"""The FMI 3.0 form of an `FMUSpec`: array variables, modelDescription, C tables, build file.

The FMI 2.0 FMU's scalars `q[1]` .. `q[n]` become one Float64 array `q` with a
`<Dimension valueReference=...>` of `n`, the number of joints (the tool point `x`, `x_d`
have the fixed dimension 3). The build fixes n, so it is a UInt64 constant (causality
local), not a structural parameter: FMI 3.0 lets a Dimension refer to either, and a
structural parameter is one the importer may change in Configuration Mode. `n` is declared
first, before every array it sizes: importers such as the Reference FMUs' fmusim resolve a
Dimension's value reference while they read the variable list. Both FMUs of a component
share the C core, so an FMI 3.0 array is just a run of the FMI 2.0 value array:

    FMI 3.0 vr k  ->  elements vars[off_k .. off_k + len_k - 1]   (row-major = joint order)

Value references: the arrays and scalars in the FMI 2.0 order (inputs, outputs,
parameters), then `time` and `n` (declared first in modelDescription.xml, its value
reference last). Integer parameters are Int32, Enumerations use Int64 (FMI 3.0).
"""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass

from fmus.spec import (
    DEFAULT_START_S,
    DEFAULT_STEP_S,
    DEFAULT_STOP_S,
    LOG_CATEGORIES,
    FMUSpec,
    Variable,
)
from fmus.units import UNIT_DEFINITIONS, add_unit

N_NAME = "n"
FIXED_3 = frozenset({"x", "x_d"})  # tool-point positions: 3 elements on any arm
# displayUnit per unit: degrees for angles (factor: value in deg = factor * value in rad)
DISPLAY_UNITS: dict[str, tuple[str, float]] = {
    "rad": ("deg", 180.0 / math.pi),
    "rad/s": ("deg/s", 180.0 / math.pi),
    "rad/s2": ("deg/s2", 180.0 / math.pi),
    "rad/s3": ("deg/s3", 180.0 / math.pi),
}
TYPE_CODES = {"Float64": 0, "Int32": 1, "Enumeration": 2, "UInt64": 3}


@dataclass(frozen=True)
class Variable3:
    """One FMI 3.0 variable: a scalar or an array over FMI 2.0 elements."""

    name: str
    vr: int
    type: str                  # Float64 | Int32 | Enumeration | UInt64
    elements: tuple[Variable, ...]  # () for n
    causality: str
    variability: str
    description: str
    dimension: str | None = None    # None scalar; "n" the joints; else a fixed size

    @property
    def offset(self) -> int:
        """First element in the core's value array; -1 for n, -2 for time (the glue's)."""
        if self.elements:
            return self.elements[0].vr
        return -2 if self.causality == "independent" else -1

    @property
    def length(self) -> int:
        return len(self.elements) if self.elements else 1


def _array_description(elements: list[Variable]) -> str:
    """The array's description: element 1's with 'joint 1' -> 'joint i', 's_1' -> 's_i';
    for the 3-vectors the words that differ between the elements joined ('x, y, z')."""
    first = elements[0]
    if first.base in FIXED_3:
        words = [e.description.split(" ") for e in elements]
        if len({len(w) for w in words}) == 1:
            return " ".join(", ".join(dict.fromkeys(col)) for col in zip(*words, strict=True))
    text = re.sub(r"(?<=[ _])1\b", "i", first.description)
    return text + " (one element per joint)" if text != first.description else text


def variables3(spec: FMUSpec) -> list[Variable3]:
    """The FMI 3.0 variables of `spec`, in value-reference order (n last)."""
    groups: list[list[Variable]] = []
    for v in spec.variables:
        is_elem = "[" in v.name
        if (groups and is_elem and "[" in groups[-1][0].name and groups[-1][0].base == v.base
                and groups[-1][0].causality == v.causality):
            groups[-1].append(v)
        else:
            groups.append([v])
    out: list[Variable3] = []
    for g in groups:
        first = g[0]
        labels = [e.name.partition("[")[2].rstrip("]") for e in g]
        if "[" in first.name and labels != [str(i) for i in range(1, len(g) + 1)]:
            raise ValueError(f"{spec.model_identifier}: {first.base} is not a 1-based array")
        typ = {"Real": "Float64", "Integer": "Int32"}.get(first.type, first.type)
        if "[" in first.name:
            dim = N_NAME if (len(g) == spec.n_dof and first.base not in FIXED_3) else str(len(g))
            name, text = first.base, _array_description(g)
        else:
            dim, name, text = None, first.name, first.description
        out.append(Variable3(name=name, vr=len(out), type=typ, elements=tuple(g),
                             causality=first.causality, variability=first.variability,
                             description=text, dimension=dim))
    out.append(Variable3(name="time", vr=len(out), type="Float64", elements=(),
                         causality="independent", variability="continuous",
                         description="simulation time (the current communication point)"))
    out.append(Variable3(name=N_NAME, vr=len(out), type="UInt64", elements=(),
                         causality="local", variability="constant",
                         description="number of joints: the size of the per-joint arrays "
                                     "(a constant of the build)"))
    return out


def declaration_order(vs: list[Variable3]) -> list[Variable3]:
    """The variables in modelDescription.xml's order: `n` first (every Dimension that
    refers to it comes after it), then the others in value-reference order."""
    return [v for v in vs if v.name == N_NAME] + [v for v in vs if v.name != N_NAME]


def _num(x: float) -> str:
    return repr(float(x))


def _start_text(v: Variable3) -> str | None:
    if not v.elements:
        return None
    starts = [e.start for e in v.elements]
    if any(s is None for s in starts):
        return None
    if v.type == "Float64":
        return " ".join(_num(s) for s in starts)
    return " ".join(str(int(s)) for s in starts)


def model_description3_xml(spec: FMUSpec, token: str, *, generation_tool: str,
                           version: str) -> str:
    """modelDescription.xml (FMI 3.0 co-simulation) of `spec`; deterministic text."""
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "3.0",
        "modelName": spec.model_identifier,
        "instantiationToken": token,
        "description": spec.description or (
            f"{spec.law} control law for the {spec.n_dof}-DOF arm '{spec.robot_name}' "
            f"(fxsmc reproduction): a sampled controller with direct feedthrough. Set the "
            f"inputs at t_k, read tau (to hold over [t_k, t_k + h]), then fmi3DoStep(t_k, h) "
            f"advances the internal state; see documentation/index.html."),
        "author": "fxsmc",
        "version": version,
        "license": "MIT",
        "generationTool": generation_tool,
        "variableNamingConvention": "structured",
    })
    ET.SubElement(root, "CoSimulation", {
        "modelIdentifier": spec.model_identifier,
        "needsExecutionTool": "false",
        "canBeInstantiatedOnlyOncePerProcess": "false",
        "canGetAndSetFMUState": "true",
        "canSerializeFMUState": "true",
        "providesDirectionalDerivatives": "false",
        "providesAdjointDerivatives": "false",
        "providesPerElementDependencies": "false",
        "canHandleVariableCommunicationStepSize": "true",
        "maxOutputDerivativeOrder": "0",
        "providesIntermediateUpdate": "false",
        "mightReturnEarlyFromDoStep": "false",
        "canReturnEarlyAfterIntermediateUpdate": "false",
        "hasEventMode": "false",
        "providesEvaluateDiscreteStates": "false",
    })
    used = {v.unit for v in spec.variables if v.unit} | {"s"}
    missing = used - set(UNIT_DEFINITIONS)
    if missing:
        raise ValueError(f"units without a definition: {sorted(missing)}")
    units = ET.SubElement(root, "UnitDefinitions")
    for name, exps in UNIT_DEFINITIONS.items():
        if name in used:
            display = None
            if name in DISPLAY_UNITS:
                dname, factor = DISPLAY_UNITS[name]
                display = {"name": dname, "factor": _num(factor)}
            add_unit(ET.SubElement, units, name, exps, display=display)
    if spec.enumerations:
        types = ET.SubElement(root, "TypeDefinitions")
        for name, items in spec.enumerations.items():
            et = ET.SubElement(types, "EnumerationType", {"name": name})
            for k, item in enumerate(items):
                ET.SubElement(et, "Item", {"name": item, "value": str(k)})
    cats = ET.SubElement(root, "LogCategories")
    for name, text in LOG_CATEGORIES:
        ET.SubElement(cats, "Category", {"name": name, "description": text})
    ET.SubElement(root, "DefaultExperiment", {
        "startTime": _num(DEFAULT_START_S), "stopTime": _num(DEFAULT_STOP_S),
        "stepSize": _num(DEFAULT_STEP_S)})

    vs = variables3(spec)
    n_vr = vs[-1].vr
    mv = ET.SubElement(root, "ModelVariables")
    for v in declaration_order(vs):
        attrs = {"name": v.name, "valueReference": str(v.vr), "description": v.description,
                 "causality": v.causality, "variability": v.variability}
        first = v.elements[0] if v.elements else None
        if first is not None and first.initial is not None and v.causality != "input":
            attrs["initial"] = first.initial
        if first is not None and first.declared_type:
            attrs["declaredType"] = first.declared_type
        if first is not None and first.unit and v.type == "Float64":
            attrs["unit"] = first.unit
            if first.unit in DISPLAY_UNITS:
                attrs["displayUnit"] = DISPLAY_UNITS[first.unit][0]
        if v.causality == "independent":
            attrs["unit"] = "s"
        if first is not None and first.min_max is not None:
            attrs["min"], attrs["max"] = (str(int(x)) for x in first.min_max)
        start = _start_text(v) if v.elements else (
            str(spec.n_dof) if v.name == N_NAME else None)
        if start is not None:
            attrs["start"] = start
        el = ET.SubElement(mv, v.type, attrs)
        if v.dimension == N_NAME:
            ET.SubElement(el, "Dimension", {"valueReference": str(n_vr)})
        elif v.dimension is not None:
            ET.SubElement(el, "Dimension", {"start": v.dimension})

    of = {e.vr: v.vr for v in vs for e in v.elements}  # FMI 2.0 vr -> FMI 3.0 vr
    ms = ET.SubElement(root, "ModelStructure")
    outs = [v for v in vs if v.causality == "output"]
    for tag, table in (("Output", spec.output_dependencies),
                       ("InitialUnknown", spec.initial_dependencies)):
        for v in outs:
            deps = sorted({of[d] for e in v.elements for d in table[e.vr]})
            ET.SubElement(ms, tag, {"valueReference": str(v.vr),
                                    "dependencies": " ".join(map(str, deps))})
    ET.indent(root, space="  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") \
        + "\n"


def c_tables(spec: FMUSpec) -> str:
    """The FMI 3.0 variable table of the glue (fxsmc_fmi3.c's header lists it)."""
    vs = variables3(spec)

    def table(values):
        return ", ".join(str(x) for x in values)

    return f"""\
/* FMI 3.0 variables by value reference: first element in vars[], element count, type */
#define FX3_NV {len(vs)}
#define FX3_N {spec.n_dof}
static const int fx3_off[FX3_NV] = {{{table(v.offset for v in vs)}}};
static const int fx3_len[FX3_NV] = {{{table(v.length for v in vs)}}};
static const int fx3_type[FX3_NV] = {{{table(TYPE_CODES[v.type] for v in vs)}}};
"""


def build_description_xml(ident: str, cflags: tuple[str, ...]) -> str:
    """sources/buildDescription.xml (FMI 3.0): the one file to compile, its flags, libm."""
    flags = " ".join(f for f in cflags if f.startswith("-f") and f not in ("-fPIC",)
                     and not f.startswith("-fvisibility"))
    root = ET.Element("fmiBuildDescription", {"fmiVersion": "3.0"})
    bc = ET.SubElement(root, "BuildConfiguration", {"modelIdentifier": ident})
    sfs = ET.SubElement(bc, "SourceFileSet", {"language": "C99", "compilerOptions": flags})
    ET.SubElement(sfs, "SourceFile", {"name": f"{ident}.c"})
    ET.SubElement(bc, "Library", {"name": "m"})
    ET.indent(root, space="  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") \
        + "\n"


def run_check(md, unzipdir: str) -> tuple[list[str], str]:
    """`fxsmc fmu validate`'s run of an FMI 3.0 FMU: a non-finite parameter must be refused
    on leaving initialization mode with a message naming it; after fmi3Reset, initialise
    with the start values, 100 steps of the default step, an FMU state round trip
    (serialized too) that must give the same outputs. Returns (problems, note); never
    raises for a bad FMU."""
    from fmpy.fmi1 import FMICallException

    from fmus.session import FMUSession

    outs = [v for v in md.modelVariables if v.causality == "output" and v.type == "Float64"]
    vrs = [v.valueReference for v in outs]
    n_val = sum(element_count(v) for v in outs)
    h = float(md.defaultExperiment.stepSize) if md.defaultExperiment else DEFAULT_STEP_S
    problems: list[str] = []
    try:
        with FMUSession(unzipdir, model_description=md) as s:
            params = [v for v in md.modelVariables
                      if v.causality == "parameter" and v.type == "Float64"]
            if params:
                p = params[0]
                s.fmu.enterInitializationMode(startTime=0.0)
                s.fmu.setFloat64([p.valueReference], [float("nan")] * element_count(p))
                try:
                    s.fmu.exitInitializationMode()
                    problems.append(f"{p.name} = nan was accepted at "
                                    f"fmi3ExitInitializationMode")
                except FMICallException:
                    if not any(p.name in m for m in s.errors()):
                        problems.append(f"{p.name} = nan was refused without a message "
                                        f"naming it")
                s.fmu.reset()
            s.fmu.enterInitializationMode(startTime=0.0)
            s.fmu.exitInitializationMode()
            for k in range(50):
                s.fmu.doStep(k * h, h)
            blob = s.fmu.serializeFMUState(s.fmu.getFMUState())
            y0 = s.fmu.getFloat64(vrs, n_val)
            for k in range(50, 100):
                s.fmu.doStep(k * h, h)
            s.fmu.setFMUState(s.fmu.deserializeFMUState(blob))
            if s.fmu.getFloat64(vrs, n_val) != y0:
                problems.append("restoring a serialized FMU state changed the outputs")
    except Exception as exc:  # a bad FMU: report, never raise
        problems.append(f"the run failed: {exc}")
    return problems, (f"a non-finite parameter refused; 100 steps of {h:g} s; FMU state "
                      f"round trip exact")


def element_count(v) -> int:
    """Number of elements of an FMI 3.0 variable read by fmpy (its Dimensions multiplied)."""
    size = 1
    for d in getattr(v, "dimensions", None) or []:
        size *= int(d.start) if d.start is not None else int(d.variable.start)
    return size
