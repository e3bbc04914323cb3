"""`fxsmc system build|run` (fxsmc/system_cli.py): bad input is exit 2, one line, no files."""

from __future__ import annotations

import argparse
import contextlib
import io
from pathlib import Path

import pytest

from fxsmc.system_cli import add_parser, main
from tests.test_system_loop import parts  # noqa: F401 - the fixture


def _run(argv: list[str]) -> tuple[int, str]:
    parser = argparse.ArgumentParser(prog="fxsmc")
    add_parser(parser.add_subparsers(dest="command", required=True))
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            rc = main(parser.parse_args(argv))
        except SystemExit as exc:       # argparse's own refusals (choices)
            rc = exc.code
    return rc, err.getvalue()


@pytest.mark.parametrize("args, message", [
    (["--law", "Foo"], "argument --law: invalid choice: 'Foo'"),
    (["--law", "FxNTSMC", "--params", "nope"], "argument --params: invalid choice: 'nope'"),
    (["--law", "FxNTSMC", "--set", "beta"], "--set 'beta': expected NAME=VALUE"),
    (["--law", "FxNTSMC", "--set", "beta=x"], "--set beta 'x': expected comma-separated"),
    (["--law", "FxNTSMC", "--set", "nosuch=1"], "FxNTSMC has no parameter 'nosuch'"),
    (["--law", "FxNTSMC", "--set", "beta=1"], "beta"),            # breaks beta > 2 (Eq. 30)
    (["--law", "FxNTSMC", "--scale", "1.5"], "--scale: 1.5 must satisfy"),
    (["--law", "FxNTSMC", "--q0", "1,2"], "--q0 '1,2': expected 3 numbers"),
    (["--law", "FxNTSMC", "--plant-fmu", "/nonexistent/Plant.fmu"],
     "--plant-fmu /nonexistent/Plant.fmu: no such file"),
    (["--law", "FxNTSMC", "--fmi-version", "3"],
     "--fmi-version 3: not for a system: SSP 1.0 connectors are scalars"),
    (["--law", "FxNTSMC", "--fmi-version", "4"], "argument --fmi-version: invalid choice: 4"),
])
def test_build_refuses_bad_input_naming_it(tmp_path, args, message):
    out = tmp_path / "out"
    rc, err = _run(["system", "build", *args, "--out", str(out)])
    assert rc == 2
    assert message in err
    assert not out.exists()


def test_build_with_a_broken_component_fmu_fails_cleanly(tmp_path):
    """A component that is not an FMU stops the build with exit 2, one line naming it, and
    nothing left in (or of) the output directory."""
    bad = tmp_path / "Plant.fmu"
    bad.write_text("not a zip")
    out = tmp_path / "out"
    rc, err = _run(["system", "build", "--law", "NFTSMC1", "--plant-fmu", str(bad),
                    "--out", str(out)])
    assert rc == 2 and "Plant.fmu" in err and len(err.strip().splitlines()) == 1, err
    assert not out.exists()


@pytest.mark.parametrize("name, message", [
    ("run.ssp", "no such file"), ("run.txt", "expected a .ssp or a .fmu file")])
def test_run_refuses_bad_paths(tmp_path, name, message):
    p = tmp_path / name
    if name.endswith(".txt"):
        p.write_text("x")
    rc, err = _run(["system", "run", str(p), "--out", str(tmp_path / "r.mcap")])
    assert rc == 2 and message in err
    assert not (tmp_path / "r.mcap").exists()


def test_the_top_level_cli_can_register_and_dispatch_it(tmp_path):
    """cosim/cli.py will do add_parser(sub) and then args.func(args), as for its commands."""
    from fxsmc.cli import _Parser

    parser = _Parser(prog="fxsmc")
    add_parser(parser.add_subparsers(dest="command", parser_class=_Parser))
    args = parser.parse_args(["system", "build", "--law", "FxNTSMC", "--set", "beta",
                              "--out", str(tmp_path / "o")])
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        assert args.func(args) == 2
    assert err.getvalue().startswith("fxsmc system build: error: --set 'beta'")


@pytest.mark.parametrize("args, message", [
    (["--set", "=3"], "--set '=3': expected NAME=VALUE, e.g. --set beta=3"),
    (["--set", "beta"], "--set 'beta': expected NAME=VALUE, e.g. --set beta=3"),
    (["--set", " beta =x"], "--set beta 'x': expected comma-separated numbers"),
    (["--scale", "-1", "--duration", "-2"],
     "--scale: -1.0 must satisfy 0 <= uncertainty_scale < 1; "
     "--duration: must be a finite number > 0, got -2.0"),
])
def test_run_and_system_build_refuse_the_same_input_with_the_same_line(tmp_path, args,
                                                                       message):
    """One --set parser and one ScenarioError -> flag mapping (fxsmc/usage.py) for both."""
    import fxsmc.cli

    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc_run = fxsmc.cli.main(["run", "--law", "FxNTSMC", *args,
                                 "--out", str(tmp_path / "r.mcap")])
    rc_sys, err_sys = _run(["system", "build", "--law", "FxNTSMC", *args,
                            "--out", str(tmp_path / "out")])
    assert (rc_run, rc_sys) == (2, 2)
    assert err.getvalue() == f"fxsmc run: error: {message}\n"
    assert err_sys == f"fxsmc system build: error: {message}\n"
    assert list(tmp_path.iterdir()) == []


@pytest.fixture(scope="module")
def plant3(tmp_path_factory):
    from fmus.build import build_component_fmu
    from plant.robot import TABLE2_ARM
    from plant.urdf import write_urdf

    out = tmp_path_factory.mktemp("plant3") / "Plant.fmu"
    return build_component_fmu("plant", write_urdf(TABLE2_ARM), out, fmi_version=3)


def test_an_fmi3_component_is_refused_with_the_reason_and_nothing_written(tmp_path, plant3):
    out = tmp_path / "out"
    rc, err = _run(["system", "build", "--law", "NFTSMC1", "--plant-fmu", str(plant3),
                    "--out", str(out)])
    assert rc == 2 and len(err.strip().splitlines()) == 1, err
    assert f"component 'plant': {plant3} is an FMI 3.0 FMU: SSP 1.0 connectors" in err
    assert not out.exists()


def test_the_reason_for_fmi2_systems_still_holds(plant3):
    """FMI3_SYSTEM_REASON's facts about the pinned tools: if one stops holding (a newer fmpy
    runs FMI 3.0 components in simulate_ssp, or the SSP schema gains array connectors),
    this fails and `fxsmc system build --fmi-version 3` is worth building."""
    import inspect

    import fmpy.ssp.simulation
    from fmpy import read_model_description
    from lxml import etree

    source = inspect.getsource(fmpy.ssp.simulation.instantiate_fmu)
    assert "FMU2Slave" in source and "FMU3" not in source
    xsd = Path(fmpy.ssp.simulation.__file__).parent / "schema/SystemStructureCommon.xsd"
    types = etree.parse(str(xsd)).getroot()
    ns = {"xs": "http://www.w3.org/2001/XMLSchema"}
    names = {e.get("name") for e in types.iterfind(".//xs:element", ns)}
    assert {"Real", "Integer", "Boolean", "String", "Enumeration"} <= names
    assert "Dimension" not in names and "Float64" not in names
    md = read_model_description(str(plant3))
    v = {x.name: x for x in md.modelVariables}
    assert md.fmiVersion == "3.0" and v["q"].dimensions and "q[1]" not in v


# -- the default schedule ---------------------------------------------------------------------

def _run_out(argv: list[str]) -> tuple[int, str, str]:
    parser = argparse.ArgumentParser(prog="fxsmc")
    add_parser(parser.add_subparsers(dest="command", required=True))
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        rc = main(parser.parse_args(argv))
    return rc, out.getvalue(), err.getvalue()


def test_system_run_of_an_ssp_defaults_to_the_experiments_schedule(tmp_path,
                                                                    parts):  # noqa: F811
    """`fxsmc system run X.ssp` records what `fxsmc system run X-system.fmu` records (the
    same schedule: bit for bit), and its summary line names the schedule; fmpy's Jacobi
    loop is `--schedule jacobi`, named too, and differs."""
    from cosim.recording.reader import read_run
    from cosim.scenario import Scenario
    from cosim.system_build import build_system

    sc = Scenario(law="NFTSMC1", params="paper", plant="reference", via="fmu", duration_s=0.1)
    ssp, fmu = build_system(sc, tmp_path / "sys", **parts)
    lines = {}
    for name, argv in (("ssp", [str(ssp)]), ("fmu", [str(fmu)]),
                       ("jacobi", [str(ssp), "--schedule", "jacobi"])):
        rc, out, err = _run_out(["system", "run", *argv, "--out", str(tmp_path / f"{name}.mcap")])
        assert rc == 0, err
        lines[name] = out.strip()
    assert "schedule ordered (the SSD's connection order)" in lines["ssp"]
    assert "schedule ordered (the system FMU's container)" in lines["fmu"]
    assert "schedule jacobi (fmpy's simulate_ssp" in lines["jacobi"]
    runs = {name: read_run(tmp_path / f"{name}.mcap") for name in lines}
    assert set(runs["ssp"]) == set(runs["fmu"])
    for topic, frame in runs["fmu"].items():
        assert frame.equals(runs["ssp"][topic]), topic
    assert not runs["jacobi"]["/control"].equals(runs["fmu"]["/control"])
    # --schedule jacobi names a schedule of the .ssp; given with the system FMU it was
    # ignored (the FMU's own schedule ran, exit 0): refused, one line, nothing written
    out = tmp_path / "fmu-jacobi.mcap"
    rc, _, err = _run_out(["system", "run", str(fmu), "--schedule", "jacobi", "--out",
                           str(out)])
    assert rc == 2 and len(err.strip().splitlines()) == 1, err
    assert "--schedule jacobi: for an .ssp only" in err and not out.exists()


def test_the_workflows_system_runs_step_keeps_one_recording_of_the_two_equal_series(
        tmp_path, parts):  # noqa: F811
    """workflows/rules/system.smk's system_runs job: the .ssp's two schedules recorded, the
    system FMU's series checked equal to ssp.mcap's and said so instead of recorded, each
    run's metrics from memory equal to `metrics_step` of its recording, bit for bit (for
    the FMU: of the recording `fxsmc system run` makes of it)."""
    from dataclasses import replace

    import numpy as np

    from cosim.recording.reader import read_run
    from cosim.scenario import Scenario
    from cosim.system_build import build_system
    from fxsmc.system_cli import same_series, system_runs_step
    from reports.pipeline import metrics_step

    sc = Scenario(law="NFTSMC1", params="paper", plant="reference", via="fmu", duration_s=0.1)
    ssp, fmu = build_system(sc, tmp_path / "sys", **parts)
    outs = {"ssp": tmp_path / "ssp.mcap", "ssp-jacobi": tmp_path / "ssp-jacobi.mcap"}
    metrics = {via: tmp_path / f"{via}.metrics.json" for via in ("fmu", "ssp", "ssp-jacobi")}
    system_runs_step(ssp, fmu, outs, metrics, tmp_path / "same.txt", tmp_path / "log")
    assert "the same series, bit for bit" in (tmp_path / "same.txt").read_text()
    assert not (tmp_path / "fmu.mcap").exists()
    rc, _, err = _run_out(["system", "run", str(fmu), "--out", str(tmp_path / "fmu.mcap")])
    assert rc == 0, err
    outs["fmu"] = tmp_path / "fmu.mcap"
    for via, mcap in outs.items():
        metrics_step(str(mcap), str(tmp_path / f"{via}.check.json"), str(tmp_path / "log2"))
        assert metrics[via].read_bytes() == (tmp_path / f"{via}.check.json").read_bytes(), via
    assert metrics["fmu"].read_bytes() == metrics["ssp"].read_bytes()
    a, b = read_run(outs["fmu"]), read_run(outs["ssp"])
    assert set(a) == set(b) and all(a[k].equals(b[k]) for k in a)
    assert metrics["ssp-jacobi"].read_bytes() != metrics["ssp"].read_bytes()
    # the check sees a difference: one value of one signal, or the status
    from cosim.loop import RunResult

    q = a["/joint_state"][["q[1]", "q[2]", "q[3]"]].to_numpy()
    r = RunResult(sc, "completed", "", a["/joint_state"]["t"].to_numpy(), {"q": q}, 0.0)
    assert same_series(r, replace(r, signals={"q": q.copy()})) is None
    bent = q.copy()
    bent[-1, 0] = np.nextafter(bent[-1, 0], np.inf)  # one ulp of one value
    assert same_series(r, replace(r, signals={"q": bent})).startswith(
        "q[1] differs first at row")
    assert same_series(r, replace(r, status="diverged")).startswith("status")


def test_the_kind_of_a_run_is_the_workflows_name_for_it():
    """The workflow's via "ssp" is the ordered .ssp run and "ssp-jacobi" fmpy's loop
    (workflows/rules/system.smk); a SystemRun's kind never calls the Jacobi run "ssp"."""
    import inspect

    from cosim import system_run

    assert set(system_run.SCHEDULE_OF_KIND) == {"ssp-ordered", "ssp-jacobi", "fmu"}
    assert system_run.SCHEDULE_OF_KIND["ssp-jacobi"].startswith("jacobi")
    assert 'SystemRun("ssp-jacobi"' in inspect.getsource(system_run.run_ssp)


def test_the_system_runs_step_fails_when_the_system_fmus_series_differ(
        tmp_path, parts, monkeypatch):  # noqa: F811
    """The system FMU's series fed one ulp away from the .ssp's in one value: the job fails
    with one message naming the case and the difference (where and by how much), says so in
    its log, and leaves none of its outputs (Snakemake would remove them; outside it nothing
    half-written): no fmu-vs-ssp.txt stating a difference as a result."""
    from dataclasses import replace

    import numpy as np

    from cosim import system_run
    from cosim.scenario import Scenario
    from cosim.system_build import build_system
    from fxsmc.system_cli import system_runs_step

    sc = Scenario(law="NFTSMC1", params="paper", plant="reference", via="fmu", duration_s=0.1)
    ssp, fmu = build_system(sc, tmp_path / "sys", **parts)
    real = system_run.run_result
    calls = []

    def bent_for_the_fmu(run, scenario, n_dof):
        result = real(run, scenario, n_dof)
        calls.append(result)
        if len(calls) == 3:  # the system FMU's run: one value, one ulp
            q = result.signals["q"].copy()
            q[5, 1] = np.nextafter(q[5, 1], np.inf)
            result = replace(result, signals={**result.signals, "q": q})
        return result

    monkeypatch.setattr(system_run, "run_result", bent_for_the_fmu)
    outs = {"ssp": tmp_path / "ssp.mcap", "ssp-jacobi": tmp_path / "ssp-jacobi.mcap"}
    metrics = {via: tmp_path / f"{via}.metrics.json" for via in ("fmu", "ssp", "ssp-jacobi")}
    same, log = tmp_path / "fmu-vs-ssp.txt", tmp_path / "log"
    with pytest.raises(RuntimeError) as err:
        system_runs_step(ssp, fmu, outs, metrics, same, log)
    message = str(err.value)
    assert len(calls) == 3 and len(message.splitlines()) == 1
    assert f"{fmu.name}" in message and f"{ssp.name}" in message and "differ" in message
    assert "q[2]" in message and "row 5" in message, message
    assert message in log.read_text()
    assert not same.exists()
    assert not any(p.exists() for p in [*outs.values(), *metrics.values()])
