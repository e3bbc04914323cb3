"""The workflow's `results:` folder is checked before any job (NEWUSER_FINDINGS item 9): a
folder inside the project's source (the rule the CLI applies to --out,
`filerules.source_folder_problem`) or an existing file is refused in one line naming the
value, and nothing is written."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SMOKE = REPO / "workflows/smoke.yaml"


def _dry(cwd: Path, results: str) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", "snakemake", "--snakefile", str(REPO / "Snakefile"),
           "--directory", str(cwd), "-n", "--configfile", str(SMOKE),
           "--config", f"results={results}"]
    env = dict(os.environ, PYTHONPATH=str(REPO))
    return subprocess.run(cmd, capture_output=True, text=True, cwd=cwd, env=env)


def _lines(r: subprocess.CompletedProcess) -> list[str]:
    return [ln for ln in r.stderr.strip().splitlines()
            if not ln.startswith("Using workflow specific profile")]


@pytest.mark.parametrize("where", ["source", "file", "under-a-file"])
def test_a_results_folder_that_cannot_hold_results_is_refused(tmp_path, where):
    afile = tmp_path / "afile"
    afile.write_text("x")
    value = {"source": str(REPO / "plant" / "res"), "file": str(afile),
             "under-a-file": str(afile / "sub")}[where]
    before = sorted(p.name for p in (REPO / "plant").iterdir())
    r = _dry(tmp_path, value)
    assert r.returncode != 0
    lines = _lines(r)
    assert len(lines) == 1, r.stderr
    assert f"results {value}" in lines[0] or f"results: {value}" in lines[0], lines[0]
    assert "Traceback" not in r.stdout + r.stderr
    assert sorted(p.name for p in (REPO / "plant").iterdir()) == before
    assert afile.read_text() == "x"


def test_a_results_folder_elsewhere_is_planned(tmp_path):
    r = _dry(tmp_path, str(tmp_path / "elsewhere"))
    assert r.returncode == 0, r.stderr
