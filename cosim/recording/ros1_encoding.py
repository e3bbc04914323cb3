"""The ros1 encoding of a recording's messages (``--encoding ros1``; ros1msg schemas).

A message is the packed little-endian row ``float64 t`` then the fields in order
(``float64[n]`` fixed-length vectors, ``float64`` scalars, ``int64`` integers): the same values
as the JSON encoding, bit for bit, written as raw float64. Non-finite values follow the same
policy as JSON's (refused, or NaN as JSON's null reads back).
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from typing import Any, Final

import numpy as np

import cosim.recording.json_encoding as json_encoding
from cosim.recording.channel import (
    INTEGER,
    SCALAR,
    Channel,
    FieldKind,
    NonFinite,
    Plan,
    RecordingError,
    numbers,
    ros1_dtype,
)


def check(channels: Sequence[Channel]) -> None:
    """What ros1msg (and Foxglove's parser of it) cannot carry, refused before any file."""
    seen: dict[str, str] = {}
    for ch in channels:
        other = seen.setdefault(ch.ros1_name, ch.topic)
        if other != ch.topic:
            raise ValueError(f"channels {other} and {ch.topic} would share the ros1 datatype "
                             f"name {ch.ros1_name!r}; rename one")
        for name in ch.fields:
            if name.startswith("_"):
                raise ValueError(f"channel {ch.topic}: field name {name!r}: ros1 field names "
                                 "may not begin with '_'")
        for name, unit in ch.units.items():
            if "\n" in unit or "\r" in unit:
                raise ValueError(f"channel {ch.topic}: unit of {name!r} spans lines, which a "
                                 "ros1msg comment cannot hold")


def encode_rows(topic: str, plan: Plan, dtype: np.dtype, times: np.ndarray,
                fields: Mapping[str, Any], nonfinite: NonFinite) -> list[bytes]:
    """The ros1 payloads of len(times) messages (the packed rows of `dtype`)."""
    K = times.shape[0]
    rows = np.empty(K, dtype=dtype)
    rows["t"] = times
    bad = ~np.isfinite(times)
    for name, kind in plan:
        value = fields[name]
        want = (K, kind) if type(kind) is int else (K,)
        try:
            if kind == INTEGER:
                arr = np.asarray(value)
                if arr.shape == want and arr.dtype.kind not in "iub":
                    raise TypeError(f"integers expected, got dtype {arr.dtype}")
                arr = arr.astype(np.int64)  # uint64 above 2**63 would wrap: refuse it
                if arr.shape == want and not np.array_equal(arr, np.asarray(value)):
                    raise ValueError("a value is outside the int64 range")
            else:
                arr = numbers(value)
        except (TypeError, ValueError, OverflowError) as exc:
            raise ValueError(f"{topic}: field {name!r}: {exc}") from None
        if arr.shape != want:
            raise ValueError(f"{topic}: field {name!r}: expected shape {want}, "
                             f"got {arr.shape}")
        if kind != INTEGER:
            width = kind if type(kind) is int else 1
            bad |= ~np.isfinite(arr.reshape(K, width)).all(axis=1)
            if nonfinite == "null":  # as JSON's null reads back: NaN (Inf too)
                arr = np.where(np.isfinite(arr), arr, np.nan)
        rows[name] = arr
    if nonfinite == "raise" and bad.any():
        k = int(np.flatnonzero(bad)[0])
        values = [float(times[k])]
        for name, kind in plan:
            v = rows[name][k]
            values.extend(v.tolist() if type(kind) is int else [v.item()])
        json_encoding.encode_nonfinite(topic, plan, values, nonfinite)  # raises, naming the field
    buf = rows.tobytes()
    w = dtype.itemsize
    return [buf[i:i + w] for i in range(0, K * w, w)]


_FIELD_RE: Final = re.compile(
    r"(float64|int64)(?:\[([1-9][0-9]*)\])? ([A-Za-z_][A-Za-z0-9_]*)")


def layout(where: str, text: str) -> tuple[tuple[str, FieldKind], ...]:
    """The fields of a ros1msg definition as `Channel.ros1_schema` writes it."""
    fields: list[tuple[str, FieldKind]] = []
    for line in text.split("\n"):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        m = _FIELD_RE.fullmatch(line)
        if m is None:
            raise RecordingError(f"{where}: unexpected ros1msg line {line!r}")
        ros_type, n, name = m.groups()
        if n is not None and ros_type != "float64":
            raise RecordingError(f"{where}: unexpected ros1msg line {line!r}")
        fields.append((name, int(n) if n else SCALAR if ros_type == "float64" else INTEGER))
    if not fields or fields[0] != ("t", SCALAR):
        raise RecordingError(f"{where}: unexpected schema (first field must be float64 t)")
    return tuple(fields[1:])


def columns(where: str, layout: tuple[tuple[str, FieldKind], ...],
                  payloads: list[bytes]) -> dict[str, np.ndarray]:
    dtype = ros1_dtype(layout)
    bad = [i for i, p in enumerate(payloads) if len(p) != dtype.itemsize]
    if bad:
        raise RecordingError(f"{where}: message {bad[0]} has {len(payloads[bad[0]])} bytes, "
                             f"the schema says {dtype.itemsize}")
    return columns_of_rows(layout, np.frombuffer(b"".join(payloads), dtype=dtype))


def columns_of_rows(layout: tuple[tuple[str, FieldKind], ...],
                    rows: np.ndarray) -> dict[str, np.ndarray]:
    """`columns` of the messages as one structured array of `ros1_dtype(layout)`."""
    columns: dict[str, np.ndarray] = {"t": rows["t"].astype(np.float64)}
    for name, kind in layout:
        if type(kind) is int:
            block = rows[name].astype(np.float64).reshape(len(rows), kind)
            for i in range(kind):
                columns[f"{name}[{i + 1}]"] = block[:, i].copy()
        else:
            columns[name] = rows[name].astype(np.int64 if kind == INTEGER else np.float64)
    return columns
