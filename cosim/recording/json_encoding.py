"""The JSON encoding of a recording's messages (the default; JSON-schema channels).

A message is a compact JSON object ``{"t":0.001,"q":[...],"status":0}`` with keys in the
channel's field order, floats as Python's shortest round-trip repr (so they read back bit for
bit). JSON has no NaN or Inf: the writer's `NonFinite` policy refuses them ("raise", naming
topic and field) or writes ``null`` ("null"), read back as NaN.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from cosim.recording.channel import (
    INTEGER,
    SCALAR,
    FieldKind,
    NonFinite,
    Plan,
    RecordingError,
    numbers,
)


def template(plan: Sequence[tuple[str, FieldKind]]) -> str:
    """A %-format string producing the message JSON from the flat value list [t, ...].

    Keys are validated identifiers (nothing to escape) and ``%r`` of a Python float is the
    shortest round-trip repr that `json` writes too, so the output equals
    ``json.dumps(msg, separators=(",", ":"))`` while skipping the encoder's per-call setup,
    which costs more than the formatting itself.
    """
    parts = ['{"t":%r']
    for name, kind in plan:
        if kind == SCALAR:
            parts.append(f',"{name}":%r')
        elif kind == INTEGER:
            parts.append(f',"{name}":%d')
        else:
            parts.append(f',"{name}":[' + ",".join(["%r"] * kind) + "]")
    parts.append("}")
    return "".join(parts)


def encode_rows(topic: str, plan: Plan, fmt: str, times: np.ndarray,
                fields: Mapping[str, Any], nonfinite: NonFinite) -> list[bytes]:
    """The JSON payloads of len(times) messages, row k from times[k] and fields[name][k];
    `fmt` is the channel's `template`."""
    K = times.shape[0]
    columns = [times.reshape(K, 1)]
    for name, kind in plan:
        try:
            arr = numbers(fields[name])
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{topic}: field {name!r}: {exc}") from None
        want = (K, kind) if type(kind) is int else (K,)
        if arr.shape != want:
            raise ValueError(f"{topic}: field {name!r}: expected shape {want}, "
                             f"got {arr.shape}")
        columns.append(arr.reshape(K, kind if type(kind) is int else 1))
    table = np.hstack(columns)
    rows = table.tolist()
    finite = np.isfinite(table).all(axis=1)
    if finite.all():
        return [(fmt % tuple(r)).encode() for r in rows]
    return [(fmt % tuple(r) if ok else encode_nonfinite(topic, plan, r, nonfinite)).encode()
            for r, ok in zip(rows, finite.tolist(), strict=True)]


def encode_nonfinite(topic: str, plan: Plan, values: list[Any], nonfinite: NonFinite) -> str:
    """The slow path: name the offending field, or write null for ``nonfinite="null"``."""
    t = values[0]
    msg: dict[str, Any] = {"t": t}
    pos = 1
    for name, kind in plan:
        if isinstance(kind, int):
            vec = values[pos : pos + kind]
            pos += kind
            bad = [i for i, x in enumerate(vec) if not math.isfinite(x)]
            if bad and nonfinite == "raise":
                where = ", ".join(f"{name}[{i + 1}]={vec[i]!r}" for i in bad)
                raise ValueError(
                    f"{topic}: field {name!r} at t={t!r} has non-finite value(s) {where}; "
                    "JSON has no NaN/Inf (use nonfinite='null' to record them as null)"
                )
            msg[name] = [x if math.isfinite(x) else None for x in vec]
        else:
            x = values[pos]
            pos += 1
            if kind == SCALAR and not math.isfinite(x):
                if nonfinite == "raise":
                    raise ValueError(
                        f"{topic}: field {name!r} at t={t!r} is {x!r}; JSON has no "
                        "NaN/Inf (use nonfinite='null' to record it as null)"
                    )
                x = None
            msg[name] = x
    return json.dumps(msg, separators=(",", ":"), allow_nan=False)


def layout(where: str, schema_data: bytes) -> Plan:
    """The fields of a channel's JSON schema as `Channel.json_schema` writes it."""
    try:
        props = json.loads(schema_data)["properties"]
        if list(props)[:1] != ["t"] or props["t"]["type"] != "number":
            raise ValueError("first property must be the number 't'")
        fields: list[tuple[str, FieldKind]] = []
        for name, prop in list(props.items())[1:]:
            kind = prop["type"]
            if kind == "number":
                fields.append((name, SCALAR))
            elif kind == "integer":
                fields.append((name, INTEGER))
            elif kind == "array" and prop["items"]["type"] == "number":
                n = prop["maxItems"]
                if not isinstance(n, int) or n < 1 or prop["minItems"] != n:
                    raise ValueError(f"field {name!r}: not a fixed-length vector")
                fields.append((name, n))
            else:
                raise ValueError(f"field {name!r}: unsupported type {kind!r}")
    except (ValueError, KeyError, TypeError) as exc:
        raise RecordingError(f"{where}: unexpected schema ({exc})") from exc
    return tuple(fields)


def columns(where: str, layout: tuple[tuple[str, FieldKind], ...],
                  payloads: list[bytes]) -> dict[str, np.ndarray]:
    try:
        # One parse of a JSON array is several times faster than one json.loads per message.
        msgs = json.loads(b"[" + b",".join(payloads) + b"]")
    except ValueError as exc:
        raise RecordingError(f"{where}: a message is not valid JSON ({exc})") from exc
    count = len(msgs)
    try:
        if any(len(m) != len(layout) + 1 for m in msgs):
            raise ValueError("a message has missing or extra keys")
        t = np.array([m["t"] for m in msgs], dtype=np.float64)
        columns: dict[str, np.ndarray] = {"t": t}
        for name, kind in layout:
            values = [m[name] for m in msgs]
            if kind == INTEGER:
                if not all(type(v) is int for v in values):
                    raise ValueError(f"field {name!r}: non-integer value")
                columns[name] = np.array(values, dtype=np.int64)
            elif kind == SCALAR:
                columns[name] = np.array(values, dtype=np.float64).reshape(count)
            else:
                # None (written for non-finite values under nonfinite="null") becomes NaN.
                arr = np.array(values, dtype=np.float64).reshape(count, kind)
                for i in range(kind):
                    columns[f"{name}[{i + 1}]"] = arr[:, i]
    except (KeyError, TypeError, ValueError) as exc:
        raise RecordingError(f"{where}: messages do not match the schema ({exc})") from exc
    return columns
