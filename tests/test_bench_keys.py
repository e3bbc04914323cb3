"""`fxsmc bench --json` writes every key of issue 15's table, and its sweep timings keep to
the paper's studies when the default config holds others (the FMI system, Monte Carlo)."""

from __future__ import annotations

import json

import yaml

import fxsmc.bench as bench
import fxsmc.bench_sweep as bench_sweep

ISSUE_KEYS = {"floor_s", "run_fmu_s", "run_fmu_norec_s", "metrics_s", "sweep_1core_s",
              "sweep_2core_s", "results_mb", "peak_rss_mb"}


def test_every_key_is_written(monkeypatch, tmp_path, capsys):
    def constant(value):
        return lambda *a, **k: value

    counter = iter(range(1, 1000))
    monkeypatch.setattr(bench, "_median", lambda fn, repeats: float(next(counter)))
    monkeypatch.setattr(bench, "bench_step_cost", constant(
        {"fmu_calls": 2.0, "python_step": 100.0}))
    monkeypatch.setattr(bench, "record_seconds", constant((0.8, 0.5, 0.1)))
    monkeypatch.setattr(bench, "metrics_seconds", constant((0.1, 1.5)))
    monkeypatch.setattr(bench, "run_seconds", lambda via, record, repeats, encoding="ros1":
                        {("fmu", True, "ros1"): 1.5, ("fmu", False, "ros1"): 1.3,
                         ("fmu", True, "json"): 2.1}.get((via, record, encoding), 4.0))
    monkeypatch.setattr(bench, "peak_rss_mb", constant(250.0))
    monkeypatch.setattr(bench, "system_seconds", constant({"run_reference_s": 1.0}))
    monkeypatch.setattr(bench, "sweep_seconds", lambda cores, studies, log: (100.0 / cores,
                                                                             350.0))
    import fxsmc.bench_mc as bench_mc
    monkeypatch.setattr(bench_mc, "mc_bench", constant(
        {"mc_samples_timed": 6, "mc_samples_per_hour_1core": 600.0,
         "mc_samples_per_hour_2core": 1100.0, "mc_cpu_s_per_sample": 5.0,
         "mc_kb_per_sample": 2.0,
         "mc_projection_10000": {"samples": 30000, "laws": ["FxNTSMC"], "params": ["paper"],
                                 "hours_2core": 27.3,
                                 "disk_mb": 60.0}}))
    out = tmp_path / "bench.json"
    assert bench.main_bench(str(out), 3, True) == 0
    res = json.loads(out.read_text())
    assert ISSUE_KEYS <= set(res)
    assert res["run_fmu_s"] == 1.5 and res["run_fmu_norec_s"] == 1.3
    assert res["run_fmu_json_s"] == 2.1 and res["run_fmu_ros1_s"] == res["run_fmu_s"]
    assert res["metrics_s"] == 0.1 and res["results_mb"] == 350.0
    assert "paper's studies" in res["sweep_subset"]
    assert res["mc_samples_per_hour_2core"] == 1100.0 and res["mc_kb_per_sample"] == 2.0
    text = capsys.readouterr().out
    assert "metrics of one run from its ros1 file" in text and "recording adds: 15% (FMU, ros1)" \
        in text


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
