"""Reading a recording: `read_run` (one DataFrame per topic) and `read_metadata`.

Every byte of the file is checked before a value is returned: the magic, the footer, the
summary and data-section CRCs here, the chunk CRCs by the mcap reader. A truncated, damaged
or foreign file is a `RecordingError` naming the file.
"""

from __future__ import annotations

import io
import json
import os
import struct
import zlib
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

import numpy as np
import zstandard
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import McapReader, make_reader
from mcap.summary import Summary

import cosim.recording.chunk_reader as chunk_reader
import cosim.recording.json_encoding as json_encoding
import cosim.recording.ros1_encoding as ros1_encoding
from cosim.recording.channel import Encoding, FieldKind, RecordingError, ros1_dtype
from cosim.recording.foxglove import SCHEMA_NAMES as ROBOT_SCHEMA_NAMES

if TYPE_CHECKING:  # pandas is imported when a file is read: writing a run does not need it
    import pandas as pd

_MAGIC: Final = b"\x89MCAP0\r\n"
_FOOTER_SIZE: Final = 1 + 8 + 8 + 8 + 4  # opcode, length, summary_start, offset_start, crc
_DATA_END_SIZE: Final = 1 + 8 + 4  # opcode, length, data_section_crc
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
    path, reader, summary, _data = _open_data(path)
    return path, reader, summary


def _open_data(path: str | os.PathLike[str]) -> tuple[Path, McapReader, Summary, bytes]:
    """`_open`, and the file's bytes (checked)."""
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
    return path, reader, summary, data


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
        return "ros1", ros1_encoding.layout(where, text)
    if schema is None or schema.encoding != "jsonschema" or channel.message_encoding != "json":
        raise RecordingError(f"{where}: neither a JSON channel with a jsonschema schema nor a "
                             "ros1 channel with a ros1msg schema")
    return "json", json_encoding.layout(where, schema.data)


def _columns(where: str, encoding: Encoding, layout: tuple[tuple[str, FieldKind], ...],
             got: chunk_reader.Messages) -> dict[str, np.ndarray]:
    """The columns of one channel's messages read by `chunk_reader` (ros1: no per-message
    Python object; JSON: one parse of all payloads)."""
    if encoding == "json":
        return json_encoding.columns(where, layout, got.payloads())
    dtype = ros1_dtype(layout)
    bad = np.flatnonzero(got.sizes != dtype.itemsize)
    if bad.size:
        raise RecordingError(f"{where}: message {int(bad[0])} has {int(got.sizes[bad[0]])} "
                             f"bytes, the schema says {dtype.itemsize}")
    return ros1_encoding.columns_of_rows(layout, got.rows(dtype))


def _frame(
    where: str,
    encoding: Encoding,
    layout: tuple[tuple[str, FieldKind], ...],
    payloads: list[bytes] | dict[str, np.ndarray],
    log_times: list[int] | np.ndarray,
) -> pd.DataFrame:
    if isinstance(payloads, dict):  # columns already (the chunk reader's)
        columns = payloads
    elif encoding == "ros1":
        columns = ros1_encoding.columns(where, layout, payloads)
    else:
        columns = json_encoding.columns(where, layout, payloads)
    t = columns["t"]
    count = t.shape[0]
    ns = np.array(log_times, dtype=np.int64)
    if count and (np.any(np.diff(ns) <= 0) or not np.isfinite(t).all()):
        raise RecordingError(f"{where}: message times do not increase strictly")
    if not np.array_equal(np.rint(t * 1e9), ns.astype(np.float64)):
        raise RecordingError(f"{where}: field t disagrees with the messages' log times")
    import pandas as pd

    return pd.DataFrame(columns)

def _is_robot_channel(summary: Summary, channel_id: int) -> bool:
    schema = summary.schemas.get(summary.channels[channel_id].schema_id)
    return schema is not None and schema.name in ROBOT_SCHEMA_NAMES


def _read_chunks(path: Path, data: bytes, summary: Summary, wanted: list[int],
                 layouts: dict) -> tuple[dict[int, Any], dict[int, Any]]:
    """The wanted channels' columns and log times via `chunk_reader`; every channel's
    message count checked against the statistics."""
    stats = summary.statistics
    assert stats is not None
    try:
        got, counts = chunk_reader.messages(path, data, summary, wanted)
    except _DECODE_ERRORS as exc:
        raise RecordingError(f"{path}: corrupted MCAP data ({_describe(exc)})") from exc
    for cid in sorted(set(counts) | set(stats.channel_message_counts)):
        expected = stats.channel_message_counts.get(cid, 0)
        if counts.get(cid, 0) != expected:
            topic = summary.channels[cid].topic if cid in summary.channels else cid
            raise RecordingError(f"{path}: topic {topic!r} has {counts.get(cid, 0)} "
                                 f"messages, the summary says {expected}")
    if sum(counts.values()) != stats.message_count:
        raise RecordingError(f"{path}: message count differs from the summary statistics")
    columns = {cid: _columns(f"{path}: topic {summary.channels[cid].topic!r}",
                             *layouts[cid], got[cid]) for cid in wanted}
    return columns, {cid: got[cid].log_times for cid in wanted}


def _read_messages(path: Path, reader: McapReader, summary: Summary, topics, wanted):
    """The wanted channels' payloads and log times through the mcap library's reader."""
    stats = summary.statistics
    assert stats is not None
    payloads: dict[int, list[bytes]] = {cid: [] for cid in wanted}
    log_times: dict[int, list[int]] = {cid: [] for cid in wanted}
    try:
        # File order, not log-time order: it is the write order, and skips the library's heap.
        for _schema, channel, message in reader.iter_messages(
            topics=None if topics is None else [summary.channels[c].topic for c in wanted],
            log_time_order=False,
        ):
            got = payloads.get(channel.id)
            if got is None:  # a robot channel
                continue
            got.append(message.data)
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
    robot = sum(stats.channel_message_counts.get(cid, 0) for cid in summary.channels
                if _is_robot_channel(summary, cid))
    if topics is None and sum(map(len, payloads.values())) + robot != stats.message_count:
        raise RecordingError(f"{path}: message count differs from the summary statistics")
    return payloads, log_times


def read_run(
    path: str | os.PathLike[str], topics: Iterable[str] | None = None
) -> dict[str, pd.DataFrame]:
    """One DataFrame per numeric topic (all, or those in ``topics``), in channel order.

    The robot channels in Foxglove's types (`cosim.recording.robot`) are skipped here.

    Columns: ``t`` [s], then each vector field expanded 1-based (``q[1]``, ``q[2]``, ...),
    scalar fields as named. Vectors and `SCALAR` fields are float64, `INTEGER` int64.
    ``df.attrs`` holds ``topic``, ``description`` and ``units``. The whole file is read
    into memory (about 85 B per message) to check its CRCs before any value is returned.

    Raises:
        RecordingError: truncated, corrupted or inconsistent file (message names the file).
        FileNotFoundError: no file at ``path``.
    """
    path, reader, summary, data = _open_data(path)
    stats = summary.statistics
    assert stats is not None  # checked by _open
    # Foxglove's robot channels (frames, scene, URDF) are not DataFrames: `cosim.recording.robot`
    by_topic = {summary.channels[cid].topic: cid for cid in sorted(summary.channels)
                if not _is_robot_channel(summary, cid)}
    if topics is None:
        wanted = list(by_topic.values())
    else:
        topics = list(topics)
        unknown = sorted(set(topics) - by_topic.keys())
        if unknown:
            raise RecordingError(f"{path}: no topic(s) {unknown}; has {sorted(by_topic)}")
        wanted = sorted({by_topic[topic] for topic in topics})
    layouts = {cid: _layout(path, summary, cid) for cid in wanted}
    if chunk_reader.usable(summary):
        payloads, log_times = _read_chunks(path, data, summary, wanted, layouts)
    else:  # a file this project did not write (e.g. lz4 chunks): the mcap library
        payloads, log_times = _read_messages(path, reader, summary, topics, wanted)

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
