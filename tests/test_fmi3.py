"""FMI 3.0 FMUs (`fxsmc fmu build --fmi-version 3`): arrays, validation, parity, boundary.

The FMI 3.0 FMU of a component shares the C core with its FMI 2.0 FMU (fmus/c/fxsmc_core.c),
so the torques must be the same bits; these tests compare three independent paths (FMI 3.0
FMU, FMI 2.0 FMU, the CasADi law in process) and read the FMU's log for every refusal.
"""

from __future__ import annotations

import ctypes
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from cosim.loop import run_scenario, simulate
from cosim.master import FMUController
from cosim.parts import law_params, robot_for
from cosim.scenario import Scenario
from fmus.build import build_component_fmu, build_fmu
from fmus.session import FMUSession
from tests.fmu_host import support
from tests.run_cache import cached_run

FMPY_CLI = Path(sys.executable).parent / "fmpy"


def _fmi3(tmp_path_factory, law: str, pset: str = "paper", n_dof: int = 3) -> Path:
    out = tmp_path_factory.mktemp(f"fmi3-{law}-{pset}-{n_dof}") / f"{law}.fmu"
    return build_fmu(law, support.urdf_text(n_dof), out, params=pset, fmi_version=3)


@pytest.fixture(scope="module")
def fx3(tmp_path_factory) -> Path:
    return _fmi3(tmp_path_factory, "FxNTSMC")


@pytest.fixture(scope="module")
def components3(tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("fmi3-components")
    return {c: build_component_fmu(c, support.urdf_text(3), d / f"{c}.fmu", fmi_version=3)
            for c in ("plant", "reference")}


def test_fmi3_model_description_has_arrays_units_and_structure(fx3):
    md = read_model_description(str(fx3))
    assert md.fmiVersion == "3.0"
    import xml.etree.ElementTree as ET

    with zipfile.ZipFile(fx3) as z:
        cs = ET.fromstring(z.read("modelDescription.xml")).find("CoSimulation").attrib
    assert cs["canGetAndSetFMUState"] == cs["canSerializeFMUState"] == "true"
    assert cs["providesIntermediateUpdate"] == cs["hasEventMode"] == "false"
    v = {x.name: x for x in md.modelVariables}
    assert v["n"].variability == "constant" and int(v["n"].start) == 3  # not structural
    for name in ("q", "dq", "q_d", "dq_d", "ddq_d", "tau", "s", "v2_hat", "Gamma"):
        assert [d.variable.name for d in v[name].dimensions] == ["n"], name
    assert v["q"].unit == "rad" and v["q"].displayUnit == "deg"
    assert v["tau"].unit == "N.m" and v["tau"].initial == "calculated"
    assert v["q_exp"].causality == "parameter" and v["q_exp"].variability == "tunable"
    outs = {u.variable.name: {d.name for d in u.dependencies} for u in md.outputs}
    assert "q" in outs["tau"] and "dq" in outs["tau"]
    assert outs["v2_hat"] == set()  # an observer state: no direct feedthrough
    assert [u.variable.name for u in md.initialUnknowns][:1] == ["tau"]
    with zipfile.ZipFile(fx3) as z:
        names = z.namelist()
    assert "binaries/x86_64-linux/FxNTSMC.so" in names
    assert "sources/buildDescription.xml" in names


@pytest.mark.parametrize("which", ["FxNTSMC", "NFTSMC1", "NFTSMC2", "plant", "reference"])
def test_fmpy_validate_is_clean(tmp_path_factory, fx3, components3, which):
    path = {"FxNTSMC": fx3, **components3}.get(which) or _fmi3(tmp_path_factory, which)
    assert validate_fmu(str(path)) == []
    assert "No problems found" in subprocess.run(
        [str(FMPY_CLI), "validate", str(path)], capture_output=True, text=True).stdout


def test_fmpy_simulate_without_project_python_and_no_libpython(fx3, tmp_path):
    empty = tmp_path / "bin"
    empty.mkdir()
    env = {"PATH": str(empty), "LANG": "C", "HOME": str(tmp_path)}
    assert not shutil.which("fxsmc", path=env["PATH"])
    out = tmp_path / "out.csv"
    fmpy_main = "import sys; from fmpy.cli import main; sys.argv[0] = 'fmpy'; sys.exit(main())"
    proc = subprocess.run([sys.executable, "-c", fmpy_main, "simulate", str(fx3),
                           "--stop-time", "0.05", "--output-file", str(out)],
                          capture_output=True, text=True, env=env, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert out.read_text().splitlines()[0].startswith('"time","tau"')
    with zipfile.ZipFile(fx3) as z:
        lib = tmp_path / "FxNTSMC.so"
        lib.write_bytes(z.read("binaries/x86_64-linux/FxNTSMC.so"))
    ldd = subprocess.run(["ldd", str(lib)], capture_output=True, text=True, check=True).stdout
    assert "python" not in ldd.lower()


def _three_paths(tmp_path_factory, run_cache, law: str, pset: str, duration: float):
    scenario = Scenario(law=law, params=pset, duration_s=duration, via="fmu")
    params = law_params(scenario, robot_for(scenario).n_dof)
    fmu3 = _fmi3(tmp_path_factory, law, pset)
    r3 = simulate(scenario, progress=False,
                  controller=FMUController(fmu3, params, scenario.step_s))
    # the FMI 2.0 FMU (cached build): `run_scenario(scenario)`, simulated once per session
    # (tests/run_cache.py; tests/test_closed_loop.py records the same run)
    r2 = cached_run(run_cache, scenario)
    rp = run_scenario(Scenario(law=law, params=pset, duration_s=duration, via="python"),
                      progress=False)
    return r3, r2, rp


def _assert_identical(r3, r2, rp, steps: int):
    assert r3.status == r2.status == rp.status == "completed"
    assert r3.signals["tau"].shape == (steps, 3)
    for k in rp.signals:
        assert np.array_equal(r3.signals[k], r2.signals[k]), k
        assert np.array_equal(r3.signals[k], rp.signals[k]), k


def test_paper_case_fmi3_bit_identical_to_fmi2_and_in_process(tmp_path_factory, run_cache):
    _assert_identical(*_three_paths(tmp_path_factory, run_cache, "FxNTSMC", "paper", 20.0),
                      20000)


@pytest.mark.slow
@pytest.mark.parametrize("law", support.LAWS)
@pytest.mark.parametrize("pset", support.PSETS)
def test_every_law_and_set_fmi3_bit_identical(tmp_path_factory, run_cache, law, pset):
    _assert_identical(*_three_paths(tmp_path_factory, run_cache, law, pset, 20.0), 20000)


def _session(path, **kw) -> FMUSession:
    s = FMUSession(path, **kw)
    assert s.fmi_version == 3
    return s


def _vr(s: FMUSession, name: str) -> int:
    return s.vr[name]


def _init(s: FMUSession, q0=(0.1, 0.2, 0.3)):
    s.fmu.enterInitializationMode(startTime=0.0)
    s.fmu.setFloat64([_vr(s, "q")], list(q0))
    s.fmu.exitInitializationMode()


def test_state_save_restore_and_serialize(fx3):
    with _session(fx3) as s:
        _init(s)
        tau, v2 = _vr(s, "tau"), _vr(s, "v2_hat")
        s.fmu.setFloat64([_vr(s, "dq")], [0.5, -0.2, 0.1])
        s.fmu.doStep(0.0, 1e-3)
        state = s.fmu.getFMUState()
        blob = s.fmu.serializeFMUState(state)
        first = [s.fmu.getFloat64([tau, v2], 6) for _ in range(1)]
        for k in range(1, 5):
            s.fmu.doStep(k * 1e-3, 1e-3)
        after = s.fmu.getFloat64([tau, v2], 6)
        s.fmu.setFMUState(state)
        assert s.fmu.getFloat64([tau, v2], 6) == first[0]
        restored = s.fmu.deserializeFMUState(blob)
        for k in range(1, 5):
            s.fmu.doStep(k * 1e-3, 1e-3)
        assert s.fmu.getFloat64([tau, v2], 6) == after
        s.fmu.setFMUState(restored)
        assert s.fmu.getFloat64([tau, v2], 6) == first[0]
        assert after != first[0]
        s.fmu.freeFMUState(state)
        s.fmu.freeFMUState(restored)


def _status(s: FMUSession, fn: str, *args) -> int:
    return s.status(fn, *args)


def _f64(values):
    return (ctypes.c_double * len(values))(*values)


def _vrs(*vrs):
    return (ctypes.c_uint32 * len(vrs))(*vrs)


def test_invalid_parameter_refused_at_exit_init_naming_it(fx3):
    with _session(fx3) as s:
        s.fmu.enterInitializationMode(startTime=0.0)
        assert _status(s, "fmi3SetFloat64", _vrs(_vr(s, "beta")), 1, _f64([1.0]), 1) == 0
        assert _status(s, "fmi3ExitInitializationMode") == 3
        assert any("FxNTSMC.beta = 1 violates the rule" in m for m in s.errors())
        assert _status(s, "fmi3SetFloat64", _vrs(_vr(s, "beta")), 1, _f64([3.0]), 1) == 0
        assert _status(s, "fmi3ExitInitializationMode") in (0, 1)


def test_non_finite_input_refused_with_its_name(fx3):
    with _session(fx3) as s:
        _init(s)
        q = _vr(s, "q")
        assert _status(s, "fmi3SetFloat64", _vrs(q), 1, _f64([0.1, float("nan"), 0.3]), 3) == 0
        out = (ctypes.c_double * 3)()
        assert _status(s, "fmi3GetFloat64", _vrs(_vr(s, "tau")), 1, out, 3) == 3
        assert any("input q[2] = nan is not finite" in m for m in s.errors())
        b = ctypes.c_bool()
        t = ctypes.c_double()
        assert _status(s, "fmi3DoStep", 0.0, 1e-3, True, ctypes.byref(b), ctypes.byref(b),
                       ctypes.byref(b), ctypes.byref(t)) == 3
        assert t.value == 0.0  # the state was not advanced


def test_debug_logging_categories_as_in_fmi2(fx3):
    """The category loop is the core's (fx_set_debug_logging), named per version."""
    with _session(fx3, logging_on=False) as s:
        _init(s)
        assert not [m for _, cat, m in s.messages if cat == "logCalls"]
        cats = (ctypes.c_char_p * 1)(b"logCalls")
        assert _status(s, "fmi3SetDebugLogging", True, 1, cats) == 0
        s.fmu.doStep(0.0, 1e-3)
        calls = [m for _, cat, m in s.messages if cat == "logCalls"]
        assert calls and calls[-1].startswith("fmi3DoStep(")
        bad = (ctypes.c_char_p * 2)(b"logStatusWarning", b"logEverything")
        assert _status(s, "fmi3SetDebugLogging", False, 2, bad) == 3
        assert s.errors()[-1] == ("fmi3SetDebugLogging: unknown log category logEverything "
                                  "(known: logStatusError, logStatusDiscard, "
                                  "logStatusWarning, logCalls)")
        n0 = len(s.messages)       # refused as a whole: logCalls is still on
        s.fmu.doStep(1e-3, 1e-3)
        assert [cat for _, cat, _ in s.messages[n0:]] == ["logCalls"]
        assert _status(s, "fmi3SetDebugLogging", False, 0, None) == 0    # all off
        n0 = len(s.messages)
        s.fmu.doStep(2e-3, 1e-3)
        assert s.messages[n0:] == []


def test_wrong_counts_types_and_setting_n_are_refused(fx3):
    with _session(fx3) as s:
        q = _vr(s, "q")
        assert _status(s, "fmi3SetFloat64", _vrs(q), 1, _f64([0.1, 0.2]), 2) == 3
        assert "nValues = 2, but the 1 value references have 3 elements" in s.errors()[-1]
        for value in (4, 3):  # n is a constant: not even its own value is set
            n = (ctypes.c_uint64 * 1)(value)
            assert _status(s, "fmi3SetUInt64", _vrs(_vr(s, "n")), 1, n, 1) == 3
            assert "n is a constant (the number of joints, 3" in s.errors()[-1]
        assert _status(s, "fmi3SetFloat64", _vrs(_vr(s, "tau")), 1, _f64([0.0] * 3), 3) == 3
        assert "is an output and cannot be set" in s.errors()[-1]


def test_instantiation_token_checked(fx3, tmp_path):
    from fmpy import extract
    from fmpy.fmi3 import FMU3Slave

    md = read_model_description(str(fx3))
    d = extract(str(fx3), unzipdir=str(tmp_path / "x"))
    messages = []
    fmu = FMU3Slave(guid="{00000000-0000-0000-0000-000000000000}", unzipDirectory=d,
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="bad")
    with pytest.raises(Exception, match="Failed to instantiate"):  # noqa: B017 (fmpy raises Exception)
        fmu.instantiate(logMessage=lambda env, st, cat, msg: messages.append(msg.decode()))
    assert any("instantiationToken" in m and "does not match" in m for m in messages)
    fmu.freeLibrary()


def test_reset_many_cycles_and_several_instances(fx3):
    with _session(fx3, instance_name="a") as a, _session(fx3, instance_name="b") as b:
        _init(a, (0.1, 0.2, 0.3))
        _init(b, (0.3, 0.2, 0.1))
        ta, tb = a.fmu.getFloat64([_vr(a, "tau")], 3), b.fmu.getFloat64([_vr(b, "tau")], 3)
        assert ta != tb
        a.fmu.reset()
        _init(a, (0.3, 0.2, 0.1))
        assert a.fmu.getFloat64([_vr(a, "tau")], 3) == tb
    for _ in range(50):
        with _session(fx3) as s:
            _init(s)
            s.fmu.doStep(0.0, 1e-3)


def test_six_dof_arm_fmi3_builds_validates_and_runs(tmp_path_factory):
    path = _fmi3(tmp_path_factory, "FxNTSMC", n_dof=6)
    assert validate_fmu(str(path)) == []
    md = read_model_description(str(path))
    assert int({v.name: v for v in md.modelVariables}["n"].start) == 6
    from controllers import named_params

    c = FMUController(path, named_params("FxNTSMC", "paper", n_dof=6), 1e-3)
    try:
        c.reset(np.full(6, 0.1), np.zeros(6))
        tau, diag = c.step(0.0, np.full(6, 0.1), np.zeros(6), np.zeros(6), np.zeros(6),
                           np.zeros(6))
        assert tau.shape == (6,) and np.all(np.isfinite(tau)) and np.any(tau != 0)
        assert len(c.diag_names) == diag.size
    finally:
        c.close()


def test_cli_builds_fmi3(tmp_path, capsys):
    from fxsmc.cli import main

    assert main(["fmu", "build", "--law", "NFTSMC1", "--fmi-version", "3", "--out",
                 str(tmp_path)]) == 0
    assert "parameters (FMI 3.0)" in capsys.readouterr().out
    assert read_model_description(str(tmp_path / "NFTSMC1.fmu")).fmiVersion == "3.0"




@pytest.mark.parametrize("which", ["law", "plant", "reference"])
def test_fxsmc_fmu_validate_checks_fmi3(fx3, components3, which):
    from fmus.validate import check_fmu

    report = check_fmu(fx3 if which == "law" else components3[which])
    assert report.ok, report.text()
    assert "run (FMI 3.0)" in report.text()


def test_plant_refuses_non_finite_and_too_large_torque(components3):
    with _session(components3["plant"]) as s:
        _init_plain(s)
        tau = _vr(s, "tau")
        for bad, fragment in ((float("inf"), "tau[1] = inf"), (1e7, "tau[1]")):
            assert _status(s, "fmi3SetFloat64", _vrs(tau), 1, _f64([bad, 0.0, 0.0]), 3) == 0
            out = (ctypes.c_double * 3)()
            assert _status(s, "fmi3GetFloat64", _vrs(_vr(s, "ddq")), 1, out, 3) == 3
            assert fragment in s.errors()[-1]
        assert _status(s, "fmi3SetFloat64", _vrs(tau), 1, _f64([0.0, 0.0, 0.0]), 3) == 0
        s.fmu.doStep(0.0, 1e-3)  # a refused call changed nothing: the instance goes on


def test_reference_branch_is_int32_and_checked(components3):
    """ik_branch is an Int32 0..4, as the FMI 2.0 FMU's Integer (not an Enumeration)."""
    with _session(components3["reference"]) as s:
        branch = _vr(s, "ik_branch")
        s.fmu.enterInitializationMode(startTime=0.0, stopTime=1.0)
        assert _status(s, "fmi3SetInt32", _vrs(branch), 1, (ctypes.c_int32 * 1)(7), 1) == 0
        assert _status(s, "fmi3ExitInitializationMode") == 3
        assert any("ik_branch must be 0 (nearest)" in m for m in s.errors())
        assert _status(s, "fmi3SetInt64", _vrs(branch), 1, (ctypes.c_int64 * 1)(1), 1) == 3
        assert "is of type Int32, not Enumeration (Int64)" in s.errors()[-1]
        assert _status(s, "fmi3SetInt32", _vrs(branch), 1, (ctypes.c_int32 * 1)(1), 1) == 0
        assert _status(s, "fmi3ExitInitializationMode") == 0
        s.fmu.doStep(0.0, 1e-3)
        assert s.fmu.getFloat64([_vr(s, "time")]) == [1e-3]


def _init_plain(s: FMUSession) -> None:
    s.fmu.enterInitializationMode(startTime=0.0)
    s.fmu.exitInitializationMode()


def test_fxsmc_run_with_an_fmi3_fmu(fx3, tmp_path):
    out = tmp_path / "run.mcap"
    r = subprocess.run([str(Path(sys.executable).parent / "fxsmc"), "run", "--law", "FxNTSMC",
                        "--via", "fmu", "--fmu", str(fx3), "--duration", "0.2", "--out",
                        str(out), "--no-progress"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert out.is_file()


def _run3(unzipdir: Path, u: np.ndarray) -> np.ndarray:
    """tau over the input rows `u` (q, dq, q_d, dq_d, ddq_d per row) of an extracted FMU."""
    md = read_model_description(str(unzipdir))
    rows = []
    with FMUSession(unzipdir, model_description=md) as s:
        vin = [s.vr[b] for b in ("q", "dq", "q_d", "dq_d", "ddq_d")]
        s.fmu.enterInitializationMode(startTime=0.0)
        s.fmu.setFloat64(vin, list(u[0]))
        s.fmu.exitInitializationMode()
        for k, row in enumerate(u):
            s.fmu.setFloat64(vin, list(row))
            rows.append(s.fmu.getFloat64([s.vr["tau"]], 3))
            s.fmu.doStep(k * support.H, support.H)
    return np.array(rows)


def test_sources_rebuild_with_fmpy_compile_from_the_build_description(fx3, tmp_path):
    if not shutil.which("cmake"):
        pytest.skip("cmake not installed")
    from fmpy import extract
    from fmpy.build import build_platform_binary

    u = support.input_sequence(3, 300)
    original = _run3(Path(extract(str(fx3), unzipdir=str(tmp_path / "orig"))), u)
    unz = Path(extract(str(fx3), unzipdir=str(tmp_path / "fmpy")))
    shutil.rmtree(unz / "binaries")
    (tmp_path / "build").mkdir()
    build_platform_binary(unz, build_dir=tmp_path / "build")  # reads buildDescription.xml
    assert (unz / "binaries" / "x86_64-linux" / "FxNTSMC.so").is_file()
    np.testing.assert_array_equal(_run3(unz, u), original)


def test_fxsmc_fmu_validate_finds_a_broken_fmi3_fmu(fx3, tmp_path):
    from fmus.validate import check_fmu

    bad = tmp_path / "FxNTSMC.fmu"
    with zipfile.ZipFile(fx3) as src, zipfile.ZipFile(bad, "w") as dst:
        for info in src.infolist():
            data = src.read(info)
            if info.filename == "modelDescription.xml":
                md = read_model_description(str(fx3))
                data = data.replace(md.guid.encode(), b"{not-this-build}")
            dst.writestr(info, data)
    report = check_fmu(bad)
    assert not report.ok
    assert "does not match this binary's" in report.text()


def test_a_state_of_the_fmi2_fmu_is_refused(fx3, tmp_path_factory):
    fmu2 = support.fmu_path(tmp_path_factory, "FxNTSMC")
    with FMUSession(fmu2) as s2:
        s2.fmu.setupExperiment(startTime=0.0)
        s2.fmu.enterInitializationMode()
        s2.fmu.exitInitializationMode()
        blob2 = s2.fmu.serializeFMUstate(s2.fmu.getFMUstate())
    with _session(fx3) as s3:
        _init(s3)
        blob3 = s3.fmu.serializeFMUState(s3.fmu.getFMUState())
        assert len(blob2) == len(blob3)  # same layout; only the token tells them apart
        buf = (ctypes.c_uint8 * len(blob2)).from_buffer_copy(blob2)
        state = ctypes.c_void_p()
        assert _status(s3, "fmi3DeserializeFMUState", buf, len(blob2),
                       ctypes.byref(state)) == 3
        assert "serialized by another FMU (instantiationToken differs)" in s3.errors()[-1]
