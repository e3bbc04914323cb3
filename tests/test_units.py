"""Unit definitions are written one way (fmus/units.py) into every model description and
system file, and a copy of an FMU's unit keeps all of its BaseUnit (factor and offset too)."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path
from types import SimpleNamespace

from lxml import etree

from fmus.units import EXPONENTS, UNIT_DEFINITIONS, add_unit, base_of

REPO = Path(__file__).resolve().parents[1]


def _fmpy_unit(**base):
    """A unit as fmpy reads it: a BaseUnit with every exponent, factor and offset."""
    b = SimpleNamespace(**{k: 0 for k in EXPONENTS}, factor=1.0, offset=0.0)
    for k, v in base.items():
        setattr(b, k, v)
    return SimpleNamespace(name="u", baseUnit=b)


def test_a_copied_unit_keeps_its_factor_and_offset():
    """degC as an FMU may define it (K, factor 1, offset 273.15), and a scaled one: what
    fmpy read is written back whole, by xml.etree and by lxml alike."""
    for base, want in (({"K": 1, "offset": 273.15}, {"K": "1", "offset": "273.15"}),
                       ({"rad": 1, "factor": 0.5}, {"rad": "1", "factor": "0.5"})):
        got = base_of(_fmpy_unit(**base))
        assert got == base
        for sub, root in ((ET.SubElement, ET.Element("U")), (etree.SubElement,
                                                             etree.Element("U"))):
            u = add_unit(sub, root, "u", got)
            assert dict(u.find("BaseUnit").attrib) == want
    assert base_of(SimpleNamespace(name="x", baseUnit=None)) is None
    root = ET.Element("U")
    assert add_unit(ET.SubElement, root, "x", None).find("BaseUnit") is None


def test_the_fmus_units_round_trip_through_fmpys_reader(tmp_path):
    """Every unit of UNIT_DEFINITIONS, written and read back by fmpy, gives its exponents."""
    from fmpy.model_description import read_model_description

    from tests.fmu_host import support

    md = read_model_description(str(support.fmu_path(tmp_path_factory=_Factory(tmp_path),
                                                     law="NFTSMC1")))
    assert md.unitDefinitions
    for u in md.unitDefinitions:
        assert base_of(u) == UNIT_DEFINITIONS[u.name], u.name


class _Factory:
    def __init__(self, path):
        self.path = path

    def getbasetemp(self):
        return self.path


def test_only_fmus_units_writes_a_base_unit():
    """A fifth writer of unit definitions (one that could drop factor/offset) fails here."""
    packages = ("filerules", "plant", "controllers", "fmus", "cosim", "reports", "fxsmc")
    writers = sorted(str(p.relative_to(REPO)) for pkg in packages
                     for p in (REPO / pkg).rglob("*.py") if '"BaseUnit"' in p.read_text())
    assert writers == ["fmus/units.py"]
