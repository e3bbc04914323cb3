"""Limits before work (new user's findings, items 1 and 13): a run too long to hold in
memory, a plant step of too many substeps, a delay beyond the sensor's capacity or longer
than the run, a Monte Carlo study too large for a cluster's week: refused up front in one
line naming the value, exit 2, nothing written; the same rule for the CLI, the workflow's
config check and the FMI system builder (cosim.run_limits through cosim.scenario,
cosim.monte_carlo)."""

from __future__ import annotations

import os
import subprocess
import sys
import tracemalloc
from pathlib import Path

import pytest
import yaml

from cosim.monte_carlo import MAX_SAMPLES, study_problems
from cosim.scenario import (
    MAX_DELAY_STEPS,
    MAX_SUBSTEPS,
    MAX_TOTAL_SUBSTEPS,
    RUN_MEMORY_BOUND_BYTES,
    Scenario,
    ScenarioError,
    run_bytes_per_step,
)
from fxsmc.cli import build_parser, main

REPO = Path(__file__).resolve().parents[1]
SMOKE = REPO / "workflows/smoke.yaml"
SCHEMA = REPO / "workflows/config.schema.yaml"


def _refused(argv: list[str], tmp_path: Path, capsys, *names: str) -> str:
    before = sorted(tmp_path.rglob("*"))
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    for name in names:
        assert name in err, err
    assert sorted(tmp_path.rglob("*")) == before, "something was written"
    return err


@pytest.mark.parametrize("extra, names", [
    (["--duration", "0.5", "--step", "1e-9"], ["--duration", "1e-09", "steps"]),
    (["--duration", "1e12"], ["--duration", "1e+12"]),
    (["--duration", "100000"], ["--duration", "100000", "GiB"]),
    (["--duration", "0.5", "--substeps", "1000000000"], ["--substeps", "1000000000"]),
    # each within its own cap, together more substeps than a run may take
    (["--duration", "1500", "--substeps", str(MAX_SUBSTEPS)], ["--substeps", "substeps in all"]),
    # a held substep sets the substeps itself: the same two caps
    (["--duration", "0.05", "--substep", "1e-9"], ["--substep", "1e-09", "1000000 substeps"]),
    (["--duration", "1500", "--substep", "1e-7"], ["--substep", "substeps in all"]),
    (["--duration", "0.5", "--delay-steps", "100000000"], ["--delay-steps", "100000000",
                                                           str(MAX_DELAY_STEPS)]),
    # within the cap but longer than the run: the law's torque never reaches the plant
    (["--duration", "0.5", "--delay-steps", "600"], ["--delay-steps", "600", "500 steps"]),
    (["--duration", "0.5", "--delay-steps", "500"], ["--delay-steps", "500", "500 steps"]),
])
def test_run_refuses_values_beyond_the_limits_before_any_work(tmp_path, capsys, extra, names):
    out = tmp_path / "run.mcap"
    _refused(["run", "--via", "python", "--out", str(out), *extra], tmp_path, capsys, *names)


def test_a_held_substep_is_held_to_the_substep_caps():
    """substep_s gives substeps = step_s / substep_s only once the scenario is valid: the caps
    must read that count, not the default 10 still in the field while it is checked."""
    with pytest.raises(ScenarioError, match="substep_s"):
        Scenario(step_s=1e-3, substep_s=1e-9)
    assert Scenario(step_s=1e-3, substep_s=1e-3 / MAX_SUBSTEPS).substeps == MAX_SUBSTEPS
    with pytest.raises(ScenarioError, match="substep_s"):
        Scenario(step_s=1e-3, substep_s=1e-3 / (MAX_SUBSTEPS + 1))


def _scenario(argv: list[str]):
    from fxsmc.cli import _scenario_from_args

    return _scenario_from_args(build_parser().parse_args(["run", "--out", "x.mcap", *argv]))


def test_values_just_under_each_cap_are_accepted():
    """Validation only (no run): the largest run, substeps, delay that the rules allow."""
    per_step = run_bytes_per_step(3)
    k_max = RUN_MEMORY_BOUND_BYTES // per_step
    # (the paper's circle drifts out of reach after 200 s: a still circle for the longest run)
    assert _scenario(["--duration", f"{k_max * 0.001:.3f}", "--circle-drift", "0"]
                     ).n_steps == k_max
    with pytest.raises(ScenarioError, match="duration_s"):
        Scenario(duration_s=(k_max + 1) * 0.001)
    assert _scenario(["--duration", "1", "--substeps", str(MAX_SUBSTEPS)]).substeps == MAX_SUBSTEPS
    k_total = MAX_TOTAL_SUBSTEPS // MAX_SUBSTEPS
    Scenario(duration_s=k_total * 0.001, substeps=MAX_SUBSTEPS)
    with pytest.raises(ScenarioError, match="substeps"):
        Scenario(duration_s=(k_total + 1) * 0.001, substeps=MAX_SUBSTEPS)
    assert _scenario(["--duration", "1.001", "--delay-steps",
                      str(MAX_DELAY_STEPS)]).delay_steps == MAX_DELAY_STEPS
    assert _scenario(["--duration", "0.5", "--delay-steps", "499"]).delay_steps == 499
    study = _mc_config(MAX_SAMPLES)
    assert study_problems(study) == []
    assert any("samples" in p and str(MAX_SAMPLES + 1) in p
               for p in study_problems(_mc_config(MAX_SAMPLES + 1)))


def test_the_memory_rule_follows_the_arm_and_the_sensor_reads_the_same_cap():
    from fmus.sensor_fmu import MAX_DELAY_CAPACITY

    assert MAX_DELAY_STEPS == MAX_DELAY_CAPACITY  # one number: fxsmc run's and Sensor.fmu's
    assert run_bytes_per_step(6) > run_bytes_per_step(3)
    k6 = RUN_MEMORY_BOUND_BYTES // run_bytes_per_step(6)
    Scenario(robot="arm6", reference="joint-sine", ic="on-path", duration_s=k6 * 0.001)
    with pytest.raises(ScenarioError, match="arm6|6 joints"):
        Scenario(robot="arm6", reference="joint-sine", ic="on-path",
                 duration_s=(k6 + 1) * 0.001)


def test_the_bytes_per_step_bound_what_the_loop_holds():
    """cosim.loop.simulate's memory per step (traced by Python: numpy's buffers and the
    lists of rows) is under `run_bytes_per_step`, with the observer and an effect on (the
    measured rows too): the difference of two runs' peaks over their difference in steps.
    The joint-sine reference: the circle's IK grid is a larger transient than 1 000 steps'
    rows. A coarse step keeps it short (the arrays per step do not depend on h); the RSS of a
    whole `fxsmc run` (its recording written too) grew by 0.62 KiB per step, 0.96 KiB with an
    effect on (cosim/run_limits.py)."""
    from cosim.loop import simulate

    def peak(k: int) -> int:
        s = Scenario(law="FxNTSMC", via="python", plant="reference", step_s=0.01, substeps=1,
                     reference="joint-sine", ic="on-path", duration_s=k * 0.01,
                     delay_steps=1, noise_q=1e-4)
        tracemalloc.start()
        try:
            simulate(s, progress=False)
            return tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()

    peak(300)  # the first run builds the law and loads the models: not per step
    a, b = peak(300), peak(1200)
    per_step = (b - a) / 900
    assert 0.3 * run_bytes_per_step(3) < per_step <= run_bytes_per_step(3), per_step


def _mc_config(samples: int) -> dict:
    cfg = yaml.safe_load((REPO / "workflows/config.yaml").read_text())
    cfg["studies"] = {"monte_carlo": {**cfg["studies"]["monte_carlo"], "samples": samples,
                                      "laws": ["NFTSMC2"], "params": ["paper"]}}
    return cfg


def test_monte_carlo_refuses_a_study_beyond_the_cap(tmp_path, capsys):
    out = tmp_path / "mcb"
    _refused(["monte-carlo", "--law", "NFTSMC2", "--samples", "1000000000000", "--duration",
              "2.1", "--out", str(out)], tmp_path, capsys, "--samples", "1000000000000",
             str(MAX_SAMPLES))
    _refused(["monte-carlo", "--law", "NFTSMC2", "--samples", "2", "--duration", "1e12",
              "--out", str(out)], tmp_path, capsys, "duration_s", "1e+12")


def test_system_build_refuses_a_run_beyond_the_limits(tmp_path, capsys):
    out = tmp_path / "sys"
    _refused(["system", "build", "--law", "NFTSMC2", "--duration", "1e12", "--out", str(out)],
             tmp_path, capsys, "--duration", "1e+12")
    _refused(["system", "build", "--law", "NFTSMC2", "--duration", "0.5", "--step", "1e-9",
              "--out", str(out)], tmp_path, capsys, "--duration", "1e-09")


def test_the_workflow_refuses_the_same_values_before_any_job(tmp_path):
    from cosim.sweep import SweepError, check_config

    cfg = yaml.safe_load(SMOKE.read_text())
    for key, value, fragment in (("duration_s", 1e12, "1e+12"), ("substeps", 10**9, "1000000000"),
                                 ("delay_steps", 10**8, "100000000")):
        c = yaml.safe_load(yaml.safe_dump(cfg))
        c["defaults"][key] = value
        with pytest.raises(SweepError) as info:
            check_config(c, SCHEMA)
        assert any(key in p and fragment in p for p in info.value.problems), info.value.problems
    c = yaml.safe_load(yaml.safe_dump(cfg))
    c["studies"]["monte_carlo"] = _mc_config(10**12)["studies"]["monte_carlo"]
    with pytest.raises(SweepError) as info:
        check_config(c, SCHEMA)
    assert any("monte_carlo.samples" in p for p in info.value.problems), info.value.problems
    # and Snakemake itself stops on it in one line, before any job, nothing written
    c = yaml.safe_load(yaml.safe_dump(cfg))
    c["defaults"]["duration_s"] = 1e12
    path = tmp_path / "huge.yaml"
    path.write_text(yaml.safe_dump(c))
    r = subprocess.run([sys.executable, "-m", "snakemake", "--snakefile", str(REPO / "Snakefile"),
                        "--directory", str(tmp_path), "--cores", "1", "--configfile", str(path)],
                       capture_output=True, text=True, cwd=tmp_path,
                       env=dict(os.environ, PYTHONPATH=str(REPO)))
    assert r.returncode != 0
    assert "duration_s" in r.stderr and "1e+12" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "results").exists()
