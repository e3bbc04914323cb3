"""The system as one FMU: fmpy 0.3.32's container FMU around the component FMUs.

    write_system_fmu(resolve(spec), "out/FxNTSMC-system.fmu", metadata={...})
    check_system_fmu("out/FxNTSMC-system.fmu", resolve(spec), steps=200)

The container is fmpy's prebuilt `container_fmu` binary (FMI 2.0 co-simulation), which
reads `resources/container.json` and runs the nested FMUs, extracted under
`resources/<FMU file stem>/`, with a fixed step. Its schedule, per fixed step h:

    every component: fmi2DoStep(t, h), in the component order
    then every connection, in the order given: get the output, set the input
    (at fmi2ExitInitializationMode: the connections first, then every component's exit)

so a connection listed after the ones feeding its source component reads that component's
output from its new inputs (direct feedthrough): list reference -> law and plant -> law
before law -> plant, and the torque read after a step is tau_{k+1} from the measurement at
t_{k+1}, the step convention of fmus/README.md.

What fmpy's own container writer gets wrong, handled here (the model description is written
here, the JSON with fmpy's `write_configuration` and then corrected):
- connections carry the FMI 2.0 type name ("Real"), which the binary refuses: it wants
  "Float64" ("Int32" for Integer);
- the binary answers value reference 0 with the container's time, so vr 0 is an
  `independent` variable `time` and the mapped variables are vr 1..N, in the order of the
  JSON's `variables` (the binary indexes them as vr - 1).

Variables of the system FMU: "<component>.<variable>" for every output the system exposes
(connected or listed in `outputs`), every bound parameter (causality parameter, start = the
bound value) and every bound input (causality input, start = the bound value).
"""

from __future__ import annotations

import hashlib
import json
import shutil
import tempfile
import zipfile
from pathlib import Path

from lxml import etree

from fmus.build import guid_from_digest
from fmus.system.archive import write_zip
from fmus.system.model import ResolvedSystem, SystemSpecError, literal
from fmus.system.ssp import METADATA
from fmus.units import add_unit, base_of

CONTAINER_ID = "container_fmu"
_JSON_TYPES = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "String": "String"}


def _fmi_type(variable) -> str:
    """The container's type of a component variable: an Enumeration is exposed as Integer
    (FMI 2.0 sets both with fmi2SetInteger; the binary knows no enumerations)."""
    return "Integer" if variable.type == "Enumeration" else variable.type


def container_variables(system: ResolvedSystem) -> list[tuple[str, str]]:
    """(path, causality) of the system FMU's variables after `time`, in value-reference
    order 1..N: the exposed outputs (component order, then model order), then the bound
    parameters and inputs (in the order of the parameter set)."""
    spec = system.spec
    exposed = {a for a, _ in spec.connections} | set(spec.outputs)
    out = []
    for c in system.components:
        for name, v in c.variables.items():
            if f"{c.name}.{name}" in exposed and v.causality == "output":
                out.append((f"{c.name}.{name}", "output"))
    for p in spec.parameters:
        out.append((p, system.variable(p).causality))
    return out


def _model_description(system: ResolvedSystem, guid: str) -> etree._Element:
    spec = system.spec
    md = etree.Element("fmiModelDescription", fmiVersion="2.0", modelName=spec.name,
                       guid=guid, description=spec.description or f"system {spec.name}",
                       generationTool="fxsmc.fmus.system (fmpy container_fmu)",
                       variableNamingConvention="structured", numberOfEventIndicators="0")
    etree.SubElement(md, "CoSimulation", modelIdentifier=CONTAINER_ID,
                     canHandleVariableCommunicationStepSize="false",
                     canNotUseMemoryManagementFunctions="true")
    units = {}
    for c in system.components:
        for u in c.model_description.unitDefinitions:
            units.setdefault(u.name, u)
    variables = container_variables(system)
    used = sorted({system.variable(p).unit for p, _ in variables
                   if system.variable(p).unit} & set(units))
    if used:
        ud = etree.SubElement(md, "UnitDefinitions")
        for name in used:  # as the component's FMU defines it, factor and offset too
            add_unit(etree.SubElement, ud, name, base_of(units[name]))
    etree.SubElement(md, "DefaultExperiment", startTime=repr(float(spec.start_time_s)),
                     stopTime=repr(float(spec.stop_time_s)), stepSize=repr(float(spec.step_s)))
    mv = etree.SubElement(md, "ModelVariables")
    t = etree.SubElement(mv, "ScalarVariable", name="time", valueReference="0",
                         causality="independent", variability="continuous",
                         description="simulation time")
    etree.SubElement(t, "Real", unit="s") if "s" in used else etree.SubElement(t, "Real")
    for vr, (path, causality) in enumerate(variables, start=1):
        v = system.variable(path)
        attrs = dict(name=path, valueReference=str(vr), causality=causality)
        if v.description:
            attrs["description"] = v.description
        if causality == "output":
            attrs["variability"] = v.variability or "continuous"
        elif causality == "parameter":
            attrs["variability"] = v.variability or "tunable"
            attrs["initial"] = "exact"
        else:
            attrs["variability"] = v.variability or "continuous"
        sv = etree.SubElement(mv, "ScalarVariable", **attrs)
        typ = etree.SubElement(sv, _fmi_type(v))
        if v.type == "Real" and v.unit:
            typ.set("unit", v.unit)
        if causality != "output":
            typ.set("start", literal(_fmi_type(v), spec.parameters[path]))
    ms = etree.SubElement(md, "ModelStructure")
    outs = [i for i, (_, c) in enumerate(variables, start=2) if c == "output"]
    if outs:
        o = etree.SubElement(ms, "Outputs")
        for i in outs:
            etree.SubElement(o, "Unknown", index=str(i))
        iu = etree.SubElement(ms, "InitialUnknowns")
        for i in outs:
            etree.SubElement(iu, "Unknown", index=str(i))
    return md


def _configuration(system: ResolvedSystem, guid: str, path: Path) -> None:
    """container.json: fmpy's write_configuration, then the corrections of the module doc."""
    from fmpy.container_fmu import write_configuration
    from fmpy.container_fmu.config import Component, Configuration, Connection
    from fmpy.model_description import CoSimulation, ModelDescription, ModelVariable

    spec = system.spec
    comps = {c.name: Component(name=c.name, filename=c.fmu, modelDescription=c.model_description)
             for c in system.components}
    md = ModelDescription(fmiVersion="2.0", modelName=spec.name, instantiationToken=guid,
                          coSimulation=CoSimulation(modelIdentifier=CONTAINER_ID,
                                                    fixedInternalStepSize=spec.step_s))
    mappings = {}
    for vr, (p, causality) in enumerate(container_variables(system), start=1):
        comp, var = p.split(".", 1)
        v = system.variable(p)
        cv = ModelVariable(name=p, valueReference=vr, type=_fmi_type(v), causality=causality)
        if causality != "output":
            cv.start = literal(_fmi_type(v), spec.parameters[p])
        mappings[cv] = [(comps[comp], v)]
    connections = []
    for a, b in spec.connections:
        ca, _ = a.split(".", 1)
        cb, _ = b.split(".", 1)
        connections.append(Connection(startElement=comps[ca],
                                      startConnectors=[system.variable(a)],
                                      endElement=comps[cb], endConnectors=[system.variable(b)]))
    config = Configuration(parallelDoStep=False, modelDescription=md,
                           components=list(comps.values()), connections=connections,
                           variableMappings=mappings)
    write_configuration(config, path)
    data = json.loads(path.read_text(encoding="utf-8"))
    for c in data["connections"]:
        c["variableType"] = _JSON_TYPES.get(c["variableType"], c["variableType"])
    for v in data["variables"]:
        v["variableType"] = _JSON_TYPES.get(v["variableType"], v["variableType"])
    path.write_text(json.dumps(data, indent=1), encoding="utf-8")


def container_binary() -> Path:
    import fmpy

    return Path(fmpy.__file__).parent / "container_fmu" / "binaries" / "x86_64-linux" / \
        "container_fmu.so"


# written where the GUID goes while the content is hashed, then replaced by the GUID
PLACEHOLDER_GUID = "{00000000-0000-0000-0000-000000000000}"


def content_guid(members: list[tuple[str, bytes]]) -> str:
    """The GUID of an FMU whose (arcname, bytes) members hold PLACEHOLDER_GUID where the
    GUID goes: a version-8 UUID (RFC 9562, "custom") of the first 122 bits of SHA-256 over
    every member's name and bytes. Any change to what is written (modelDescription.xml,
    container.json, a component FMU, the binary, the metadata) gives another GUID, as FMI
    2.0 asks of one; the same bytes give the same GUID."""
    h = hashlib.sha256(b"fxsmc.system-fmu/2\0")
    for name, data in sorted(members):
        h.update(hashlib.sha256(name.encode("utf-8")).digest())
        h.update(hashlib.sha256(data).digest())
    return guid_from_digest(h.digest())


def write_system_fmu(system: ResolvedSystem, out: str | Path, *,
                     metadata: dict | None = None) -> Path:
    """Write `system` as one FMI 2.0 co-simulation FMU (linux64; atomically and
    reproducibly: fmus.system.archive.write_zip; the GUID from content_guid)."""
    out = Path(out)
    with tempfile.TemporaryDirectory(prefix="fxsmc-container-") as tmp:
        root = Path(tmp)
        (root / "resources").mkdir()
        md = _model_description(system, PLACEHOLDER_GUID)
        (root / "modelDescription.xml").write_bytes(
            etree.tostring(md, xml_declaration=True, encoding="UTF-8", pretty_print=True))
        _configuration(system, PLACEHOLDER_GUID, root / "resources" / "container.json")
        for c in system.components:
            dest = root / "resources" / c.fmu.stem
            if not dest.exists():
                with zipfile.ZipFile(c.fmu) as zf:
                    zf.extractall(dest)
        binary = root / "binaries" / "linux64"
        binary.mkdir(parents=True)
        shutil.copyfile(container_binary(), binary / f"{CONTAINER_ID}.so")
        if metadata is not None:
            (root / METADATA).write_text(json.dumps(metadata, indent=1, sort_keys=True))
        members = [(p.relative_to(root).as_posix(), p.read_bytes()) for p in root.rglob("*")
                   if p.is_file()]
        guid = content_guid(members)
        members = [(name, data.replace(PLACEHOLDER_GUID.encode(), guid.encode())
                    if name in ("modelDescription.xml", "resources/container.json") else data)
                   for name, data in members]
        return write_zip(out, members, first=("modelDescription.xml",))


def check_system_fmu(path: str | Path, system: ResolvedSystem, *, steps: int = 100) -> int:
    """Check the system FMU against its components; return the number of values compared.

    Static: vr 0 is `time`; every variable's mapping points at the component variable its
    name says; connection types are "Float64". Dynamic: the system FMU and, separately,
    every component FMU (same parameters, the container's schedule replayed here) run
    `steps` steps; every mapped variable must read exactly the component's value, at
    initialization and after every step. SystemSpecError names the first mismatch.
    """
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    from fmus.system.instances import open_component, set_value

    path = Path(path)
    md = read_model_description(str(path), validate=True)
    if md.modelVariables[0].name != "time" or md.modelVariables[0].causality != "independent":
        raise SystemSpecError(f"{path.name}: value reference 0 is not the independent time")
    with zipfile.ZipFile(path) as zf:
        conf = json.loads(zf.read("resources/container.json"))
    names = [c.name for c in system.components]
    expected = container_variables(system)
    variables = [v for v in md.modelVariables if v.valueReference != 0]
    if [v.name for v in variables] != [p for p, _ in expected]:
        raise SystemSpecError(f"{path.name}: its variables are not those of the system")
    for v, entry in zip(variables, conf["variables"], strict=True):
        comp, var = v.name.split(".", 1)
        want = [names.index(comp), system.variable(v.name).valueReference]
        if entry["mappings"] != [want]:
            raise SystemSpecError(f"{path.name}: variable {v.name} (vr {v.valueReference}) is "
                                  f"mapped to {entry['mappings']}, not {want}")
    for c in conf["connections"]:
        if c["variableType"] not in _JSON_TYPES.values():
            raise SystemSpecError(f"{path.name}: a connection has type {c['variableType']!r}")

    spec = system.spec
    h = spec.step_s
    dirs = []
    try:
        box = FMU2Slave(guid=md.guid, unzipDirectory=(d := extract(str(path))),
                        modelIdentifier=CONTAINER_ID, instanceName="system")
        dirs.append(d)
        parts = {}
        for c in system.components:
            parts[c.name], d = open_component(c)
            dirs.append(d)
        box.instantiate()
        for f in parts.values():
            f.instantiate()
        for p, value in spec.parameters.items():
            comp, _ = p.split(".", 1)
            set_value(parts[comp], system.variable(p), value)
        for f in [box, *parts.values()]:
            f.setupExperiment(startTime=spec.start_time_s)
            f.enterInitializationMode()
        wired = [(parts[a.split(".", 1)[0]], system.variable(a).valueReference,
                  parts[b.split(".", 1)[0]], system.variable(b).valueReference)
                 for a, b in spec.connections]

        def propagate():
            for src, vs, dst, vd in wired:
                dst.setReal([vd], src.getReal([vs]))

        propagate()
        box.exitInitializationMode()
        for f in parts.values():
            f.exitInitializationMode()
        mapped = [(v.valueReference, parts[v.name.split(".", 1)[0]],
                   system.variable(v.name).valueReference, v.name)
                  for v in variables if v.type == "Real"]
        compared = 0
        t = spec.start_time_s
        for k in range(steps + 1):
            got = box.getReal([m[0] for m in mapped])
            for (_, comp, vr, name), value in zip(mapped, got, strict=True):
                want = comp.getReal([vr])[0]
                if not (value == want or (value != value and want != want)):
                    raise SystemSpecError(f"{path.name}: {name} reads {value!r} at t = {t:g} "
                                          f"s; the component reads {want!r}")
                compared += 1
            if k == steps:
                break
            box.doStep(currentCommunicationPoint=t, communicationStepSize=h)
            for f in parts.values():
                f.doStep(currentCommunicationPoint=t, communicationStepSize=h)
            propagate()
            t = spec.start_time_s + (k + 1) * h  # as the container counts its steps
        for f in [box, *parts.values()]:
            f.terminate()
            f.freeInstance()
        return compared
    finally:
        for d in dirs:
            shutil.rmtree(d, ignore_errors=True)

