"""FMI 3.0 array sizes as importers read them (issue 20, item 3).

The per-joint arrays have `<Dimension valueReference=...>` of `n`. FMI 3.0 lets a Dimension
refer to a UInt64 constant or to a structural parameter, which an importer may change in
Configuration Mode. The build fixes n, so it is a constant: no importer needs Configuration
Mode (the FMU has no structural parameter, and FMI 3.0 says fmi3EnterConfigurationMode must
not be called then), and n is declared before every variable whose size it gives, because
importers such as the Reference FMUs' fmusim resolve a Dimension while they read the
variable list (fmusim 0.0.39 crashed on our FMUs with n declared last).

fmusim itself runs only if FXSMC_FMUSIM names its binary (built from
github.com/modelica/Reference-FMUs, v0.0.39 or later).
"""

from __future__ import annotations

import csv
import ctypes
import os
import subprocess
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description

from controllers.params import LAWS
from fmus.build import build_component_fmu, build_fmu
from fmus.session import FMUSession
from tests.fmu_host import support

WHICH = (*LAWS, "plant", "reference", "sensor")  # every registered law, CTC included
OK, ERROR = 0, 3


@pytest.fixture(scope="module")
def fmus3(tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("fmi3-dimensions")
    urdf = support.urdf_text(3)
    out = {law: build_fmu(law, urdf, d / f"{law}.fmu", fmi_version=3) for law in LAWS}
    out.update({c: build_component_fmu(c, urdf, d / f"{c}.fmu", fmi_version=3)
                for c in WHICH[len(LAWS):]})
    return out


def _variables(path: Path) -> list[ET.Element]:
    with zipfile.ZipFile(path) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    return list(root.find("ModelVariables"))


@pytest.mark.parametrize("which", WHICH)
def test_every_dimension_refers_to_a_constant_declared_before_it(fmus3, which):
    seen: dict[int, ET.Element] = {}
    referring = 0
    for v in _variables(fmus3[which]):
        for dim in v.findall("Dimension"):
            if dim.get("valueReference") is None:
                assert dim.get("start") is not None and int(dim.get("start")) > 0
                continue
            vr = int(dim.get("valueReference"))
            assert vr in seen, (f"{v.get('name')} (vr {v.get('valueReference')}) has a "
                                f"Dimension of vr {vr}, declared after it (or never)")
            size = seen[vr]
            assert size.tag == "UInt64" and int(size.get("start")) == 3
            assert (size.get("causality"), size.get("variability")) == ("local", "constant")
            referring += 1
        seen[int(v.get("valueReference"))] = v
    assert referring >= 3  # the per-joint arrays


@pytest.mark.parametrize("which", WHICH)
def test_no_structural_parameter_so_no_configuration_mode(fmus3, which):
    md = read_model_description(str(fmus3[which]))
    assert [v.name for v in md.modelVariables if v.causality == "structuralParameter"] == []
    n = {v.name: v for v in md.modelVariables}["n"]
    assert (n.type, n.causality, n.variability, int(n.start)) == ("UInt64", "local",
                                                                  "constant", 3)


def _n(s: FMUSession) -> tuple[int, int]:
    vr = (ctypes.c_uint32 * 1)(s.vr["n"])
    out = (ctypes.c_uint64 * 1)()
    return s.status("fmi3GetUInt64", vr, 1, out, 1), out[0]


def _set_n(s: FMUSession, value: int) -> int:
    vr = (ctypes.c_uint32 * 1)(s.vr["n"])
    return s.status("fmi3SetUInt64", vr, 1, (ctypes.c_uint64 * 1)(value), 1)


@pytest.mark.parametrize("which", ["NFTSMC2", "plant"])
def test_the_importer_sequence(fmus3, which):
    """What an FMI 3.0 importer does with these FMUs: it finds no structural parameter, so
    it never enters Configuration Mode (refused if it tries, with the reason, and nothing
    changes); it reads n, in any state, to size the arrays; n cannot be set."""
    md = read_model_description(str(fmus3[which]))
    outs = [v for v in md.modelVariables if v.causality == "output" and v.type == "Float64"]
    with FMUSession(fmus3[which], instance_name="importer") as s:
        assert _n(s) == (OK, 3)                                   # instantiated
        assert s.status("fmi3EnterConfigurationMode") == ERROR
        assert "no structural parameters" in s.errors()[-1]
        assert s.status("fmi3ExitConfigurationMode") == ERROR
        for value in (3, 4):
            assert _set_n(s, value) == ERROR
            assert "n is a constant" in s.errors()[-1]
        s.fmu.enterInitializationMode(startTime=0.0, stopTime=0.01)  # still instantiated
        assert _n(s) == (OK, 3) and _set_n(s, 3) == ERROR
        s.fmu.exitInitializationMode()
        sizes = []
        for v in outs:  # fmusim's FMIGetNumberOfVariableValues: GetUInt64 of the Dimension
            size = 1
            for d in v.dimensions:
                size *= int(d.start) if d.start is not None else _n(s)[1]
            sizes.append(size)
        for k in range(10):
            s.fmu.doStep(k * 1e-3, 1e-3)
        y = s.fmu.getFloat64([v.valueReference for v in outs], sum(sizes))
        assert len(y) == sum(sizes) and all(v == v for v in y)
        assert _n(s) == (OK, 3) and _set_n(s, 3) == ERROR        # step mode


FMUSIM = os.environ.get("FXSMC_FMUSIM")


@pytest.mark.skipif(not FMUSIM, reason="FXSMC_FMUSIM is not set: point it at an fmusim "
                                       "binary (Reference-FMUs v0.0.39 or later) to run our "
                                       "FMI 3.0 FMUs in it")
@pytest.mark.parametrize("which", WHICH)
def test_fmusim_runs_the_fmi3_fmus(fmus3, which, tmp_path):
    out = tmp_path / "out.csv"
    proc = subprocess.run([FMUSIM, "--interface-type", "cs", "--stop-time", "1",
                           "--output-file", str(out), str(fmus3[which])],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, (proc.returncode, proc.stdout, proc.stderr)
    with open(out, newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0][0] == "time" and len(rows) > 100
    assert float(rows[-1][0]) == pytest.approx(1.0)
