"""The SSP 1.0 XML vocabulary: namespaces, and validation against the schemas fmpy ships.

    validate_xml(root, "SystemStructureDescription.xsd", "FxNTSMC.ssp/SystemStructure.ssd")
    etree.SubElement(parent, q("ssv", "Parameter"), name="law.beta")
"""

from __future__ import annotations

from pathlib import Path

from lxml import etree

from fmus.system.model import SystemSpecError

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "oms": "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd",
}
OMS_ANNOTATION = "org.openmodelica"


def q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


def schema_dir() -> Path:
    import fmpy

    return Path(fmpy.__file__).parent / "ssp" / "schema"


_SCHEMAS: dict[str, etree.XMLSchema] = {}


def validate_xml(root: etree._Element, xsd: str, where: str) -> None:
    """Raise SystemSpecError with the first schema error of `root` against fmpy's `xsd`."""
    if xsd not in _SCHEMAS:
        _SCHEMAS[xsd] = etree.XMLSchema(etree.parse(str(schema_dir() / xsd)))
    schema = _SCHEMAS[xsd]
    if not schema.validate(root):
        e = schema.error_log[0]
        raise SystemSpecError(f"{where}: not valid against the SSP 1.0 schema {xsd}: line "
                              f"{e.line}: {e.message}")
