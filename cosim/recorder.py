"""MCAP recording of simulation runs: a generic writer (`RunRecorder`) and reader (`read_run`).

A closed-loop run produces, at every communication step k (t_k = k·h), a few named vector
signals. Each group of signals that is sampled together is a `Channel`; one run is one MCAP
file that Foxglove can open and plot, and that `read_run` turns into one DataFrame per topic.

File layout (``results/runs/.../run.mcap``)
-------------------------------------------
- Header: profile ``""``, library ``"fxsmc.recorder/1 mcap-python/<version>"``.
- Metadata record ``"fxsmc.run"`` (`RUN_RECORD`): everything that must be equal for two
  identical runs (scenario, package versions, git commit). MCAP metadata is str → str:
  a nested dict is stored as compact JSON text with sorted keys, so a value beginning with
  ``"{"`` always means JSON; plain strings that begin with ``"{"`` are refused.
- Metadata record ``"fxsmc.host"`` (`HOST_RECORD`): what may differ between identical runs
  (wall-clock time, host name, Python version, platform), see `host_info`.
- One schema and one channel per `Channel`: schema encoding ``"jsonschema"``, message
  encoding ``"json"``. Channel metadata: ``description``, ``units`` (JSON text, may be
  absent) and ``nonfinite`` (the writer's policy, below).
- Messages: one per channel per `RunRecorder.write`, a compact JSON object
  ``{"t":0.001,"q":[...],"status":0}`` with keys in the channel's field order. ``t`` is the
  simulation time in seconds; log_time = publish_time = round(t·1e9) ns (so t = 0 is the
  Unix epoch on Foxglove's timeline); sequence is the channel's message counter from 0.
  Times increase strictly per channel.
- Chunks: zstd, 1 MiB uncompressed by default, with message indexes. The data section CRC,
  the chunk CRCs and the summary CRC are all written; with the magic and record framing
  checked too, the reader detects damage to any byte of the file.
- Summary: schemas, channels, statistics (message counts per channel), chunk and metadata
  indexes, summary offsets. A file without a footer or summary (a crash, a truncated copy)
  is never a valid recording.

Field kinds: a vector of n float64 (n ≥ 1, JSON array of exactly n numbers), `SCALAR` (one
float64, a plain JSON number) or `INTEGER` (a plain JSON integer, e.g. a status code; note
that Foxglove types JSON-schema integers as uint32 for its message-path hints).

Units: ``t`` in s, MCAP times in ns; fields carry the units given in `Channel.units`.

Column names on reading follow FMI structured names, 1-based: ``q[1]``, ``q[2]``, ...;
Foxglove's message paths are 0-based: ``/joint_state.q[0]`` is column ``q[1]``.

Floats round-trip bit-exactly (JSON written with Python's shortest repr). JSON has no NaN or
Inf: by default a non-finite value is refused with a ValueError naming topic and field (and
the recorder stays usable, so a diverged run can stop and still `close()`); with
``nonfinite="null"`` such values are written as JSON ``null`` and read back as NaN. The
schema keeps ``"type": "number"`` even then, because Foxglove rejects type lists such as
``["number", "null"]``; the channel's ``nonfinite`` metadata says that null may occur.

Failure behaviour: the writer writes to ``.<name>.tmp-<random>`` in the target directory and
renames it to ``path`` only when `RunRecorder.close` (or a ``with`` block without exception)
has finished the file and fsync'ed it. On an exception, on `RunRecorder.abort` and at
interpreter exit for a recorder never closed, the temporary file is deleted; a file already
at ``path`` is untouched. Only a killed process can leave a ``.tmp-`` file behind, and that
is neither named like a recording nor readable as one (it has no footer).
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
import operator
import os
import platform
import re
import socket
import struct
import subprocess
import weakref
import zlib
from collections.abc import Iterable, Mapping, Sequence
from datetime import UTC, datetime
from importlib.metadata import PackageNotFoundError
from importlib.metadata import version as _dist_version
from pathlib import Path
from types import MappingProxyType
from typing import IO, Any, Final, Literal

import numpy as np
import pandas as pd
import zstandard
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import McapReader, make_reader
from mcap.summary import Summary
from mcap.writer import LIBRARY_IDENTIFIER

from cosim.mcap_writer import ChunkedWriter
from plant.files import create_temp

__all__ = [
    "HOST_RECORD",
    "INTEGER",
    "RUN_RECORD",
    "SCALAR",
    "Channel",
    "RecordingError",
    "RunRecorder",
    "git_commit",
    "host_info",
    "package_versions",
    "read_metadata",
    "read_run",
]

SCALAR: Final = "scalar"
INTEGER: Final = "integer"
RUN_RECORD: Final = "fxsmc.run"
HOST_RECORD: Final = "fxsmc.host"

FieldKind = int | Literal["scalar", "integer"]
NonFinite = Literal["raise", "null"]
Encoding = Literal["json", "ros1"]
ENCODINGS: Final = ("json", "ros1")

_FORMAT: Final = "fxsmc.recorder/1"
_MAGIC: Final = b"\x89MCAP0\r\n"
_FOOTER_SIZE: Final = 1 + 8 + 8 + 8 + 4  # opcode, length, summary_start, offset_start, crc
_DATA_END_SIZE: Final = 1 + 8 + 4  # opcode, length, data_section_crc
_NAME_RE: Final = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_TOPIC_RE: Final = re.compile(r"(/[A-Za-z_][A-Za-z0-9_]*)+")
# Everything the mcap library, zstandard or struct may raise on a malformed file; the reader
# turns each into a RecordingError naming the file.
_DECODE_ERRORS: Final = (
    McapError,
    ValueError,
    KeyError,
    IndexError,
    TypeError,
    AttributeError,
    EOFError,
    OverflowError,
    StopIteration,
    struct.error,
    zstandard.ZstdError,
)


def _describe(exc: BaseException) -> str:
    # repr() of mcap's CRCValidationError is just "CRCValidationError()"; str() has the detail.
    text = str(exc)
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


class RecordingError(ValueError):
    """A recording that is truncated, corrupted or not laid out as `RunRecorder` writes it.

    The message starts with the file's path.
    """


# --------------------------------------------------------------------------- channels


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
        return _ros1_dtype(tuple(self.fields.items()))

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


# --------------------------------------------------------------------------- metadata


def package_versions(names: Iterable[str]) -> dict[str, str]:
    """Installed versions, e.g. ``{"numpy": "2.4.6"}``; ``"not installed"`` if absent."""
    out: dict[str, str] = {}
    for name in names:
        try:
            out[name] = _dist_version(name)
        except PackageNotFoundError:
            out[name] = "not installed"
    return out


def git_commit(repo_dir: str | os.PathLike[str]) -> str:
    """The HEAD commit of the repository holding ``repo_dir``, never raising.

    Returns ``"unknown"`` outside a git work tree (or without git), else the full hash,
    with ``"+dirty"`` appended when ``git status`` reports changes, untracked files
    included: an untracked module changes what runs as surely as an edited one.
    """

    def git(*args: str) -> str | None:
        try:
            proc = subprocess.run(
                ["git", "-C", os.fspath(repo_dir), *args],
                capture_output=True,
                text=True,
                errors="replace",
                timeout=30,
                check=False,
                stdin=subprocess.DEVNULL,
                # git status may otherwise rewrite the index, racing a concurrent git process.
                env={**os.environ, "GIT_OPTIONAL_LOCKS": "0"},
            )
        except (OSError, subprocess.SubprocessError, ValueError):
            return None
        return proc.stdout if proc.returncode == 0 else None

    head = git("rev-parse", "--verify", "HEAD")
    commit = head.strip() if head else ""
    if not re.fullmatch(r"[0-9a-f]{40}|[0-9a-f]{64}", commit):
        return "unknown"
    status = git("status", "--porcelain")
    # If the state cannot be read, claiming a clean tree would be the unsafe answer.
    return commit if status == "" else commit + "+dirty"


def host_info() -> dict[str, str]:
    """What may differ between two identical runs: the `HOST_RECORD` contents."""
    return {
        "wall_clock_utc": datetime.now(UTC).isoformat(timespec="milliseconds"),
        "hostname": socket.gethostname(),
        "python": platform.python_version(),
        "platform": platform.platform(),
    }


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    raise TypeError(f"{type(obj).__name__} is not JSON serializable")


def _encode_metadata(record: str, metadata: Mapping[str, Any]) -> dict[str, str]:
    """str → str for an MCAP metadata record; keys sorted so equal dicts give equal bytes."""
    out: dict[str, str] = {}
    for key in sorted(metadata):
        if not isinstance(key, str) or not key:
            raise TypeError(f"metadata {record!r}: keys must be non-empty str, got {key!r}")
        value = metadata[key]
        if isinstance(value, str):
            if value.startswith("{"):
                raise ValueError(
                    f"metadata {record!r} key {key!r}: a str value may not begin with '{{' "
                    "(reserved for JSON-encoded dicts); pass the dict itself"
                )
            out[key] = value
        elif isinstance(value, Mapping):
            try:
                out[key] = json.dumps(
                    value,
                    sort_keys=True,
                    separators=(",", ":"),
                    ensure_ascii=False,
                    allow_nan=False,
                    default=_json_default,
                )
            except (TypeError, ValueError) as exc:
                raise type(exc)(f"metadata {record!r} key {key!r}: {exc}") from exc
        else:
            raise TypeError(
                f"metadata {record!r} key {key!r}: values must be str or dict, "
                f"got {type(value).__name__}"
            )
    return out


# --------------------------------------------------------------------------- writer


@dataclasses.dataclass(eq=False)
class _Slot:
    """Per-channel writer state, laid out for the hot path of `RunRecorder.write`."""

    channel_id: int
    plan: tuple[tuple[str, FieldKind], ...]
    names: frozenset[str]
    template: str
    ros1: struct.Struct  # the same message as ros1: the packed row [t, fields...]
    ros1_dtype: np.dtype
    last_ns: int = -1
    sequence: int = 0


def _check_ros1(channels: Sequence[Channel]) -> None:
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


def _numbers(value: Any) -> np.ndarray:
    """float64 array of `value`; strings refused as `RunRecorder.write` refuses them (numpy
    would parse "1.5")."""
    arr = np.asarray(value)
    if arr.dtype.kind in "USO" and arr.size:
        if arr.dtype.kind != "O" or any(isinstance(v, str | bytes) for v in arr.flat):
            raise TypeError("a str is not a number")
    return np.asarray(arr, dtype=np.float64)


def _ros1_dtype(plan: Sequence[tuple[str, FieldKind]]) -> np.dtype:
    parts: list[tuple[Any, ...]] = [("t", "<f8")]
    for name, kind in plan:
        if kind == SCALAR:
            parts.append((name, "<f8"))
        elif kind == INTEGER:
            parts.append((name, "<i8"))
        else:
            parts.append((name, "<f8", (kind,)))
    return np.dtype(parts)  # packed: numpy aligns nothing unless asked


def _template(plan: Sequence[tuple[str, FieldKind]]) -> str:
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


_INT64_MIN: Final = -(2**63)
_INT64_MAX: Final = 2**63 - 1


def _discard(stream: IO[bytes], tmp_path: str, owner_pid: int) -> None:
    # A forked child inherits this finalizer; it must not delete its parent's recording.
    if os.getpid() != owner_pid:
        return
    # Runs while an error is being handled: a second error here must not mask the first.
    try:
        stream.close()
    except OSError:
        pass
    try:
        os.unlink(tmp_path)
    except FileNotFoundError:
        pass


class RunRecorder:
    """Writes one run to an MCAP file, atomically.

    Args:
        path: the final file, e.g. ``results/runs/.../run.mcap``; parent directories are
            created. An existing file is replaced only on a successful `close`.
        channels: the channels; topics must be distinct.
        metadata: the deterministic `RUN_RECORD` (scenario, versions, commit): str → str or
            dict (stored as sorted compact JSON).
        host: the `HOST_RECORD`; ``None`` (default) collects `host_info` now. Pass a fixed
            mapping to make two runs' files byte-identical.
        nonfinite: ``"raise"`` (default) refuses NaN/Inf; ``"null"`` writes them as null.
        chunk_size: uncompressed bytes per zstd chunk.

    Use as a context manager, or call `close` (success) / `abort` (discard) yourself.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        channels: Sequence[Channel],
        metadata: Mapping[str, str | Mapping[str, Any]],
        *,
        host: Mapping[str, str | Mapping[str, Any]] | None = None,
        nonfinite: NonFinite = "raise",
        chunk_size: int = 1 << 20,
        encoding: Encoding = "json",
    ) -> None:
        if nonfinite not in ("raise", "null"):
            raise ValueError(f"nonfinite must be 'raise' or 'null', got {nonfinite!r}")
        if encoding not in ENCODINGS:
            raise ValueError(f"encoding must be one of {list(ENCODINGS)}, got {encoding!r}")
        self.encoding = encoding
        if encoding == "ros1":
            _check_ros1(channels)
        topics = [ch.topic for ch in channels]
        if len(set(topics)) != len(topics):
            raise ValueError(f"duplicate channel topics in {topics}")
        run_md = _encode_metadata(RUN_RECORD, metadata)
        host_md = _encode_metadata(HOST_RECORD, host_info() if host is None else host)

        self.path = Path(path)
        self._nonfinite = nonfinite
        self._closed = False
        self._slots: dict[str, _Slot] = {}

        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._tmp_path, fd = self._create_temp()
        self._stream = os.fdopen(fd, "wb")
        self._finalizer = weakref.finalize(
            self, _discard, self._stream, self._tmp_path, os.getpid()
        )
        try:
            # The same bytes as mcap.writer.Writer(..., ZSTD, enable_data_crcs=True), written
            # at a fraction of its per-message cost (tests/test_mcap_writer.py).
            self._writer = ChunkedWriter(self._stream, chunk_size=chunk_size)
            self._writer.start(profile="", library=f"{_FORMAT} {LIBRARY_IDENTIFIER}")
            self._writer.add_metadata(RUN_RECORD, run_md)
            self._writer.add_metadata(HOST_RECORD, host_md)
            for ch in channels:
                if encoding == "json":
                    schema_id = self._writer.register_schema(
                        name=ch.schema_name,
                        encoding="jsonschema",
                        data=json.dumps(ch.json_schema(), separators=(",", ":")).encode(),
                    )
                else:
                    schema_id = self._writer.register_schema(
                        name=ch.ros1_name, encoding="ros1msg", data=ch.ros1_schema().encode()
                    )
                ch_md = {"description": ch.description, "nonfinite": nonfinite}
                if ch.units:
                    ch_md["units"] = json.dumps(dict(ch.units), sort_keys=True)
                channel_id = self._writer.register_channel(
                    topic=ch.topic, message_encoding=encoding, schema_id=schema_id,
                    metadata=ch_md
                )
                plan = tuple(ch.fields.items())
                self._slots[ch.topic] = _Slot(
                    channel_id=channel_id,
                    plan=plan,
                    names=frozenset(ch.fields),
                    template=_template(plan),
                    ros1=struct.Struct("<d" + "".join(
                        "d" if k == SCALAR else "q" if k == INTEGER else "d" * k
                        for _, k in plan)),
                    ros1_dtype=_ros1_dtype(plan),
                )
        except BaseException:
            self.abort()
            raise

    def _create_temp(self) -> tuple[str, int]:
        # honours the umask (mkstemp would leave the result 0600)
        tmp, fd = create_temp(self.path, pattern=".{name}.tmp-{token}")
        return os.fspath(tmp), fd

    def __enter__(self) -> RunRecorder:
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()

    def write(self, topic: str, t: float, **fields: Any) -> None:
        """Record one message on ``topic`` at simulation time ``t`` [s].

        ``fields`` are exactly the channel's fields: vectors as numpy arrays or sequences of
        the declared length, scalars as numbers. A rejected call (ValueError naming the topic
        and field) writes nothing and leaves the recorder usable.
        """
        if self._closed:
            raise ValueError(f"{self.path}: recorder is closed; cannot write {topic!r}")
        slot = self._slot(topic, fields)

        t = float(t)
        if not math.isfinite(t):
            raise ValueError(f"{topic}: time t={t!r} is not finite")
        ns = round(t * 1e9)
        if ns < 0:
            raise ValueError(f"{topic}: time t={t!r} is negative (MCAP times are unsigned)")
        if ns <= slot.last_ns:
            raise ValueError(
                f"{topic}: time t={t!r} s does not increase (last message at "
                f"{slot.last_ns * 1e-9!r} s); MCAP log times must be monotonic"
            )

        values: list[Any] = [t]  # flat, in template order
        for name, kind in slot.plan:
            value = fields[name]
            try:
                if type(kind) is int:  # vectors first: they are the common case
                    arr = np.asarray(value, dtype=np.float64)
                    if arr.shape != (kind,):
                        raise ValueError(f"expected shape ({kind},), got {arr.shape}")
                    values.extend(arr.tolist())
                elif kind == SCALAR:
                    if isinstance(value, str | bytes):
                        raise TypeError("a str is not a number")
                    values.append(float(value))
                else:
                    i = operator.index(value)
                    if not _INT64_MIN <= i <= _INT64_MAX:
                        raise ValueError(f"{i} is outside the int64 range")
                    values.append(i)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"{topic}: field {name!r}: {exc}") from None
        # One sum detects any NaN/Inf (and, harmlessly, an overflow to inf) in one C call.
        finite = math.isfinite(sum(values))
        if self.encoding == "ros1":
            if not finite:
                if self._nonfinite == "raise":
                    self._encode_nonfinite(topic, slot, values)  # raises, naming the field
                # as JSON's null reads back: NaN, whatever the value was (Inf included)
                values = [v if type(v) is int or math.isfinite(v) else math.nan for v in values]
            data = slot.ros1.pack(*values)
        elif finite:
            data = (slot.template % tuple(values)).encode()
        else:
            data = self._encode_nonfinite(topic, slot, values).encode()

        self._writer.add_message(
            channel_id=slot.channel_id,
            log_time=ns,
            data=data,
            publish_time=ns,
            sequence=slot.sequence & 0xFFFFFFFF,
        )
        slot.last_ns = ns
        slot.sequence += 1

    def _slot(self, topic: str, fields: Mapping[str, Any]) -> _Slot:
        """The topic's writer state; refuses an unknown topic or a wrong set of fields."""
        slot = self._slots.get(topic)
        if slot is None:
            raise ValueError(f"unknown topic {topic!r}; channels are {sorted(self._slots)}")
        if fields.keys() != slot.names:
            missing = sorted(slot.names - fields.keys())
            extra = sorted(fields.keys() - slot.names)
            what = f"missing field(s) {missing}" if missing else f"unknown field(s) {extra}"
            raise ValueError(f"{topic}: {what}; expected {sorted(slot.names)}")
        return slot

    def write_rows(self, t: Any, topics: Mapping[str, Mapping[str, Any]]) -> None:
        """Record len(t) time steps at once: at each t[k] one message per topic, in the order
        of `topics`, exactly as the loop ``for k: for topic: write(topic, t[k], **row k)``
        would, and with the same bytes in the file (tests/test_recorder.py compares them).

        ``topics[topic][field]`` is an array with one row per time step: shape (K, n) for a
        vector field of length n, (K,) for a scalar field (integer fields: `write`). The call is
        checked before anything is written: a rejected call (ValueError naming the topic,
        the field and, for values, the time) writes nothing and leaves the recorder usable.
        """
        if self._closed:
            raise ValueError(f"{self.path}: recorder is closed; cannot write {list(topics)}")
        times = np.asarray(t, dtype=np.float64)
        if times.ndim != 1:
            raise ValueError(f"write_rows: t must be one-dimensional, got shape {times.shape}")
        K = times.shape[0]
        first = next(iter(topics), "write_rows")
        if K and topics:
            if not np.all(np.isfinite(times)):
                bad = float(times[~np.isfinite(times)][0])
                raise ValueError(f"{first}: time t={bad!r} is not finite")
            ns_arr = np.rint(times * 1e9)
            if ns_arr[0] < 0:
                raise ValueError(f"{first}: time t={float(times[0])!r} is negative "
                                 "(MCAP times are unsigned)")
            steps = np.diff(ns_arr)
            if np.any(steps <= 0):
                k = int(np.flatnonzero(steps <= 0)[0]) + 1
                raise ValueError(f"{first}: time t={float(times[k])!r} s does not "
                                 f"increase (last message at {float(times[k - 1])!r} s); MCAP log "
                                 "times must be monotonic")
        encoded: list[list[bytes]] = []
        slots: list[_Slot] = []
        for topic, fields in topics.items():
            slot = self._slot(topic, fields)
            if self.encoding == "json" and any(kind == INTEGER for _, kind in slot.plan):
                # rows pass through a float64 matrix, where integers above 2**53 would change
                raise ValueError(f"{topic}: write_rows does not take integer fields in JSON; "
                                 "use write")
            slots.append(slot)
            encode = self._encode_rows if self.encoding == "json" else self._encode_rows_ros1
            encoded.append(encode(topic, slot, times, fields))
        if K == 0 or not slots:
            return
        # write()'s round(t * 1e9): the same double product, rounded half to even
        ns = np.rint(times * 1e9).astype(np.int64)
        first_ns, last_ns = int(ns[0]), int(ns[-1])
        for topic, slot in zip(topics, slots, strict=True):
            if first_ns <= slot.last_ns:
                raise ValueError(f"{topic}: time t={float(times[0])!r} s does not increase "
                                 f"(last message at {slot.last_ns * 1e-9!r} s); MCAP log "
                                 "times must be monotonic")
        C = len(slots)
        channel_ids = np.tile([s.channel_id for s in slots], K)
        log_times = np.repeat(ns, C)
        datas = [b""] * (K * C)  # time-major: row k holds every topic's message at t[k]
        for j, enc in enumerate(encoded):
            datas[j::C] = enc
        sequences = ((np.arange(K, dtype=np.int64)[:, None]
                      + np.array([s.sequence for s in slots], dtype=np.int64)[None, :])
                     & 0xFFFFFFFF).reshape(-1)
        self._writer.add_message_arrays(channel_ids, log_times, datas, log_times, sequences)
        for s in slots:
            s.last_ns = last_ns
            s.sequence += K

    def _encode_rows(self, topic: str, slot: _Slot, times: np.ndarray,
                     fields: Mapping[str, Any]) -> list[bytes]:
        K = times.shape[0]
        columns = [times.reshape(K, 1)]
        for name, kind in slot.plan:
            try:
                arr = _numbers(fields[name])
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
        template = slot.template
        if finite.all():
            return [(template % tuple(r)).encode() for r in rows]
        return [(template % tuple(r) if ok else self._encode_nonfinite(topic, slot, r)).encode()
                for r, ok in zip(rows, finite.tolist(), strict=True)]

    def _encode_rows_ros1(self, topic: str, slot: _Slot, times: np.ndarray,
                          fields: Mapping[str, Any]) -> list[bytes]:
        K = times.shape[0]
        rows = np.empty(K, dtype=slot.ros1_dtype)
        rows["t"] = times
        bad = ~np.isfinite(times)
        for name, kind in slot.plan:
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
                    arr = _numbers(value)
            except (TypeError, ValueError, OverflowError) as exc:
                raise ValueError(f"{topic}: field {name!r}: {exc}") from None
            if arr.shape != want:
                raise ValueError(f"{topic}: field {name!r}: expected shape {want}, "
                                 f"got {arr.shape}")
            if kind != INTEGER:
                width = kind if type(kind) is int else 1
                bad |= ~np.isfinite(arr.reshape(K, width)).all(axis=1)
                if self._nonfinite == "null":  # as JSON's null reads back: NaN (Inf too)
                    arr = np.where(np.isfinite(arr), arr, np.nan)
            rows[name] = arr
        if self._nonfinite == "raise" and bad.any():
            k = int(np.flatnonzero(bad)[0])
            values = [float(times[k])]
            for name, kind in slot.plan:
                v = rows[name][k]
                values.extend(v.tolist() if type(kind) is int else [v.item()])
            self._encode_nonfinite(topic, slot, values)  # raises, naming the field
        buf = rows.tobytes()
        w = slot.ros1_dtype.itemsize
        return [buf[i:i + w] for i in range(0, K * w, w)]

    def _encode_nonfinite(self, topic: str, slot: _Slot, values: list[Any]) -> str:
        """The slow path: name the offending field, or write null for ``nonfinite="null"``."""
        t = values[0]
        msg: dict[str, Any] = {"t": t}
        pos = 1
        for name, kind in slot.plan:
            if isinstance(kind, int):
                vec = values[pos : pos + kind]
                pos += kind
                bad = [i for i, x in enumerate(vec) if not math.isfinite(x)]
                if bad and self._nonfinite == "raise":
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
                    if self._nonfinite == "raise":
                        raise ValueError(
                            f"{topic}: field {name!r} at t={t!r} is {x!r}; JSON has no "
                            "NaN/Inf (use nonfinite='null' to record it as null)"
                        )
                    x = None
                msg[name] = x
        return json.dumps(msg, separators=(",", ":"), allow_nan=False)

    def close(self) -> None:
        """Finish the file and move it to ``path``. Idempotent."""
        if self._closed:
            return
        try:
            self._writer.finish()
            self._stream.flush()
            os.fsync(self._stream.fileno())
            self._stream.close()
            os.replace(self._tmp_path, self.path)
        except BaseException:
            self.abort()
            raise
        self._closed = True
        self._finalizer.detach()
        _fsync_dir(self.path.parent)

    def abort(self) -> None:
        """Discard the recording: delete the temporary file; ``path`` is left as it was."""
        self._closed = True
        self._finalizer()  # runs _discard at most once


def _fsync_dir(directory: Path) -> None:
    # Makes the rename durable; not every platform or file system allows it.
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


# --------------------------------------------------------------------------- reader


def _check_envelope(path: Path, data: bytes) -> None:
    """Magic, footer, summary CRC and data-section CRC, checked on the raw bytes.

    The mcap reader checks neither the trailing magic nor the summary and data-section
    CRCs when seeking, so these are checked here; together with the chunk CRCs (checked by
    the reader) every byte of a file written by `RunRecorder` is covered.
    """
    size = len(data)
    if data[:8] != _MAGIC[:size]:
        raise RecordingError(f"{path}: not an MCAP file (bad magic)")
    if size < 2 * len(_MAGIC) + _DATA_END_SIZE + _FOOTER_SIZE:
        raise RecordingError(f"{path}: truncated MCAP file ({size} bytes)")
    if data[-8:] != _MAGIC:
        raise RecordingError(f"{path}: truncated MCAP file (no trailing magic)")
    footer = size - len(_MAGIC) - _FOOTER_SIZE
    opcode, length, summary_start, _offsets, summary_crc = struct.unpack_from(
        "<BQQQI", data, footer
    )
    if opcode != Opcode.FOOTER or length != _FOOTER_SIZE - 9:
        raise RecordingError(f"{path}: truncated MCAP file (no footer record)")
    if summary_start == 0:
        raise RecordingError(f"{path}: MCAP file has no summary section (not finished)")
    data_end = summary_start - _DATA_END_SIZE
    if not len(_MAGIC) <= data_end < footer:
        raise RecordingError(f"{path}: corrupted MCAP footer (summary offset out of range)")
    view = memoryview(data)
    # The summary CRC runs from the summary's start through the footer's offset fields.
    actual = zlib.crc32(view[summary_start : size - len(_MAGIC) - 4])
    if summary_crc != 0 and actual != summary_crc:
        raise RecordingError(f"{path}: corrupted MCAP file (summary CRC mismatch)")
    opcode, length, data_crc = struct.unpack_from("<BQI", data, data_end)
    if opcode != Opcode.DATA_END or length != 4:
        raise RecordingError(f"{path}: corrupted MCAP file (no data-end record before summary)")
    # A zero CRC means "not computed" in MCAP; the chunk CRCs still guard the messages then.
    if data_crc != 0 and zlib.crc32(view[:data_end]) != data_crc:
        raise RecordingError(f"{path}: corrupted MCAP file (data section CRC mismatch)")


def _open(path: str | os.PathLike[str]) -> tuple[Path, McapReader, Summary]:
    path = Path(path)
    data = path.read_bytes()  # a missing file stays a FileNotFoundError
    _check_envelope(path, data)
    try:
        reader = make_reader(io.BytesIO(data), validate_crcs=True)
        summary = reader.get_summary()
    except _DECODE_ERRORS as exc:
        raise RecordingError(f"{path}: unreadable MCAP summary ({_describe(exc)})") from exc
    if summary is None or summary.statistics is None:
        raise RecordingError(f"{path}: MCAP file has no summary statistics")
    stats = summary.statistics
    if stats.chunk_count != len(summary.chunk_indexes):
        raise RecordingError(
            f"{path}: {stats.chunk_count} chunks in the statistics, "
            f"{len(summary.chunk_indexes)} indexed"
        )
    return path, reader, summary


_ROS1_FIELD_RE: Final = re.compile(
    r"(float64|int64)(?:\[([1-9][0-9]*)\])? ([A-Za-z_][A-Za-z0-9_]*)")


def _ros1_layout(where: str, text: str) -> tuple[tuple[str, FieldKind], ...]:
    """The fields of a ros1msg definition as `Channel.ros1_schema` writes it."""
    fields: list[tuple[str, FieldKind]] = []
    for line in text.split("\n"):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        m = _ROS1_FIELD_RE.fullmatch(line)
        if m is None:
            raise RecordingError(f"{where}: unexpected ros1msg line {line!r}")
        ros_type, n, name = m.groups()
        if n is not None and ros_type != "float64":
            raise RecordingError(f"{where}: unexpected ros1msg line {line!r}")
        fields.append((name, int(n) if n else SCALAR if ros_type == "float64" else INTEGER))
    if not fields or fields[0] != ("t", SCALAR):
        raise RecordingError(f"{where}: unexpected schema (first field must be float64 t)")
    return tuple(fields[1:])


def _layout(path: Path, summary: Summary,
            channel_id: int) -> tuple[Encoding, tuple[tuple[str, FieldKind], ...]]:
    """The channel's encoding and fields in order, recovered from its schema."""
    channel = summary.channels[channel_id]
    schema = summary.schemas.get(channel.schema_id)
    where = f"{path}: topic {channel.topic!r}"
    if (schema is not None and schema.encoding == "ros1msg"
            and channel.message_encoding == "ros1"):
        try:
            text = schema.data.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise RecordingError(f"{where}: ros1msg schema is not UTF-8") from exc
        return "ros1", _ros1_layout(where, text)
    if schema is None or schema.encoding != "jsonschema" or channel.message_encoding != "json":
        raise RecordingError(f"{where}: neither a JSON channel with a jsonschema schema nor a "
                             "ros1 channel with a ros1msg schema")
    try:
        props = json.loads(schema.data)["properties"]
        if list(props)[:1] != ["t"] or props["t"]["type"] != "number":
            raise ValueError("first property must be the number 't'")
        layout: list[tuple[str, FieldKind]] = []
        for name, prop in list(props.items())[1:]:
            kind = prop["type"]
            if kind == "number":
                layout.append((name, SCALAR))
            elif kind == "integer":
                layout.append((name, INTEGER))
            elif kind == "array" and prop["items"]["type"] == "number":
                n = prop["maxItems"]
                if not isinstance(n, int) or n < 1 or prop["minItems"] != n:
                    raise ValueError(f"field {name!r}: not a fixed-length vector")
                layout.append((name, n))
            else:
                raise ValueError(f"field {name!r}: unsupported type {kind!r}")
    except (ValueError, KeyError, TypeError) as exc:
        raise RecordingError(f"{where}: unexpected schema ({exc})") from exc
    return "json", tuple(layout)


def _frame(
    where: str,
    encoding: Encoding,
    layout: tuple[tuple[str, FieldKind], ...],
    payloads: list[bytes],
    log_times: list[int],
) -> pd.DataFrame:
    if encoding == "ros1":
        columns = _ros1_columns(where, layout, payloads)
    else:
        columns = _json_columns(where, layout, payloads)
    t = columns["t"]
    count = t.shape[0]
    ns = np.array(log_times, dtype=np.int64)
    if count and (np.any(np.diff(ns) <= 0) or not np.isfinite(t).all()):
        raise RecordingError(f"{where}: message times do not increase strictly")
    if not np.array_equal(np.rint(t * 1e9), ns.astype(np.float64)):
        raise RecordingError(f"{where}: field t disagrees with the messages' log times")
    return pd.DataFrame(columns)


def _ros1_columns(where: str, layout: tuple[tuple[str, FieldKind], ...],
                  payloads: list[bytes]) -> dict[str, np.ndarray]:
    dtype = _ros1_dtype(layout)
    bad = [i for i, p in enumerate(payloads) if len(p) != dtype.itemsize]
    if bad:
        raise RecordingError(f"{where}: message {bad[0]} has {len(payloads[bad[0]])} bytes, "
                             f"the schema says {dtype.itemsize}")
    rows = np.frombuffer(b"".join(payloads), dtype=dtype)
    columns: dict[str, np.ndarray] = {"t": rows["t"].astype(np.float64)}
    for name, kind in layout:
        if type(kind) is int:
            block = rows[name].astype(np.float64).reshape(len(rows), kind)
            for i in range(kind):
                columns[f"{name}[{i + 1}]"] = block[:, i].copy()
        else:
            columns[name] = rows[name].astype(np.int64 if kind == INTEGER else np.float64)
    return columns


def _json_columns(where: str, layout: tuple[tuple[str, FieldKind], ...],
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


def read_run(
    path: str | os.PathLike[str], topics: Iterable[str] | None = None
) -> dict[str, pd.DataFrame]:
    """One DataFrame per topic (all, or those in ``topics``), in channel order.

    Columns: ``t`` [s], then each vector field expanded 1-based (``q[1]``, ``q[2]``, ...),
    scalar fields as named. Vectors and `SCALAR` fields are float64, `INTEGER` int64.
    ``df.attrs`` holds ``topic``, ``description`` and ``units``. The whole file is read
    into memory (about 85 B per message) to check its CRCs before any value is returned.

    Raises:
        RecordingError: truncated, corrupted or inconsistent file (message names the file).
        FileNotFoundError: no file at ``path``.
    """
    path, reader, summary = _open(path)
    stats = summary.statistics
    assert stats is not None  # checked by _open
    by_topic = {summary.channels[cid].topic: cid for cid in sorted(summary.channels)}
    if topics is None:
        wanted = list(by_topic.values())
    else:
        topics = list(topics)
        unknown = sorted(set(topics) - by_topic.keys())
        if unknown:
            raise RecordingError(f"{path}: no topic(s) {unknown}; has {sorted(by_topic)}")
        wanted = sorted({by_topic[topic] for topic in topics})
    layouts = {cid: _layout(path, summary, cid) for cid in wanted}
    payloads: dict[int, list[bytes]] = {cid: [] for cid in wanted}
    log_times: dict[int, list[int]] = {cid: [] for cid in wanted}

    try:
        # File order, not log-time order: it is the write order, and skips the library's heap.
        for _schema, channel, message in reader.iter_messages(
            topics=None if topics is None else [summary.channels[c].topic for c in wanted],
            log_time_order=False,
        ):
            payloads[channel.id].append(message.data)
            log_times[channel.id].append(message.log_time)
    except _DECODE_ERRORS as exc:
        raise RecordingError(f"{path}: corrupted MCAP data ({_describe(exc)})") from exc

    for cid in wanted:
        expected = stats.channel_message_counts.get(cid, 0)
        if len(payloads[cid]) != expected:
            raise RecordingError(
                f"{path}: topic {summary.channels[cid].topic!r} has {len(payloads[cid])} "
                f"messages, the summary says {expected}"
            )
    if topics is None and sum(map(len, payloads.values())) != stats.message_count:
        raise RecordingError(f"{path}: message count differs from the summary statistics")

    frames: dict[str, pd.DataFrame] = {}
    for cid in wanted:
        channel = summary.channels[cid]
        df = _frame(f"{path}: topic {channel.topic!r}", *layouts[cid], payloads[cid],
                    log_times[cid])
        units = channel.metadata.get("units")
        df.attrs = {
            "topic": channel.topic,
            "description": channel.metadata.get("description", ""),
            "units": json.loads(units) if units else {},
        }
        frames[channel.topic] = df
    return frames


def read_metadata(path: str | os.PathLike[str]) -> dict[str, dict[str, str | dict[str, Any]]]:
    """Metadata records by name (`RUN_RECORD`, `HOST_RECORD`), JSON values decoded to dicts.

    Raises:
        RecordingError: truncated or corrupted file, duplicate record names, bad JSON values.
    """
    path, reader, summary = _open(path)
    assert summary.statistics is not None
    out: dict[str, dict[str, str | dict[str, Any]]] = {}
    try:
        records = list(reader.iter_metadata())
    except _DECODE_ERRORS as exc:
        raise RecordingError(f"{path}: corrupted MCAP metadata ({_describe(exc)})") from exc
    if len(records) != summary.statistics.metadata_count:
        raise RecordingError(f"{path}: metadata count differs from the summary statistics")
    for record in records:
        if record.name in out:
            raise RecordingError(f"{path}: duplicate metadata record {record.name!r}")
        decoded: dict[str, str | dict[str, Any]] = {}
        for key, value in record.metadata.items():
            if value.startswith("{"):
                try:
                    decoded[key] = json.loads(value)
                except ValueError as exc:
                    raise RecordingError(
                        f"{path}: metadata {record.name!r} key {key!r} is not valid JSON"
                    ) from exc
            else:
                decoded[key] = value
        out[record.name] = decoded
    return out
