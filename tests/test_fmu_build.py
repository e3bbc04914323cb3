"""The FMUs as files an engineer downloads: model description, validation, binary, sources.

Built once per session (tests/fmu_host/support.py); checked with fmpy's validation, our own
checks, a C host that runs without any Python, fmpy's simulate and compile, the standalone
CMake build, a 6-DOF arm and the `fxsmc fmu` command line.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.validation import validate_fmu

from controllers import PARAM_CLASSES, named_params
from fmus.build import build_fmu
from fmus.session import FMUSession
from fmus.spec import PARAMETER_RENAMES, UNIT_DEFINITIONS
from fmus.validate import check_fmu
from fxsmc.cli import main
from tests.fmu_host import support

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def fmus(tmp_path_factory) -> dict[tuple[str, str], Path]:
    return {(law, pset): support.fmu_path(tmp_path_factory, law, pset)
            for law in support.LAWS for pset in support.PSETS}


def _fmu_name(python_name: str) -> str:
    base, bracket, rest = python_name.partition("[")
    return PARAMETER_RENAMES.get(base, base) + bracket + rest


# --------------------------------------------------------------------------------------
# validation and model description


@pytest.mark.parametrize("pset", support.PSETS)
@pytest.mark.parametrize("law", support.LAWS)
def test_fmpy_validation_reports_no_problem(fmus, law, pset):
    assert validate_fmu(str(fmus[(law, pset)])) == []


def test_fmpy_validate_command_line(fmus):
    r = subprocess.run([sys.executable, "-m", "fmpy", "validate", str(fmus[("FxNTSMC", "paper")])],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "No problems found." in r.stdout


@pytest.mark.parametrize("law", support.LAWS)
def test_own_validation_is_clean(fmus, law):
    report = check_fmu(fmus[(law, "paper")])
    print(report.text())
    assert report.ok, report.problems
    names = [c.name for c in report.checks if not c.skipped]
    assert {"fmpy validation", "no Python needed", "smoke run", "refuses bad input"} <= set(names)


@pytest.mark.parametrize("pset", support.PSETS)
@pytest.mark.parametrize("law", support.LAWS)
def test_model_description_comes_from_the_law_and_its_dataclass(fmus, law, pset):
    md = read_model_description(str(fmus[(law, pset)]))
    f = support.functions(law)
    n = f.n_dof
    params = named_params(law, pset, n_dof=n)
    units = {u.name: u for u in md.unitDefinitions}
    by_cause: dict[str, list] = {}
    for v in md.modelVariables:
        by_cause.setdefault(v.causality, []).append(v)
        assert v.description, v.name
        if v.unit is not None:
            base = units[v.unit].baseUnit
            for k, e in UNIT_DEFINITIONS[v.unit].items():
                assert getattr(base, k) == e
    inputs = by_cause["input"]
    assert [v.name for v in inputs] == [f"{b}[{i}]" for b in ("q", "dq", "q_d", "dq_d", "ddq_d")
                                        for i in range(1, n + 1)]
    assert [v.unit for v in inputs] == (["rad"] * n + ["rad/s"] * n + ["rad"] * n
                                        + ["rad/s"] * n + ["rad/s2"] * n)
    assert all(v.variability == "continuous" and float(v.start) == 0.0 for v in inputs)
    outputs = by_cause["output"]
    assert [v.name for v in outputs] == [f"tau[{i}]" for i in range(1, n + 1)] \
        + list(f.diag_names)
    unit_of = {"tau": "N.m", "s": None, "v2_hat": "rad/s", "delta_hat": "rad/s2",
               "a_cmd": "rad/s2"}
    for v in outputs:
        assert v.initial == "calculated" and v.start is None
        assert v.unit == unit_of[v.name.partition("[")[0]]
    pars = by_cause["parameter"]
    assert [v.name for v in pars] == [_fmu_name(p) for p in params.names()]
    assert [float(v.start) for v in pars] == params.to_vector()
    cls = PARAM_CLASSES[law]
    for v in pars:
        assert (v.variability, v.initial) == ("tunable", "exact")
        fld = next(p for p in params.names() if _fmu_name(p) == v.name).partition("[")[0]
        assert v.unit == cls.units.get(fld)
        assert v.description.startswith(cls.descriptions[fld])
    assert set(by_cause) == {"input", "output", "parameter"}
    de = md.defaultExperiment
    assert (float(de.startTime), float(de.stopTime), float(de.stepSize)) == (0.0, 20.0, 0.001)
    cosim = md.coSimulation
    assert cosim.modelIdentifier == law and not cosim.needsExecutionTool
    assert cosim.canGetAndSetFMUstate and cosim.canSerializeFMUstate
    assert cosim.canHandleVariableCommunicationStepSize and not cosim.canInterpolateInputs
    assert [c.name for c in md.logCategories] == ["logStatusError", "logStatusDiscard",
                                                  "logStatusWarning", "logCalls"]
    assert [u.variable.name for u in md.outputs] == [v.name for v in outputs]
    assert [u.variable.name for u in md.initialUnknowns] == [v.name for v in outputs]
    assert md.variableNamingConvention == "structured"


def test_parameter_sets_differ_only_in_start_values(fmus):
    a = read_model_description(str(fmus[("FxNTSMC", "paper")]))
    b = read_model_description(str(fmus[("FxNTSMC", "equal-gain")]))
    assert a.guid != b.guid
    diff = [(x.name, x.start, y.start) for x, y in zip(a.modelVariables, b.modelVariables,
                                                       strict=True) if x.start != y.start]
    assert diff == [("B", "0.1", "13.1")]


def test_structure_lists_the_structural_dependencies(fmus):
    md = read_model_description(str(fmus[("FxNTSMC", "paper")]))
    deps = {u.variable.name: sorted(d.name for d in (u.dependencies or []))
            for u in md.outputs}
    for i in (1, 2, 3):
        assert deps[f"s[{i}]"] == sorted([f"q[{i}]", f"dq[{i}]", f"q_d[{i}]", f"dq_d[{i}]"])
        assert deps[f"a_cmd[{i}]"] == sorted(deps[f"s[{i}]"] + [f"ddq_d[{i}]"])
        assert deps[f"v2_hat[{i}]"] == deps[f"delta_hat[{i}]"] == []  # states: no feedthrough
        assert f"ddq_d[{i}]" in deps[f"tau[{i}]"]
    init = {u.variable.name: sorted(d.name for d in (u.dependencies or []))
            for u in md.initialUnknowns}
    assert init["v2_hat[2]"] == ["dq[2]"]  # x0 = (dq(0), 0)
    assert init["delta_hat[2]"] == []
    assert "uncertainty_scale" in init["tau[1]"] and "lam" not in init["tau[1]"]


@pytest.mark.parametrize("law", support.LAWS)
def test_generated_c_checks_every_rule_of_the_dataclass(fmus, law):
    with zipfile.ZipFile(fmus[(law, "paper")]) as zf:
        text = zf.read(f"sources/{law}.c").decode()
    p = named_params(law)
    per_joint = {f: p.n_dof for f in type(p).per_joint}
    expected: dict[str, int] = {"finite": len(p.names())}
    for r in type(p).rules:
        count = 1 if r.kind == "ratio" else per_joint.get(r.names[0], 1)
        expected[r.kind] = expected.get(r.kind, 0) + count
    found = {k: text.count(f"fx_rule_{k}(report") for k in expected}
    assert found == expected


def test_binary_exports_only_the_fmi_functions_and_needs_no_python(fmus, tmp_path):
    path = fmus[("FxNTSMC", "paper")]
    with zipfile.ZipFile(path) as zf:
        zf.extractall(tmp_path)
    lib = tmp_path / "binaries" / "linux64" / "FxNTSMC.so"
    if shutil.which("nm"):
        out = subprocess.run(["nm", "-D", "--defined-only", str(lib)], capture_output=True,
                             text=True, check=True).stdout
        symbols = {ln.split()[-1] for ln in out.splitlines() if ln.strip()}
        assert symbols and all(s.startswith("fmi2") for s in symbols), symbols
        assert {"fmi2Instantiate", "fmi2DoStep", "fmi2SerializeFMUstate"} <= symbols
    ldd = subprocess.run(["ldd", str(lib)], capture_output=True, text=True, check=True).stdout
    assert "python" not in ldd.lower()
    assert "libm.so" in ldd


def test_build_is_deterministic(tmp_path):
    urdf = support.urdf_text()
    a = build_fmu("NFTSMC1", urdf, tmp_path / "a" / "NFTSMC1.fmu").read_bytes()
    b = build_fmu("NFTSMC1", urdf, tmp_path / "b" / "NFTSMC1.fmu").read_bytes()
    assert a == b


# --------------------------------------------------------------------------------------
# other hosts


def test_c_host_runs_the_fmu_without_python(fmus, tmp_path):
    law = "FxNTSMC"
    path = fmus[(law, "paper")]
    unz = tmp_path / "fmu"
    with zipfile.ZipFile(path) as zf:
        zf.extractall(unz)
    host = tmp_path / "host"
    cc = shutil.which("gcc") or shutil.which("cc")
    subprocess.run([cc, "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror",
                    "-Wno-unused-parameter", "-I", str(unz / "sources"), "-o", str(host),
                    str(support.HOST_DIR / "host.c"), "-ldl"], check=True)
    md = read_model_description(str(path))
    steps = 500
    u = support.input_sequence(3, steps)
    text = "\n".join(" ".join(repr(float(x)) for x in row) for row in u) + "\n"
    empty = tmp_path / "bin"
    empty.mkdir()
    env = {"PATH": str(empty), "LANG": "C", "HOME": str(tmp_path)}
    assert not any(k.startswith("PYTHON") for k in env)
    assert not any(shutil.which(p, path=env["PATH"]) for p in ("python", "python3"))
    lib = unz / "binaries" / "linux64" / f"{law}.so"
    r = subprocess.run([str(host), str(lib), md.guid, "15", "0", "15", "15", str(steps),
                        repr(support.H)], input=text, capture_output=True, text=True, env=env,
                       cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    y_host = np.array([[float(x) for x in ln.split()] for ln in r.stdout.splitlines()])
    ref = support.python_outputs(law, named_params(law).to_vector(), u)
    np.testing.assert_array_equal(y_host, ref)  # bit-identical to CasADi in Python
    ldd = subprocess.run(["ldd", str(host)], capture_output=True, text=True, check=True).stdout
    assert "python" not in ldd.lower()


def test_fmpy_simulate_with_an_input_table(fmus):
    from fmpy import simulate_fmu

    law = "NFTSMC2"
    path = fmus[(law, "paper")]
    md = read_model_description(str(path))
    u = support.input_sequence(3, 1000)
    names = [v.name for v in md.modelVariables if v.causality == "input"]
    signals = np.zeros(u.shape[0], dtype=[("time", float)] + [(n, float) for n in names])
    signals["time"] = np.arange(u.shape[0]) * support.H
    for j, n in enumerate(names):
        signals[n] = u[:, j]
    result = simulate_fmu(str(path), stop_time=1.0, output_interval=support.H, input=signals,
                          output=["tau[1]", "tau[2]", "tau[3]", "s[1]"])
    assert len(result) == 1001
    for n in ("tau[1]", "tau[2]", "tau[3]", "s[1]"):
        assert np.all(np.isfinite(result[n]))
    assert np.ptp(result["tau[2]"]) > 0.0


def _run_unzipped(unz: Path, u: np.ndarray) -> np.ndarray:
    with FMUSession(unz) as s:
        assert support.initialise(s, u[0]) == 0
        return support.run(s, u[1:])


def test_sources_rebuild_with_fmpy_compile_and_with_cmake(fmus, tmp_path):
    if not shutil.which("cmake"):
        pytest.skip("cmake not installed")
    from fmpy.build import build_platform_binary

    law = "FxNTSMC"
    path = fmus[(law, "paper")]
    u = support.input_sequence(3, 300)
    ref = support.python_outputs(law, named_params(law).to_vector(), u)
    # fmpy compile: reads <SourceFiles> from modelDescription.xml, fmpy's own CMake project
    unz = Path(extract(str(path), unzipdir=str(tmp_path / "fmpy")))
    shutil.rmtree(unz / "binaries")
    (tmp_path / "fmpy-build").mkdir()
    build_platform_binary(unz, build_dir=tmp_path / "fmpy-build")
    assert (unz / "binaries" / "linux64" / f"{law}.so").is_file()
    np.testing.assert_array_equal(_run_unzipped(unz, u), ref)
    # the shipped sources/CMakeLists.txt, stand-alone
    unz2 = Path(extract(str(path), unzipdir=str(tmp_path / "cmake")))
    lib = unz2 / "binaries" / "linux64" / f"{law}.so"
    lib.unlink()
    build = tmp_path / "cmake-build"
    subprocess.run(["cmake", "-S", str(unz2 / "sources"), "-B", str(build),
                    "-DCMAKE_BUILD_TYPE=Release"], check=True, capture_output=True)
    subprocess.run(["cmake", "--build", str(build)], check=True, capture_output=True)
    shutil.copyfile(build / f"{law}.so", lib)
    np.testing.assert_array_equal(_run_unzipped(unz2, u), ref)


def test_six_dof_arm_fmu_validates_and_matches_python(tmp_path_factory, tmp_path, monkeypatch):
    from cosim.loop import run_scenario
    from cosim.scenario import Scenario

    path = support.fmu_path(tmp_path_factory, "FxNTSMC", "paper", n_dof=6)
    assert validate_fmu(str(path)) == []
    report = check_fmu(path)
    assert report.ok, report.problems
    md = read_model_description(str(path))
    assert sum(v.causality == "input" for v in md.modelVariables) == 30
    assert sum(v.name.startswith("Gamma[") for v in md.modelVariables) == 6
    monkeypatch.setenv("FXSMC_FMU_CACHE", str(support.cache_dir(tmp_path_factory)))
    kw = dict(law="FxNTSMC", robot="arm6", reference="joint-sine", ic="on-path",
              duration_s=1.0, disturbance_scale=0.0)
    a = run_scenario(Scenario(via="fmu", **kw), progress=False)
    b = run_scenario(Scenario(via="python", **kw), progress=False)
    assert a.completed and b.completed
    np.testing.assert_array_equal(a.signals["tau"], b.signals["tau"])
    assert a.signals["tau"].shape == (1000, 6)


# --------------------------------------------------------------------------------------
# the command line


def _fxsmc(*args: str, env=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "fxsmc.cli", *args], capture_output=True,
                          text=True, env=env, cwd=REPO)


@pytest.mark.parametrize("sub", [["fmu"], ["fmu", "build"], ["fmu", "validate"]])
def test_fmu_commands_have_help(sub, capsys):
    with pytest.raises(SystemExit) as info:
        main([*sub, "--help"])
    assert info.value.code == 0
    assert "usage: fxsmc fmu" in capsys.readouterr().out


def test_cli_build_then_validate(tmp_path, capsys):
    from plant.robot import generic_arm
    from plant.urdf import write_urdf_file

    urdf = write_urdf_file(generic_arm(6), tmp_path / "arm6.urdf")
    out = tmp_path / "fmus"
    assert main(["fmu", "build", "--law", "NFTSMC1", "--params", "equal-gain", "--urdf",
                 str(urdf), "--out", str(out)]) == 0
    assert "wrote" in capsys.readouterr().out
    assert sorted(p.name for p in out.iterdir()) == ["NFTSMC1.fmu"]
    assert main(["fmu", "validate", str(out / "NFTSMC1.fmu")]) == 0
    text = capsys.readouterr().out
    assert "clean: no problems found" in text and "30 inputs" in text


def test_cli_run_via_fmu(tmp_path, tmp_path_factory):
    env = dict(os.environ, FXSMC_FMU_CACHE=str(support.cache_dir(tmp_path_factory)))
    out = tmp_path / "run.mcap"
    r = _fxsmc("run", "--law", "FxNTSMC", "--via", "fmu", "--duration", "0.5", "--out",
               str(out), "--no-progress", env=env)
    assert r.returncode == 0, r.stderr
    assert out.is_file() and "wrote" in r.stdout


def _not_an_fmu(tmp_path: Path) -> list[str]:
    bad = tmp_path / "bad.fmu"
    bad.write_text("not a zip")
    return ["fmu", "validate", str(bad)]


@pytest.mark.parametrize("case, fragment", [
    ("missing-urdf", "--urdf"),
    ("not-urdf", "not well-formed URDF"),
    ("out-is-file", "is a file; give a directory"),
    ("no-compiler", "no C compiler found"),
    ("broken-compiler", "compiling FxNTSMC.c failed"),
    ("bad-law", "invalid choice: 'PID'"),
    ("bad-params", "invalid choice: 'table3'"),
    ("validate-missing", "no such file"),
])
def test_cli_bad_input_is_one_line_exit_2_and_writes_nothing(tmp_path, case, fragment):
    out = tmp_path / "out"
    env = dict(os.environ)
    args = ["fmu", "build", "--law", "FxNTSMC", "--out", str(out)]
    if case == "missing-urdf":
        args += ["--urdf", str(tmp_path / "nope.urdf")]
    elif case == "not-urdf":
        (tmp_path / "x.urdf").write_text("<robot><link")
        args += ["--urdf", str(tmp_path / "x.urdf")]
    elif case == "out-is-file":
        out.write_text("")
    elif case == "no-compiler":
        env["CC"] = "no-such-compiler-xyz"
    elif case == "broken-compiler":
        env["CC"] = "false"
    elif case == "bad-law":
        args[3] = "PID"
    elif case == "bad-params":
        args += ["--params", "table3"]
    elif case == "validate-missing":
        args = ["fmu", "validate", str(tmp_path / "nope.fmu")]
    r = _fxsmc(*args, env=env)
    assert r.returncode == 2, (r.stdout, r.stderr)
    assert fragment in r.stderr
    assert "Traceback" not in r.stderr
    if case != "broken-compiler":  # the compiler's own output follows its one-line summary
        assert len([ln for ln in r.stderr.splitlines() if ln.startswith("fxsmc")]) == 1
    if out.is_dir():
        assert list(out.iterdir()) == []  # no FMU, no temporary file
    elif case == "out-is-file":
        assert out.read_text() == ""


def test_cli_validate_reports_problems_with_exit_2(tmp_path, fmus, capsys):
    assert main(_not_an_fmu(tmp_path)) == 2
    assert "not a zip archive" in capsys.readouterr().out
    # an FMU whose binary is missing
    broken = tmp_path / "nobin.fmu"
    with zipfile.ZipFile(fmus[("NFTSMC1", "paper")]) as src, \
            zipfile.ZipFile(broken, "w") as dst:
        for item in src.infolist():
            if not item.filename.startswith("binaries/"):
                dst.writestr(item, src.read(item))
    assert main(["fmu", "validate", str(broken)]) == 2
    assert "binaries/linux64/NFTSMC1.so is missing" in capsys.readouterr().out


@pytest.mark.parametrize("component, stem, counts", [
    ("plant", "Plant", "3 inputs, 12 outputs, 25 parameters"),
    ("reference", "Reference", "0 inputs, 12 outputs, 11 parameters"),
    ("sensor", "Sensor", "9 inputs, 9 outputs, 6 parameters"),
])
def test_cli_builds_the_plant_and_the_reference(tmp_path, capsys, component, stem, counts):
    out = tmp_path / "fmus"
    assert main(["fmu", "build", "--component", component, "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert f"wrote {out / (stem + '.fmu')}: the {component} for the Table 2 arm; {counts}" \
        in text
    assert sorted(p.name for p in out.iterdir()) == [f"{stem}.fmu"]
    assert main(["fmu", "validate", str(out / f"{stem}.fmu")]) == 0
    assert "clean: no problems found" in capsys.readouterr().out
    # --params belongs to --law; --law and --component exclude each other: exit 2, no file
    bad = tmp_path / "bad"
    assert main(["fmu", "build", "--component", component, "--params", "paper", "--out",
                 str(bad)]) == 2
    assert "--params paper is for --law" in capsys.readouterr().err
    with pytest.raises(SystemExit) as info:
        main(["fmu", "build", "--component", component, "--law", "NFTSMC1", "--out",
              str(bad)])
    assert info.value.code == 2
    assert not bad.exists()


def test_cli_component_with_a_urdf_that_is_not_an_arm(tmp_path, capsys):
    urdf = tmp_path / "bad.urdf"
    urdf.write_text("<robot name='x'><link name='a'/></robot>", encoding="utf-8")
    assert main(["fmu", "build", "--component", "plant", "--urdf", str(urdf), "--out",
                 str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"fxsmc fmu build: error: --urdf {urdf}: ")
    assert not (tmp_path / "out" / "Plant.fmu").exists()
