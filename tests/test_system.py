"""The system machinery (fmus/system, cosim/system_run.py) on real law FMUs.

The systems here are made of law FMUs only: one law whose inputs are constants of the
parameter set ("a"), and a second law fed by the first (a.a_cmd[i] -> b.ddq_d[i]), so that
what fmpy computes can be checked against the law in process. The component list is a
parameter of every function; the closed loop with Plant.fmu and Reference.fmu is
tests/test_system_loop.py.
"""

from __future__ import annotations

import json
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from lxml import etree

from controllers import named_params
from cosim.master import cached_fmu
from cosim.system_run import (
    SystemRunError,
    readback_ssp,
    readback_system_fmu,
    run_ssp,
    run_system_fmu,
)
from fmus.system.container import check_system_fmu, write_system_fmu
from fmus.system.model import Component, SystemSpec, SystemSpecError, array_connections, resolve
from fmus.system.ssp import NS, SSD, check_ssp, read_ssp, validate_xml, write_ssp
from plant.robot import TABLE2_ARM
from plant.urdf import write_urdf

REPO = Path(__file__).resolve().parents[1]
# Inputs of "a" (constants) and non-default parameters: start values differ from these, so
# a binding that did not take effect shows.
A_INPUTS = {"q": (0.3, -0.2, 0.1), "dq": (0.05, 0.0, -0.1), "q_d": (0.25, -0.1, 0.0),
            "dq_d": (0.0, 0.1, 0.0), "ddq_d": (0.0, 0.0, 0.2)}
A_PARAMS = {"beta": 3.0, "uncertainty_scale": 0.3, "Gamma[2]": 0.7}


@pytest.fixture(scope="module")
def law_fmus():
    urdf = write_urdf(TABLE2_ARM)
    return {law: cached_fmu(law, urdf, named_params(law, "paper", n_dof=3))
            for law in ("FxNTSMC", "NFTSMC1")}


def _spec(law_fmus, stop=0.05, two=True) -> SystemSpec:
    params = {f"a.{k}": v for k, v in A_PARAMS.items()}
    for base, vals in A_INPUTS.items():
        params.update({f"a.{base}[{i + 1}]": v for i, v in enumerate(vals)})
    comps = [Component("a", law_fmus["FxNTSMC"])]
    conns, outputs = [], [f"a.tau[{i}]" for i in (1, 2, 3)] + ["a.v2_hat[1]"]
    if two:
        comps.append(Component("b", law_fmus["NFTSMC1"]))
        conns = array_connections("a", "a_cmd", "b", "ddq_d", 3)
        params.update({"b.q[1]": 0.2, "b.q_d[1]": 0.1, "b.K1": 9.0})
        outputs += [f"b.tau[{i}]" for i in (1, 2, 3)]
    return SystemSpec("Test", comps, conns, params, outputs, stop_time_s=stop, step_s=1e-3)


@pytest.fixture(scope="module")
def built(law_fmus, tmp_path_factory):
    d = tmp_path_factory.mktemp("system")
    system = resolve(_spec(law_fmus))
    return (system, write_ssp(system, d / "Test.ssp", metadata={"format": "test"}),
            write_system_fmu(system, d / "Test-system.fmu"))


def _rewrite(src: Path, dst: Path, *, drop=(), edit=None) -> Path:
    """Copy an archive without the members in `drop`; `edit(name, bytes)` may change one."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            if item.filename in drop:
                continue
            data = zin.read(item.filename)
            if edit is not None:
                data = edit(item.filename, data)
            zout.writestr(item, data)
    return dst


# -- the archive ---------------------------------------------------------------------------

def test_ssd_is_valid_ssp_and_carries_omsimulators_annotation_first(built):
    system, ssp, _ = built
    with zipfile.ZipFile(ssp) as zf:
        root = etree.fromstring(zf.read(SSD))
        names = set(zf.namelist())
        ssv = etree.fromstring(zf.read("resources/Test.ssv"))
    validate_xml(root, "SystemStructureDescription.xsd", "ssd")   # raises if invalid
    validate_xml(ssv, "SystemStructureParameterValues.xsd", "ssv")
    assert root.nsmap["oms"] == NS["oms"]           # declared on the document root
    first = root.find("ssd:System/ssd:Annotations", NS)[0]
    assert first.tag == f"{{{NS['ssc']}}}Annotation" and first.get("type") == "org.openmodelica"
    master = first.find("oms:Annotations/oms:SimulationInformation/oms:FixedStepMaster", NS)
    assert master.get("description") == "oms-ma" and float(master.get("stepSize")) == 1e-3
    exp = root.find("ssd:DefaultExperiment", NS)
    assert (float(exp.get("startTime")), float(exp.get("stopTime"))) == (0.0, 0.05)
    assert {"resources/FxNTSMC.fmu", "resources/NFTSMC1.fmu"} <= names
    # fmpy's own reader (it validates against the same schemas) accepts it too
    from fmpy.ssp.ssd import read_ssd

    ssd = read_ssd(str(ssp))
    assert [c.name for c in ssd.system.elements] == ["a", "b"]


def test_schema_validation_rejects_a_broken_ssd(built, tmp_path):
    _, ssp, _ = built
    bad = _rewrite(ssp, tmp_path / "bad.ssp", edit=lambda n, d: d.replace(
        b'kind="output"', b'kind="sideways"', 1) if n == SSD else d)
    with pytest.raises(SystemSpecError, match="SystemStructureDescription.xsd"):
        check_ssp(bad)


def test_read_back_gives_the_same_system(built, tmp_path):
    system, ssp, _ = built
    spec, meta = read_ssp(ssp, tmp_path)
    want = system.spec
    assert spec.connections == want.connections
    assert spec.parameters == want.parameters               # values exactly, types kept
    assert set(spec.outputs) == set(want.outputs) - {a for a, _ in want.connections}
    assert (spec.start_time_s, spec.stop_time_s, spec.step_s) == (0.0, 0.05, 1e-3)
    assert meta == {"format": "test"}


@pytest.mark.parametrize("case, message", [
    ("missing_fmu", "component 'b': its FMU resources/NFTSMC1.fmu is missing"),
    ("dangling_variable", "b (NFTSMC1.fmu) has no variable 'ddq_x[2]'"),
    ("unknown_component", "no component 'c'"),
    ("wrong_causality", "b.ddq_d[1] is a input, not an output"),
])
def test_checker_refuses_a_bad_archive_naming_the_element(built, tmp_path, case, message):
    _, ssp, _ = built

    def edit(name, data):
        if name != SSD:
            return data
        if case == "dangling_variable":
            return data.replace(b'name="ddq_d[2]"', b'name="ddq_x[2]"').replace(
                b'endConnector="ddq_d[2]"', b'endConnector="ddq_x[2]"')
        if case == "unknown_component":
            return data.replace(b'endElement="b" endConnector="ddq_d[3]"',
                                b'endElement="c" endConnector="ddq_d[3]"')
        if case == "wrong_causality":
            return data.replace(b'startElement="a" startConnector="a_cmd[1]"',
                                b'startElement="b" startConnector="ddq_d[1]"')
        return data

    drop = ("resources/NFTSMC1.fmu",) if case == "missing_fmu" else ()
    bad = _rewrite(ssp, tmp_path / f"{case}.ssp", drop=drop, edit=edit)
    with pytest.raises(SystemSpecError) as exc:
        check_ssp(bad)
    assert message in str(exc.value)
    assert "\n" not in str(exc.value)
    # the command line: exit 2, that one message, no recording written
    out = tmp_path / "run.mcap"
    proc = subprocess.run([sys.executable, "-m", "fxsmc.system_cli", "system", "run", str(bad),
                           "--out", str(out)], capture_output=True, text=True, cwd=REPO)
    assert proc.returncode == 2, proc.stderr
    assert message in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert not out.exists()


def test_spec_errors_name_the_element(law_fmus):
    import re

    fx, nf = law_fmus["FxNTSMC"], law_fmus["NFTSMC1"]
    one = [Component("a", fx)]
    cases = [
        (SystemSpec("S", one, [("a.tau[1]", "a.q[1]")], {"a.q[1]": 0.1}),
         "parameter a.q[1]: the input is fed by the connection from a.tau[1]"),
        (SystemSpec("S", one, parameters={"a.tau[1]": 1.0}), "parameter a.tau[1]: is a output"),
        (SystemSpec("S", one, parameters={"a.beta": "x"}), "parameter a.beta = 'x': not a valid"),
        (SystemSpec("S", one, outputs=["a.q[1]"]), "output a.q[1]: is a input"),
        (SystemSpec("S", one, [("a.tau[1]", "a.nope")]), "a (FxNTSMC.fmu) has no variable 'nope'"),
        (SystemSpec("S", [Component("a", fx), Component("ab", nf)]),
         "component 'a': a prefix of component 'ab'"),
        (SystemSpec("S", [Component("a", "/nonexistent/X.fmu")]), "X.fmu does not exist"),
    ]
    for spec, message in cases:
        with pytest.raises(SystemSpecError, match=re.escape(message)):
            resolve(spec)


def test_a_failed_write_leaves_nothing(law_fmus, tmp_path):
    spec = _spec(law_fmus)
    system = resolve(spec)
    out = tmp_path / "x" / "Test.ssp"
    system.components[1].fmu = tmp_path / "gone.fmu"  # the FMU vanished after resolve
    with pytest.raises(FileNotFoundError):
        write_ssp(system, out)
    assert list(out.parent.iterdir()) == []


# -- fmpy's SSP simulation -------------------------------------------------------------------

def test_every_bound_parameter_takes_effect_in_fmpys_ssp_instantiation(built, law_fmus):
    system, ssp, _ = built
    from fmpy import read_model_description

    starts = {f"a.{v.name}": v.start
              for v in read_model_description(str(law_fmus["FxNTSMC"])).modelVariables}
    got = readback_ssp(ssp)
    assert set(got) == set(system.spec.parameters)
    for name, (bound, read) in got.items():
        assert read == bound, name
    # the check is not vacuous: the bound values differ from the FMU's start values
    assert all(float(starts[f"a.{k}"]) != v for k, v in A_PARAMS.items())


def _python_tau(steps: int) -> np.ndarray:
    """tau of FxNTSMC with A_PARAMS and the constant A_INPUTS, from the CasADi step
    function in process (no FMU): rows k = 0..steps, tau computed from x_k."""
    from cosim.parts import PythonController

    gamma = list(named_params("FxNTSMC", "paper", n_dof=3).Gamma)
    gamma[1] = 0.7
    params = named_params("FxNTSMC", "paper", n_dof=3, beta=3.0, uncertainty_scale=0.3,
                          Gamma=tuple(gamma))
    c = PythonController("FxNTSMC", write_urdf(TABLE2_ARM), params, 1e-3,
                         gravity_mps2=TABLE2_ARM.gravity_mps2)
    u = {k: np.array(v) for k, v in A_INPUTS.items()}
    c.reset(u["q"], u["dq"])
    return np.array([c.step(k * 1e-3, u["q"], u["dq"], u["q_d"], u["dq_d"], u["ddq_d"])[0]
                     for k in range(steps + 1)])


def test_ssp_run_reaches_the_stop_time_and_computes_what_the_file_says(built):
    _, ssp, _ = built
    run = run_ssp(ssp)
    assert run.t.shape == (50,) and run.t[-1] == pytest.approx(0.05, abs=1e-15)
    assert np.allclose(np.diff(run.t), 1e-3, rtol=0, atol=1e-15)
    tau = np.column_stack([run.values[f"a.tau[{i}]"] for i in (1, 2, 3)])
    # fmpy reads the outputs after each step: the row at t_{k+1} is the law's tau from
    # x_{k+1}, which in process is the torque of step k + 1
    want = _python_tau(50)[1:]
    assert np.max(np.abs(tau - want)) <= 1e-12 * max(1.0, np.max(np.abs(want)))


# -- the system FMU -----------------------------------------------------------------------

def test_system_fmu_layout_handles_fmpys_container_pitfalls(built):
    system, _, fmu = built
    from fmpy import read_model_description

    md = read_model_description(str(fmu), validate=True)
    first = md.modelVariables[0]
    assert (first.name, first.valueReference, first.causality) == ("time", 0, "independent")
    with zipfile.ZipFile(fmu) as zf:
        conf = json.loads(zf.read("resources/container.json"))
    assert {c["variableType"] for c in conf["connections"]} == {"Float64"}
    assert len(conf["variables"]) == len(md.modelVariables) - 1


def test_system_fmu_passes_fmpy_validate(built):
    _, _, fmu = built
    proc = subprocess.run([str(Path(sys.executable).parent / "fmpy"), "validate", str(fmu)],
                          capture_output=True, text=True)
    assert proc.returncode == 0 and "No problems found" in proc.stdout, proc.stdout + proc.stderr


def test_every_mapped_value_reads_the_same_as_the_components(built):
    system, _, fmu = built
    compared = check_system_fmu(fmu, system, steps=30)
    # 21 bound values + 7 listed outputs + a.a_cmd[1..3] (connected), at 31 time points
    assert len(system.spec.parameters) == 21
    assert compared == 31 * (21 + 7 + 3)


def test_a_wrong_mapping_is_caught(built, tmp_path):
    system, _, fmu = built

    def swap(name, data):
        if name != "resources/container.json":
            return data
        conf = json.loads(data)
        v = conf["variables"]
        v[0]["mappings"], v[1]["mappings"] = v[1]["mappings"], v[0]["mappings"]
        return json.dumps(conf).encode()

    bad = _rewrite(fmu, tmp_path / "bad.fmu", edit=swap)
    with pytest.raises(SystemSpecError, match=r"variable a\.tau\[1\] \(vr 1\) is mapped to"):
        check_system_fmu(bad, system, steps=1)


def test_system_fmu_run_reaches_stop_time_and_agrees_with_the_ssp_run(built):
    system, ssp, fmu = built
    got = readback_system_fmu(fmu)
    assert {k: b for k, (b, _) in got.items()} == system.spec.parameters
    assert all(b == r for b, r in got.values())
    f = run_system_fmu(fmu)
    s = run_ssp(ssp)
    assert f.t.shape == (51,) and f.t[0] == 0.0 and f.t[-1] == pytest.approx(0.05, abs=1e-15)
    # "a" has only constant inputs: both masters must give the same series, row for row
    for i in (1, 2, 3):
        assert np.array_equal(f.values[f"a.tau[{i}]"][1:], s.values[f"a.tau[{i}]"])
    # "b" is fed by a: fmpy's SSP loop is Jacobi (b sees a's output one step late, and
    # 0.0 before the first step), the container applies connections after each step
    assert not np.array_equal(f.values["b.tau[1]"][1:], s.values["b.tau[1]"])


def test_run_system_fmu_refuses_a_missing_file(tmp_path):
    with pytest.raises(SystemRunError, match="no such file"):
        run_system_fmu(tmp_path / "nope.fmu")
