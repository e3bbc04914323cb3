"""modelDescription.xml (FMI 2.0 co-simulation) from an `FMUSpec`.

Deterministic text: no generation date, attributes in a fixed order, so the same law,
arm and parameter set always give the same file (and the same GUID, see fmus/build.py).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

from fmus.spec import (
    DEFAULT_START_S,
    DEFAULT_STEP_S,
    DEFAULT_STOP_S,
    LOG_CATEGORIES,
    FMUSpec,
)
from fmus.units import UNIT_DEFINITIONS, add_unit


def _num(x: float) -> str:
    return repr(float(x))


def model_description_xml(spec: FMUSpec, guid: str, source_files: list[str], *,
                          generation_tool: str, version: str) -> str:
    """The modelDescription.xml text. `source_files` are relative to sources/."""
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "2.0",
        "modelName": spec.model_identifier,
        "guid": guid,
        "description": spec.description or (
            f"{spec.law} control law for the {spec.n_dof}-DOF arm '{spec.robot_name}' "
            f"(fxsmc reproduction): a sampled controller with direct feedthrough. Set the "
            f"inputs at t_k, read tau (to hold over [t_k, t_k + h]), then fmi2DoStep(t_k, h) "
            f"advances the internal state; see documentation/index.html."),
        "author": "fxsmc",
        "version": version,
        "license": "MIT",
        "generationTool": generation_tool,
        "variableNamingConvention": "structured",
    })
    cosim = ET.SubElement(root, "CoSimulation", {
        "modelIdentifier": spec.model_identifier,
        "needsExecutionTool": "false",
        "canHandleVariableCommunicationStepSize": "true",
        "canInterpolateInputs": "false",
        "maxOutputDerivativeOrder": "0",
        "canRunAsynchronuously": "false",
        "canBeInstantiatedOnlyOncePerProcess": "false",
        "canNotUseMemoryManagementFunctions": "false",
        "canGetAndSetFMUstate": "true",
        "canSerializeFMUstate": "true",
        "providesDirectionalDerivative": "false",
    })
    files = ET.SubElement(cosim, "SourceFiles")
    for name in source_files:
        ET.SubElement(files, "File", {"name": name})

    units = ET.SubElement(root, "UnitDefinitions")
    used = {v.unit for v in spec.variables if v.unit}
    for name, exps in UNIT_DEFINITIONS.items():
        if name in used:
            add_unit(ET.SubElement, units, name, exps)
    missing = used - set(UNIT_DEFINITIONS)
    if missing:
        raise ValueError(f"units without a definition: {sorted(missing)}")

    if spec.enumerations:
        types = ET.SubElement(root, "TypeDefinitions")
        for name, items in spec.enumerations.items():
            st = ET.SubElement(types, "SimpleType", {"name": name})
            enum = ET.SubElement(st, "Enumeration")
            for k, item in enumerate(items):
                ET.SubElement(enum, "Item", {"name": item, "value": str(k)})

    cats = ET.SubElement(root, "LogCategories")
    for name, text in LOG_CATEGORIES:
        ET.SubElement(cats, "Category", {"name": name, "description": text})

    ET.SubElement(root, "DefaultExperiment", {
        "startTime": _num(DEFAULT_START_S), "stopTime": _num(DEFAULT_STOP_S),
        "stepSize": _num(DEFAULT_STEP_S),
    })

    mv = ET.SubElement(root, "ModelVariables")
    index = {}  # vr -> 1-based index in ModelVariables
    for k, v in enumerate(spec.variables, start=1):
        index[v.vr] = k
        attrs = {"name": v.name, "valueReference": str(v.vr), "description": v.description,
                 "causality": v.causality, "variability": v.variability}
        if v.initial is not None and v.causality != "input":
            attrs["initial"] = v.initial
        sv = ET.SubElement(mv, "ScalarVariable", attrs)
        typed = {}
        if v.declared_type:
            typed["declaredType"] = v.declared_type
        if v.unit:
            typed["unit"] = v.unit
        if v.min_max is not None:
            typed["min"], typed["max"] = (str(int(x)) for x in v.min_max)
        if v.start is not None:
            typed["start"] = _num(v.start) if v.type == "Real" else str(int(v.start))
        ET.SubElement(sv, v.type, typed)

    ms = ET.SubElement(root, "ModelStructure")
    outs = ET.SubElement(ms, "Outputs")
    for v in spec.outputs:
        deps = " ".join(str(index[d]) for d in spec.output_dependencies[v.vr])
        ET.SubElement(outs, "Unknown", {"index": str(index[v.vr]), "dependencies": deps})
    inits = ET.SubElement(ms, "InitialUnknowns")
    for v in spec.outputs:
        deps = " ".join(str(index[d]) for d in spec.initial_dependencies[v.vr])
        ET.SubElement(inits, "Unknown", {"index": str(index[v.vr]), "dependencies": deps})

    ET.indent(root, space="  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") \
        + "\n"


def documentation_html(spec: FMUSpec, guid: str, fmi_version: int = 2) -> str:
    """documentation/index.html: the variables and the step convention, self-contained.
    fmi_version 3: the FMI 3.0 variables (arrays) and function names."""
    from html import escape

    intro = spec.description or (
        f"Control law {spec.law} of the fxsmc reproduction for the {spec.n_dof}-DOF arm "
        f"'{spec.robot_name}', generated from the law's CasADi step function.")
    rows = "\n".join(
        f"<tr><td><code>{escape(v.name)}</code></td><td>{v.vr}</td><td>{v.causality}</td>"
        f"<td>{escape(v.unit or '')}</td><td>{'' if v.start is None else repr(v.start)}</td>"
        f"<td>{escape(v.description)}</td></tr>" for v in spec.variables)
    convention = spec.convention or LAW_CONVENTION
    if fmi_version == 3:
        from fmus.fmi3 import variables3

        rows = "\n".join(
            f"<tr><td><code>{escape(v.name)}</code></td><td>{v.vr}</td><td>{v.causality}</td>"
            f"<td>{escape((v.elements[0].unit or '') if v.elements else '')}</td>"
            f"<td>{escape(' '.join(repr(e.start) for e in v.elements if e.start is not None))}"
            f"</td><td>{escape(v.description)}</td></tr>" for v in variables3(spec))
        convention = convention.replace("fmi2", "fmi3")
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{spec.model_identifier}</title>
<style>body{{font-family:sans-serif;max-width:60em;margin:2em auto}}
td,th{{border-bottom:1px solid #ccc;padding:2px 8px;text-align:left;vertical-align:top}}
table{{border-collapse:collapse}}</style></head><body>
<h1>{escape(spec.law)} &mdash; FMI {fmi_version}.0 co-simulation FMU</h1>
<p>{escape(intro)} {"instantiationToken" if fmi_version == 3 else "GUID"}
<code>{escape(guid)}</code>. No Python or other run-time is needed:
the binary depends only on the C library and libm.</p>
<h2>Step convention</h2>
{convention}
<h2>Variables</h2>
<table><tr><th>name</th><th>vr</th><th>causality</th><th>unit</th><th>start</th>
<th>description</th></tr>
{rows}
</table></body></html>
"""


LAW_CONVENTION = """
<p>A sampled controller with direct feedthrough. At communication point t<sub>k</sub>:</p>
<ol><li>set the inputs q, dq (measured at t<sub>k</sub>) and q_d, dq_d, ddq_d
(the reference at t<sub>k</sub>);</li>
<li>read tau (and the diagnostics): computed from these inputs and the internal state;
hold tau over [t<sub>k</sub>, t<sub>k</sub> + h];</li>
<li>call fmi2DoStep(t<sub>k</sub>, h): the internal state (the observer, if any) advances
over h with these inputs.</li></ol>
<p>The initial internal state is computed at fmi2ExitInitializationMode from q and dq set by
then. Parameters are tunable: a change in step mode is checked against the law's rules and
refused (fmi2Error) if it breaks one. Non-finite inputs, or outputs that would not be
finite, make the call return fmi2Error; the outputs keep their last finite values.</p>
"""
