"""An MCAP writer whose message path is cheap enough for 100,000+ messages per run.

`mcap.writer.Writer` builds every message through a `Message` dataclass, a `RecordBuilder`
with one `struct.pack` per field and a `MessageIndex` tuple list: about 10 µs per message,
more than the whole simulated step it records. `ChunkedWriter` writes the same file layout
(it is meant to be byte-for-byte what `Writer(stream, chunk_size, CompressionType.ZSTD,
enable_data_crcs=True)` writes for the same calls; tests/test_mcap_writer.py compares the
two), but packs a message record with one `struct.pack` into a list of byte strings, keeps
the per-chunk message indexes as flat integer lists, and joins a chunk once when it is
finished. The structural records (header, schemas, channels, metadata, chunk, indexes,
statistics, summary offsets, footer) are written with `mcap.records`, as `Writer` does.

Layout, as `Writer` makes it (MCAP spec, https://mcap.dev/spec):
    magic, Header, Metadata records (each indexed), then chunks. The first chunk starts with
    the Schema and Channel records (registered before any message), then Message records in
    the order they were added. A chunk is closed as soon as its uncompressed size exceeds
    `chunk_size` after a record was added; after it come one MessageIndex per channel in the
    order of the channel's first message in that chunk. DataEnd (with the CRC of everything
    before it), summary (schemas, channels, statistics, chunk indexes, attachment indexes,
    metadata indexes), summary offsets, Footer (summary CRC), magic.
"""

from __future__ import annotations

import os
import struct
import zlib
from collections import defaultdict
from typing import IO

import numpy as np
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

MAGIC = b"\x89MCAP0\r\n"
_MESSAGE_HEAD = struct.Struct("<BQHIQQ")  # opcode, record length, channel, sequence, times
_MESSAGE_FIXED = 2 + 4 + 8 + 8  # the record's fields before the data
_MESSAGE_HEAD_SIZE = _MESSAGE_HEAD.size
_HEAD_DTYPE = np.dtype([("op", "u1"), ("length", "<u8"), ("channel", "<u2"),
                        ("sequence", "<u4"), ("log_time", "<u8"), ("publish_time", "<u8")])
assert _HEAD_DTYPE.itemsize == _MESSAGE_HEAD_SIZE  # packed, as the record is


def _in_first_order(ids: np.ndarray) -> list[int]:
    """The distinct values of `ids` in the order of their first occurrence."""
    values, first = np.unique(ids, return_index=True)
    return [int(v) for v in values[np.argsort(first)]]


class ChunkedWriter:
    """zstd-chunked MCAP with message indexes, statistics, summary and all CRCs.

    stream: a binary stream opened for writing at its start (`tell()` must work).
    chunk_size: uncompressed bytes after which a chunk is closed.
    message_indexes: write a MessageIndex record per channel after each chunk (as `Writer`
        with `IndexType.ALL`); without them (`IndexType.ALL & ~IndexType.MESSAGE`) a file is
        smaller by 16 bytes per message, uncompressed, and readers decode whole chunks.
    compression_level: zstd's level; 3 (zstd's default, and `Writer`'s) or any other.
    Call `start`, then `add_metadata` / `register_schema` / `register_channel` (before the
    first message, as `cosim.recording` does), `add_message` or `add_messages`, `finish`.
    """

    def __init__(self, stream: IO[bytes], *, chunk_size: int = 1 << 20,
                 message_indexes: bool = True, compression_level: int = 3) -> None:
        self._stream = stream
        self._compressor = zstandard.ZstdCompressor(level=compression_level)
        self._message_indexes = bool(message_indexes)
        self._chunk_size = int(chunk_size)
        self._data_crc = 0
        self._schemas: list[Schema] = []
        self._channels: list[Channel] = []
        self._chunk_indexes: list[ChunkIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._attachment_indexes: list[AttachmentIndex] = []
        self._counts: dict[int, int] = defaultdict(int)
        self._message_count = 0
        self._start_time = 0
        self._end_time = 0
        self._chunk_count = 0
        self._new_chunk()

    # -- the data section --------------------------------------------------------------
    def _write(self, data: bytes) -> None:
        self._data_crc = zlib.crc32(data, self._data_crc)
        self._stream.write(data)

    def _records(self, *records) -> bytes:
        b = RecordBuilder()
        for r in records:
            r.write(b)
        return b.end()

    def start(self, profile: str = "", library: str = "") -> None:
        self._write(MAGIC)
        self._write(self._records(Header(profile, library)))

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        offset = self._stream.tell()
        record = self._records(Metadata(name=name, metadata=data))
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=len(record),
                                                    name=name))
        self._write(record)

    def add_attachment(self, name: str, media_type: str, data: bytes, log_time: int = 0,
                       create_time: int = 0) -> None:
        """An Attachment record in the data section (outside any chunk), indexed in the
        summary, as `mcap.writer.Writer.add_attachment` writes it."""
        offset = self._stream.tell()
        record = self._records(Attachment(create_time=create_time, log_time=log_time,
                                          name=name, media_type=media_type, data=data))
        self._attachment_indexes.append(AttachmentIndex(
            offset=offset, length=len(record), create_time=create_time, log_time=log_time,
            data_size=len(data), name=name, media_type=media_type))
        self._write(record)

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        schema = Schema(id=len(self._schemas) + 1, data=data, encoding=encoding, name=name)
        self._schemas.append(schema)
        self._add_structural(self._records(schema))
        return schema.id

    def register_channel(self, topic: str, message_encoding: str, schema_id: int,
                         metadata: dict[str, str]) -> int:
        channel = Channel(id=len(self._channels) + 1, topic=topic,
                          message_encoding=message_encoding, schema_id=schema_id,
                          metadata=dict(metadata))
        self._channels.append(channel)
        self._add_structural(self._records(channel))
        return channel.id

    def _add_structural(self, record: bytes) -> None:
        self._parts.append(record)
        self._size += len(record)
        if self._size > self._chunk_size:
            self._finish_chunk()

    def _new_chunk(self) -> None:
        self._parts: list[bytes] = []
        self._size = 0
        # channel -> pieces of its message index, each a flat [log_time, offset, ...] list
        # (add_messages) or uint64 array (add_message_arrays); channels in first-message order
        self._index: dict[int, list] = {}
        self._chunk_messages = 0
        self._chunk_start = 0
        self._chunk_end = 0

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int,
                    sequence: int = 0) -> None:
        self.add_messages([channel_id], [log_time], [data], [publish_time], [sequence])

    def add_messages(self, channel_ids, log_times, datas, publish_times, sequences) -> None:
        """Add messages in order; the arguments are equally long sequences of Python ints
        (and bytes for `datas`)."""
        pack = _MESSAGE_HEAD.pack
        op = Opcode.MESSAGE
        counts = self._counts
        for ch, lt, d, pt, seq in zip(channel_ids, log_times, datas, publish_times, sequences,
                                      strict=True):
            if self._message_count == 0:
                self._start_time = lt
            elif lt < self._start_time:
                self._start_time = lt
            if lt > self._end_time:
                self._end_time = lt
            counts[ch] += 1
            self._message_count += 1
            if self._chunk_messages == 0:
                self._chunk_start = lt
                self._chunk_end = lt
            else:
                if lt < self._chunk_start:
                    self._chunk_start = lt
                if lt > self._chunk_end:
                    self._chunk_end = lt
            pieces = self._index.get(ch)
            if pieces is None:
                pieces = self._index[ch] = [[]]
            tail = pieces[-1]
            if type(tail) is not list:
                tail = []
                pieces.append(tail)
            tail.append(lt)
            tail.append(self._size)
            self._chunk_messages += 1
            self._parts.append(pack(op, _MESSAGE_FIXED + len(d), ch, seq, lt, pt))
            self._parts.append(d)
            self._size += _MESSAGE_HEAD_SIZE + len(d)
            if self._size > self._chunk_size:
                self._finish_chunk()

    def add_message_arrays(self, channel_ids, log_times, datas: list[bytes], publish_times,
                           sequences) -> None:
        """`add_messages` for many messages at once: the same file, with the per-message work
        (record headers, message indexes, chunk boundaries, statistics) done by numpy.

        channel_ids, log_times, publish_times, sequences: integer arrays of len(datas).
        """
        n = len(datas)
        if n == 0:
            return
        ch = np.asarray(channel_ids, dtype=np.int64)
        lt = np.asarray(log_times, dtype=np.uint64)
        pt = np.asarray(publish_times, dtype=np.uint64)
        seq = np.asarray(sequences, dtype=np.uint32)
        if not ch.shape == lt.shape == pt.shape == seq.shape == (n,):
            raise ValueError(f"add_message_arrays: {n} messages but arrays of shapes "
                             f"{ch.shape}, {lt.shape}, {pt.shape}, {seq.shape}")
        lens = np.fromiter(map(len, datas), dtype=np.int64, count=n)
        sizes = lens + _MESSAGE_HEAD_SIZE
        head = np.empty(n, dtype=_HEAD_DTYPE)
        head["op"] = Opcode.MESSAGE
        head["length"] = lens + _MESSAGE_FIXED
        head["channel"] = ch
        head["sequence"] = seq
        head["log_time"] = lt
        head["publish_time"] = pt
        hb = head.tobytes()
        w = _MESSAGE_HEAD_SIZE
        heads = [hb[i:i + w] for i in range(0, w * n, w)]

        lo_t, hi_t = int(lt.min()), int(lt.max())
        self._start_time = lo_t if self._message_count == 0 else min(self._start_time, lo_t)
        self._end_time = max(self._end_time, hi_t)
        self._message_count += n
        counts = np.bincount(ch)
        for c in _in_first_order(ch):
            self._counts[c] += int(counts[c])

        total = np.cumsum(sizes)  # bytes up to and including message i, from this call's start
        lo, base = 0, 0
        while lo < n:
            # the chunk closes after the first message that takes it over chunk_size
            limit = self._chunk_size - self._size + base
            hi = max(int(np.searchsorted(total, limit, side="right")), lo)
            end = min(hi, n - 1) + 1
            seg = slice(lo, end)
            seg_lt = lt[seg]
            offsets = (self._size - base + total[seg] - sizes[seg]).astype(np.uint64)
            a, b = int(seg_lt.min()), int(seg_lt.max())
            if self._chunk_messages == 0:
                self._chunk_start, self._chunk_end = a, b
            else:
                self._chunk_start = min(self._chunk_start, a)
                self._chunk_end = max(self._chunk_end, b)
            self._chunk_messages += end - lo
            seg_ch = ch[seg]
            for c in (_in_first_order(seg_ch) if self._message_indexes else ()):
                mask = seg_ch == c
                pairs = np.empty((int(mask.sum()), 2), dtype=np.uint64)
                pairs[:, 0] = seg_lt[mask]
                pairs[:, 1] = offsets[mask]
                self._index.setdefault(c, []).append(pairs.reshape(-1))
            parts: list[bytes] = [b""] * (2 * (end - lo))
            parts[0::2] = heads[seg]
            parts[1::2] = datas[seg]
            self._parts.extend(parts)
            self._size += int(total[end - 1]) - base
            base, lo = int(total[end - 1]), end
            if self._size > self._chunk_size:
                self._finish_chunk()

    def _finish_chunk(self) -> None:
        if self._chunk_messages == 0:
            return
        self._chunk_count += 1
        raw = b"".join(self._parts)
        compressed = self._compressor.compress(raw)
        chunk = Chunk(compression="zstd", data=compressed,
                      message_start_time=self._chunk_start, message_end_time=self._chunk_end,
                      uncompressed_crc=zlib.crc32(raw), uncompressed_size=len(raw))
        chunk_offset = self._stream.tell()
        chunk_record = self._records(chunk)
        self._write(chunk_record)
        index = ChunkIndex(
            message_start_time=self._chunk_start, message_end_time=self._chunk_end,
            chunk_start_offset=chunk_offset, chunk_length=len(chunk_record),
            message_index_offsets={}, message_index_length=0, compression="zstd",
            compressed_size=len(compressed), uncompressed_size=len(raw))
        start = self._stream.tell()
        pieces = []
        pos = 0
        for ch, flats in (self._index.items() if self._message_indexes else ()):
            index.message_index_offsets[ch] = start + pos
            body = b"".join(struct.pack(f"<{len(f)}Q", *f) if type(f) is list
                            else f.astype("<u8").tobytes() for f in flats)
            piece = struct.pack("<BQHI", Opcode.MESSAGE_INDEX, 2 + 4 + len(body), ch,
                                len(body)) + body
            pieces.append(piece)
            pos += len(piece)
        index.message_index_length = pos
        self._write(b"".join(pieces))
        self._chunk_indexes.append(index)
        self._new_chunk()

    # -- summary ------------------------------------------------------------------------
    def finish(self) -> None:
        self._finish_chunk()
        self._write(self._records(DataEnd(self._data_crc)))
        summary_start = self._stream.tell()
        b = RecordBuilder()
        offsets: list[SummaryOffset] = []

        def group(opcode, records) -> None:
            begin = b.count
            for r in records:
                r.write(b)
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + begin,
                                         group_length=b.count - begin))

        stats = Statistics(
            message_count=self._message_count, schema_count=len(self._schemas),
            channel_count=len(self._channels), attachment_count=len(self._attachment_indexes),
            metadata_count=len(self._metadata_indexes), chunk_count=self._chunk_count,
            message_start_time=self._start_time, message_end_time=self._end_time,
            channel_message_counts=self._counts)
        group(Opcode.SCHEMA, self._schemas)
        group(Opcode.CHANNEL, self._channels)
        group(Opcode.STATISTICS, [stats])
        group(Opcode.CHUNK_INDEX, self._chunk_indexes)
        group(Opcode.ATTACHMENT_INDEX, self._attachment_indexes)
        group(Opcode.METADATA_INDEX, self._metadata_indexes)
        offset_start = summary_start + b.count
        for o in offsets:
            o.write(b)
        summary = b.end()
        crc = zlib.crc32(summary)
        crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4, summary_start,
                                     offset_start), crc)
        self._stream.write(summary)
        self._stream.write(self._records(Footer(summary_start=summary_start,
                                                summary_offset_start=offset_start,
                                                summary_crc=crc)))
        self._stream.write(MAGIC)


def fsync_dir(directory) -> None:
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


__all__ = ["ChunkedWriter", "MAGIC", "fsync_dir"]
