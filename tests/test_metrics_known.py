"""Table 4's metrics (`reports/metrics.py`) on synthetic signals whose answers are known by
hand: each expected value below is derived from the metric's definition in the module's
docstring, not from the module. Every case goes through both public entry points:
`metrics_from_result` (a constructed `RunResult`) and `compute_metrics` (its DataFrames).

The synthetic run samples t_k = k h, h = 1 ms, k = 0 .. 19999, as a 20 s run does, so
Table 4's window [2, 20] s holds the 18 000 samples k = 2000 .. 19999 (t = 2 .. 19.999 s).
Each signal carries something large before 2 s that a window starting elsewhere would see,
and each joint and axis its own amplitude, so that a swapped index shows.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from cosim.loop import RunResult
from cosim.scenario import Scenario
from reports.metrics import (
    SETTLE_TOL_RAD,
    MetricsError,
    compute_metrics,
    metrics_from_result,
    settle_times,
    with_fallback,
)

H = 1e-3
K = 20_000
T = np.arange(K) * H
WIN = (T >= 2.0 - 1e-12)  # the window's samples, k >= 2000
N_WIN = 18_000
SPAN = 19.999 - 2.0  # the window's first to last sample (s)
BEFORE = T < 2.0

# per-joint and per-axis amplitudes, all different (a swapped index changes a value)
A_JOINT = np.array([0.011, 0.023, 0.047])  # rad
A_AXIS = np.array([0.0031, 0.0057, 0.0089])  # m
A_OBS = np.array([0.13, 0.29, 0.61])  # rad/s^2
F_HZ = np.array([1.0, 2.0, 5.0])  # whole periods of 1000 / f samples in the window


def _sines(amplitudes: np.ndarray, t: np.ndarray = T) -> np.ndarray:
    return amplitudes * np.sin(2 * np.pi * F_HZ * t[:, None])


def _reference(t: np.ndarray) -> np.ndarray:
    """An arbitrary smooth q_d (rad): the errors ride on it, as in a run."""
    return np.column_stack([-1.6 + 0.3 * np.sin(0.5 * t), -1.0 + 0.2 * np.cos(0.7 * t),
                            -0.5 + 0.1 * t / 20])


def _result(e=None, ex=None, tau=None, obs_err=None, t=T, status="completed",
            law="FxNTSMC") -> RunResult:
    """A RunResult with q = q_d + e, x = x_d + ex, tau, delta_hat = delta + obs_err (zeros
    where not given) and every other recorded signal zero."""
    k = t.shape[0]
    zeros = np.zeros((k, 3))
    q_d = _reference(t)
    x_d = np.column_stack([0.4 * np.cos(t), 0.4 * np.sin(t), 0.3 + 0 * t])
    delta = 3.0 * np.sin(1.3 * t)[:, None] * np.ones(3)
    sig = {"q": q_d + (zeros if e is None else e), "dq": zeros, "q_d": q_d, "dq_d": zeros,
           "ddq_d": zeros, "tau": zeros if tau is None else tau, "s": zeros, "a_cmd": zeros,
           "delta": delta, "ddq": zeros, "x": x_d + (zeros if ex is None else ex), "x_d": x_d}
    if law == "FxNTSMC":
        sig["v2_hat"] = zeros
        sig["delta_hat"] = delta + (zeros if obs_err is None else obs_err)
    scenario = Scenario(law=law, params="paper", duration_s=float(round(k * H, 6)))
    return RunResult(scenario=scenario, status=status,
                     reason="" if status == "completed" else "test: blew up", t=t,
                     signals={n: np.ascontiguousarray(v, dtype=np.float64)
                              for n, v in sig.items()})


def _both(result: RunResult, window=(2.0, 20.0)) -> dict:
    """The metrics through both entry points; they must agree exactly."""
    a = metrics_from_result(result, window)
    b = compute_metrics(result.frames(), result.scenario.to_dict(), result.status_record(),
                        window)
    assert json.dumps(a, allow_nan=False) == json.dumps(b, allow_nan=False)
    return a


def _rmse_keys(m: dict) -> tuple[np.ndarray, np.ndarray]:
    return (np.array([m["rmse_ex"], m["rmse_ey"], m["rmse_ez"]]),
            np.array([m["rmse_e1"], m["rmse_e2"], m["rmse_e3"]]))


# ------------------------------------------------------------------------------ RMSE

def test_sine_rmse_over_the_window_is_a_over_sqrt2():
    """A sin(2 pi f t) sampled over whole periods: mean of sin^2 is exactly 1/2, so the RMSE
    is A / sqrt(2). Before 2 s every error is 5 (rad or m): a window starting at 0 s gives
    ~ 5 sqrt(2000 / 20000) = 1.6 instead."""
    e = _sines(A_JOINT) + 5.0 * BEFORE[:, None]
    ex = _sines(A_AXIS) + 5.0 * BEFORE[:, None]
    m = _both(_result(e=e, ex=ex))
    got_x, got_e = _rmse_keys(m)
    np.testing.assert_allclose(got_e, A_JOINT / math.sqrt(2), rtol=1e-9)
    np.testing.assert_allclose(got_x, A_AXIS / math.sqrt(2), rtol=1e-9)
    assert m["window_s"] == [2.0, pytest.approx(19.999, abs=1e-12)]
    assert m["status"] == "completed"


def test_a_constant_error_has_its_magnitude_as_rmse_not_its_mean():
    """e = -c (negative constant) has RMSE c; an error that alternates +-c (mean 0) too."""
    c = np.array([0.002, 0.005, 0.009])
    alternating = np.where(np.arange(K) % 2 == 0, 1.0, -1.0)[:, None] * c
    m = _both(_result(e=-np.ones((K, 3)) * c, ex=alternating))
    got_x, got_e = _rmse_keys(m)
    np.testing.assert_allclose(got_e, c, rtol=1e-9)
    np.testing.assert_allclose(got_x, c, rtol=1e-12)


def test_the_window_ends_at_20_s_when_the_run_is_longer():
    """A 21 s run with errors of 5 after 20 s: the window is [2, 20] s, k = 2000 .. 20000
    (18 001 samples, the last one at a zero of the sine): RMSE = A sqrt(9000 / 18001)."""
    t = np.arange(21_000) * H
    e = _sines(A_JOINT, t) + 5.0 * ((t < 2.0) | (t > 20.0 + 1e-9))[:, None]
    m = _both(_result(e=e, t=t))
    _, got_e = _rmse_keys(m)
    np.testing.assert_allclose(got_e, A_JOINT * math.sqrt(9000 / 18001), rtol=1e-9)
    assert m["window_s"] == [2.0, pytest.approx(20.0, abs=1e-12)]


def test_exponential_rmse_is_the_integral():
    """e = e0 exp(-t / tau): RMSE^2 = e0^2 tau (exp(-2 a / tau) - exp(-2 b / tau)) /
    (2 (b - a)) over [a, b] = [2, 19.999] s; the sample mean differs from the integral by
    O(h / tau), below 1e-3 here; a window from 0 s gives several times more."""
    e0 = np.array([0.5, 0.2, 0.05])
    tau_s = np.array([2.0, 3.0, 1.0])
    e = e0 * np.exp(-T[:, None] / tau_s)
    a, b = 2.0, 19.999
    expected = e0 * np.sqrt(tau_s * (np.exp(-2 * a / tau_s) - np.exp(-2 * b / tau_s))
                            / (2 * (b - a)))
    m = _both(_result(e=e))
    _, got_e = _rmse_keys(m)
    np.testing.assert_allclose(got_e, expected, rtol=1e-3)
    # settling: |e| = tol at t* = tau ln(e0 / tol); the first sample at or after it
    t_star = tau_s * np.log(e0 / SETTLE_TOL_RAD)
    for got, ts in zip(m["settle_s"], t_star, strict=True):
        assert ts <= got < ts + H + 1e-12, (got, ts)


# ------------------------------------------------------------------------------ settling

def test_step_settles_at_its_instant():
    """Joint 1: 0.3 rad until 4.5 s, then 0. Joint 2: leaves the band again at 7 s for
    one sample (the last excursion counts: 7.001 s), then stays just inside it. Joint 3: in
    the band from the start (t[0] = 0)."""
    e = np.zeros((K, 3))
    e[T < 4.5 - 1e-12, 0] = 0.3
    e[T < 1.0 - 1e-12, 1] = -0.2
    e[7000, 1] = 2 * SETTLE_TOL_RAD
    e[7001:, 1] = -0.99 * SETTLE_TOL_RAD
    e[:, 2] = 0.5 * SETTLE_TOL_RAD
    m = _both(_result(e=e))
    assert m["settle_s"][0] == pytest.approx(4.5, abs=1e-12)
    assert m["settle_s"][1] == pytest.approx(7.001, abs=1e-12)
    assert m["settle_s"][2] == 0.0
    # exactly on the tolerance counts as inside (|e| <= tol), the next float above does not
    # (settle_times directly: q - q_d would round the boundary)
    edge = np.zeros((K, 2))
    edge[:, 0] = SETTLE_TOL_RAD
    edge[:, 1] = np.nextafter(SETTLE_TOL_RAD, 1.0)
    edge[-1, 1] = 0.0
    assert settle_times(T, edge) == [0.0, pytest.approx(19.999, abs=1e-12)]


def test_an_error_outside_at_the_last_sample_never_settles():
    e = np.zeros((K, 3))
    e[-1, 0] = 0.01
    e[:, 1] = 0.002
    assert _both(_result(e=e))["settle_s"] == [None, None, 0.0]
    assert settle_times(T, e) == [None, None, 0.0]


# ------------------------------------------------------------------------------ torque

def _square(amplitude: float, half_period_samples: int) -> np.ndarray:
    """+-amplitude, switching every `half_period_samples` samples (k = 0 starts a + half)."""
    return amplitude * np.where((np.arange(K) // half_period_samples) % 2 == 0, 1.0, -1.0)


def test_chattering_of_a_square_wave_a_ramp_and_a_sine():
    """chattering = sum over the window of |tau_k+1 - tau_k| / (t_last - t_first).
    Joint 1: +-A at 5 Hz (switches between k-1 and k for k % 100 == 0): within the window's
    diffs (k = 2000 .. 19999) the switches at k = 2100, 2200, .., 19900: 179 of 2A each,
    over 17.999 s (~ 4 A f = 20 A). Joint 2: the ramp c t scores its slope c. Joint 3:
    B sin(2 pi t), 18 whole periods of total variation 4B each, less the last step's
    B sin(2 pi h) that the window does not reach. Before 2 s, a burst of 100 on every joint
    (outside the window: no effect on chattering, but the peak torque sees it)."""
    amp, c, b = 7.0, 0.37, 2.5
    tau = np.column_stack([_square(amp, 100), c * T, b * np.sin(2 * np.pi * T)])
    tau[1000] = [100.0, -120.0, 80.0]
    tau[1500, 2] = -130.0
    m = _both(_result(tau=tau))
    expected = [179 * 2 * amp / SPAN, c, (72 * b - b * math.sin(2 * math.pi * H)) / SPAN]
    np.testing.assert_allclose(m["chattering"], expected, rtol=1e-9)
    assert m["chattering"][0] == pytest.approx(4 * amp * 5.0, rel=0.01)
    # peak |tau| over the whole run, the burst included; its sign does not matter
    assert m["peak_tau"] == [100.0, 120.0, 130.0]


def test_peak_torque_after_the_window_start_and_negative():
    tau = np.column_stack([np.full(K, 1.0), np.full(K, -2.0), np.zeros(K)])
    tau[15000] = [-42.0, 3.0, 1e-3]
    assert _both(_result(tau=tau))["peak_tau"] == [42.0, 3.0, 1e-3]


# ------------------------------------------------------------------------------ observer

def test_observer_rmse_is_that_of_delta_hat_minus_delta():
    """delta_hat = delta + B sin(2 pi f t), and 50 before 2 s: RMSE B / sqrt(2)."""
    obs = _sines(A_OBS) + 50.0 * BEFORE[:, None]
    m = _both(_result(obs_err=obs))
    np.testing.assert_allclose(m["observer_rmse"], A_OBS / math.sqrt(2), rtol=1e-9)
    assert _both(_result(law="NFTSMC1"))["observer_rmse"] is None


def test_every_key_of_a_perfect_run_is_zero():
    m = _both(_result(tau=np.ones((K, 3))))
    assert [m[k] for k in ("rmse_ex", "rmse_ey", "rmse_ez", "rmse_e1", "rmse_e2",
                           "rmse_e3")] == [0.0] * 6
    assert m["chattering"] == [0.0] * 3 and m["observer_rmse"] == [0.0] * 3
    assert m["settle_s"] == [0.0] * 3 and m["peak_tau"] == [1.0] * 3


# ------------------------------------------------------------------------------ bad runs

def test_a_diverged_run_gives_nulls_but_its_initial_error():
    """A diverged run's partial data is not a result: every numeric metric is null (also
    where the data is NaN), the initial error e(0) is given, and the dict is valid JSON."""
    k = 1234
    t = T[:k]
    e = np.full((k, 3), np.nan)
    e[0] = [0.1, -0.2, 0.3]
    m = _both(_result(e=e, t=t, tau=np.full((k, 3), np.inf), status="diverged"))
    assert m["status"] == "diverged" and m["reason"] == "test: blew up"
    for key in ("rmse_ex", "rmse_ey", "rmse_ez", "rmse_e1", "rmse_e2", "rmse_e3",
                "settle_s", "peak_tau", "chattering", "observer_rmse", "window_s"):
        assert m[key] is None, key
    np.testing.assert_allclose(m["initial_error"], [0.1, -0.2, 0.3], rtol=1e-12)
    assert m["sliding_bound_s"] is not None and m["sliding_bound_s"] > 0


@pytest.mark.parametrize("signal, bad", [("e", np.nan), ("tau", np.inf), ("obs", -np.inf),
                                         ("ex", np.nan)])
def test_a_completed_run_with_nonfinite_data_is_refused(signal, bad, tmp_path):
    """A run recorded as completed has finite signals (the loop stops a run whose torque or
    state is not finite); if one is not, the metrics refuse it with a MetricsError naming
    the signal and the time, rather than give NaN (which no JSON file can hold) or inf."""
    arrays = {"e": np.zeros((K, 3)), "tau": np.zeros((K, 3)), "obs": np.zeros((K, 3)),
              "ex": np.zeros((K, 3))}
    arrays[signal][5000, 1] = bad
    result = _result(e=arrays["e"], tau=arrays["tau"], obs_err=arrays["obs"],
                     ex=arrays["ex"])
    for compute in (lambda: metrics_from_result(result),
                    lambda: compute_metrics(result.frames(), result.scenario.to_dict(),
                                            result.status_record())):
        with pytest.raises(MetricsError, match=r"not finite at t = 5 s"):
            compute()
    # and the workflow's fallback to a shorter window does not hide it behind a retry
    log = tmp_path / "log.txt"
    with pytest.raises(MetricsError, match="not finite"):
        with_fallback(lambda w: metrics_from_result(result, w), lambda: 20.0, log)
    assert not log.exists()


def test_a_run_too_short_for_the_window_falls_back_to_its_last_80_percent(tmp_path):
    t = T[:1000]
    e = np.full((1000, 3), 0.004)
    result = _result(e=e, t=t)
    with pytest.raises(MetricsError, match="fewer than two samples"):
        metrics_from_result(result)
    log = tmp_path / "log.txt"
    m = with_fallback(lambda w: metrics_from_result(result, w), lambda: 1.0, log)
    assert m["window_s"] == [pytest.approx(0.2), pytest.approx(0.999)]
    np.testing.assert_allclose([m["rmse_e1"], m["rmse_e2"], m["rmse_e3"]], 0.004, rtol=1e-9)
    assert "using the window 0.2..1 s instead" in log.read_text()
