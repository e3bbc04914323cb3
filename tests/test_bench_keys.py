"""`fxsmc bench` measured for real on a 0.2 s run: every key of issue 15's table, with its
meaning, unit and range checked by relations that hold whatever the machine's speed (no
assertion on how long anything took); the sweep's size and progress figures against real
files and real Snakemake output; its timings keep to the paper's studies when the default
config holds others (the FMI system, Monte Carlo)."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest
import yaml

import fxsmc.bench as bench
import fxsmc.bench_sweep as bench_sweep

ISSUE_KEYS = {"floor_s", "run_fmu_s", "run_fmu_norec_s", "metrics_s", "sweep_1core_s",
              "sweep_2core_s", "results_mb", "peak_rss_mb"}
# every figure that is a duration in seconds, and the per-step costs in microseconds
SECONDS = ("floor_s", "plant_s", "record_s", "record_ros1_s", "record_json_write_s",
           "record_json_s", "metrics_s", "metrics_json_s", "run_fmu_s", "run_fmu_norec_s",
           "run_fmu_json_s", "run_fmu_ros1_s", "run_python_s", "run_python_norec_s",
           "fmu_20s_s")
MICROSECONDS = ("fmu_step_us", "python_step_us")
STAGES = 12  # run_bench's stages without the sweeps and Monte Carlo


@pytest.fixture(scope="module")
def short_bench():
    """run_bench on 0.2 s runs, once, no sweep, no Monte Carlo; the FMI system's figures,
    which build the system FMU and .ssp (tests/test_system*.py run those), are the one
    stage replaced, by a marker value that must come back unchanged."""
    lines: list[str] = []
    mp = pytest.MonkeyPatch()
    mp.setattr(bench, "system_seconds", lambda repeats, log=print: {"run_reference_s": 0.5})
    try:
        res = bench.run_bench(repeats=1, sweep=False, mc=False, duration_s=0.2,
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
    assert bench.main_bench(str(out), 1, False, mc=False) == 0
    assert json.loads(out.read_text()) == res
    assert bench.table(res) in capsys.readouterr().out


def test_results_mb_is_the_size_of_the_files_in_megabytes(tmp_path):
    (tmp_path / "a" / "b").mkdir(parents=True)
    (tmp_path / "a" / "x.bin").write_bytes(b"\0" * 250_000)
    (tmp_path / "a" / "b" / "y.bin").write_bytes(b"\0" * 1_250_000)
    (tmp_path / "z.txt").write_bytes(b"1234")
    assert bench_sweep._tree_mb(tmp_path) == pytest.approx(1.500004, rel=1e-12)


def test_the_progress_patterns_match_the_pinned_snakemakes_output(tmp_path):
    """timed_sweep counts finished runs and jobs from Snakemake's stderr under `--quiet
    rules`: run the pinned Snakemake on three `simulate` jobs and one other, and count."""
    (tmp_path / "Snakefile").write_text(
        'rule all:\n    input: "done.txt"\n'
        'rule simulate:\n    output: "run{i}.txt"\n    shell: "echo {wildcards.i} > {output}"\n'
        'rule gather:\n    input: expand("run{i}.txt", i=range(3))\n    output: "done.txt"\n'
        '    shell: "cat {input} > {output}"\n')
    r = subprocess.run([sys.executable, "-m", "snakemake", "--cores", "1", "--quiet", "rules",
                        "--directory", str(tmp_path), "--snakefile",
                        str(tmp_path / "Snakefile")], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    lines = r.stderr.splitlines()
    runs = sum(1 for ln in lines if bench_sweep._RUN_DONE.match(ln))
    jobs = [bench_sweep._JOBS_DONE.match(ln) for ln in lines]
    jobs = [(int(m[1]), int(m[2])) for m in jobs if m]
    assert runs == 3, r.stderr
    assert jobs and jobs[-1] == (5, 5), r.stderr  # 3 runs, gather, all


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
