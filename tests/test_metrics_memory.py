"""The metrics the simulate job computes from memory equal those read back from the
recording, bit for bit (==, not approx), in both encodings, for every law and a diverged run."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from cosim.loop import simulate, write_run
from cosim.recording import read_run
from cosim.scenario import Scenario
from reports.metrics import metrics_from_mcap, metrics_from_result

HOST = {"hostname": "test", "wall_clock_utc": "fixed"}
WINDOW = (0.02, 0.08)  # the runs here are 0.1 s long


@pytest.fixture(scope="module")
def runs():
    out = {law: simulate(Scenario(via="python", law=law, duration_s=0.1), progress=False)
           for law in ("FxNTSMC", "NFTSMC1", "NFTSMC2")}
    # the paper start (off the path) at a tiny velocity bound: stops after a few steps
    out["diverged"] = simulate(Scenario(via="python", law="FxNTSMC", duration_s=0.1,
                                        max_velocity_rps=0.05), progress=False)
    return out


def test_the_diverged_run_is_a_partial_run(runs):
    r = runs["diverged"]
    assert r.status == "diverged" and 0 < r.t.shape[0] < 100


@pytest.mark.parametrize("encoding", ["json", "ros1"])
@pytest.mark.parametrize("name", ["FxNTSMC", "NFTSMC1", "NFTSMC2", "diverged"])
def test_metrics_from_memory_equal_metrics_from_the_recording(runs, tmp_path, name, encoding):
    result = runs[name]
    path = write_run(result, tmp_path / "run.mcap", host=HOST, encoding=encoding)
    read = metrics_from_mcap(path, WINDOW)
    mem = metrics_from_result(result, WINDOW)
    assert mem == read
    assert json.dumps(mem, allow_nan=False) == json.dumps(read, allow_nan=False)
    assert mem["status"] == result.status
    if name != "diverged":
        assert mem["rmse_ex"] is not None and mem["window_s"] is not None
        # the default (Table 4) window does not fit a 0.1 s run: the same error both ways
        with pytest.raises(ValueError) as a:
            metrics_from_result(result)
        with pytest.raises(ValueError) as b:
            metrics_from_mcap(path)
        assert str(a.value) == str(b.value)
    else:
        assert mem["rmse_ex"] is None and mem["initial_error"] is not None


@pytest.mark.parametrize("encoding", ["json", "ros1"])
def test_result_frames_are_the_frames_read_back(runs, tmp_path, encoding):
    result = runs["FxNTSMC"]
    frames = read_run(write_run(result, tmp_path / "run.mcap", host=HOST, encoding=encoding))
    mine = result.frames()
    assert list(mine) == list(frames)
    for topic, df in frames.items():
        pd.testing.assert_frame_equal(mine[topic], df, check_exact=True)
        assert mine[topic].attrs == df.attrs
        assert (mine[topic].to_numpy().view("u8") == df.to_numpy().view("u8")).all()
