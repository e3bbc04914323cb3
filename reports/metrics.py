"""Table 4 and the other run metrics, of a recording or of the run that was recorded.

    metrics_from_mcap(path) -> dict      (JSON-ready; the `fxsmc metrics` output)
    metrics_from_result(result) -> dict  (the same dict, bit for bit, from the in-memory
                                          `cosim.loop.RunResult` before or after it is
                                          written: the simulate job's metrics.json)

Both compute from the same inputs: each signal as a C-contiguous float64 array (from the
recording's DataFrames, `read_run`, or from the run's own arrays: the same values, the
same layout, so the same bits) and the scenario and status records (read from the
metadata, or the same dicts passed through the JSON the metadata holds); the job needs no
pandas. tests/test_metrics_memory.py compares the two with ==.

Keys (units; per-joint values are lists in joint order):
    rmse_ex, rmse_ey, rmse_ez   RMSE of the tool-point error x - x_d over the window (m)
    rmse_e1 ... rmse_en         RMSE of the joint error q - q_d over the window (rad)
    settle_s                    per joint: the time the joint error enters |e| <= 1e-3 rad and
                                stays there to the end (s); null if it never does
    peak_tau                    per joint: max |tau| over the whole run (N m)
    chattering                  per joint: total variation of tau per second after the
                                window start, sum |tau_k+1 - tau_k| / (t_end - t_start) (N m/s);
                                a smooth torque scores its own slope, a square wave
                                between -A and +A at f Hz ~ 4 A f (2f jumps of 2A a second)
    observer_rmse               per joint: RMSE of delta_hat - delta over the window (rad/s^2),
                                null for laws without an observer
    window_s                    [t_start, t_end] actually used (Table 4: [2, 20] s)
    initial_error               per joint: e1(0) = q(0) - q_d(0), the first recorded sample
                                (rad); an input of the run, so given for a diverged run too
    sliding_bound_s             Eq. 23's sliding-phase bound t_s for the run's recorded
                                FxNTSMC gains (named set + overrides of Gamma, q, eta) (s);
                                null for the other laws; a design constant, given always
    status, reason              "completed", or "diverged" and why; for a diverged run every
                                other numeric key is null (its partial data is not a result);
                                a completed run with a non-finite signal is refused
                                (MetricsError), never given NaN
    law, params, ic, scale      from the recording's scenario
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

SETTLE_TOL_RAD = 1e-3
TABLE4_WINDOW_S = (2.0, 20.0)


class MetricsError(ValueError):
    """The recording cannot give the requested metrics (e.g. shorter than the window)."""


class WindowError(MetricsError):
    """The run holds fewer than two samples of the requested window (`with_fallback`
    retries with a window that fits; any other MetricsError it lets through)."""


def _check_finite(name: str, t: np.ndarray, x: np.ndarray) -> None:
    """A completed run's signal must be finite: the loop stops a run whose torque or state
    is not, so a NaN here is a damaged or inconsistent recording, and its metrics would be
    NaN (which no JSON file holds) or inf."""
    bad = ~np.isfinite(x).all(axis=1)
    if bad.any():
        k = int(np.argmax(bad))
        raise MetricsError(f"the run is recorded as completed, but its {name} is not finite "
                           f"at t = {t[k]:g} s ({int(bad.sum())} samples); it has no metrics")


def _rmse(x: np.ndarray) -> list[float]:
    return [float(v) for v in np.sqrt(np.mean(x**2, axis=0))]


def settle_times(t: np.ndarray, err: np.ndarray, tol: float = SETTLE_TOL_RAD) -> list[float | None]:
    """Per column: first time after which |err| <= tol for every later sample, else None."""
    out: list[float | None] = []
    for j in range(err.shape[1]):
        outside = np.flatnonzero(np.abs(err[:, j]) > tol)
        if outside.size == 0:
            out.append(float(t[0]))
        elif outside[-1] == err.shape[0] - 1:
            out.append(None)
        else:
            out.append(float(t[outside[-1] + 1]))
    return out


def compute_metrics(frames: dict, scenario: dict, status: dict,
                    window_s: tuple[float, float] = TABLE4_WINDOW_S) -> dict[str, Any]:
    """The metrics of a recording's DataFrames (`read_run`) and its scenario and status."""
    js = frames["/joint_state"]
    n = sum(1 for c in js.columns if c.startswith("q["))
    topic = {name: top for top, names in _TOPICS.items() for name in names}

    def signal(name: str) -> np.ndarray:
        width = 3 if name in ("x", "x_d") else n
        df = frames[topic[name]]
        return np.ascontiguousarray(df[[f"{name}[{i + 1}]" for i in range(width)]].to_numpy())

    return _metrics(signal, n, js["t"].to_numpy(), "/observer" in frames, scenario, status,
                    window_s)


# the signals the metrics use, by the topic that records them (cosim.loop.RECORDED_GROUPS)
_TOPICS = {"/joint_state": ("q",), "/reference": ("q_d",), "/ee": ("x", "x_d"),
           "/control": ("tau",), "/observer": ("delta_hat",), "/uncertainty": ("delta",)}


def _metrics(signal, n: int, t: np.ndarray, has_observer: bool, scenario: dict, status: dict,
             window_s: tuple[float, float]) -> dict[str, Any]:
    """The metrics from `signal(name)`: a recorded signal as a C-contiguous (K, width) array
    (the same layout from a file or from memory, so that both give the same bits)."""
    base: dict[str, Any] = {
        "law": scenario.get("law"), "params": scenario.get("params"),
        "ic": scenario.get("ic"), "scale": scenario.get("uncertainty_scale"),
        "status": status.get("status", "unknown"), "reason": status.get("reason", ""),
    }
    keys = ["rmse_ex", "rmse_ey", "rmse_ez", *[f"rmse_e{i + 1}" for i in range(n)],
            "settle_s", "peak_tau", "chattering", "observer_rmse"]
    q = signal("q")
    q_d = signal("q_d")
    inputs = {"initial_error": ([float(v) for v in q[0] - q_d[0]]
                                if len(q) and len(q_d) else None),
              "sliding_bound_s": sliding_bound(scenario, n)}
    if base["status"] != "completed":
        return {**base, **{k: None for k in keys}, "window_s": None, **inputs}

    x = signal("x")
    x_d = signal("x_d")
    tau = signal("tau")
    used = {"q": q, "q_d": q_d, "x": x, "x_d": x_d, "tau": tau}
    if has_observer:
        used.update(delta_hat=signal("delta_hat"), delta=signal("delta"))
    for name, values in used.items():
        _check_finite(name, t, values)

    t0 = float(window_s[0])
    t1 = min(float(window_s[1]), float(t[-1]))
    win = (t >= t0 - 1e-9) & (t <= t1 + 1e-9)
    if win.sum() < 2:
        raise WindowError(
            f"the run covers t = {t[0]:g} .. {t[-1]:g} s, which holds fewer than two samples of "
            f"the metrics window [{window_s[0]:g}, {window_s[1]:g}] s; run longer or pass a "
            f"window that fits")
    e = q - q_d
    ex = x - x_d
    out = dict(base)
    rx = _rmse(ex[win])
    out.update(rmse_ex=rx[0], rmse_ey=rx[1], rmse_ez=rx[2])
    for i, v in enumerate(_rmse(e[win])):
        out[f"rmse_e{i + 1}"] = v
    out["settle_s"] = settle_times(t, e)
    out["peak_tau"] = [float(v) for v in np.max(np.abs(tau), axis=0)]
    span = float(t[win][-1] - t[win][0])
    tv = np.sum(np.abs(np.diff(tau[win], axis=0)), axis=0)
    out["chattering"] = [float(v / span) for v in tv]
    if has_observer:
        out["observer_rmse"] = _rmse((used["delta_hat"] - used["delta"])[win])
    else:
        out["observer_rmse"] = None
    out["window_s"] = [float(t[win][0]), float(t[win][-1])]
    out.update(inputs)
    return out


def sliding_bound(scenario: dict, n: int) -> float | None:
    """Eq. 23's bound t_s <= max_i (t1s_i + t2s_i) (s) for the gains a run recorded: the
    scenario's named set of FxNTSMC with its overrides of Gamma_i, q, eta (the exponents).
    None for the laws without that surface. Only the analytic bound is taken from
    `controllers`; the gains come from the recording's scenario."""
    if scenario.get("law") != "FxNTSMC":
        return None
    from controllers import bounds, named_params

    p = named_params("FxNTSMC", scenario.get("params") or "paper", n_dof=n)
    over = scenario.get("param_overrides") or {}
    gammas = (float(over["Gamma"]),) * n if "Gamma" in over else tuple(p.Gamma)
    return bounds.sliding_time_bound(gammas, float(over.get("q", p.q)),
                                     float(over.get("eta", p.eta)))


def metrics_from_result(result, window_s: tuple[float, float] = TABLE4_WINDOW_S
                        ) -> dict[str, Any]:
    """Metrics of a `cosim.loop.RunResult`, equal to `metrics_from_mcap` of its recording."""
    import json

    from cosim.recording.provenance import encode_metadata

    # the metadata's records are JSON text: the same round trip as writing and reading them
    text = encode_metadata("fxsmc.run", {"scenario": result.scenario.to_dict(),
                                         "status": result.status_record()})
    scenario, status = json.loads(text["scenario"]), json.loads(text["status"])
    s = result.signals
    return _metrics(lambda name: np.ascontiguousarray(s[name], dtype=np.float64),
                    s["q"].shape[1], np.asarray(result.t, dtype=np.float64),
                    "delta_hat" in s, scenario, status, window_s)


def metrics_from_mcap(path: str | Path,
                      window_s: tuple[float, float] = TABLE4_WINDOW_S) -> dict[str, Any]:
    """Metrics of one recording (see the module docstring)."""
    from cosim.recording import read_metadata, read_run

    meta = read_metadata(path)["fxsmc.run"]
    scenario = meta.get("scenario", {})
    status = meta.get("status", {"status": "unknown"})
    if not isinstance(scenario, dict) or not isinstance(status, dict):
        raise MetricsError(f"{path}: metadata 'fxsmc.run' lacks a scenario/status record")
    frames = read_run(path)
    return compute_metrics(frames, scenario, status, window_s)


def with_fallback(compute, duration_s, log) -> dict[str, Any]:
    """compute(window) over Table 4's window; a run too short for it uses its last 80 %
    (said in the log, and in window_s). duration_s() gives the run's duration (s)."""
    from filerules import append_log

    try:
        return compute(TABLE4_WINDOW_S)
    except WindowError as exc:
        dur = float(duration_s())
        window = (0.2 * dur, dur)
        append_log(log, f"{exc}; using the window {window[0]:g}..{window[1]:g} s instead")
        return compute(window)


def write_metrics(m: dict[str, Any], out, log, shown: str | None = None) -> None:
    """The metrics JSON file of a run (atomically), as the workflow writes it; the log names
    it as `shown` (default: `out` as given)."""
    import json

    from filerules import append_log, atomic_write_text

    atomic_write_text(out, json.dumps(m, indent=1, allow_nan=False) + "\n")
    append_log(log, f"{m['status']}: wrote {out if shown is None else shown}")


def write_result_metrics(result, out, log, shown: str | None = None) -> None:
    """`reports.pipeline.metrics_step` of a run's recording, computed from the run in memory
    (the simulate job, after writing the recording): the same file, bit for bit."""
    m = with_fallback(lambda w: metrics_from_result(result, w),
                      lambda: result.scenario.duration_s, log)
    write_metrics(m, out, log, shown)
