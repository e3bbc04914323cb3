"""`fxsmc monte-carlo`: a few samples without Snakemake, each the workflow's own sample."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

REPO = Path(__file__).resolve().parents[1]


def _fxsmc(*args: str, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "fxsmc.cli", *args], capture_output=True,
                          text=True, cwd=cwd)


def test_samples_are_the_workflows_and_a_summary_is_printed(tmp_path):
    from cosim.monte_carlo import study_from_config
    from cosim.sweep import load_config
    from fxsmc.monte_carlo_sample_step import run_sample, sample_json

    out = tmp_path / "mc"
    r = _fxsmc("monte-carlo", "--law", "NFTSMC2", "--samples", "2", "--seed", "3",
               "--duration", "2.5", "--via", "python", "--out", str(out))
    assert r.returncode == 0, r.stderr
    progress = [line for line in r.stderr.splitlines() if line.startswith("[")]
    assert [p.split()[0] for p in progress] == ["[1/2]", "[2/2]"]
    assert "| NFTSMC2 | paper | 2 |" in r.stdout and "success rate" in r.stdout
    # the workflow's study with the same settings gives the same files, byte for byte
    cfg = load_config(REPO / "workflows/config.yaml")
    cfg["defaults"]["via"] = "python"
    cfg["studies"] = {"monte_carlo": {**cfg["studies"]["monte_carlo"], "laws": ["NFTSMC2"],
                                      "samples": 2, "seed": 3, "duration_s": 2.5}}
    study = study_from_config(cfg)
    for law, pset, i in study.samples_list():
        doc, _ = run_sample(study.job_spec(law, pset, i))
        assert study.path(out, law, pset, i).read_text() == sample_json(doc)
    table = pd.read_csv(out / "monte_carlo.csv")
    assert list(table["sample"]) == [0, 1] and set(table["law"]) == {"NFTSMC2"}
    summary = pd.read_csv(out / "monte_carlo_summary.csv")
    assert summary.loc[0, "n"] == 2
    assert json.loads(study.path(out, "NFTSMC2", "paper", 1).read_text())["seed"] == 3
    assert (out / "monte_carlo_summary.md").is_file()


@pytest.mark.parametrize("args, fragment", [
    (["--samples", "0"], "--samples 0: must be >= 1"),
    (["--samples", "1", "--config", "nope.yaml"], "--config nope.yaml: no such file"),
    (["--samples", "1", "--duration", "1"], "--duration 1: the metrics window starts at 2 s"),
    (["--samples", "1", "--law", "PID"], "invalid choice: 'PID'"),
])
def test_bad_input_is_one_line_exit_2_nothing_written(tmp_path, args, fragment):
    r = _fxsmc("monte-carlo", *args, "--out", str(tmp_path / "mc"))
    assert r.returncode == 2, r.stderr
    assert fragment in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert list(tmp_path.iterdir()) == []


def test_out_inside_a_source_folder_is_refused():
    r = _fxsmc("monte-carlo", "--samples", "1", "--out", "reports/mc", cwd=REPO)
    assert r.returncode == 2 and "inside the project's source folder reports/" in r.stderr
    assert not (REPO / "reports/mc").exists()
