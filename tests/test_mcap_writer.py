"""cosim.recording.chunks.ChunkedWriter against the mcap library's own Writer: for the same calls
both must write the same bytes (so everything the mcap reader, `mcap doctor` and Foxglove
accept in one holds for the other), over one and many chunks."""

from __future__ import annotations

import io
import json
import random

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, IndexType, Writer

from cosim.recording.chunks import ChunkedWriter


def _calls(seed: int, n_messages: int):
    rng = random.Random(seed)
    calls = [("metadata", "fxsmc.run", {"a": "1", "b": json.dumps({"x": [1, 2]})}),
             ("metadata", "fxsmc.host", {"host": "h"})]
    for i in range(3):
        calls.append(("schema", f"s{i}", "jsonschema", json.dumps({"i": i}).encode()))
    for i in range(3):
        calls.append(("channel", f"/topic{i}", "json", i + 1, {"description": f"d{i}"}))
    seqs = [0, 0, 0]
    t = 0
    msgs = []
    for _ in range(n_messages):
        ch = rng.randrange(3)
        t += rng.choice([0, 1, 1000, 10**6])
        data = json.dumps({"t": t, "v": [rng.random() for _ in range(rng.randrange(1, 9))]})
        msgs.append((ch + 1, t, data.encode(), t, seqs[ch]))
        seqs[ch] += 1
    return calls, msgs


def _register(w, calls) -> None:
    """Replay the metadata, schema and channel calls of `_calls` on a writer."""
    for c in calls:
        if c[0] == "metadata":
            w.add_metadata(c[1], c[2])
        elif c[0] == "schema":
            w.register_schema(name=c[1], encoding=c[2], data=c[3])
        else:
            w.register_channel(topic=c[1], message_encoding=c[2], schema_id=c[3],
                               metadata=c[4])


def _write(cls, calls, msgs, chunk_size: int, batch: int | None,
           arrays: str = "lists", message_indexes: bool = True) -> bytes:
    buf = io.BytesIO()
    if cls is Writer:
        w = Writer(buf, chunk_size=chunk_size, compression=CompressionType.ZSTD,
                   enable_data_crcs=True,
                   index_types=IndexType.ALL if message_indexes
                   else IndexType.ALL & ~IndexType.MESSAGE)
    else:
        w = ChunkedWriter(buf, chunk_size=chunk_size, message_indexes=message_indexes)
    w.start(profile="", library="lib/1")
    _register(w, calls)
    if batch is None:
        for ch, lt, d, pt, seq in msgs:
            w.add_message(channel_id=ch, log_time=lt, data=d, publish_time=pt, sequence=seq)
    else:
        for j, i in enumerate(range(0, len(msgs), batch)):
            part = msgs[i:i + batch]
            cols = [list(col) for col in zip(*part, strict=True)]
            if arrays == "arrays" or (arrays == "mixed" and j % 2):
                w.add_message_arrays(np.array(cols[0]), np.array(cols[1], dtype=np.uint64),
                                     cols[2], np.array(cols[3], dtype=np.uint64),
                                     np.array(cols[4]))
            else:
                w.add_messages(*cols)
    w.finish()
    return buf.getvalue()


@pytest.mark.parametrize("chunk_size", [1 << 20, 4096, 200, 1])
@pytest.mark.parametrize("batch, arrays", [(None, "lists"), (1, "lists"), (7, "lists"),
                                           (10**6, "lists"), (1, "arrays"), (7, "arrays"),
                                           (333, "mixed"), (10**6, "arrays")])
@pytest.mark.parametrize("seed", [0, 1])
def test_same_bytes_as_the_mcap_library(chunk_size, batch, arrays, seed):
    calls, msgs = _calls(seed, 2000)
    ours = _write(ChunkedWriter, calls, msgs, chunk_size, batch, arrays)
    ref = _write(Writer, calls, msgs, chunk_size, None)
    assert ours == ref
    # and the file reads back: every message, in order
    reader = make_reader(io.BytesIO(ours), validate_crcs=True)
    got = [(c.id, m.log_time, m.data, m.sequence) for _, c, m in
           reader.iter_messages(log_time_order=False)]
    assert got == [(ch, lt, d, seq) for ch, lt, d, _, seq in msgs]
    assert reader.get_summary().statistics.message_count == len(msgs)


@pytest.mark.parametrize("chunk_size", [1 << 20, 4096, 1])
@pytest.mark.parametrize("batch, arrays", [(None, "lists"), (7, "lists"), (333, "mixed"),
                                           (10**6, "arrays")])
def test_without_message_indexes_same_bytes_as_the_mcap_library(chunk_size, batch, arrays):
    """What `RunRecorder` writes: no message indexes (mcap's IndexType.ALL & ~MESSAGE)."""
    calls, msgs = _calls(5, 2000)
    ours = _write(ChunkedWriter, calls, msgs, chunk_size, batch, arrays, message_indexes=False)
    ref = _write(Writer, calls, msgs, chunk_size, None, message_indexes=False)
    assert ours == ref
    assert len(ours) < len(_write(Writer, calls, msgs, chunk_size, None))
    reader = make_reader(io.BytesIO(ours), validate_crcs=True)
    assert all(not ci.message_index_offsets for ci in reader.get_summary().chunk_indexes)
    got = [(c.id, m.log_time, m.data, m.sequence) for _, c, m in
           reader.iter_messages(log_time_order=False)]
    assert got == [(ch, lt, d, seq) for ch, lt, d, _, seq in msgs]


def test_no_messages_same_bytes():
    calls, _ = _calls(3, 0)
    assert _write(ChunkedWriter, calls, [], 1 << 20, None) == _write(Writer, calls, [],
                                                                      1 << 20, None)


@pytest.mark.parametrize("level", [1, 3, 9])
def test_any_zstd_level_reads_back(level):
    """RunRecorder's zstd level (1) changes the chunks' compressed bytes only: the file reads
    back, CRCs checked, with every message; level 3 is the library's file."""
    calls, msgs = _calls(7, 3000)
    buf = io.BytesIO()
    w = ChunkedWriter(buf, chunk_size=4096, compression_level=level)
    w.start(profile="", library="lib/1")
    _register(w, calls)
    w.add_messages(*[list(col) for col in zip(*msgs, strict=True)])
    w.finish()
    ours = buf.getvalue()
    assert (ours == _write(Writer, calls, msgs, 4096, None)) == (level == 3)
    reader = make_reader(io.BytesIO(ours), validate_crcs=True)
    got = [(c.id, m.log_time, m.data, m.sequence) for _, c, m in
           reader.iter_messages(log_time_order=False)]
    assert got == [(ch, lt, d, seq) for ch, lt, d, _, seq in msgs]
