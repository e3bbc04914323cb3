"""The Monte Carlo aggregation rules (workflows/rules/monte_carlo_report.smk) run by
Snakemake on synthetic sample files: a small Snakefile stands in for the study's jobs
(its mc_sample_files() lists the files the test wrote), the rules make the table, the
summary and the figures, a second run has nothing to do, and adding a sample reruns them.
Without mc_sample_files() the file defines no rule and the report needs nothing."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pandas as pd

from reports.monte_carlo import FIGURE_NAMES
from tests import mc_samples as S
from tests.workflow_plan import snakemake

REPO = Path(__file__).resolve().parents[1]
RULES = REPO / "workflows/rules/monte_carlo_report.smk"

HEAD = f'''
import glob, importlib.util, os
RES = "results"
ROOT = {str(REPO)!r}
_spec = importlib.util.spec_from_file_location("ci", os.path.join(ROOT, "workflows/code_inputs.py"))
_ci = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_ci)
_INDEX = _ci.CodeIndex(ROOT)


def code_of(script):  # relative, as common.smk gives them (absolute paths are a lint)
    return [os.path.relpath(f) for f in _INDEX.script_code(
        os.path.join(ROOT, "workflows/scripts", script + ".py"))]
'''

STUDY = '''

def mc_sample_files():
    return sorted(glob.glob(f"{RES}/monte_carlo/*/*/sample*.json"))
'''

TAIL = f'''
include: {str(RULES)!r}


rule all:
    input:
        mc_report_inputs(),
'''


def _smk(cwd: Path, *args: str) -> subprocess.CompletedProcess:
    """Snakemake on this directory's Snakefile (tests/workflow_plan.py: forked, a dry run
    once per session)."""
    return snakemake(["--snakefile", str(cwd / "Snakefile"), "--directory", str(cwd),
                      "--cores", "1", *args], cwd=cwd)


def test_the_rules_make_the_table_summary_and_figures(tmp_path):
    S.write_study(tmp_path, n=6, special={("NFTSMC1", 2): {"status": "diverged"}})
    S.write_study(tmp_path, n=6, pset="equal-gain", laws=("FxNTSMC",))
    (tmp_path / "Snakefile").write_text(HEAD + STUDY + TAIL)
    r = _smk(tmp_path)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    res = tmp_path / "results"
    df = pd.read_csv(res / "tables/monte_carlo.csv")
    assert len(df) == 6 * 3 + 6
    summary = pd.read_csv(res / "tables/monte_carlo_summary.csv")
    assert sorted(zip(summary["law"], summary["params"], strict=True)) == [
        ("FxNTSMC", "equal-gain"), ("FxNTSMC", "paper"), ("NFTSMC1", "paper"),
        ("NFTSMC2", "paper")]
    for pset in ("paper", "equal-gain"):
        for name in FIGURE_NAMES:
            assert (res / f"figures/monte_carlo/{name}_{pset}.png").stat().st_size > 2000
    for log in ("mc_table", "mc_summary", "mc_figures"):
        assert (res / f"logs/{log}.log").read_text().strip(), log
    lint = _smk(tmp_path, "--lint")
    lints = lint.stdout + lint.stderr  # this test's Snakefile aside: no lint of our rules
    assert not re.search(r"Lints for (rule mc_|snakefile \S*monte_carlo)", lints), lints
    again = _smk(tmp_path, "-n")
    assert "Nothing to be done" in again.stdout + again.stderr, again.stdout
    # one more sample: the table, the summary and the figures are made again
    S.write(tmp_path, S.sample("NFTSMC2", "paper", 6))
    dry = _smk(tmp_path, "-n")
    out = dry.stdout + dry.stderr
    assert all(f"rule {r}:" in out for r in ("mc_table", "mc_summary", "mc_figures")), out


def test_without_the_study_no_rule_and_no_report_input(tmp_path):
    (tmp_path / "Snakefile").write_text(HEAD + TAIL + '''
print("MC_INPUTS", mc_report_inputs(), sorted(r.name for r in workflow.rules))
''')
    r = _smk(tmp_path, "-n")
    assert r.returncode == 0, r.stderr[-3000:]
    assert "MC_INPUTS [] ['all']" in r.stdout


def test_each_rule_depends_on_the_code_it_runs_and_no_more():
    """The derived code inputs (workflows/code_inputs.py) of the three scripts: the
    table's rule does not rerun for a figure change, and none depends on the simulation."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("ci", REPO / "workflows/code_inputs.py")
    ci = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(ci)
    index = ci.CodeIndex(REPO)
    code = {s: {Path(f).relative_to(REPO).as_posix() for f in
                index.script_code(REPO / f"workflows/scripts/{s}.py")}
            for s in ("mc_table", "mc_summary", "mc_figures")}
    assert "reports/monte_carlo.py" in code["mc_table"] & code["mc_summary"] & code["mc_figures"]
    assert "reports/monte_carlo_figures.py" in code["mc_figures"]
    assert "reports/monte_carlo_figures.py" not in code["mc_table"] | code["mc_summary"]
    # controllers/ may be reached: the laws' names and styles come from the one registry
    # (controllers.params, which names each law's module), and a change there reruns the
    # samples anyway
    # cosim's recording reader may be reached (reports read recordings: Table 4's labels of
    # the paper case read its run.mcap, and reports.tables is shared); nothing that simulates
    readers = ("cosim/__init__.py", "cosim/recording/", "cosim/labels.py")
    assert not {f for c in code.values() for f in c
                if f.startswith(("fmus/", "cosim/", "plant/_native"))
                and not f.startswith(readers)}
    report = {Path(f).relative_to(REPO).as_posix() for f in
              index.script_code(REPO / "workflows/scripts/report.py")}
    assert {"reports/monte_carlo_report.py", "reports/templates/monte_carlo.html.j2",
            "reports/claims.py"} <= report
