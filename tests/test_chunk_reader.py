"""cosim.recording.chunk_reader against the mcap library's reader, on files with irregular
and with repeating record patterns (the walk's numpy shortcut and its fallback), and on
damaged chunks."""

from __future__ import annotations

import io
import random
import zlib
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

import cosim.recording.chunk_reader as chunk_reader
from cosim.recording import RecordingError
from cosim.recording.chunks import ChunkedWriter


def _file(seed: int, pattern: str, chunk_size: int) -> tuple[bytes, list]:
    rng = random.Random(seed)
    buf = io.BytesIO()
    w = ChunkedWriter(buf, chunk_size=chunk_size, message_indexes=bool(seed % 2))
    w.start(profile="", library="t")
    for i in range(3):
        w.register_schema(name=f"s{i}", encoding="x", data=b"{}")
        w.register_channel(topic=f"/t{i}", message_encoding="x", schema_id=i + 1, metadata={})
    msgs = []
    t = 0
    for k in range(3000):
        if pattern == "periodic" and (k < 2000 or rng.random() > 0.01):  # a cycle of sizes
            ch, size = k % 3 + 1, 8 * (k % 3 + 1)
        else:
            ch, size = rng.randrange(1, 4), rng.randrange(0, 40)
        t += rng.choice([0, 1, 10**6])
        # payload bytes that look like records (opcodes, lengths) to trip a naive walk
        data = bytes(rng.choice([5, 3, 4, 0, 255]) for _ in range(size))
        msgs.append((ch, t, data))
        w.add_message(ch, t, data, t, k)
    w.finish()
    return buf.getvalue(), msgs


@pytest.mark.parametrize("pattern", ["random", "periodic"])
@pytest.mark.parametrize("chunk_size", [1 << 20, 4096, 100])
@pytest.mark.parametrize("seed", [0, 1])
def test_the_same_messages_as_the_mcap_reader(pattern, chunk_size, seed):
    data, msgs = _file(seed, pattern, chunk_size)
    summary = make_reader(io.BytesIO(data)).get_summary()
    lib = [(c.id, m.log_time, m.data) for _, c, m in
           make_reader(io.BytesIO(data), validate_crcs=True).iter_messages(log_time_order=False)]
    assert lib == msgs
    got, counts = chunk_reader.messages(Path("f.mcap"), data, summary, [1, 2, 3])
    assert counts == {c: sum(1 for m in msgs if m[0] == c) for c in (1, 2, 3)}
    for c in (1, 2, 3):
        mine = list(zip(got[c].log_times.tolist(), got[c].payloads(), strict=True))
        assert mine == [(lt, d) for ch, lt, d in msgs if ch == c]
    if {len(d) for ch, _, d in msgs if ch == 2} == {16}:  # a fixed-size channel as rows
        rows = got[2].rows(np.dtype([("a", "<f8"), ("b", "<f8")]))
        assert rows.tobytes() == b"".join(d for ch, _, d in msgs if ch == 2)


def test_a_damaged_chunk_is_refused():
    data, _ = _file(0, "periodic", 1 << 20)
    summary = make_reader(io.BytesIO(data)).get_summary()
    ci = summary.chunk_indexes[0]
    # a changed length field inside the (uncompressed) records: rebuild the chunk with a
    # valid zstd frame but a CRC that no longer matches
    bad = bytearray(data)
    bad[ci.chunk_start_offset + ci.chunk_length - 5] ^= 0xFF  # in the compressed records
    with pytest.raises(RecordingError):
        chunk_reader.messages(Path("f.mcap"), bytes(bad), summary, [1])
    assert zlib.crc32(bytes(bad)) != zlib.crc32(data)


def test_frame_transforms_at_once_equal_the_message_encoder():
    """foxglove.frame_transforms_ros1 (what a ros1 recording's /tf holds) against `encode`
    of each message, byte for byte, -0.0 and unicode names included."""
    from cosim.recording.foxglove import FRAME_TRANSFORMS, encode, frame_transforms_ros1, stamp

    rng = np.random.default_rng(3)
    K, parents, children = 7, ["world", "base", "lïnk1"], ["base", "lïnk1", "tool"]
    tr = rng.normal(size=(K, 3, 3))
    rot = rng.normal(size=(K, 3, 4))
    tr[0, 0, 0], rot[1, 2, 3] = -0.0, -0.0
    ns = np.array([0, 1, 999_999_999, 10**9, 10**9 + 5, 3 * 10**9, 2**40])
    got = frame_transforms_ros1(ns, parents, children, tr, rot)
    want = [encode(FRAME_TRANSFORMS, {"transforms": [
        {"timestamp": stamp(int(n)), "parent_frame_id": p, "child_frame_id": c,
         "translation": dict(zip("xyz", tr[k, i].tolist(), strict=True)),
         "rotation": dict(zip("xyzw", rot[k, i].tolist(), strict=True))}
        for i, (p, c) in enumerate(zip(parents, children, strict=True))]}, "ros1")
        for k, n in enumerate(ns)]
    assert got == want
    with pytest.raises(ValueError, match="translation"):
        frame_transforms_ros1(ns, parents, children, tr[:, :2], rot)
