"""The Snakemake workflow: lint, dry runs, the cluster profile, and the smoke run end to end
(report written, a second invocation does nothing, a gain change reruns only its law)."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest
import yaml

from cosim.sweep import SweepError, expand, load_config
from tests.workflow_plan import snakemake

REPO = Path(__file__).resolve().parents[1]


def _smk(*args: str, cwd: Path, config: Path) -> subprocess.CompletedProcess:
    """Snakemake on the checkout's Snakefile in `cwd` (a dry run: once per session,
    tests/workflow_plan.py)."""
    return snakemake(["--snakefile", str(REPO / "Snakefile"), "--directory", str(cwd), *args,
                      "--configfile", str(config)], cwd=cwd)


def _planned_jobs(out: str) -> dict[str, int]:
    """The 'Job stats' table of a dry run: rule -> count."""
    jobs, on = {}, False
    for line in out.splitlines():
        if line.startswith("job ") and "count" in line:
            on = True
            continue
        if on:
            parts = line.split()
            if not parts or parts[0].startswith("-"):
                continue
            if parts[0] == "total":
                break
            jobs[parts[0]] = int(parts[1])
    return jobs


def _simulate_jobs(jobs: dict[str, int]) -> int:
    """The planned batch jobs of runs (rules simulate_<law>_<params>, workflows/rules/
    simulate.smk)."""
    return sum(n for rule, n in jobs.items() if rule.startswith("simulate_"))


def _planned_runs(out: str) -> set[str]:
    """The recordings among a dry run's planned outputs."""
    import re

    return set(re.findall(r"[^\s,]+/run\.mcap", out))


def test_lint_is_clean(tmp_path):
    r = _smk("--lint", cwd=tmp_path, config=REPO / "workflows/smoke.yaml")
    assert r.returncode == 0, r.stdout + r.stderr
    assert "Lints for" not in r.stdout + r.stderr


@pytest.mark.parametrize("config, n_simulate", [("config.yaml", None), ("smoke.yaml", 2)])
def test_dry_runs(tmp_path, config, n_simulate):
    r = _smk("-n", cwd=tmp_path, config=REPO / "workflows" / config)
    assert r.returncode == 0, r.stderr
    jobs = _planned_jobs(r.stdout + r.stderr)
    runs = expand(load_config(REPO / "workflows" / config))
    expected = len(runs)
    assert len(_planned_runs(r.stdout)) == expected == (n_simulate or expected)
    # one batch job per folder results/runs/<law>/<params>/, the one-run folders of the
    # implementation effects of a law, set and axis together (none holds more than 12 runs)
    from cosim.labels import set_label

    def group(key):
        law, label = key.split("/")[:2]
        base = set_label(runs[key].scenario.params, runs[key].scenario.param_overrides)
        axes = tuple(sorted({axis for _, axis, _ in runs[key].axes}))
        return (law, label) if label == base else (law, base, "effects", axes)

    folders = {group(k) for k in runs}
    assert _simulate_jobs(jobs) == len(folders) < expected or expected == len(folders) == 2
    # each run's metrics.json is an output of its simulate job: no job re-reads the recording
    assert "metrics" not in jobs and jobs["report"] == 1


def test_default_sweep_covers_the_issue(tmp_path):
    runs = expand(load_config(REPO / "workflows/config.yaml"))
    keys = set(runs)
    for law in ("FxNTSMC", "NFTSMC1", "NFTSMC2"):
        for pset in ("paper", "equal-gain"):
            assert f"{law}/{pset}/paper/s0.2" in keys
        for s in ("0", "0.1", "0.2", "0.3", "0.4"):
            assert f"{law}/paper/paper/s{s}" in keys
        ics = {k.split("/")[2] for k in keys if k.startswith(f"{law}/paper/")}
        assert "on-path" in ics and len(ics - {"paper", "on-path"}) >= 4
    for beta in ("2.2", "3"):
        assert f"FxNTSMC/paper-beta{beta}/paper/s0.2" in keys
    for r in runs.values():
        if r.studies == ("implementation",):  # its h axis varies h (tests/test_implementation_*)
            assert r.scenario.duration_s == 20 and r.scenario.step_s / r.scenario.substeps == (
                pytest.approx(1e-4, rel=1e-12))
            continue
        assert (r.scenario.duration_s, r.scenario.step_s, r.scenario.substeps) == (20, 1e-3, 10)


def test_slurm_profile_dry_run(tmp_path):
    r = _smk("-n", "--profile", str(REPO / "workflows/profiles/slurm"), cwd=tmp_path,
             config=REPO / "workflows/smoke.yaml")
    assert r.returncode == 0, r.stdout + r.stderr
    assert _simulate_jobs(_planned_jobs(r.stdout + r.stderr)) == 2


def test_bad_config_is_rejected_before_any_job(tmp_path):
    cfg = yaml.safe_load((REPO / "workflows/smoke.yaml").read_text())
    cfg["defaults"]["substeps"] = 0
    cfg["studies"]["paper_case"]["bogus"] = 1
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(cfg))
    r = _smk("-n", cwd=tmp_path, config=bad)
    assert r.returncode != 0
    out = r.stdout + r.stderr
    assert "config defaults.substeps: 0 is less than the minimum of 1" in out
    assert "config studies.paper_case.bogus: unknown key; the keys here: laws," in out
    assert not (tmp_path / "results").exists()


def test_sweep_names_every_problem():
    cfg = yaml.safe_load((REPO / "workflows/smoke.yaml").read_text())
    cfg["studies"]["paper_case"]["ics"] = ["nowhere"]
    cfg["gains"]["NFTSMC2"] = {"nope": 1.0}
    with pytest.raises(SweepError) as info:
        expand(cfg)
    text = str(info.value)
    assert "unknown initial condition 'nowhere'" in text


@pytest.mark.slow  # a whole smoke workflow three times: run by .ci/run
def test_smoke_end_to_end_then_nothing_then_only_the_changed_law(tmp_path):
    cfg = tmp_path / "smoke.yaml"
    shutil.copy(REPO / "workflows/smoke.yaml", cfg)
    # a full sweep's results already there: the smoke run must leave them alone
    full = {rel: f"the full sweep's {rel}\n" for rel in (
        "results/report/report.html", "results/tables/table4.csv", "results/tables/table4.md",
        "results/runs/FxNTSMC/paper/paper/s0.2/run.mcap", "results/robot/arm3.urdf")}
    for rel, text in full.items():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(text)
    r = _smk("--cores", "2", cwd=tmp_path, config=cfg)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert {rel: (tmp_path / rel).read_text() for rel in full} == full
    res = tmp_path / yaml.safe_load(cfg.read_text())["results"]
    assert res.is_relative_to(tmp_path / "results") and res != tmp_path / "results"
    html = (res / "report/report.html").read_text()
    assert "<img src=\"data:image/png;base64," in html and "http://" not in html.replace(
        "http://www.w3.org", "")
    assert (res / "tables/table4.csv").read_text().startswith(
        "law,params,ic,scale,rmse_ex,rmse_ey,rmse_ez,rmse_e1,rmse_e2,rmse_e3")
    for law in ("FxNTSMC", "NFTSMC2"):
        assert (res / f"runs/{law}/paper/paper/s0.2/run.mcap").is_file()
        assert (res / f"logs/simulate/{law}/paper/paper/s0.2.log").is_file()
    # a second invocation does nothing
    again = _smk("-n", cwd=tmp_path, config=cfg)
    assert "Nothing to be done" in again.stdout + again.stderr
    # one law's gain changes: only that law's run (and what reads it) is redone
    data = yaml.safe_load(cfg.read_text())
    data["gains"]["NFTSMC2"] = {"K2": 6.0}
    cfg.write_text(yaml.safe_dump(data))
    r = _smk("-n", cwd=tmp_path, config=cfg)
    out = r.stdout + r.stderr
    jobs = _planned_jobs(out)
    assert _simulate_jobs(jobs) == jobs.get("simulate_NFTSMC2_paper_K26") == 1
    assert "metrics" not in jobs
    assert "urdf" not in jobs
    assert "runs/NFTSMC2/paper-K26/paper/s0.2/run.mcap" in out  # the one simulate job


@pytest.mark.slow  # a sweep: run by .ci/run
def test_a_diverging_run_is_reported_and_the_sweep_goes_on(tmp_path):
    """NFTSMC2 with K2 = 5000 at h = 1 ms is unstable (K2 h = 5 > 2): it must stop cleanly,
    be recorded with its status, listed in the report, and not stop the workflow."""
    cfg = yaml.safe_load((REPO / "workflows/smoke.yaml").read_text())
    cfg["defaults"]["duration_s"] = 2.2
    cfg["gains"]["NFTSMC2"] = {"K2": 5000.0}
    path = tmp_path / "diverge.yaml"
    path.write_text(yaml.safe_dump(cfg))
    r = _smk("--cores", "2", cwd=tmp_path, config=path)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    res = tmp_path / cfg["results"]
    import json

    m = json.loads((res / "runs/NFTSMC2/paper-K25000/paper/s0.2/metrics.json").read_text())
    assert m["status"] == "diverged" and "exceeds max_velocity_rps" in m["reason"]
    assert m["rmse_e1"] is None
    table = (res / "tables/table4.csv").read_text()
    assert "diverged" in table
    html = (res / "report/report.html").read_text()
    failed = html[html.index('id="failed"'):html.index('id="deviations"')]
    assert "NFTSMC2/paper-K25000/paper/s0.2" in failed and "exceeds" in failed
    log = (res / "logs/paper_figures.log").read_text()
    assert "did not complete" in log
