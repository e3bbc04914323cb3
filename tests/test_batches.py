"""Runs and Monte Carlo samples simulated in batches (issue 22): a batch job writes each
run's and each sample's files byte for byte as the run or sample alone does in its own
process (the single-run steps, what the rules ran before), and Snakemake schedules only
the batches a change touches."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]


def _python(code: str, cwd: Path) -> None:
    """`code` in a fresh interpreter (a job's own process), in `cwd`."""
    r = subprocess.run([sys.executable, "-c", code], cwd=cwd, capture_output=True, text=True,
                       env=dict(os.environ, PYTHONPATH=str(REPO)))
    assert r.returncode == 0, r.stderr[-3000:]


_WALL_CLOCK = re.compile(rb"(wall_clock_utc\x1d\x00\x00\x00)[0-9T:.+-]{29}")


def _without_wall_clock(data: bytes) -> bytes:
    """A recording's bytes with the one field that differs between any two runs of the same
    scenario masked: the host's wall clock (metadata `fxsmc.host`, `wall_clock_utc`), and
    the data section's CRC that covers it (the DataEnd record just before the summary
    section, whose offset the footer gives). Everything else is compared byte for byte."""
    masked, n = _WALL_CLOCK.subn(rb"\g<1>" + b"X" * 29, data)
    assert n == 1, n
    footer = len(data) - 8 - 29  # the footer record before the closing magic
    assert data[footer] == 0x02
    summary_start = int.from_bytes(data[footer + 9:footer + 17], "little")
    data_end = summary_start - 13  # opcode, length (8), data section crc (4)
    assert masked[data_end] == 0x0F
    assert masked[data_end + 1:data_end + 9] == (4).to_bytes(8, "little")
    return masked[:summary_start - 4] + b"CRC!" + masked[summary_start:]


def _scenarios():
    from cosim.scenario import Scenario

    # two runs of one law (its FMU loaded twice in one process), one of another law, one
    # in process: the second run of a law is where a batch could leak state into a run
    return [Scenario(law="FxNTSMC", duration_s=0.4, uncertainty_scale=0.1),
            Scenario(law="NFTSMC2", duration_s=0.4),
            Scenario(law="FxNTSMC", duration_s=0.4, ic="on-path"),
            Scenario(law="NFTSMC1", duration_s=0.3, via="python")]


def _batch_against_alone(tmp_path: Path, scenarios) -> None:
    """The scenarios as one batch job and each alone in its own process: the same files."""
    from cosim.master import fmu_for_scenario

    fmus = {s.law: str(fmu_for_scenario(s)) for s in scenarios if s.via == "fmu"}
    runs = [{"scenario": s.to_dict(), "mcap": f"results/runs/{i}/run.mcap",
             "metrics": f"results/runs/{i}/metrics.json", "log": f"results/logs/{i}.log"}
            for i, s in enumerate(scenarios)]
    batch, alone = tmp_path / "batch", tmp_path / "alone"
    batch.mkdir()
    alone.mkdir()
    _python("from fxsmc.workflow_steps import simulate_batch_step\n"
            f"simulate_batch_step({json.dumps(json.dumps(runs))}, fmus={fmus!r})\n", batch)
    for run in runs:
        scenario = json.dumps(run["scenario"], sort_keys=True)
        _python("from fxsmc.workflow_steps import simulate_step\n"
                f"simulate_step({scenario!r}, {run['mcap']!r}, {run['log']!r}, "
                f"fmu={fmus.get(run['scenario']['law'])!r}, metrics={run['metrics']!r})\n",
                alone)
    for run in runs:
        a, b = (batch / run["mcap"]).read_bytes(), (alone / run["mcap"]).read_bytes()
        assert a != b  # the wall clocks: the check below would see any other difference
        assert _without_wall_clock(a) == _without_wall_clock(b), run["mcap"]
        a, b = (batch / run["metrics"]).read_bytes(), (alone / run["metrics"]).read_bytes()
        assert a == b and len(a) > 100, run["metrics"]
        log = (batch / run["log"]).read_text()
        assert log.startswith("scenario: ") and "status: completed" in log  # its own log
    # the runs differ: the comparison is not of one file with itself
    assert len({(batch / r["mcap"]).read_bytes() for r in runs}) == len(runs)


def test_a_batch_writes_each_run_byte_for_byte_as_the_run_alone(tmp_path):
    _batch_against_alone(tmp_path, _scenarios())


# a short implementation study: per law and set, its effect runs are one batch
IMPLEMENTATION = {
    "results": "results",
    "defaults": {"duration_s": 0.3, "via": "fmu", "plant": "pybullet"},
    "studies": {"implementation": {
        "laws": ["NFTSMC2"], "params": ["paper"], "params_by_law": {"FxNTSMC": ["paper"]},
        "ics": ["paper"], "scales": [0.2], "substep_s": 1e-4,
        "axes": {"step_s": [0.001, 0.002], "delay_steps": [0, 1], "noise": [
            [0.0, 0.0], [1e-4, 1e-2]], "encoder_counts": [None, 4096]}}},
}


def test_an_implementation_batch_writes_each_run_byte_for_byte_as_the_run_alone(tmp_path):
    """The effect runs of one law and set (h, delay, noise, encoder: the noise generator,
    the delay line and the encoder's last count are per run) in one process, the FxNTSMC
    runs after the NFTSMC2 ones as its batch runs them."""
    from cosim.sweep import expand

    runs = expand(IMPLEMENTATION)
    effects = [r.scenario for key, r in sorted(runs.items()) if r.run_label != "paper"]
    assert len(effects) == 8 and {s.law for s in effects} == {"FxNTSMC", "NFTSMC2"}
    _batch_against_alone(tmp_path, effects)


def test_a_sample_batch_writes_each_sample_byte_for_byte_as_the_sample_alone(tmp_path):
    from cosim.monte_carlo import study_from_config

    cfg = yaml.safe_load((REPO / "workflows/config.yaml").read_text())
    cfg["defaults"]["duration_s"] = 2.1
    study = study_from_config(cfg)
    specs = [study.job_spec("NFTSMC2", "paper", i) for i in (0, 1, 7)]
    outs = [f"mc/sample{i}.json" for i in (0, 1, 7)]
    logs = [f"logs/sample{i}.log" for i in (0, 1, 7)]
    batch, alone = tmp_path / "batch", tmp_path / "alone"
    batch.mkdir()
    alone.mkdir()
    _python("from fxsmc.monte_carlo_sample_step import monte_carlo_batch_step\n"
            f"monte_carlo_batch_step({json.dumps(json.dumps(specs))}, {outs!r}, {logs!r})\n",
            batch)
    for spec, out, log in zip(specs, outs, logs, strict=True):
        _python("from fxsmc.monte_carlo_sample_step import monte_carlo_sample_step\n"
                f"monte_carlo_sample_step({json.dumps(spec, sort_keys=True)!r}, {out!r}, "
                f"{log!r})\n", alone)
    docs = []
    for out, log in zip(outs, logs, strict=True):
        a, b = (batch / out).read_bytes(), (alone / out).read_bytes()
        assert a == b, out
        docs.append(json.loads(a))
        assert (batch / log).read_text().startswith("sample: ")
    assert [d["sample"] for d in docs] == [0, 1, 7]
    assert docs[0]["drawn"] != docs[1]["drawn"]


def _smk(cwd: Path, cfg: dict, *args: str) -> subprocess.CompletedProcess:
    path = cwd / "cfg.yaml"
    path.write_text(yaml.safe_dump(cfg))
    cmd = [sys.executable, "-m", "snakemake", *args, "--snakefile", str(REPO / "Snakefile"),
           "--directory", str(cwd), "--cores", "2", "--configfile", str(path)]
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=cwd,
                       env=dict(os.environ, PYTHONPATH=str(REPO)))
    assert r.returncode == 0, (r.stdout + r.stderr)[-3000:]
    return r


def _targets(cfg: dict) -> list[str]:
    """Table 4 and every run's recording and metrics (a missing file that only a target's
    up-to-date output read would not be asked for)."""
    from cosim.sweep import expand

    runs = [str(r.path(cfg["results"])) for r in expand(cfg).values()]
    return ["results/tables/table4.csv", *runs,
            *(str(Path(r).with_name("metrics.json")) for r in runs)]


def _planned(out: str) -> dict[str, list[str]]:
    """rule -> the outputs of its planned jobs (a dry run's job blocks)."""
    plan, rule = {}, None
    for line in out.splitlines():
        if m := re.fullmatch(r"(?:local)?rule (\w+):", line):
            rule = m[1]
        elif rule and line.startswith("    output: "):
            plan.setdefault(rule, []).extend(o.strip() for o in line[12:].split(","))
    return plan


@pytest.mark.slow  # four real workflow invocations: run by .ci/run
def test_snakemake_schedules_only_the_batches_a_change_touches(tmp_path):
    cfg = yaml.safe_load((REPO / "workflows/smoke.yaml").read_text())
    cfg["results"] = "results"
    cfg["defaults"].update(duration_s=0.05, via="python", plant="reference")
    cfg["studies"]["paper_case"].update(laws=["NFTSMC1", "NFTSMC2"], scales=[0.1, 0.2])
    plan = _planned(_smk(tmp_path, cfg, "-n", *_targets(cfg)).stdout)
    # two batches, one per law's folder, each with its two runs and their metrics
    assert {k: len(v) for k, v in plan.items() if k.startswith("simulate_")} == {
        "simulate_NFTSMC1_paper": 4, "simulate_NFTSMC2_paper": 4}, plan
    _smk(tmp_path, cfg, *_targets(cfg))
    runs = sorted(str(p.relative_to(tmp_path)) for p in tmp_path.glob("results/runs/**/run.mcap"))
    assert len(runs) == 4
    again = _smk(tmp_path, cfg, "-n", *_targets(cfg))
    assert "Nothing to be done" in again.stdout + again.stderr
    # one run's recording missing: its batch only
    (tmp_path / "results/runs/NFTSMC2/paper/paper/s0.1/run.mcap").unlink()
    plan = _planned(_smk(tmp_path, cfg, "-n", *_targets(cfg)).stdout)
    assert set(plan) == {"simulate_NFTSMC2_paper", "tables"}, plan  # tables: a new input
    assert sorted(o for o in plan["simulate_NFTSMC2_paper"] if o.endswith("run.mcap")) == [
        r for r in runs if "/NFTSMC2/" in r]
    _smk(tmp_path, cfg, *_targets(cfg))
    # one law's gain: that law's batch (a new folder) only, the other law's runs untouched
    before = {r: (tmp_path / r).stat().st_mtime_ns for r in runs if "/NFTSMC1/" in r}
    cfg["gains"]["NFTSMC2"] = {"K2": 6.0}
    plan = _planned(_smk(tmp_path, cfg, "-n", *_targets(cfg)).stdout)
    assert set(plan) == {"simulate_NFTSMC2_paper_K26", "tables"}, plan
    _smk(tmp_path, cfg, *_targets(cfg))
    assert {r: (tmp_path / r).stat().st_mtime_ns for r in before} == before
    # batch_runs: 1 is one job per run (the rules as they were before batches)
    one = {**cfg, "batch_runs": 1}
    plan = _planned(_smk(tmp_path, one, "-n", "--forceall", *_targets(cfg)).stdout)
    sims = {rule: outs for rule, outs in plan.items() if rule.startswith("simulate_")}
    assert len(sims) == 4 and all(len(outs) == 2 for outs in sims.values()), sims


def test_the_implementation_studys_effect_runs_are_one_batch_per_law_set_and_axis(tmp_path):
    """The default study's 48 effect runs, each in a folder of its own (paper-delay_steps1,
    ...), in one job per law, set and axis (16 of 3 runs), beside the centre's folder batch:
    not 48 jobs, and not one job whose runs every axis value touches."""
    from cosim.sweep import expand, load_config

    cmd = [sys.executable, "-m", "snakemake", "-n", "--snakefile", str(REPO / "Snakefile"),
           "--directory", str(tmp_path), "--cores", "2", "--config",
           "only_studies=implementation"]
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp_path,
                       env=dict(os.environ, PYTHONPATH=str(REPO)))
    assert r.returncode == 0, (r.stdout + r.stderr)[-3000:]
    plan = {rule: outs for rule, outs in _planned(r.stdout).items()
            if rule.startswith("simulate_")}
    cases = ("FxNTSMC_paper", "FxNTSMC_equal_gain", "NFTSMC1_paper", "NFTSMC2_paper")
    axes = ("step_s", "delay_steps", "noise", "encoder_counts")
    assert set(plan) == {f"simulate_{c}{s}" for c in cases
                         for s in ("", *(f"_effects_{a}" for a in axes))}, plan
    # each batch's runs are the runs of its axis (the sweep's own RunSpec.axes)
    runs = expand(load_config(REPO / "workflows/config.yaml"))
    on_axis = {}
    for run in runs.values():
        for _, axis, _ in run.axes:
            if run.run_label != run.scenario.params:  # not the centre
                on_axis.setdefault((run.law, run.scenario.params, axis), []).append(
                    str(run.path("results")))
    for case in cases:
        centre = plan[f"simulate_{case}"]
        assert len(centre) == 2 and all("/runs/" in o for o in centre), centre
        law, pset = case.split("_", 1)
        for axis in axes:
            effects = plan[f"simulate_{case}_effects_{axis}"]
            mcaps = sorted(o for o in effects if o.endswith("/run.mcap"))
            # 3 values besides the centre, each at its own path, each with its metrics
            assert len(mcaps) == 3 and len(effects) == 6, effects
            assert mcaps == sorted(on_axis[law, pset.replace("_", "-"), axis]), mcaps


@pytest.mark.slow  # three real workflow invocations: run by .ci/run
def test_snakemake_reruns_only_the_effect_batch_a_change_touches(tmp_path):
    """An implementation study of two laws on four axes: a missing effect run reruns its
    law's batch of its axis only; a changed delay value reruns the delay batches only, never
    the h, noise or encoder batches nor the centres."""
    cfg = {"results": "results",
           "defaults": {"duration_s": 0.05, "via": "python", "plant": "reference"},
           "studies": {"implementation": {
               "laws": ["NFTSMC1", "NFTSMC2"], "params": ["paper"], "ics": ["paper"],
               "scales": [0.2], "substep_s": 0.0001,
               "axes": {"step_s": [0.001, 0.002], "delay_steps": [0, 1, 2],
                        "noise": [[0, 0], [1.0e-5, 1.0e-3]],
                        "encoder_counts": [None, 4096]}}}}
    plan = _planned(_smk(tmp_path, cfg, "-n", *_targets(cfg)).stdout)
    sims = {k: len(v) for k, v in plan.items() if k.startswith("simulate_")}
    axes = {"step_s": 1, "delay_steps": 2, "noise": 1, "encoder_counts": 1}  # runs besides
    assert sims == {f"simulate_{law}_paper{s}": 2 * n for law in ("NFTSMC1", "NFTSMC2")
                    for s, n in (("", 1), *((f"_effects_{a}", k) for a, k in axes.items()))
                    }, plan
    _smk(tmp_path, cfg, *_targets(cfg))
    runs = sorted(str(p.relative_to(tmp_path)) for p in tmp_path.glob("results/runs/**/run.mcap"))
    assert len(runs) == 12
    (tmp_path / "results/runs/NFTSMC2/paper-delay_steps2/paper/s0.2/run.mcap").unlink()
    plan = _planned(_smk(tmp_path, cfg, "-n", *_targets(cfg)).stdout)
    assert {k for k in plan if k.startswith("simulate_")} == {
        "simulate_NFTSMC2_paper_effects_delay_steps"}, plan
    assert sorted(o for o in plan["simulate_NFTSMC2_paper_effects_delay_steps"]
                  if o.endswith("run.mcap")) == [r for r in runs if "/NFTSMC2/paper-delay" in r]
    _smk(tmp_path, cfg, *_targets(cfg))
    times = {r: (tmp_path / r).stat().st_mtime_ns for r in runs}
    cfg["studies"]["implementation"]["axes"]["delay_steps"] = [0, 1, 5]
    plan = _planned(_smk(tmp_path, cfg, "-n", *_targets(cfg)).stdout)
    assert {k for k in plan if k.startswith("simulate_")} == {
        "simulate_NFTSMC1_paper_effects_delay_steps",
        "simulate_NFTSMC2_paper_effects_delay_steps"}, plan
    _smk(tmp_path, cfg, *_targets(cfg))
    # every run off the delay axis untouched: the centres, h, noise and encoder runs
    kept = {r: t for r, t in times.items() if "-delay_steps" not in r}
    assert len(kept) == 8
    assert {r: (tmp_path / r).stat().st_mtime_ns for r in kept} == kept
