"""Reliability: configs are accepted or rejected with messages (never a traceback), killed
runs leave nothing that looks complete, results do not depend on the core count, damaged
recordings are refused."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cosim.recording import RecordingError, read_run
from cosim.sweep import SweepError, check_config

REPO = Path(__file__).resolve().parents[1]
SCHEMA = REPO / "workflows/config.schema.yaml"
SMOKE = yaml.safe_load((REPO / "workflows/smoke.yaml").read_text())
SMOKE["results"] = "results"  # the paths below (the smoke config's own is results/smoke)

# --- configs -----------------------------------------------------------------------------

number = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=32),
                   st.integers(-5, 50), st.sampled_from([0, 1, 2.5, -1, 1e-3, 0.2, 0.99]))
anything = st.one_of(number, st.text(max_size=5), st.none(), st.booleans(),
                     st.lists(st.integers(0, 3), max_size=3))


@st.composite
def configs(draw):
    cfg = json.loads(json.dumps(SMOKE))  # deep copy
    d = cfg["defaults"]

    def maybe() -> bool:  # each mutation one time in five, so many configs stay valid
        return draw(st.integers(0, 4)) == 0

    for key in ("duration_s", "step_s", "substeps", "disturbance_scale"):
        if maybe():
            d[key] = draw(st.one_of(st.sampled_from([0.5, 1, 2, 3.0]), number, anything))
    if maybe():
        d[draw(st.sampled_from(["plant", "via", "bogus_key"]))] = draw(
            st.sampled_from(["pybullet", "reference", "python", "fmu", "x", 3]))
    study = cfg["studies"]["paper_case"]
    if maybe():
        study["laws"] = draw(st.lists(st.sampled_from(["FxNTSMC", "NFTSMC1", "NFTSMC2", "PID"]),
                                      min_size=0, max_size=3))
    if maybe():
        study["scales"] = draw(st.lists(number, min_size=0, max_size=3))
    if maybe():
        study["ics"] = draw(st.lists(st.sampled_from(["paper", "on-path", "nowhere", "e1"]),
                                     min_size=1, max_size=2))
        cfg["initial_conditions"] = {"e1": {"offset_rad": draw(st.lists(number, min_size=0,
                                                                        max_size=4))}}
    if maybe():
        law = draw(st.sampled_from(["FxNTSMC", "NFTSMC1", "NFTSMC2"]))
        name = draw(st.sampled_from(["beta", "q", "eta", "omega1", "K2", "Gamma", "kappa1",
                                     "nope", "uncertainty_scale"]))
        cfg["gains"][law] = {name: draw(number)}
    if maybe():
        study["overrides"] = [{"beta": draw(number)}]
    return cfg


@pytest.mark.slow  # 200 hypothesis configs, ~3.5 min: run by .ci/run
@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cfg=configs())
def test_every_config_is_accepted_and_runnable_or_rejected_with_messages(cfg):
    try:
        runs = check_config(cfg, SCHEMA)
    except SweepError as exc:
        assert exc.problems and all(isinstance(p, str) and p for p in exc.problems)
        for p in exc.problems:  # every message names where the problem is
            assert p.startswith(("config ", "studies.", "initial_conditions.", "gains.",
                                 "defaults.")), p
        return
    assert runs  # accepted: every run has a valid scenario and parameter set
    from cosim.loop import law_params

    for r in runs.values():
        law_params(r.scenario, 3)
        assert r.scenario.step_s > 0 and r.scenario.substeps >= 1
        assert 0 <= r.scenario.uncertainty_scale < 1


@pytest.mark.parametrize("mutate, fragment", [
    (lambda c: c["defaults"].update(step_s=-0.001), "config defaults.step_s"),
    (lambda c: c["defaults"].update(substeps=0), "config defaults.substeps"),
    (lambda c: c["studies"]["paper_case"].update(scales=[1.0]),
     "config studies.paper_case.scales.0"),
    (lambda c: c["gains"].update(FxNTSMC={"eta": 4.0}), "eta must be a positive odd integer"),
    (lambda c: c["gains"].update(FxNTSMC={"q": 5.0, "eta": 3.0}), "1 < eta/q < 2"),
    (lambda c: c["gains"].update(FxNTSMC={"beta": 2.0}), "beta > 2"),
    (lambda c: c["defaults"].update(lawz=1), "config defaults.lawz: unknown key"),
    (lambda c: c["studies"]["paper_case"].update(laws=["PID"]), "'PID' is not one of"),
])
def test_config_rule_messages(mutate, fragment):
    cfg = json.loads(json.dumps(SMOKE))
    mutate(cfg)
    with pytest.raises(SweepError) as info:
        check_config(cfg, SCHEMA)
    assert fragment in str(info.value)


# --- interruption ------------------------------------------------------------------------

def test_killed_run_leaves_nothing_that_looks_complete(tmp_path):
    out = tmp_path / "runs" / "run.mcap"
    # 100 substeps: with the native plant loop a 20 s run at 10 substeps can finish (FMU
    # cached) before the kill at 4 s, and then there is nothing to kill.
    proc = subprocess.Popen([sys.executable, "-m", "fxsmc.cli", "run", "--duration", "20",
                             "--substeps", "100", "--out", str(out), "--no-progress"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(4.0)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not out.exists()
    leftovers = list(tmp_path.rglob("*.mcap"))
    assert leftovers == []  # a temporary file, if any, is hidden and not named *.mcap


def test_terminated_recording_cleans_its_temporary_file(tmp_path):
    code = (
        "import time, numpy as np\n"
        "from cosim.recording import Channel, RunRecorder\n"
        f"r = RunRecorder({str(tmp_path / 'run.mcap')!r}, [Channel('/a', {{'x': 1}})], {{}})\n"
        "for k in range(100): r.write('/a', k * 1e-3, x=[1.0])\n"
        "print('ready', flush=True)\n"
        "time.sleep(30)\n"
    )
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "ready"
    assert any(p.name.startswith(".run.mcap.tmp-") for p in tmp_path.iterdir())
    proc.send_signal(signal.SIGINT)  # KeyboardInterrupt: the interpreter exits normally
    proc.wait(timeout=20)
    assert list(tmp_path.iterdir()) == []


# --- determinism across core counts ----------------------------------------------------

def _smk(cwd: Path, cores: int, config: Path) -> None:
    # Table 4 needs every run and its metrics, which is all that is compared: the figures
    # and the report (most of the smoke workflow's time) are left out.
    cmd = [sys.executable, "-m", "snakemake", "results/tables/table4.csv", "--snakefile",
           str(REPO / "Snakefile"), "--directory", str(cwd), "--cores", str(cores),
           "--configfile", str(config)]
    r = subprocess.run(cmd, capture_output=True, text=True,
                       env=dict(os.environ, PYTHONPATH=str(REPO)))
    assert r.returncode == 0, r.stderr[-2000:]


@pytest.mark.slow  # two sweeps: run by .ci/run
def test_same_results_with_one_and_two_cores(tmp_path):
    cfg = tmp_path / "smoke.yaml"
    cfg.write_text(yaml.safe_dump(SMOKE))
    a, b = tmp_path / "one", tmp_path / "two"
    a.mkdir()
    b.mkdir()
    _smk(a, 1, cfg)
    _smk(b, 2, cfg)
    runs = sorted((a / "results/runs").rglob("run.mcap"))
    assert len(runs) == 2
    for ra in runs:
        rb = b / ra.relative_to(a)
        fa, fb = read_run(ra), read_run(rb)
        assert fa.keys() == fb.keys()
        for topic in fa:
            assert np.array_equal(fa[topic].to_numpy(), fb[topic].to_numpy()), topic
        ma = json.loads(ra.with_name("metrics.json").read_text())
        mb = json.loads(rb.with_name("metrics.json").read_text())
        assert ma == mb


# --- damaged recordings ------------------------------------------------------------------

def test_metrics_step_refuses_a_truncated_recording(tmp_path):
    from cosim.loop import simulate, write_run
    from cosim.scenario import Scenario
    from reports.pipeline import metrics_step

    path = write_run(simulate(Scenario(duration_s=0.3), progress=False), tmp_path / "run.mcap")
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    log = tmp_path / "metrics.log"
    with pytest.raises(RecordingError, match=str(path)):
        metrics_step(str(path), str(tmp_path / "metrics.json"), str(log))
    assert not (tmp_path / "metrics.json").exists()
    assert "FAILED" in log.read_text() and str(path) in log.read_text()
