"""`fxsmc metrics` of a real recording against the same metrics computed from the raw MCAP
channels with plain numpy (tests/metrics_numpy.py: the `mcap` library's reader, no code of
ours), for a short run of a law with and without the observer, in both encodings. The
paper's 20 s runs are compared the same way over Table 4's own window in
tests/test_closed_loop.py (`test_table4_from_the_raw_channels`)."""

from __future__ import annotations

import pytest

from cosim.loop import simulate, write_run
from cosim.scenario import Scenario
from reports.metrics import metrics_from_mcap, metrics_from_result
from tests.metrics_numpy import compare, table4

HOST = {"hostname": "test", "wall_clock_utc": "fixed"}
# the runs are 0.6 s; the window's ends fall between samples, and it ends before the run
WINDOW = (0.2505, 0.5505)


@pytest.fixture(scope="module")
def short_runs():
    return {law: simulate(Scenario(law=law, duration_s=0.6, via="python"), progress=False)
            for law in ("FxNTSMC", "NFTSMC2")}


@pytest.mark.parametrize("encoding", ["ros1", "json"])
@pytest.mark.parametrize("law", ["FxNTSMC", "NFTSMC2"])
def test_metrics_equal_a_numpy_computation_from_the_raw_channels(short_runs, tmp_path, law,
                                                                  encoding):
    result = short_runs[law]
    assert result.completed, result.reason
    path = write_run(result, tmp_path / "run.mcap", host=HOST, encoding=encoding)
    mine = table4(path, WINDOW)
    assert mine["window_s"] == [pytest.approx(0.251), pytest.approx(0.550)]
    assert (mine["observer_rmse"] is None) == (law != "FxNTSMC")
    compare(mine, metrics_from_mcap(path, WINDOW))
    compare(mine, metrics_from_result(result, WINDOW))
    # the run's errors are not trivially zero: the comparison compares numbers
    assert all(mine[f"rmse_e{j}"] > 1e-6 for j in (1, 2, 3))
    assert min(mine["chattering"]) > 0 and min(mine["peak_tau"]) > 0
