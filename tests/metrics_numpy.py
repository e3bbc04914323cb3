"""Table 4 of one recording with plain numpy, independently of `reports.metrics` and of our
reader: the raw MCAP channels through the `mcap` library's own reader, the ros1 payloads
unpacked by a dtype parsed here from each channel's ros1msg schema text (JSON payloads by
`json`), the metrics written out again from their definitions. Used by
tests/test_metrics_independent.py (a short run) and tests/test_closed_loop.py (the paper
runs, Table 4's own window).
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
from mcap.reader import make_reader

SETTLE_TOL_RAD = 1e-3  # the paper's settling band, restated: not imported on purpose


def _ros1_dtype(schema_text: str) -> tuple[np.dtype, dict[str, int]]:
    """The packed layout of a message from its ros1msg text ("float64[3] q" lines)."""
    parts, widths = [], {}
    for line in schema_text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        m = re.fullmatch(r"(float64|int64)(?:\[(\d+)\])? (\w+)", line)
        assert m, f"unexpected ros1msg line {line!r}"
        base = "<f8" if m[1] == "float64" else "<i8"
        if m[2]:
            parts.append((m[3], base, (int(m[2]),)))
            widths[m[3]] = int(m[2])
        else:
            parts.append((m[3], base))
            widths[m[3]] = 0
    return np.dtype(parts), widths


def raw_channels(path: str | Path, topics) -> tuple[dict[str, dict[str, np.ndarray]], dict]:
    """{topic: {field: (K, width) array, "t": (K,)}} of the given topics, and the metadata
    records (name -> {key: value text})."""
    rows: dict[str, list[bytes]] = {t: [] for t in topics}
    schemas: dict[str, tuple[str, str]] = {}
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        for schema, channel, message in reader.iter_messages(topics=list(topics)):
            rows[channel.topic].append(message.data)
            schemas[channel.topic] = (channel.message_encoding, schema.data.decode())
        fh.seek(0)
        meta = {m.name: dict(m.metadata) for m in make_reader(fh).iter_metadata()}
    out: dict[str, dict[str, np.ndarray]] = {}
    for topic, payloads in rows.items():
        if not payloads:
            continue
        encoding, text = schemas[topic]
        if encoding == "ros1":
            dtype, _ = _ros1_dtype(text)
            packed = np.frombuffer(b"".join(payloads), dtype=dtype)
            out[topic] = {n: np.array(packed[n], dtype=np.float64) for n in dtype.names}
        else:
            assert encoding == "json", encoding
            msgs = [json.loads(p) for p in payloads]
            out[topic] = {n: np.array([m[n] for m in msgs], dtype=np.float64)
                          for n in msgs[0]}
        for name, arr in out[topic].items():
            if arr.ndim == 1 and name != "t":
                out[topic][name] = arr[:, None]
    return out, meta


def table4(path: str | Path, window: tuple[float, float], h: float = 1e-3) -> dict:
    """The metrics dict of `reports.metrics` (its keys but sliding_bound_s), from scratch."""
    topics = ("/joint_state", "/reference", "/control", "/ee", "/observer", "/uncertainty")
    ch, meta = raw_channels(path, topics)
    run = meta["fxsmc.run"]
    scenario, status = json.loads(run["scenario"]), json.loads(run["status"])
    t = ch["/joint_state"]["t"]
    for topic in ch:  # every channel is sampled at the same instants
        assert np.array_equal(ch[topic]["t"], t), topic
    e = ch["/joint_state"]["q"] - ch["/reference"]["q_d"]
    ex = ch["/ee"]["x"] - ch["/ee"]["x_d"]
    tau = ch["/control"]["tau"]
    out = {"law": scenario["law"], "params": scenario["params"], "ic": scenario["ic"],
           "scale": scenario["uncertainty_scale"], "status": status["status"],
           "reason": status.get("reason", ""), "initial_error": e[0].tolist()}
    # the window: the samples from window[0] to min(window[1], the last sample), half a
    # step of slack for sample times like 2000 * 0.001
    last = min(window[1], t[-1])
    idx = np.nonzero((t > window[0] - h / 2) & (t < last + h / 2))[0]
    first, end = idx[0], idx[-1] + 1
    assert np.all(np.diff(idx) == 1)

    def rms(a):
        seg = a[first:end]
        return [float(np.sqrt((seg * seg).sum(axis=0) / seg.shape[0])[j])
                for j in range(a.shape[1])]

    out["rmse_ex"], out["rmse_ey"], out["rmse_ez"] = rms(ex)
    for j, v in enumerate(rms(e)):
        out[f"rmse_e{j + 1}"] = v
    settle = []
    for j in range(e.shape[1]):
        inside = np.abs(e[:, j]) <= SETTLE_TOL_RAD
        # stays inside to the end from sample k on: the reversed running "and"
        to_end = np.logical_and.accumulate(inside[::-1])[::-1]
        settle.append(float(t[np.argmax(to_end)]) if to_end[-1] else None)
    out["settle_s"] = settle
    out["peak_tau"] = [float(max(tau[:, j].max(), -tau[:, j].min()))
                       for j in range(tau.shape[1])]
    span = t[end - 1] - t[first]
    out["chattering"] = [float(sum(abs(tau[k + 1, j] - tau[k, j])
                                   for k in range(first, end - 1)) / span)
                         for j in range(tau.shape[1])]
    if "/observer" in ch:
        out["observer_rmse"] = rms(ch["/observer"]["delta_hat"] - ch["/uncertainty"]["delta"])
    else:
        out["observer_rmse"] = None
    out["window_s"] = [float(t[first]), float(t[end - 1])]
    return out


def compare(mine: dict, theirs: dict, rel: float = 1e-9) -> None:
    """Every key of `mine` equal in `theirs` (numbers within `rel`: the sums run in another
    order), and `theirs` has no key but these and sliding_bound_s."""
    assert set(theirs) == set(mine) | {"sliding_bound_s"}, set(theirs) ^ set(mine)
    for key, want in mine.items():
        got = theirs[key]
        if isinstance(want, list):
            assert isinstance(got, list) and len(got) == len(want), (key, got, want)
            for g, w in zip(got, want, strict=True):
                assert (g is None) == (w is None), (key, got, want)
                if w is not None:
                    assert abs(g - w) <= rel * abs(w) + 1e-300, (key, got, want)
        elif isinstance(want, float):
            assert abs(got - want) <= rel * abs(want) + 1e-300, (key, got, want)
        else:
            assert got == want, (key, got, want)
