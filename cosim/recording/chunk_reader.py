"""The messages of a recording, read chunk by chunk with numpy (the reader underneath
`read_run` and `read_frames`).

    messages(path, data, summary, channel_ids) -> {channel id: Messages}

Each zstd chunk is decompressed once and its CRC checked; its records are walked by their
length fields (one `struct` call per record); what follows is numpy: the message headers are
gathered at once, and a fixed-size ros1 channel's payloads become one structured array
(`Messages.rows`) without a Python object per message. The checks are those of the mcap
library's reader with ``validate_crcs=True``, plus: every record in a chunk is a schema,
channel or message record, the records fill the chunk exactly, and every message's channel
is in the summary. The caller compares the counts with the summary statistics.

`usable(summary)` says whether this reader applies (chunked, every chunk zstd or
uncompressed); `cosim.recording.reader` falls back to the mcap library otherwise.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import zstandard
from mcap.opcode import Opcode
from mcap.summary import Summary

from cosim.recording.channel import RecordingError

_CHUNK_HEAD = struct.Struct("<QQQI")  # message start, end time, uncompressed size and CRC
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
_MSG_FIXED = 2 + 4 + 8 + 8  # channel, sequence, log time, publish time
_IN_CHUNK = (Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE)
# a message record's head: opcode, record length, channel, sequence, log and publish time
_HEAD = np.dtype([("op", "u1"), ("length", "<u8"), ("channel", "<u2"), ("sequence", "<u4"),
                  ("log_time", "<u8"), ("publish_time", "<u8")])


@dataclass
class Messages:
    """One channel's messages in file order: their log times (ns) and payloads, as slices
    of `raw` (`payloads`) or, for fixed-size payloads, as rows of a dtype (`rows`)."""

    raw: bytes  # every chunk's records one after the other
    starts: np.ndarray  # int64 offsets of the payloads in `raw`
    sizes: np.ndarray  # int64 payload sizes
    log_times: np.ndarray  # int64 ns

    def __len__(self) -> int:
        return int(self.starts.shape[0])

    def payloads(self) -> list[bytes]:
        raw = self.raw
        return [raw[s:s + n] for s, n in zip(self.starts.tolist(), self.sizes.tolist(),
                                             strict=True)]

    def rows(self, dtype: np.dtype) -> np.ndarray:
        """The payloads as one structured array (every payload must be dtype.itemsize)."""
        if self.starts.size and int((self.starts + dtype.itemsize).max()) > len(self.raw):
            raise RecordingError("a message runs past its chunk")
        return _rows_at(self.raw, self.starts, dtype)


def usable(summary: Summary) -> bool:
    return bool(summary.chunk_indexes) and all(
        ci.compression in ("zstd", "") for ci in summary.chunk_indexes)


def _chunk_records(path: Path, data: bytes, offset: int, length: int) -> bytes:
    """The uncompressed records of the chunk record at `offset` (CRC checked)."""
    end = offset + length
    if data[offset] != Opcode.CHUNK or offset + 9 + _CHUNK_HEAD.size + 4 > end:
        raise RecordingError(f"{path}: corrupted MCAP data (no chunk at offset {offset})")
    (body_len,) = _U64.unpack_from(data, offset + 1)
    if offset + 9 + body_len != end:
        raise RecordingError(f"{path}: corrupted MCAP data (chunk length at offset {offset})")
    pos = offset + 9
    _t0, _t1, size, crc = _CHUNK_HEAD.unpack_from(data, pos)
    pos += _CHUNK_HEAD.size
    (n,) = _U32.unpack_from(data, pos)
    compression = data[pos + 4:pos + 4 + n].decode("utf-8", "replace")
    pos += 4 + n
    (m,) = _U64.unpack_from(data, pos)
    pos += 8
    if pos + m != end:
        raise RecordingError(f"{path}: corrupted MCAP data (chunk records at offset {offset})")
    body = data[pos:end]
    try:
        if compression == "zstd":
            raw = zstandard.ZstdDecompressor().decompress(body, max_output_size=size)
        elif compression == "":
            raw = body
        else:
            raise RecordingError(f"{path}: unsupported chunk compression {compression!r}")
    except zstandard.ZstdError as exc:
        raise RecordingError(f"{path}: corrupted MCAP data (zstd: {exc})") from exc
    if len(raw) != size:
        raise RecordingError(f"{path}: corrupted MCAP data (chunk at offset {offset} holds "
                             f"{len(raw)} bytes, its header says {size})")
    if crc != 0 and zlib.crc32(raw) != crc:
        raise RecordingError(f"{path}: corrupted MCAP data (chunk CRC mismatch at offset "
                             f"{offset})")
    return raw


def _step(path: Path, raw: bytes, pos: int) -> tuple[int, int]:
    """(opcode, length) of the record at `pos`, checked."""
    if pos + 9 > len(raw):
        raise RecordingError(f"{path}: corrupted MCAP data (a record is cut off)")
    op = raw[pos]
    if op not in _IN_CHUNK:
        raise RecordingError(f"{path}: corrupted MCAP data (record opcode {op:#x} in a chunk)")
    return op, _U64.unpack_from(raw, pos + 1)[0]


def _u64_at(windows: np.ndarray, at: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(windows[at]).view("<u8").reshape(-1)


_SAMPLE = 16  # records stepped in Python before a repeating pattern is looked for


def _walk(path: Path, raw: bytes) -> np.ndarray:
    """The offsets of the message records in one chunk's records.

    The records are followed by their length fields. Where a few records repeat a pattern
    (the numeric channels' messages at one time step, each of a fixed size), the pattern is
    assumed for the rest of the chunk and checked at once with numpy at every position it
    gives: opcode and length of every record, so each offset is where the chain of lengths
    leads; the walk goes on record by record from the first position that differs."""
    end = len(raw)
    buf = np.frombuffer(raw, dtype=np.uint8)
    windows = np.lib.stride_tricks.sliding_window_view(buf, 8) if end >= 8 else None
    parts: list[np.ndarray] = []
    pos = 0
    while pos < end:
        sample: list[tuple[int, int, int]] = []
        p = pos
        while p < end and len(sample) < _SAMPLE:
            op, length = _step(path, raw, p)
            sample.append((p, op, length))
            p += 9 + length
        period = next((k for k in range(1, len(sample) // 2 + 1)
                       if all(sample[i][1:] == sample[i + k][1:]
                              for i in range(len(sample) - k))), None)
        accepted = 0
        if period is not None and len(sample) == _SAMPLE and windows is not None:
            rel = np.array([q - pos for q, _, _ in sample[:period]], dtype=np.int64)
            size = int(rel[-1]) + 9 + sample[period - 1][2]
            count = (end - pos) // size
            at = pos + np.arange(count, dtype=np.int64)[:, None] * size + rel[None, :]
            ops = np.array([op for _, op, _ in sample[:period]], dtype=np.uint8)
            lens = np.array([n for _, _, n in sample[:period]], dtype=np.uint64)
            ok = ((buf[at] == ops) & (_u64_at(windows, (at + 1).reshape(-1)).reshape(
                at.shape) == lens)).all(axis=1)
            bad = np.flatnonzero(~ok)
            accepted = int(bad[0]) if bad.size else count
            if accepted:
                keep = at[:accepted].reshape(-1)
                parts.append(keep[np.tile(ops == Opcode.MESSAGE, accepted)])
                pos += accepted * size
        if not accepted:  # no pattern: the sampled records as they are
            parts.append(np.array([q for q, op, _ in sample if op == Opcode.MESSAGE],
                                  dtype=np.int64))
            pos = p
    if pos != end:
        raise RecordingError(f"{path}: corrupted MCAP data (a record runs past its chunk)")
    return np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64)


def _rows_at(raw: bytes, starts: np.ndarray, dtype: np.dtype) -> np.ndarray:
    """The `dtype.itemsize` bytes at each of `starts` (in range), as one array of dtype."""
    if not starts.size:
        return np.zeros(0, dtype=dtype)
    windows = np.lib.stride_tricks.sliding_window_view(
        np.frombuffer(raw, dtype=np.uint8), dtype.itemsize)
    return np.ascontiguousarray(windows[starts]).reshape(-1).view(dtype)


def messages(path: Path, data: bytes, summary: Summary,
             channel_ids: Iterable[int]) -> tuple[dict[int, Messages], dict[int, int]]:
    """({channel id: its messages} for `channel_ids`, {channel id: message count} for every
    channel with messages), from the chunks in file order."""
    raws: list[bytes] = []
    offsets: list[np.ndarray] = []
    base = 0
    for ci in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
        if not 0 < ci.chunk_start_offset < len(data) - ci.chunk_length:
            raise RecordingError(f"{path}: corrupted MCAP chunk index (offset out of range)")
        raw = _chunk_records(path, data, ci.chunk_start_offset, ci.chunk_length)
        offsets.append(_walk(path, raw) + base)
        raws.append(raw)
        base += len(raw)
    joined = b"".join(raws)
    pos = np.concatenate(offsets) if offsets else np.zeros(0, dtype=np.int64)
    w = _HEAD.itemsize
    if pos.size and int(pos[-1]) + w > len(joined):
        raise RecordingError(f"{path}: corrupted MCAP data (a message record is cut off)")
    head = _rows_at(joined, pos, _HEAD)
    length = head["length"].astype(np.int64)
    if np.any(head["length"] < _MSG_FIXED) or np.any(pos + 9 + length > len(joined)):
        raise RecordingError(f"{path}: corrupted MCAP data (a message record's length)")
    channel = head["channel"].astype(np.int64)
    log_time = head["log_time"]
    if log_time.size and int(log_time.max()) > np.iinfo(np.int64).max:
        raise RecordingError(f"{path}: message log time beyond the int64 range")
    log_time = log_time.astype(np.int64)
    known = np.array(sorted(summary.channels), dtype=np.int64)
    if not np.isin(channel, known).all():
        bad = int(channel[~np.isin(channel, known)][0])
        raise RecordingError(f"{path}: corrupted MCAP data (a message on unknown channel "
                             f"{bad})")
    ids, counts = np.unique(channel, return_counts=True)
    out = {}
    for cid in channel_ids:
        mask = channel == cid
        out[cid] = Messages(joined, pos[mask] + 9 + _MSG_FIXED, length[mask] - _MSG_FIXED,
                            log_time[mask])
    return out, {int(i): int(c) for i, c in zip(ids, counts, strict=True)}
