"""The implementation study through the workflow: the default sweep plans its runs as
ordinary simulate jobs and its one table-and-figures job before the report; a short study
runs end to end (its runs recorded, its table, d = 1 next to its centre, one figure per
axis)."""

from __future__ import annotations

import json
import re
import subprocess
from pathlib import Path

import pandas as pd
import pytest
import yaml

from tests.workflow_plan import planned_recordings, snakemake

REPO = Path(__file__).resolve().parents[1]


def _smk(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    """Snakemake on the checkout's Snakefile in `cwd` (a dry run: once per session,
    tests/workflow_plan.py)."""
    return snakemake(["--snakefile", str(REPO / "Snakefile"), "--directory", str(cwd), *args],
                     cwd=cwd)


def _counts(out: str) -> dict[str, int]:
    """The dry run's job counts per rule (its 'Job stats' table)."""
    counts = {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) == 2 and parts[1].isdigit() and parts[0] != "total":
            counts[parts[0]] = int(parts[1])
    return counts


def _planned_recordings(dry_run: str) -> int:
    """The run.mcap files among the outputs of the planned batch jobs (rules simulate_*)."""
    return len(planned_recordings(dry_run))


def test_the_default_sweep_plans_the_study_before_the_report(tmp_path):
    r = _smk("-n", "--cores", "1", "--config", "only_studies=paper_case,implementation",
             cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    counts = _counts(r.stdout)
    # the paper case's 8 runs and the study's 48 (its centre is the paper case's run), in
    # the runs' batch jobs (simulate_<law>_<params>: one recording per run among outputs)
    assert _planned_recordings(r.stdout) == 8 + 48
    assert counts["implementation_figures"] == 1 and counts["report"] == 1
    r = _smk("-n", "--cores", "1", "--config", "only_studies=paper_case", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "implementation_figures" not in _counts(r.stdout)


SHORT = {
    "results": "results/short",
    "defaults": {"duration_s": 0.6, "via": "python", "plant": "pybullet"},
    "studies": {"implementation": {
        "laws": ["FxNTSMC", "NFTSMC2"], "params": ["paper"], "ics": ["paper"],
        "scales": [0.2], "substep_s": 1e-4,
        "axes": {"step_s": [0.001, 0.002], "delay_steps": [0, 1],
                 "noise": [[0.0, 0.0], [1e-4, 1e-2]], "encoder_counts": [None, 4096]}}},
}


@pytest.mark.slow
def test_a_short_study_end_to_end(tmp_path):
    cfg = tmp_path / "short.yaml"
    cfg.write_text(yaml.safe_dump(SHORT))
    res = tmp_path / "results/short"
    targets = ["results/short/tables/implementation.csv",
               "results/short/tables/implementation_delay.csv"]
    # the targets before --configfile, which takes every word after it
    r = _smk(*targets, "--cores", "2", "--configfile", str(cfg), cwd=tmp_path)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    df = pd.read_csv(res / "tables/implementation.csv")
    # 2 laws x 4 axes x (centre + 1 value)
    assert len(df) == 16 and set(df["axis"]) == set(SHORT["studies"]["implementation"]["axes"])
    for label in ("paper", "paper-step_s0.002-substep_s0.0001", "paper-delay_steps1",
                  "paper-noise_q0.0001-noise_dq0.01", "paper-encoder_counts4096"):
        run = res / "runs/NFTSMC2" / label / "paper/s0.2"
        assert (run / "run.mcap").stat().st_size > 0
        m = json.loads((run / "metrics.json").read_text())
        assert m["status"] in ("completed", "diverged")
    for axis in SHORT["studies"]["implementation"]["axes"]:
        for ext in ("png", "svg"):
            assert (res / f"figures/implementation_{axis}.{ext}").stat().st_size > 0
    delay = pd.read_csv(res / "tables/implementation_delay.csv")
    assert set(delay["law"]) == {"FxNTSMC", "NFTSMC2"}
    # the h = 2 ms run holds the 0.1 ms substep: 20 plant steps per controller step
    log = (res / "logs/simulate/FxNTSMC/paper-step_s0.002-substep_s0.0001/paper/s0.2.log"
           ).read_text()
    assert '"substeps": 20' in log and '"substep_s": 0.0001' in log


def test_the_jacobi_comparison_adds_the_d1_runs_on_the_reference_plant_only(tmp_path):
    """With the fmi_system study: one job runs the study's d = 1 case of every law and set
    on the reference plant beside the Jacobi run; d = 0 there is system_master's (8 jobs as
    without the study), and the table job reads all three."""
    r = _smk("-n", "--cores", "1", "--config", "only_studies=implementation,fmi_system",
             cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    counts = _counts(r.stdout)
    assert counts["implementation_reference_delay"] == 1 and counts["system_master"] == 8
    made = set(re.findall(r"results/system/(\S+?)/master-delay_steps1\.mcap", r.stdout))
    assert made == {"FxNTSMC/paper", "FxNTSMC/equal-gain", "NFTSMC1/paper", "NFTSMC2/paper"}
    r = _smk("-n", "--cores", "1", "--config", "only_studies=implementation", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "implementation_reference_delay" not in _counts(r.stdout)
