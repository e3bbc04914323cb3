"""The `tables` rule reruns when a paper-case recording changes or is missing: table4.md's
heading (reports.case_labels) reads each paper-case run.mcap, so they are the rule's inputs
beside the metrics files."""

from __future__ import annotations

from pathlib import Path

from cosim.sweep import expand, load_config
from tests.workflow_plan import planned_inputs, snakemake

REPO = Path(__file__).resolve().parents[1]


def test_the_tables_job_takes_every_paper_case_recording(tmp_path):
    path = REPO / "workflows" / "config.yaml"  # other studies too: their runs are not inputs
    cfg = load_config(path)
    r = snakemake(["--snakefile", str(REPO / "Snakefile"), "--directory", str(tmp_path), "-n",
                   "--configfile", str(path)], cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    inputs = set(planned_inputs(r.stdout + r.stderr)["tables"])
    res = cfg["results"]
    runs = expand(cfg).values()
    case = {str(run.path(res)) for run in runs if "paper_case" in run.studies}
    others = {str(run.path(res)) for run in runs if "paper_case" not in run.studies}
    assert case and case <= inputs, sorted(case - inputs)
    assert others and not others & inputs  # the other studies' recordings: not read by the tables
    assert {str(run.path(res).with_name("metrics.json")) for run in runs} <= inputs
