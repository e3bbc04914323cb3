"""A recording's channels: topics, field kinds, the JSON schema and the ros1msg of a message.

    Channel("/joint_state", {"q": 3, "dq": 3}, "measured joint state", {"q": "rad"})

Field kinds: a vector of n float64 (n >= 1), `SCALAR` (one float64) or `INTEGER` (int64).
The file layout the channels go into is described in `cosim.recording`.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Mapping, Sequence
from types import MappingProxyType
from typing import Any, Final, Literal

import numpy as np

SCALAR: Final = "scalar"
INTEGER: Final = "integer"
RUN_RECORD: Final = "fxsmc.run"
HOST_RECORD: Final = "fxsmc.host"

FieldKind = int | Literal["scalar", "integer"]
Plan = tuple[tuple[str, FieldKind], ...]  # a channel's (field, kind) pairs in message order
NonFinite = Literal["raise", "null"]
Encoding = Literal["json", "ros1"]
ENCODINGS: Final = ("json", "ros1")

_NAME_RE: Final = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_TOPIC_RE: Final = re.compile(r"(/[A-Za-z_][A-Za-z0-9_]*)+")


class RecordingError(ValueError):
    """A recording that is truncated, corrupted or not laid out as `RunRecorder` writes it.

    The message starts with the file's path.
    """


@dataclasses.dataclass(frozen=True)
class Channel:
    """One topic: a group of signals sampled together.

    Attributes:
        topic: ROS-style name, e.g. ``"/joint_state"`` (``/`` and identifiers only, so that
            Foxglove message paths need no quoting).
        fields: field name → kind, in message order: a vector length n ≥ 1, `SCALAR` or
            `INTEGER`. ``"t"`` is reserved.
        description: free text, stored in the schema and the channel metadata.
        units: optional field name → unit string, e.g. ``{"q": "rad", "tau": "N m"}``.
    """

    topic: str
    fields: Mapping[str, FieldKind]
    description: str = ""
    units: Mapping[str, str] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.topic, str) or not _TOPIC_RE.fullmatch(self.topic):
            raise ValueError(
                f"channel topic {self.topic!r}: expected '/name' or '/a/b' made of letters, "
                "digits and '_'"
            )
        if not self.fields:
            raise ValueError(f"channel {self.topic}: needs at least one field")
        for name, kind in self.fields.items():
            if not isinstance(name, str) or not _NAME_RE.fullmatch(name) or name == "t":
                raise ValueError(
                    f"channel {self.topic}: field name {name!r} must be an identifier other "
                    "than 't'"
                )
            vector = isinstance(kind, int) and not isinstance(kind, bool) and kind >= 1
            if not vector and kind not in (SCALAR, INTEGER):
                raise ValueError(
                    f"channel {self.topic}: field {name!r} has kind {kind!r}; expected a "
                    f"vector length >= 1, {SCALAR!r} or {INTEGER!r}"
                )
        for name, unit in self.units.items():
            if name not in self.fields and name != "t":
                raise ValueError(f"channel {self.topic}: unit given for unknown field {name!r}")
            if not isinstance(unit, str):
                raise ValueError(f"channel {self.topic}: unit of {name!r} must be a str")
        # Copies, so that a caller mutating its dicts later cannot change a registered channel.
        object.__setattr__(self, "fields", MappingProxyType(dict(self.fields)))
        object.__setattr__(self, "units", MappingProxyType(dict(self.units)))

    @property
    def schema_name(self) -> str:
        return "fxsmc" + self.topic.replace("/", ".")

    @property
    def columns(self) -> list[str]:
        """The DataFrame columns `read_run` gives this channel: ``t``, ``q[1]``, ..."""
        cols = ["t"]
        for name, kind in self.fields.items():
            if isinstance(kind, int):
                cols.extend(f"{name}[{i}]" for i in range(1, kind + 1))
            else:
                cols.append(name)
        return cols

    @property
    def ros1_name(self) -> str:
        """The ros1 datatype name (``package/Name``): ``fxsmc/joint_state`` for ``/joint_state``."""
        return "fxsmc/" + self.topic[1:].replace("/", "_")

    def ros1_schema(self) -> str:
        """The ros1msg definition of one message: ``float64 t`` first, then the fields in order
        (``float64[n]`` fixed-length vectors, ``float64`` scalars, ``int64`` integers), units
        and the description as comments."""
        # ros1msg is split at "\n" only (Foxglove's parser and ours): no other line break
        lines = [f"# {line}" for line in re.split(r"\r\n|\r|\n", self.description)
                 if line]
        lines.append("float64 t  # simulation time [s]")
        for name, kind in self.fields.items():
            ros_type = ("float64" if kind == SCALAR else "int64" if kind == INTEGER
                        else f"float64[{kind}]")
            unit = self.units.get(name)
            lines.append(f"{ros_type} {name}" + (f"  # [{unit}]" if unit else ""))
        return "\n".join(lines) + "\n"

    def ros1_dtype(self) -> np.dtype:
        """The packed little-endian layout of one ros1 message (fixed-size arrays carry no
        length prefix in ros1, so every message of a channel has the same size)."""
        return ros1_dtype(tuple(self.fields.items()))

    def json_schema(self) -> dict[str, Any]:
        """The JSON schema of one message (an object; Foxglove requires ``"type": "object"``)."""

        def described(prop: dict[str, Any], name: str) -> dict[str, Any]:
            unit = self.units.get(name)
            if unit:
                prop["description"] = f"[{unit}]"
            return prop

        props: dict[str, Any] = {"t": {"type": "number", "description": "simulation time [s]"}}
        for name, kind in self.fields.items():
            if kind == SCALAR:
                prop: dict[str, Any] = {"type": "number"}
            elif kind == INTEGER:
                prop = {"type": "integer"}
            else:
                prop = {
                    "type": "array",
                    "items": {"type": "number"},
                    "minItems": kind,
                    "maxItems": kind,
                }
            props[name] = described(prop, name)
        return {
            "title": self.schema_name,
            "description": self.description,
            "type": "object",
            "properties": props,
            "required": list(props),
            "additionalProperties": False,
        }


@dataclasses.dataclass(frozen=True)
class EncodedChannel:
    """A channel of `RunRecorder(encoded=...)` whose payloads the caller encodes: topic,
    (schema name, schema encoding, schema data) and a description for the channel metadata."""

    topic: str
    schema: tuple[str, str, bytes]
    description: str = ""


def numbers(value: Any) -> np.ndarray:
    """float64 array of `value`; strings refused as `RunRecorder.write` refuses them (numpy
    would parse "1.5")."""
    arr = np.asarray(value)
    if arr.dtype.kind in "USO" and arr.size:
        if arr.dtype.kind != "O" or any(isinstance(v, str | bytes) for v in arr.flat):
            raise TypeError("a str is not a number")
    return np.asarray(arr, dtype=np.float64)


def ros1_dtype(plan: Sequence[tuple[str, FieldKind]]) -> np.dtype:
    parts: list[tuple[Any, ...]] = [("t", "<f8")]
    for name, kind in plan:
        if kind == SCALAR:
            parts.append((name, "<f8"))
        elif kind == INTEGER:
            parts.append((name, "<i8"))
        else:
            parts.append((name, "<f8", (kind,)))
    return np.dtype(parts)  # packed: numpy aligns nothing unless asked
