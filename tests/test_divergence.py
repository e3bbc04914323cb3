"""A run that blows up is a diverged run on every path: recorded with its reason, exit 3 from
the CLI, a listed failed run (not a failed job) in the workflow.

The blow-up: p(0) = (1e130, 0, 0) rad. The laws' terms in q grow past the double range, so
the torque of the very first step is -inf. In process the loop sees the non-finite torque;
through the FMU the glue refuses fmi2GetReal (fmi2Error, "tau[1] = -inf is not finite"), and
an FMU that answers fmi2Discard mid-run must be taken the same way.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from cosim.recording import read_metadata, read_run
from tests.workflow_plan import snakemake

REPO = Path(__file__).resolve().parents[1]
BLOW_UP = ("--q0", "1e130,0,0", "--duration", "0.01", "--plant", "reference")


def _fxsmc(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "fxsmc.cli", *args], capture_output=True,
                          text=True)


def _status(path: Path) -> dict:
    return read_metadata(path)["fxsmc.run"]["status"]


@pytest.mark.parametrize("via", ["python", "fmu"])
def test_cli_blow_up_is_a_diverged_run_on_both_paths(tmp_path, via):
    out = tmp_path / "x.mcap"
    r = _fxsmc("run", *BLOW_UP, "--via", via, "--out", str(out), "--no-progress")
    assert r.returncode == 3, r.stderr
    assert "Traceback" not in r.stderr
    assert "diverged" in r.stderr and str(out) in r.stderr
    status = _status(out)
    assert status["status"] == "diverged" and status["steps"] == 0
    # the reason says what was not finite, whichever side noticed it first
    assert "tau[1]" in status["reason"] or "non-finite torque" in status["reason"]
    assert "t = 0" in status["reason"]
    assert status["reason"] in r.stderr


def _fault_at(controller, k_fail: int, status: int):
    """Make the FMU's doStep answer `status` from step k_fail on, as an FMU that discards
    (2) or errs (3) mid-run does; the FMU's real calls run until then. The controller's one
    exchange per step (set inputs, get outputs, doStep) is wrapped, so this holds for the
    FMI 2.0 and 3.0 bindings alike."""
    from fmpy.fmi1 import FMICallException

    real = controller._exchange
    calls = {"n": 0}

    def exchange(t):
        calls["n"] += 1
        if calls["n"] > k_fail:
            raise FMICallException("fmi2DoStep", status)
        return real(t)

    controller._exchange = exchange


@pytest.mark.parametrize("status, label", [(2, "discard"), (3, "error")])
def test_an_fmu_refusing_mid_run_is_a_diverged_run(status, label):
    """fmi2Discard and fmi2Error mid-run stop the run as diverged, with what was simulated
    until then kept: the steps before the refusal equal an undisturbed run's."""
    from cosim.loop import simulate
    from cosim.master import fmu_controller
    from cosim.scenario import Scenario

    scenario = Scenario(duration_s=0.05, plant="reference")
    full = simulate(scenario)
    assert full.completed
    controller = fmu_controller(scenario)
    _fault_at(controller, 20, status)
    cut = simulate(scenario, controller=controller)
    assert cut.status == "diverged"
    assert f"({label})" in cut.reason and "fmi2DoStep" in cut.reason
    assert "t = 0.02 s" in cut.reason  # the 21st step, t_20 = 20 h
    assert cut.t.shape == (20,)
    assert (cut.signals["tau"] == full.signals["tau"][:20]).all()


def test_an_fmu_fatal_error_is_not_taken_for_divergence():
    """fmi2Fatal leaves the FMU unusable: a fault of the FMU, not of the run."""
    from cosim.loop import simulate
    from cosim.master import FMUError, fmu_controller
    from cosim.scenario import Scenario

    scenario = Scenario(duration_s=0.02, plant="reference")
    controller = fmu_controller(scenario)
    _fault_at(controller, 5, 4)
    with pytest.raises(FMUError, match="fatal"):
        simulate(scenario, controller=controller)


def test_workflow_lists_a_blown_up_fmu_run_as_failed(tmp_path):
    cfg = yaml.safe_load((REPO / "workflows/smoke.yaml").read_text())
    cfg["results"] = "results"  # the smoke config has a folder of its own; here the default
    cfg["defaults"].update(duration_s=0.01, plant="reference", via="fmu")
    cfg["initial_conditions"] = {"blowup": {"offset_rad": [1e130, 0.0, 0.0]}}
    cfg["studies"] = {"paper_case": {"laws": ["FxNTSMC"], "params": ["paper"],
                                     "ics": ["blowup"], "scales": [0.2]}}
    path = tmp_path / "blowup.yaml"
    path.write_text(yaml.safe_dump(cfg))
    r = snakemake(["--snakefile", str(REPO / "Snakefile"), "--directory", str(tmp_path),
                   "--cores", "1", "results/tables/table4.csv", "--configfile", str(path)],
                  cwd=tmp_path)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    run = tmp_path / "results/runs/FxNTSMC/paper/blowup/s0.2"
    assert _status(run / "run.mcap")["status"] == "diverged"
    assert read_run(run / "run.mcap")["/control"].empty
    m = json.loads((run / "metrics.json").read_text())
    assert m["status"] == "diverged" and "tau[1]" in m["reason"]
    table = (tmp_path / "results/tables/table4.csv").read_text()
    assert "blowup" in table and "diverged" in table
    log = (tmp_path / "results/logs/simulate/FxNTSMC/paper/blowup/s0.2.log").read_text()
    assert "status: diverged" in log
    # the log names its files as the workflow sees them, relative to its directory
    assert "controller: results/fmus/FxNTSMC.fmu" in log
    assert str(tmp_path) not in log and str(REPO) not in log


def test_workflow_step_records_a_blow_up_and_logs_relative_paths(tmp_path, monkeypatch):
    """The simulate step as the rule calls it, here with absolute paths (a config whose
    `results:` is absolute): no exception, the run recorded as diverged, and the log
    naming the files relative to the workflow's directory."""
    from cosim.scenario import Scenario
    from fxsmc.workflow_steps import simulate_step

    monkeypatch.chdir(tmp_path)
    scenario = Scenario(ic="custom", q0_rad=(1e130, 0.0, 0.0), duration_s=0.01,
                        plant="reference", via="python")
    out, log = tmp_path / "results/runs/x/run.mcap", tmp_path / "results/logs/x.log"
    metrics = out.with_name("metrics.json")
    simulate_step(json.dumps(scenario.to_dict()), out, log, metrics=metrics)
    assert _status(out)["status"] == "diverged"
    assert json.loads(metrics.read_text())["status"] == "diverged"
    text = log.read_text()
    assert "status: diverged non-finite torque" in text
    assert "-> results/runs/x/run.mcap (ros1)" in text and str(tmp_path) not in text
    assert "diverged: wrote results/runs/x/metrics.json" in text
