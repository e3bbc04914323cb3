"""SSP 1.0 archives of a system: write one, read one back, check it.

    write_ssp(resolve(spec), "out/FxNTSMC.ssp", metadata={...})
    spec = read_ssp("out/FxNTSMC.ssp", workdir)     # SystemSpecError naming a bad element

The archive (SSP 1.0, the schemas fmpy ships are checked on write and on read):

    SystemStructure.ssd          the root system: components, connectors, connections, one
                                 ParameterBinding of the root to resources/<name>.ssv, the
                                 DefaultExperiment, and OMSimulator's annotation
    resources/<FMU file>         every component's FMU (one copy per distinct file)
    resources/<name>.ssv         the parameter set: "<component>.<variable>" = value
                                 (ssv:Real, ssv:Integer, ssv:Boolean only: an Enumeration
                                 is bound as ssv:Integer, its FMI 2.0 value)
    resources/fxsmc-system.json  what `fxsmc system run` needs: the scenario, the channels

SSP 1.0 has no step size. OMSimulator's command line loads an SSP only when the root
ssd:System's ssd:Annotations starts with its own annotation (type "org.openmodelica")
holding oms:Annotations/oms:SimulationInformation/oms:FixedStepMaster with
description="oms-ma" and the stepSize; without it, it aborts with "internal error". Other
tools ignore the annotation; we also read the step from it.
"""

from __future__ import annotations

import json
import tempfile
import zipfile
from pathlib import Path

from lxml import etree

from fmus.system.archive import (
    archive_member,
    distinct_targets,
    extract_member,
    leaves_archive,
    write_zip,
)
from fmus.system.model import (
    Component,
    ResolvedSystem,
    SystemSpec,
    SystemSpecError,
    literal,
    resolve,
)
from fmus.system.schema import NS, OMS_ANNOTATION, validate_xml
from fmus.system.schema import q as _q
from fmus.units import add_unit, base_of

METADATA = "resources/fxsmc-system.json"
SSD = "SystemStructure.ssd"
ROOT_SYSTEM = "root"
_TYPE_ELEMENT = {"Real": "Real", "Integer": "Integer", "Boolean": "Boolean", "String": "String",
                 "Enumeration": "Enumeration"}


def _enum_items(variable) -> list[tuple[str, int]]:
    """(item name, value) of an Enumeration variable's declared type (fmpy SimpleType)."""
    t = variable.declaredType
    return [(i.name, int(i.value)) for i in (t.items if t is not None else [])]


# The binding types every SSP host reads. OMSimulator's SSV import takes ssv:Real,
# ssv:Integer and ssv:Boolean and logs an error for any other (its Values.cpp,
# importStartValuesHelper), so an ssv:Enumeration (an item name, SSP 1.0) or ssv:String
# never reaches its FMU there. An FMI 2.0 Enumeration is set with fmi2SetInteger: it is
# bound as ssv:Integer with its number, which OMSimulator and fmpy apply to it; libcosim
# skips FMI 2.0 Enumeration variables and aborts on an ssc:Enumeration connector, so our
# own components have none (the reference's ik_branch is an Integer; fmus/README.md lists
# what each host reads).
BINDING_TYPES = ("Real", "Integer", "Boolean")
_BINDING_TYPE = {"Real": "Real", "Integer": "Integer", "Boolean": "Boolean",
                 "Enumeration": "Integer"}


def _binding(parent: etree._Element, path: str, name: str, variable, value) -> None:
    """<ssv:Parameter name=...><ssv:Real|Integer|Boolean value=.../></ssv:Parameter>."""
    kind = _BINDING_TYPE.get(variable.type)
    if kind is None:
        raise SystemSpecError(f"parameter {path}: a {variable.type} cannot be bound for "
                              f"every SSP host (OMSimulator reads "
                              f"{', '.join(BINDING_TYPES)} bindings only)")
    if variable.type == "Enumeration" and value not in {v for _, v in _enum_items(variable)}:
        raise SystemSpecError(f"parameter {path} = {value!r}: not an item of its "
                              f"enumeration")
    p = etree.SubElement(parent, _q("ssv", "Parameter"), name=name)
    etree.SubElement(p, _q("ssv", kind), value=literal(kind, value))


class _EnumItem(str):
    """An SSV Enumeration value (an item name), mapped to its number by the FMU's type."""


# ---------------------------------------------------------------------------------------
# writing


def ssd_tree(system: ResolvedSystem, ssv_source: str) -> etree._Element:
    spec = system.spec
    root = etree.Element(_q("ssd", "SystemStructureDescription"),
                         nsmap={k: NS[k] for k in ("ssd", "ssc", "ssv", "oms")},
                         name=spec.name, version="1.0", generationTool="fxsmc.fmus.system")
    if spec.description:
        root.set("description", spec.description)
    sys_el = etree.SubElement(root, _q("ssd", "System"), name=ROOT_SYSTEM)
    bindings = etree.SubElement(sys_el, _q("ssd", "ParameterBindings"))
    etree.SubElement(bindings, _q("ssd", "ParameterBinding"), source=ssv_source)
    elements = etree.SubElement(sys_el, _q("ssd", "Elements"))
    units: dict[str, object] = {}
    enums: dict[str, list[tuple[str, int]]] = {}
    for c in system.components:
        comp = etree.SubElement(elements, _q("ssd", "Component"), name=c.name,
                                type="application/x-fmu-sharedlibrary", source=c.source)
        own = {k.split(".", 1)[1]: v for k, v in spec.parameters.items()
               if k.split(".", 1)[0] == c.name}
        conns = system.connectors(c.name)
        if conns:
            holder = etree.SubElement(comp, _q("ssd", "Connectors"))
            for var, kind in conns:
                v = c.variables[var]
                if v.type not in _TYPE_ELEMENT:
                    raise SystemSpecError(f"{c.name}.{var}: type {v.type} cannot be a "
                                          f"connector here")
                el = etree.SubElement(holder, _q("ssd", "Connector"), name=var, kind=kind)
                t = etree.SubElement(el, _q("ssc", _TYPE_ELEMENT[v.type]))
                if v.type == "Enumeration":
                    # the enumeration's items are declared once on the root (ssd:Enumerations)
                    t.set("name", v.declaredType.name)
                    enums.setdefault(v.declaredType.name, _enum_items(v))
                if v.type == "Real" and v.unit:
                    t.set("unit", v.unit)
                    for u in c.model_description.unitDefinitions:
                        units.setdefault(u.name, u)
        if own:
            # The same values again, inline on the component: libcosim (Open Simulation
            # Platform) reads only component-level inline parameter sets; SSP gives the
            # root's binding precedence, and the values are the same.
            b = etree.SubElement(etree.SubElement(comp, _q("ssd", "ParameterBindings")),
                                 _q("ssd", "ParameterBinding"))
            ps = etree.SubElement(etree.SubElement(b, _q("ssd", "ParameterValues")),
                                  _q("ssv", "ParameterSet"), version="1.0", name=c.name)
            params = etree.SubElement(ps, _q("ssv", "Parameters"))
            for var, value in own.items():
                _binding(params, f"{c.name}.{var}", var, c.variables[var], value)
    if spec.connections:
        conns_el = etree.SubElement(sys_el, _q("ssd", "Connections"))
        for a, b in spec.connections:
            ca, va = a.split(".", 1)
            cb, vb = b.split(".", 1)
            etree.SubElement(conns_el, _q("ssd", "Connection"), startElement=ca,
                             startConnector=va, endElement=cb, endConnector=vb)
    ann = etree.SubElement(etree.SubElement(sys_el, _q("ssd", "Annotations")),
                           _q("ssc", "Annotation"), type=OMS_ANNOTATION)
    sim = etree.SubElement(etree.SubElement(ann, _q("oms", "Annotations")),
                           _q("oms", "SimulationInformation"))
    etree.SubElement(sim, _q("oms", "FixedStepMaster"), description="oms-ma",
                     stepSize=repr(float(spec.step_s)))
    if enums:
        enums_el = etree.SubElement(root, _q("ssd", "Enumerations"))
        for name, items in enums.items():
            e = etree.SubElement(enums_el, _q("ssc", "Enumeration"), name=name)
            for item, value in items:
                etree.SubElement(e, _q("ssc", "Item"), name=item, value=str(value))
    used_units = sorted(n for n in units
                        if root.find(f".//ssc:Real[@unit='{n}']", NS) is not None)
    if used_units:
        units_el = etree.SubElement(root, _q("ssd", "Units"))
        for name in used_units:
            add_unit(etree.SubElement, units_el, name, base_of(units[name]) or {},
                     qualify=lambda tag: _q("ssc", tag))
    etree.SubElement(root, _q("ssd", "DefaultExperiment"),
                     startTime=repr(float(spec.start_time_s)),
                     stopTime=repr(float(spec.stop_time_s)))
    return root


def ssv_tree(system: ResolvedSystem) -> etree._Element:
    root = etree.Element(_q("ssv", "ParameterSet"),
                         nsmap={k: NS[k] for k in ("ssv", "ssc")},
                         version="1.0", name=system.spec.name)
    params = etree.SubElement(root, _q("ssv", "Parameters"))
    for path, value in system.spec.parameters.items():
        _binding(params, path, path, system.variable(path), value)
    return root


def _xml(root: etree._Element) -> bytes:
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)


def write_ssp(system: ResolvedSystem, out: str | Path, *,
              metadata: dict | None = None) -> Path:
    """Write `system` as an SSP 1.0 archive (validated; atomically, reproducibly:
    fmus.system.archive.write_zip)."""
    out = Path(out)
    ssv_source = f"resources/{system.spec.name}.ssv"
    ssd = ssd_tree(system, ssv_source)
    ssv = ssv_tree(system)
    validate_xml(ssd, "SystemStructureDescription.xsd", f"{out.name}/{SSD}")
    validate_xml(ssv, "SystemStructureParameterValues.xsd", f"{out.name}/{ssv_source}")
    members: list[tuple[str, bytes | Path]] = [(SSD, _xml(ssd)), (ssv_source, _xml(ssv))]
    seen = set()
    for c in system.components:
        if c.source not in seen:
            seen.add(c.source)
            members.append((c.source, c.fmu))
    if metadata is not None:
        members.append((METADATA, json.dumps(metadata, indent=1, sort_keys=True).encode()))
    return write_zip(out, members, first=(SSD,))


# ---------------------------------------------------------------------------------------
# reading and checking


def _parse(zf: zipfile.ZipFile, name: str, where: str) -> etree._Element:
    try:
        data = zf.read(name)
    except KeyError:
        raise SystemSpecError(f"{where}: {name} is missing from the archive") from None
    try:
        return etree.fromstring(data)
    except etree.XMLSyntaxError as exc:
        raise SystemSpecError(f"{where}: {name} is not well-formed XML: {exc}") from None


def _value(p: etree._Element, where: str):
    for tag, conv in (("Real", float), ("Integer", int), ("Boolean", lambda s: s == "true"),
                      ("String", str), ("Enumeration", _EnumItem)):
        el = p.find(f"ssv:{tag}", NS)
        if el is not None:
            return conv(el.get("value"))
    raise SystemSpecError(f"{where}: parameter {p.get('name')!r} has no supported value type")


def _parameter_sets(zf, binding: etree._Element, where: str) -> list[etree._Element]:
    sets = []
    source = binding.get("source")
    if source is not None:
        archive_member(zf, source, f"{where}: ParameterBinding")
        ps = _parse(zf, source, f"{where}: ParameterBinding")
        validate_xml(ps, "SystemStructureParameterValues.xsd", f"{where}/{source}")
        sets.append(ps)
    sets += binding.findall("ssd:ParameterValues/ssv:ParameterSet", NS)
    return sets


def step_size(ssd_root: etree._Element) -> float | None:
    """The stepSize of OMSimulator's FixedStepMaster annotation on the root system."""
    el = ssd_root.find("ssd:System/ssd:Annotations/ssc:Annotation[@type='org.openmodelica']/"
                       "oms:Annotations/oms:SimulationInformation/oms:FixedStepMaster", NS)
    return None if el is None else float(el.get("stepSize"))


def read_ssp(path: str | Path, workdir: str | Path) -> tuple[SystemSpec, dict | None]:
    """The system in the SSP archive `path` (FMUs extracted to `workdir`) and its metadata.

    Checks: the archive, SystemStructure.ssd and every bound .ssv against the SSP 1.0
    schemas; every component's FMU present; every connection between declared connectors
    of existing components, output to input, with the FMU causality the connector claims.
    SystemSpecError names the first bad element.
    """
    path, workdir = Path(path), Path(workdir)
    where = path.name
    if not path.is_file():
        raise SystemSpecError(f"{path}: no such file")
    try:
        zf = zipfile.ZipFile(path)
    except zipfile.BadZipFile:
        raise SystemSpecError(f"{path}: not an SSP archive (not a zip file)") from None
    with zf:
        root = _parse(zf, SSD, where)
        validate_xml(root, "SystemStructureDescription.xsd", f"{where}/{SSD}")
        system = root.find("ssd:System", NS)
        step = step_size(root)
        if step is None:
            raise SystemSpecError(f"{where}/{SSD}: no step size (OMSimulator's "
                                  f"FixedStepMaster annotation on the root system)")
        exp = root.find("ssd:DefaultExperiment", NS)
        start = float(exp.get("startTime", 0.0)) if exp is not None else 0.0
        if exp is None or exp.get("stopTime") is None:
            raise SystemSpecError(f"{where}/{SSD}: no DefaultExperiment stopTime")
        stop = float(exp.get("stopTime"))
        if system.find("ssd:Elements/ssd:System", NS) is not None:
            raise SystemSpecError(f"{where}: nested systems are not supported")
        names = zf.namelist()
        members, declared, parameters = {}, {}, {}
        for c in system.findall("ssd:Elements/ssd:Component", NS):
            name, source = c.get("name"), c.get("source")
            if name in members:
                raise SystemSpecError(f"{where}/{SSD}: component {name!r} is declared twice")
            if leaves_archive(source) is None and source not in names:
                raise SystemSpecError(f"component {name!r}: its FMU {source} is missing "
                                      f"from {where}")
            members[name] = archive_member(zf, source, f"{where}: component {name!r}")
            declared[name] = {k.get("name"): k.get("kind")
                              for k in c.findall("ssd:Connectors/ssd:Connector", NS)}
            for b in c.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
                for ps in _parameter_sets(zf, b, f"{where}: component {name!r}"):
                    for p in ps.findall("ssv:Parameters/ssv:Parameter", NS):
                        parameters[f"{name}.{p.get('name')}"] = _value(p, where)
        for b in system.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
            for ps in _parameter_sets(zf, b, f"{where}: system {system.get('name')!r}"):
                for p in ps.findall("ssv:Parameters/ssv:Parameter", NS):
                    parameters[p.get("name")] = _value(p, where)
        connections = []
        for k in system.findall("ssd:Connections/ssd:Connection", NS):
            a = f"{k.get('startElement')}.{k.get('startConnector')}"
            b = f"{k.get('endElement')}.{k.get('endConnector')}"
            for comp, conn in ((k.get("startElement"), k.get("startConnector")),
                               (k.get("endElement"), k.get("endConnector"))):
                if comp is None:
                    raise SystemSpecError(f"connection {a} -> {b}: connections to the "
                                          f"system's own connectors are not supported")
                if comp not in declared:
                    raise SystemSpecError(f"connection {a} -> {b}: no component {comp!r}")
                if conn not in declared[comp]:
                    raise SystemSpecError(f"connection {a} -> {b}: component {comp!r} "
                                          f"declares no connector {conn!r}")
            connections.append((a, b))
        meta = json.loads(zf.read(METADATA)) if METADATA in names else None
        distinct_targets(members.values(), where)
        # written only now, every source (FMUs and parameter files) checked
        components = [Component(name, extract_member(zf, info, workdir))
                      for name, info in members.items()]
    _enumerations_to_numbers(parameters, components)
    connected = {x for ab in connections for x in ab}
    outputs = [f"{c}.{n}" for c, conns in declared.items() for n, kind in conns.items()
               if kind == "output" and f"{c}.{n}" not in connected]
    spec = SystemSpec(name=root.get("name"), components=components, connections=connections,
                      parameters=parameters, outputs=outputs, start_time_s=start,
                      stop_time_s=stop, step_s=step, description=root.get("description", ""))
    resolved = resolve(spec)
    for comp, conns in declared.items():
        variables = resolved.component(comp).variables
        for name, kind in conns.items():
            if name not in variables:
                raise SystemSpecError(f"connector {comp}.{name}: "
                                      f"{resolved.component(comp).fmu.name} has no variable "
                                      f"{name!r}")
            if variables[name].causality != kind:
                raise SystemSpecError(f"connector {comp}.{name}: declared {kind}, but the "
                                      f"FMU's variable is a {variables[name].causality}")
    return spec, meta


def _enumerations_to_numbers(parameters: dict, components: list[Component]) -> None:
    """Replace every SSV Enumeration item name by its number in the component FMU's type."""
    from fmpy import read_model_description

    fmus = {c.name: c.fmu for c in components}
    cache: dict[str, dict] = {}
    for path, value in parameters.items():
        if not isinstance(value, _EnumItem):
            continue
        comp, var = path.split(".", 1)
        if comp not in fmus:
            continue                        # resolve() names the unknown component
        if comp not in cache:
            try:
                md = read_model_description(str(fmus[comp]))
            except Exception:               # resolve() names the broken FMU
                continue
            cache[comp] = {v.name: v for v in md.modelVariables}
        v = cache[comp].get(var)
        if v is None or v.type != "Enumeration":
            continue                        # resolve() names the variable or the type
        items = dict(_enum_items(v))
        if value not in items:
            raise SystemSpecError(f"parameter {path} = {str(value)!r}: not an item of "
                                  f"{v.declaredType.name} ({', '.join(items)})")
        parameters[path] = items[value]


def check_ssp(path: str | Path) -> SystemSpec:
    """read_ssp into a temporary directory; return the spec (its FMU paths are gone)."""
    with tempfile.TemporaryDirectory(prefix="fxsmc-ssp-") as tmp:
        spec, _ = read_ssp(path, tmp)
    return spec
