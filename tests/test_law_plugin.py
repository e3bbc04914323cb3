"""A user's law from an installed package, with no edit to the project (issue 24, item 2).

The toy PD law of tests/plugin_law/toy_pd_law.py goes into a temporary directory as a
package with its distribution metadata and an entry point `ToyPD = toy_pd_law:ToyPDParams`
in the group `fxsmc.laws`; every command runs in a fresh interpreter with that directory on
its path, as an installed package would be. Checked: the CLI lists it, its FMU builds and
validates (ours and fmpy's), `fxsmc run` runs it in process and through the FMU with the
same torques, and the workflow's config check accepts its name and refuses a bad parameter.
Not checked here: a whole workflow run and its report.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
CLI = "from fxsmc.cli import main; raise SystemExit(main())"


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("site")
    shutil.copy(REPO / "tests/plugin_law/toy_pd_law.py", root / "toy_pd_law.py")
    info = root / "toy_pd_law-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: toy-pd-law\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[fxsmc.laws]\nToyPD = toy_pd_law:ToyPDParams\n")
    return root


def _py(site: Path, *args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(site), str(REPO)]))
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, cwd=cwd,
                          env=env, timeout=600)


def test_an_installed_law_goes_through_the_cli_the_fmu_and_a_run(site, tmp_path):
    r = _py(site, "-c", CLI, "run", "--help", cwd=tmp_path)
    assert r.returncode == 0 and "ToyPD" in r.stdout, r.stderr
    r = _py(site, "-c", CLI, "fmu", "build", "--law", "ToyPD", "--out", "fmu", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    fmu = tmp_path / "fmu/ToyPD.fmu"
    r = _py(site, "-c", CLI, "fmu", "validate", str(fmu), cwd=tmp_path)
    assert r.returncode == 0 and "clean: no problems found" in r.stdout, r.stdout + r.stderr
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(fmu)) == []
    runs = {}
    for via in ("python", "fmu"):
        extra = ["--fmu", str(fmu)] if via == "fmu" else []
        r = _py(site, "-c", CLI, "run", "--law", "ToyPD", "--duration", "0.5", "--via", via,
                *extra, "--no-progress", "--out", f"{via}.mcap", cwd=tmp_path)
        assert r.returncode == 0, r.stderr
        r = _py(site, "-c", CLI, "metrics", "--window", "0.1,0.5", f"{via}.mcap", cwd=tmp_path)
        assert r.returncode == 0, r.stderr
        runs[via] = json.loads(r.stdout)
    assert runs["python"]["law"] == "ToyPD" and runs["python"]["status"] == "completed"
    assert runs["fmu"]["peak_tau"] == runs["python"]["peak_tau"]
    assert runs["fmu"]["rmse_e1"] == runs["python"]["rmse_e1"]


PROBE = r'''
import json, sys
from cosim.sweep import SweepError, check_config
good = {"results": "r", "defaults": {"duration_s": 0.3}, "gains": {"ToyPD": {"Kp": 300.0}},
        "studies": {"a": {"laws": ["ToyPD", "CTC"], "params": ["paper"], "ics": ["paper"],
                          "scales": [0.2]}}}
runs = sorted(check_config(good, sys.argv[1]))
bad = dict(good, gains={"ToyPD": {"Kp": -1.0}})
try:
    check_config(bad, sys.argv[1])
    problems = []
except SweepError as exc:
    problems = exc.problems
print(json.dumps({"runs": runs, "problems": problems}))
'''


def test_the_workflow_config_accepts_its_name_and_checks_its_parameters(site, tmp_path):
    r = _py(site, "-c", PROBE, str(REPO / "workflows/config.schema.yaml"), cwd=REPO)
    assert r.returncode == 0, r.stderr
    got = json.loads(r.stdout.splitlines()[-1])
    assert got["runs"] == ["CTC/paper/paper/s0.2", "ToyPD/paper-Kp300/paper/s0.2"]
    assert any("ToyPD.Kp = -1" in p for p in got["problems"]), got["problems"]
