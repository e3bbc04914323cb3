"""`fxsmc bench` measured for real on a 0.2 s run: every key of issue 15's table, with its
meaning, unit and range checked by relations that hold whatever the machine's speed (no
assertion on how long anything took); the sweep's size and progress figures against real
files and real Snakemake output; its timings keep to the paper's studies when the default
config holds others (the FMI system, Monte Carlo)."""

from __future__ import annotations

import json
import math

import pytest
import yaml

import fxsmc.bench as bench
import fxsmc.bench_sweep as bench_sweep
from tests.workflow_plan import snakemake

ISSUE_KEYS = {"floor_s", "run_fmu_s", "run_fmu_norec_s", "metrics_s", "sweep_1core_s",
              "sweep_2core_s", "results_mb", "peak_rss_mb"}
# every figure that is a duration in seconds, and the per-step costs in microseconds
SECONDS = ("floor_s", "plant_s", "record_s", "record_ros1_s", "record_json_write_s",
           "record_json_s", "metrics_s", "metrics_json_s", "run_fmu_s", "run_fmu_norec_s",
           "run_fmu_json_s", "run_fmu_ros1_s", "run_python_s", "run_python_norec_s",
           "fmu_20s_s")
MICROSECONDS = ("fmu_step_us", "python_step_us")
STAGES = 12  # run_bench's stages without the sweeps, Monte Carlo and the full reproduction


@pytest.fixture(scope="module")
def short_bench():
    """run_bench on 0.2 s runs, once, no sweep, no Monte Carlo; the FMI system's figures,
    which build the system FMU and .ssp (tests/test_system*.py run those), are the one
    stage replaced, by a marker value that must come back unchanged."""
    lines: list[str] = []
    mp = pytest.MonkeyPatch()
    mp.setattr(bench, "system_seconds", lambda repeats, log=print: {"run_reference_s": 0.5})
    try:
        res = bench.run_bench(repeats=1, sweep=False, mc=False, full=False, duration_s=0.2,
                              log=lines.append)
    finally:
        mp.undo()
    return res, lines


def test_every_single_run_key_is_a_finite_positive_duration(short_bench):
    res, _ = short_bench
    assert (ISSUE_KEYS - {"sweep_1core_s", "sweep_2core_s", "results_mb"}) <= set(res)
    for key in (*SECONDS, *MICROSECONDS):
        v = res[key]
        assert isinstance(v, float) and math.isfinite(v) and v > 0, (key, v)
    assert res["duration_s"] == 0.2 and res["repeats"] == 1
    assert res["run_reference_s"] == 0.5  # the replaced stage, passed through untouched
    assert "sweep_1core_s" not in res and "mc_samples_timed" not in res
    assert "full_2core_s" not in res and "sweep_runs" not in res


def test_the_keys_that_are_one_figure_twice_are_equal(short_bench):
    res, _ = short_bench
    assert res["record_ros1_s"] == res["record_s"]
    assert res["run_fmu_ros1_s"] == res["run_fmu_s"]
    # fmu_20s_s is the per-step cost (us) times the 20 000 steps of the paper case (s)
    assert res["fmu_20s_s"] == pytest.approx(res["fmu_step_us"] * 20_000 * 1e-6, rel=1e-12)


def test_peak_memory_is_a_plausible_resident_size(short_bench):
    """A Python process with numpy, pandas, PyBullet, pinocchio, CasADi and an FMU loaded
    holds well over 50 MB; a 0.2 s run's arrays are a few kB, so not over 2 GB."""
    res, _ = short_bench
    assert 50.0 < res["peak_rss_mb"] < 2000.0, res["peak_rss_mb"]


def test_every_stage_is_logged_and_the_table_shows_every_timing(short_bench):
    res, lines = short_bench
    done = [ln for ln in lines if ln.strip().startswith("done in")]
    assert len(done) == STAGES and done[-1].endswith(f"({STAGES} stages)"), lines
    text = bench.table(res)
    for key in ("floor_s", "plant_s", "record_s", "metrics_s", "run_fmu_s", "run_python_s"):
        assert f"{res[key]:9.3f}" in text, key
    assert f"{res['duration_s'] / res['run_fmu_s']:.1f}" in text  # real-time factor


def test_main_bench_writes_what_run_bench_measured(short_bench, monkeypatch, tmp_path, capsys):
    res, _ = short_bench
    monkeypatch.setattr(bench, "run_bench", lambda **kw: res)
    out = tmp_path / "bench.json"
    assert bench.main_bench(str(out), 1, False, mc=False, full=False) == 0
    assert json.loads(out.read_text()) == res
    assert bench.table(res) in capsys.readouterr().out


def test_results_mb_is_the_size_of_the_files_in_megabytes(tmp_path):
    (tmp_path / "a" / "b").mkdir(parents=True)
    (tmp_path / "a" / "x.bin").write_bytes(b"\0" * 250_000)
    (tmp_path / "a" / "b" / "y.bin").write_bytes(b"\0" * 1_250_000)
    (tmp_path / "z.txt").write_bytes(b"1234")
    assert bench_sweep._tree_mb(tmp_path) == pytest.approx(1.500004, rel=1e-12)


def test_the_progress_patterns_match_the_pinned_snakemakes_output(tmp_path):
    """timed_sweep counts finished jobs from Snakemake's stderr under `--quiet rules`, and
    finished runs by their metrics.json (a batch of runs is one job): run the pinned
    Snakemake on one job of two runs, one of one run and one other, and count."""
    (tmp_path / "Snakefile").write_text(
        'rule all:\n    input: "done.txt"\n'
        'rule batch:\n    output: "results/runs/a/metrics.json", "results/runs/b/metrics.json"\n'
        '    shell: "touch {output}"\n'
        'rule single:\n    output: "results/runs/c/metrics.json"\n    shell: "touch {output}"\n'
        'rule gather:\n    input: rules.batch.output, rules.single.output\n'
        '    output: "done.txt"\n    shell: "cat {input} > {output}"\n')
    r = snakemake(["--cores", "1", "--quiet", "rules", "--directory", str(tmp_path),
                   "--snakefile", str(tmp_path / "Snakefile")], cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert bench_sweep._runs_done(tmp_path / "results") == 3
    jobs = [bench_sweep._JOBS_DONE.match(ln) for ln in r.stderr.splitlines()]
    jobs = [(int(m[1]), int(m[2])) for m in jobs if m]
    assert jobs and jobs[-1] == (4, 4), r.stderr  # batch, single, gather, all


def test_the_sweep_times_only_the_papers_studies(monkeypatch):
    seen = {}

    def fake(cfg, cores, log=None, label=""):
        seen["studies"] = list(cfg["studies"])
        return 1.0, 2.0

    monkeypatch.setattr(bench_sweep, "timed_sweep", fake)
    default = yaml.safe_load((bench_sweep.REPO / "workflows/config.yaml").read_text())
    bench_sweep.sweep_seconds(1)
    assert seen["studies"] == [s for s in bench_sweep.PAPER_STUDIES if s in default["studies"]]
    assert "fmi_system" in default["studies"] and "fmi_system" not in seen["studies"]
    assert set(bench_sweep.PAPER_STUDIES) <= set(default["studies"])
    bench_sweep.sweep_seconds(2, ["paper_case"])
    assert seen["studies"] == ["paper_case"]


# Issue 22's keys: sweep_runs, full_2core_s / full_results_mb, mc_cpu_per_sample_s


def _planned_run_files(cfg: dict, tmp_path) -> set[str]:
    """The run.mcap files Snakemake itself plans for `cfg` (a dry run, every job forced)."""
    import re

    cfgfile = tmp_path / "cfg.yaml"
    cfgfile.write_text(yaml.safe_dump(cfg))
    r = snakemake(["-n", "--forceall", "--cores", "1", "--snakefile",
                   str(bench_sweep.REPO / "Snakefile"), "--directory", str(tmp_path),
                   "--configfile", str(cfgfile)], cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    return set(re.findall(r"[^\s,]+/run\.mcap", r.stdout))


def test_sweep_runs_is_the_number_of_runs_snakemake_plans_for_the_timed_sweep(tmp_path):
    n = bench_sweep.sweep_runs()
    planned = _planned_run_files(bench_sweep.sweep_config(), tmp_path)
    assert n == len(planned) and n > 40, (n, len(planned))
    assert all("/runs/" in p for p in planned)
    assert bench_sweep.sweep_runs(["paper_case"]) == 8  # four laws x two sets, one IC, one s


def _tiny_config() -> dict:
    cfg = yaml.safe_load((bench_sweep.REPO / "workflows/smoke.yaml").read_text())
    cfg["defaults"].update(duration_s=0.05, via="python", plant="reference")
    cfg["studies"]["paper_case"]["laws"] = ["NFTSMC1", "NFTSMC2"]
    return cfg


@pytest.mark.slow  # a whole (tiny) workflow from an empty directory: run by .ci/run
def test_full_seconds_times_the_whole_workflow_and_measures_all_it_wrote(tmp_path):
    from pathlib import Path

    cfg = _tiny_config()
    lines: list[str] = []
    dt, mb = bench_sweep.full_seconds(2, log=lines.append, cfg=cfg, workdir=tmp_path)
    results = tmp_path / cfg["results"]
    files = [p for p in results.rglob("*") if p.is_file()]
    # everything under results/: the report, the FMUs of the default target, the runs
    assert (results / "report/report.html").is_file() and list(results.glob("fmus/*.fmu"))
    assert mb == pytest.approx(sum(p.stat().st_size for p in files) / 1e6, rel=1e-12)
    assert mb > sum(p.stat().st_size for p in results.glob("runs/**/run.mcap")) / 1e6
    # the wall time holds every job: at least the longest FMU build it logged
    built = [float(ln.split(" in ")[-1].split()[0])
             for p in Path(results, "logs/fmu").glob("*.log")
             for ln in p.read_text().splitlines() if ln.startswith("built ")]
    assert built and dt > max(built)
    assert lines and lines[-1].startswith("  full, 2 core(s): ")


@pytest.mark.slow  # two Snakemake runs of one sample: run by .ci/run
def test_mc_cpu_per_sample_is_the_cpu_of_a_sample_job_with_its_overhead():
    """mc_cpu_per_sample_s (issue 22) is mc_cpu_s_per_sample: Snakemake's and the jobs'
    CPU per sample on 1 core, so at least what simulating the same sample in this process
    costs in CPU time."""
    import time

    import fxsmc.bench_mc as bench_mc
    from cosim.monte_carlo import study_from_config
    from fxsmc.monte_carlo_sample_step import run_sample

    cfg = yaml.safe_load((bench_sweep.REPO / "workflows/config.yaml").read_text())
    cfg["defaults"] = {**cfg["defaults"], "duration_s": 2.1, "via": "python"}
    cfg["studies"] = {"monte_carlo": {**cfg["studies"]["monte_carlo"], "laws": ["NFTSMC2"]}}
    res = bench_mc.mc_bench(2, log=lambda m: None, cfg=cfg)
    assert res["mc_samples_timed"] == 2
    assert res["mc_cpu_per_sample_s"] == res["mc_cpu_s_per_sample"]
    study = study_from_config({**cfg, "studies": {"monte_carlo": {
        **cfg["studies"]["monte_carlo"], "samples": 2}}})
    run_sample(study.job_spec("NFTSMC2", "paper", 0))  # warm: imports, first calls
    c0 = time.process_time()
    for i in range(2):
        run_sample(study.job_spec("NFTSMC2", "paper", i))
    in_process = (time.process_time() - c0) / 2
    assert in_process < res["mc_cpu_per_sample_s"] < 3600.0, (in_process, res)


# ------------------------------------------------------- --full-dir: keep the timed reproduction
def test_full_dir_is_refused_when_it_holds_anything_or_with_no_full(tmp_path, capsys):
    """The timed run starts from nothing: a folder with files in it (or a file) would be a
    different, shorter run. One line naming the value, exit 2, nothing written."""
    from fxsmc.cli import main

    used = tmp_path / "used"
    used.mkdir()
    (used / "keep.txt").write_text("mine")
    a_file = tmp_path / "f.txt"
    a_file.write_text("x")
    for argv, named in ((["bench", "--full-dir", str(used)], str(used)),
                        (["bench", "--full-dir", str(a_file)], str(a_file)),
                        (["bench", "--no-full", "--full-dir", str(tmp_path / "new")],
                         "--no-full")):
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert named in err and "Traceback" not in err, err
    for argv, named in ((["bench", "--json", "/proc/b.json"], "/proc/b.json"),
                        (["bench", "--json", str(a_file / "b.json")], str(a_file)),
                        (["bench", "--full-dir", str(a_file / "full")], str(a_file))):
        assert main(argv) == 2, argv  # refused before the benchmark, not after its half hour
        err = capsys.readouterr().err
        assert named in err and "Traceback" not in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.txt", "used"]
    assert [p.name for p in used.iterdir()] == ["keep.txt"]


def test_run_bench_runs_the_full_reproduction_in_full_dir(monkeypatch, tmp_path):
    """`fxsmc bench --full-dir DIR` hands DIR to the timed run (full_seconds keeps a given
    workdir: test_full_seconds_times_the_whole_workflow_and_measures_all_it_wrote)."""
    seen = {}

    def full_seconds(cores, *, log=None, cfg=None, workdir=None):
        seen.update(cores=cores, workdir=workdir)
        return 1.0, 2.0

    monkeypatch.setattr(bench, "full_seconds", full_seconds)
    for name in ("floor_seconds", "plant_seconds", "run_seconds", "peak_rss_mb"):
        monkeypatch.setattr(bench, name, lambda *a, **k: 1.0)
    monkeypatch.setattr(bench, "bench_step_cost", lambda *a, **k: {"fmu_calls": 1.0,
                                                                   "python_step": 1.0})
    monkeypatch.setattr(bench, "record_seconds", lambda *a, **k: (1.0, 1.0, 1.0))
    monkeypatch.setattr(bench, "metrics_seconds", lambda *a, **k: (1.0, 1.0))
    monkeypatch.setattr(bench, "system_seconds", lambda *a, **k: {})
    res = bench.run_bench(repeats=1, sweep=False, mc=False, full=True,
                          full_dir=str(tmp_path / "kept"), log=lambda m: None)
    assert seen == {"cores": 2, "workdir": str(tmp_path / "kept")}
    assert (res["full_2core_s"], res["full_results_mb"]) == (1.0, 2.0)
