"""Writing a recording: `RunRecorder`, one run to one MCAP file, atomically.

    with RunRecorder(path, channels, metadata, encoding="json") as rec:
        rec.write("/joint_state", t, q=q, dq=dq)          # one message
        rec.write_rows(t, {"/joint_state": {"q": Q, "dq": DQ}})  # many, the same bytes

The file layout is described in `cosim.recording`; the message encodings in
`cosim.recording.json_encoding` and `cosim.recording.ros1_encoding`; the chunked MCAP
writer underneath in `cosim.recording.chunks`.
"""

from __future__ import annotations

import dataclasses
import json
import math
import operator
import os
import struct
import weakref
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import IO, Any, Final

import numpy as np
from mcap.writer import LIBRARY_IDENTIFIER

import cosim.recording.json_encoding as json_encoding
import cosim.recording.ros1_encoding as ros1_encoding
from cosim.recording.channel import (
    ENCODINGS,
    HOST_RECORD,
    INTEGER,
    RUN_RECORD,
    SCALAR,
    Channel,
    EncodedChannel,
    Encoding,
    FieldKind,
    NonFinite,
    ros1_dtype,
)
from cosim.recording.chunks import ChunkedWriter, fsync_dir
from cosim.recording.provenance import encode_metadata, host_info
from filerules import create_temp

_FORMAT: Final = "fxsmc.recorder/1"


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
        message_indexes: MCAP's per-chunk message indexes (default: on). 16 uncompressed
            bytes per message, a fifth of a ros1 run; `read_run` does not use them, but
            Foxglove's indexed reader (``@mcap/core``) refuses chunks without them.
        compression_level: zstd's; 1 (default) takes a third of level 3's time for a file
            0.6 % larger (float64 samples barely compress: level 15 is 1 % smaller).
        encoded: channels whose messages the caller encodes (`write_encoded`), registered
            after ``channels`` (whose ids stay 1, 2, ...), in the recording's encoding:
            Foxglove's types, `cosim.recording.robot`.
        attachments: (name, media type, data) written as MCAP attachments before any message.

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
        encoded: Sequence[EncodedChannel] = (),
        attachments: Sequence[tuple[str, str, bytes]] = (),
        message_indexes: bool = True,
        compression_level: int = 1,
    ) -> None:
        if nonfinite not in ("raise", "null"):
            raise ValueError(f"nonfinite must be 'raise' or 'null', got {nonfinite!r}")
        if encoding not in ENCODINGS:
            raise ValueError(f"encoding must be one of {list(ENCODINGS)}, got {encoding!r}")
        self.encoding = encoding
        if encoding == "ros1":
            ros1_encoding.check(channels)
        topics = [ch.topic for ch in channels] + [ch.topic for ch in encoded]
        if len(set(topics)) != len(topics):
            raise ValueError(f"duplicate channel topics in {topics}")
        run_md = encode_metadata(RUN_RECORD, metadata)
        host_md = encode_metadata(HOST_RECORD, host_info() if host is None else host)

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
            # mcap.writer.Writer's bytes (ZSTD, data CRCs, its index types and zstd level) at
            # a fraction of its per-message cost (tests/test_mcap_writer.py).
            self._writer = ChunkedWriter(self._stream, chunk_size=chunk_size,
                                         message_indexes=message_indexes,
                                         compression_level=compression_level)
            self._writer.start(profile="", library=f"{_FORMAT} {LIBRARY_IDENTIFIER}")
            self._writer.add_metadata(RUN_RECORD, run_md)
            self._writer.add_metadata(HOST_RECORD, host_md)
            for name, media_type, data in attachments:
                self._writer.add_attachment(name, media_type, bytes(data))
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
                    template=json_encoding.template(plan),
                    ros1=struct.Struct("<d" + "".join(
                        "d" if k == SCALAR else "q" if k == INTEGER else "d" * k
                        for _, k in plan)),
                    ros1_dtype=ros1_dtype(plan),
                )
            self._encoded: dict[str, list[int]] = {}  # topic -> [channel id, sequence, last ns]
            for enc in encoded:
                name, schema_encoding, data = enc.schema
                schema_id = self._writer.register_schema(name=name, encoding=schema_encoding,
                                                         data=data)
                channel_id = self._writer.register_channel(
                    topic=enc.topic, message_encoding=encoding, schema_id=schema_id,
                    metadata={"description": enc.description})
                self._encoded[enc.topic] = [channel_id, 0, -1]
        except BaseException:
            self.abort()
            raise

    def write_encoded(self, topic: str, log_times_ns: Sequence[int],
                      payloads: Sequence[bytes]) -> None:
        """Record messages already encoded for an `EncodedChannel` (log time = publish time,
        strictly increasing per channel, after any earlier call's)."""
        if self._closed:
            raise ValueError(f"{self.path}: recorder is closed; cannot write {topic!r}")
        state = self._encoded.get(topic)
        if state is None:
            raise ValueError(f"unknown encoded topic {topic!r}; have {sorted(self._encoded)}")
        ns = [int(v) for v in log_times_ns]
        previous = [state[2], *ns][:-1]
        if len(ns) != len(payloads) or any(b <= a for a, b in zip(previous, ns, strict=True)):
            raise ValueError(f"{topic}: need one payload per log time, times >= 0 increasing "
                             f"strictly after {state[2]} ns")
        if not ns:
            return
        channel_id, seq = state[0], state[1]
        self._writer.add_message_arrays(
            np.full(len(ns), channel_id), np.array(ns, dtype=np.uint64), list(payloads),
            np.array(ns, dtype=np.uint64), (np.arange(len(ns)) + seq) & 0xFFFFFFFF)
        state[1] += len(ns)
        state[2] = ns[-1]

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
                    # raises, naming the field
                    json_encoding.encode_nonfinite(topic, slot.plan, values, "raise")
                # as JSON's null reads back: NaN, whatever the value was (Inf included)
                values = [v if type(v) is int or math.isfinite(v) else math.nan for v in values]
            data = slot.ros1.pack(*values)
        elif finite:
            data = (slot.template % tuple(values)).encode()
        else:
            data = json_encoding.encode_nonfinite(topic, slot.plan, values,
                                                  self._nonfinite).encode()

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
            encoded.append(self._encode_rows(topic, slot, times, fields))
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
        """The payloads of len(times) messages of one topic in the recorder's encoding."""
        if self.encoding == "json":
            return json_encoding.encode_rows(topic, slot.plan, slot.template, times, fields,
                                             self._nonfinite)
        return ros1_encoding.encode_rows(topic, slot.plan, slot.ros1_dtype, times, fields,
                                         self._nonfinite)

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
        fsync_dir(self.path.parent)

    def abort(self) -> None:
        """Discard the recording: delete the temporary file; ``path`` is left as it was."""
        self._closed = True
        self._finalizer()  # runs _discard at most once
