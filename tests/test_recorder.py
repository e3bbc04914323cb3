"""MCAP recorder: exact round trip, file validity, atomicity, corruption, determinism."""

from __future__ import annotations

import io
import json
import math
import os
import shutil
import struct
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import jsonschema
import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.records import Chunk, Header, Message
from mcap.stream_reader import StreamReader

from cosim.recording import (
    HOST_RECORD,
    INTEGER,
    RUN_RECORD,
    SCALAR,
    Channel,
    RecordingError,
    RunRecorder,
    git_commit,
    package_versions,
    read_metadata,
    read_run,
)

H = 1e-3  # communication step [s]
FIXED_HOST = {"wall_clock_utc": "2000-01-01T00:00:00.000+00:00", "hostname": "test"}
RUN_META: dict[str, Any] = {
    "scenario": {"law": "FxTSMC", "duration_s": 0.05, "gains": {"beta": 2.5}, "ic": [0.1, -0.2]},
    "git_commit": "0" * 40,
    "versions": {"numpy": "2.4.6", "mcap": "1.6.0"},
}


def channels() -> list[Channel]:
    return [
        Channel("/joint_state", {"q": 3, "dq": 3}, "joint state", {"q": "rad", "dq": "rad/s"}),
        Channel("/wide", {"x": 7}, "a 7-vector"),
        Channel("/status", {"code": INTEGER, "s": SCALAR, "e": 3}, "mixed kinds"),
    ]


def awkward_floats(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    """Random bit patterns (every exponent, subnormals) mixed with normals and signed zeros."""
    bits = rng.integers(0, 2**64, size=shape, dtype=np.uint64, endpoint=False)
    values = bits.view(np.float64).copy()
    bad = ~np.isfinite(values)
    values[bad] = rng.standard_normal(int(bad.sum()))
    flat = values.reshape(-1)
    flat[::5] = rng.standard_normal(flat[::5].shape)
    flat[1::11] = -0.0
    flat[2::13] = 5e-324
    return values


def make_data(seed: int, steps: int) -> dict[str, list[dict[str, Any]]]:
    rng = np.random.default_rng(seed)
    return {
        "/joint_state": [
            {"q": awkward_floats(rng, (3,)), "dq": rng.standard_normal(3).tolist()}
            for _ in range(steps)
        ],
        "/wide": [{"x": awkward_floats(rng, (7,))} for _ in range(steps)],
        "/status": [
            {
                "code": int(rng.integers(-5, 5)),
                "s": float(awkward_floats(rng, (1,))[0]),
                "e": awkward_floats(rng, (3,)),
            }
            for _ in range(steps)
        ],
    }


def record(
    path: Path,
    data: dict[str, list[dict[str, Any]]],
    host: dict[str, str] | None = FIXED_HOST,
    **kwargs: Any,
) -> Path:
    steps = len(next(iter(data.values())))
    with RunRecorder(path, channels(), RUN_META, host=host, **kwargs) as rec:
        for k in range(steps):
            for topic, rows in data.items():
                rec.write(topic, k * H, **rows[k])
    return path


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    data = make_data(seed=1, steps=200)
    path = record(tmp_path_factory.mktemp("rec") / "run.mcap", data)
    return path, data


def bits(a: Any) -> np.ndarray:
    return np.asarray(a, dtype=np.float64).view(np.uint64)


# --------------------------------------------------------------------------- round trip


def test_round_trip_is_bit_exact(recording: tuple[Path, dict]) -> None:
    path, data = recording
    frames = read_run(path)
    assert list(frames) == ["/joint_state", "/wide", "/status"]
    steps = len(data["/joint_state"])
    for ch in channels():
        df = frames[ch.topic]
        assert list(df.columns) == ch.columns
        assert len(df) == steps
        # t as written: k*h, not a value recomputed from the nanosecond log time
        np.testing.assert_array_equal(bits(df["t"]), bits([k * H for k in range(steps)]))
        for name, kind in ch.fields.items():
            written = [row[name] for row in data[ch.topic]]
            if kind == INTEGER:
                assert df[name].dtype == np.int64
                assert df[name].tolist() == written
            elif kind == SCALAR:
                np.testing.assert_array_equal(bits(df[name]), bits(written))
            else:
                got = df[[f"{name}[{i}]" for i in range(1, kind + 1)]].to_numpy()
                np.testing.assert_array_equal(bits(got), bits(np.array(written)))
    assert frames["/joint_state"].attrs["units"] == {"q": "rad", "dq": "rad/s"}
    assert frames["/wide"].attrs["description"] == "a 7-vector"


def test_metadata_round_trip(recording: tuple[Path, dict]) -> None:
    path, _ = recording
    meta = read_metadata(path)
    assert meta == {RUN_RECORD: RUN_META, HOST_RECORD: FIXED_HOST}


def test_default_host_record_describes_the_host(tmp_path: Path) -> None:
    path = record(tmp_path / "run.mcap", make_data(2, 3), host=None)
    host = read_metadata(path)[HOST_RECORD]
    assert {"wall_clock_utc", "hostname", "python", "platform"} <= host.keys()


def test_read_selected_topics_and_empty_channels(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    with RunRecorder(path, channels(), RUN_META, host=FIXED_HOST) as rec:
        rec.write("/wide", 0.0, x=np.zeros(7))
    frames = read_run(path)
    assert len(frames["/wide"]) == 1
    assert len(frames["/joint_state"]) == 0
    assert list(frames["/joint_state"].columns) == channels()[0].columns
    assert list(read_run(path, topics=["/wide"])) == ["/wide"]
    with pytest.raises(RecordingError, match="no topic"):
        read_run(path, topics=["/nope"])


# --------------------------------------------------------------------------- file validity


def test_file_is_valid_mcap(recording: tuple[Path, dict]) -> None:
    path, data = recording
    raw = path.read_bytes()
    n_written = {topic: len(rows) for topic, rows in data.items()}

    # A linear pass validates the data-section CRC and every chunk CRC.
    records = list(StreamReader(io.BytesIO(raw), validate_crcs=True, emit_chunks=True).records)
    header = records[0]
    assert isinstance(header, Header) and header.library.startswith("fxsmc.recorder/1 ")
    chunks = [r for r in records if isinstance(r, Chunk)]
    assert chunks and {c.compression for c in chunks} == {"zstd"}
    list(StreamReader(io.BytesIO(raw), validate_crcs=True).records)  # chunk CRCs

    reader = make_reader(io.BytesIO(raw), validate_crcs=True)
    summary = reader.get_summary()
    assert summary is not None and summary.statistics is not None
    stats = summary.statistics
    assert stats.message_count == sum(n_written.values())
    assert stats.schema_count == stats.channel_count == len(channels())
    assert stats.metadata_count == 2
    assert stats.chunk_count == len(summary.chunk_indexes) == len(chunks)
    assert {ci.compression for ci in summary.chunk_indexes} == {"zstd"}
    counts = {summary.channels[cid].topic: n for cid, n in stats.channel_message_counts.items()}
    assert counts == n_written
    assert stats.message_start_time == 0
    assert stats.message_end_time == round((len(data["/wide"]) - 1) * H * 1e9)
    assert {m.name for m in reader.iter_metadata()} == {RUN_RECORD, HOST_RECORD}

    validators = {}
    for cid, ch in summary.channels.items():
        schema = summary.schemas[ch.schema_id]
        assert schema.encoding == "jsonschema" and ch.message_encoding == "json"
        doc = json.loads(schema.data)
        jsonschema.Draft202012Validator.check_schema(doc)
        assert doc["type"] == "object"  # Foxglove requires an object schema
        assert_no_type_lists(doc)  # Foxglove rejects "type": [...]
        validators[cid] = jsonschema.Draft202012Validator(doc)

    sequences: dict[int, list[int]] = {cid: [] for cid in summary.channels}
    for _schema, channel, message in reader.iter_messages(log_time_order=False):
        assert isinstance(message, Message)
        msg = json.loads(message.data)
        validators[channel.id].validate(msg)
        assert message.log_time == message.publish_time == round(msg["t"] * 1e9)
        # compact, canonical JSON: what json.dumps would write
        assert message.data == json.dumps(msg, separators=(",", ":")).encode()
        sequences[channel.id].append(message.sequence)
    for seq in sequences.values():
        assert seq == list(range(len(seq)))


def assert_no_type_lists(node: Any) -> None:
    if isinstance(node, dict):
        assert not isinstance(node.get("type"), list)
        for value in node.values():
            assert_no_type_lists(value)
    elif isinstance(node, list):
        for value in node:
            assert_no_type_lists(value)


# --------------------------------------------------------------------------- atomicity


def test_exception_leaves_no_file(tmp_path: Path) -> None:
    path = tmp_path / "runs" / "run.mcap"
    with pytest.raises(RuntimeError, match="diverged"):
        with RunRecorder(path, channels(), RUN_META, host=FIXED_HOST) as rec:
            rec.write("/wide", 0.0, x=np.ones(7))
            temps = list(path.parent.iterdir())
            assert [p.name.startswith(".run.mcap.tmp-") for p in temps] == [True]
            assert not path.exists()
            raise RuntimeError("diverged")
    assert list(path.parent.iterdir()) == []


def test_exception_keeps_existing_file(tmp_path: Path) -> None:
    path = record(tmp_path / "run.mcap", make_data(3, 5))
    before = path.read_bytes()
    with pytest.raises(KeyboardInterrupt):
        with RunRecorder(path, channels(), {"other": "run"}, host=FIXED_HOST) as rec:
            rec.write("/wide", 0.0, x=np.ones(7))
            raise KeyboardInterrupt
    assert path.read_bytes() == before
    assert list(tmp_path.iterdir()) == [path]


def test_failing_close_leaves_no_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "run.mcap"
    rec = RunRecorder(path, channels(), RUN_META, host=FIXED_HOST)
    rec.write("/wide", 0.0, x=np.ones(7))

    def disk_full() -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(rec._writer, "finish", disk_full)
    with pytest.raises(OSError, match="No space"):
        rec.close()
    assert list(tmp_path.iterdir()) == []


def test_abort_and_close_without_with(tmp_path: Path) -> None:
    rec = RunRecorder(tmp_path / "a.mcap", channels(), RUN_META, host=FIXED_HOST)
    rec.abort()
    assert list(tmp_path.iterdir()) == []
    rec = RunRecorder(tmp_path / "b.mcap", channels(), RUN_META, host=FIXED_HOST)
    rec.close()
    rec.close()  # idempotent
    assert [p.name for p in tmp_path.iterdir()] == ["b.mcap"]
    with pytest.raises(ValueError, match="closed"):
        rec.write("/wide", 0.0, x=np.ones(7))
    mode = (tmp_path / "b.mcap").stat().st_mode & 0o777
    umask = os.umask(0)
    os.umask(umask)
    assert mode == 0o666 & ~umask  # not mkstemp's 0600


def test_recorder_never_closed_leaves_no_file_at_exit(tmp_path: Path) -> None:
    script = (
        "import numpy as np\n"
        "from cosim.recording import Channel, RunRecorder\n"
        f"rec = RunRecorder({str(tmp_path / 'run.mcap')!r}, [Channel('/a', {{'x': 2}})], {{}})\n"
        "rec.write('/a', 0.0, x=np.zeros(2))\n"
        "print('written')\n"
    )
    root = Path(__file__).resolve().parents[1]
    proc = subprocess.run(
        [sys.executable, "-c", script], cwd=root, capture_output=True, text=True, timeout=60
    )
    assert proc.stdout.strip() == "written", proc.stderr
    assert list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------------- damaged files


@pytest.mark.parametrize("keep", ["half", "all_but_one", "header_only", "empty"])
def test_truncated_file_is_rejected(recording: tuple[Path, dict], tmp_path: Path, keep: str):
    raw = recording[0].read_bytes()
    cut = {"half": len(raw) // 2, "all_but_one": len(raw) - 1, "header_only": 40, "empty": 0}
    bad = tmp_path / "cut.mcap"
    bad.write_bytes(raw[: cut[keep]])
    for read in (read_run, read_metadata):
        with pytest.raises(RecordingError, match=str(bad)):
            read(bad)


def first_chunk(path: Path) -> tuple[int, int]:
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    ci = summary.chunk_indexes[0]
    return ci.chunk_start_offset, ci.chunk_length


def test_corrupted_chunk_byte_is_rejected(recording: tuple[Path, dict], tmp_path: Path) -> None:
    path = recording[0]
    raw = bytearray(path.read_bytes())
    start, length = first_chunk(path)
    raw[start + length // 2] ^= 0x01
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(raw)
    with pytest.raises(RecordingError, match=str(bad)):
        read_run(bad)


def test_corrupted_chunk_without_data_crc_is_caught_by_chunk_crc(
    recording: tuple[Path, dict], tmp_path: Path
) -> None:
    """Defence in depth: with the data-section CRC zeroed ("not computed"), the library's
    chunk CRC (or zstd) must still catch the damage."""
    path = recording[0]
    raw = bytearray(path.read_bytes())
    summary_start = struct.unpack_from("<Q", raw, len(raw) - 8 - 29 + 9)[0]
    data_end = summary_start - 13
    assert raw[data_end] == 0x0F
    raw[data_end + 9 : data_end + 13] = b"\0\0\0\0"
    start, length = first_chunk(path)
    raw[start + length // 2] ^= 0x01
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(raw)
    with pytest.raises(RecordingError, match=str(bad)):
        read_run(bad)


def test_any_flipped_byte_is_rejected(tmp_path: Path) -> None:
    """Every byte is under some CRC (data section, chunk, summary) or checked (magic)."""
    path = record(tmp_path / "run.mcap", make_data(4, 20))
    raw = path.read_bytes()
    bad = tmp_path / "bad.mcap"
    offsets = sorted(
        {*range(0, len(raw), max(1, len(raw) // 250)), *range(len(raw) - 64, len(raw))}
    )
    for offset in offsets:
        damaged = bytearray(raw)
        damaged[offset] ^= 0xFF
        bad.write_bytes(damaged)
        for read in (read_run, read_metadata):
            with pytest.raises(RecordingError, match=str(bad)):
                read(bad)


def test_statistics_disagreeing_with_messages_is_rejected(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    rec = RunRecorder(path, channels(), RUN_META, host=FIXED_HOST)
    rec.write("/wide", 0.0, x=np.ones(7))
    # A consistent file (all CRCs right) whose statistics claim a message that is not there.
    rec._writer._counts[2] += 1
    rec.close()
    with pytest.raises(RecordingError, match="the summary says 2"):
        read_run(path)


def test_foreign_schemaless_file_is_rejected(tmp_path: Path) -> None:
    from mcap.writer import Writer

    path = tmp_path / "foreign.mcap"
    with path.open("wb") as f:
        w = Writer(f, enable_data_crcs=True)
        w.start()
        cid = w.register_channel("/x", "json", schema_id=0)
        w.add_message(cid, 0, b'{"t":0}', 0)
        w.finish()
    with pytest.raises(RecordingError, match="jsonschema"):
        read_run(path)


# --------------------------------------------------------------------------- bad input


@pytest.fixture
def rec(tmp_path: Path):
    r = RunRecorder(tmp_path / "run.mcap", channels(), RUN_META, host=FIXED_HOST)
    yield r
    r.abort()


@pytest.mark.parametrize(
    ("topic", "fields", "field"),
    [
        ("/joint_state", {"q": [0.0, math.nan, 0.0], "dq": np.zeros(3)}, "q"),
        ("/joint_state", {"q": np.zeros(3), "dq": np.array([0.0, 0.0, -np.inf])}, "dq"),
        ("/status", {"code": 0, "s": math.inf, "e": np.zeros(3)}, "s"),
        ("/wide", {"x": np.full(7, np.nan)}, "x"),
    ],
)
def test_nonfinite_is_refused_naming_topic_and_field(rec, topic, fields, field) -> None:
    with pytest.raises(ValueError, match=f"^{topic}: field '{field}' at t=0.0 .*JSON has no NaN"):
        rec.write(topic, 0.0, **fields)


def test_nonfinite_message_text(rec) -> None:
    with pytest.raises(ValueError) as info:
        rec.write("/joint_state", 0.5, q=[0.0, math.nan, 0.0], dq=np.zeros(3))
    assert str(info.value).startswith("/joint_state: field 'q' at t=0.5")
    assert "q[2]=nan" in str(info.value)


def test_rejected_write_leaves_recorder_usable(tmp_path: Path) -> None:
    """A diverged run stops at the first non-finite state and still closes a valid file."""
    path = tmp_path / "run.mcap"
    with RunRecorder(path, channels(), RUN_META, host=FIXED_HOST) as rec:
        rec.write("/wide", 0.0, x=np.ones(7))
        with pytest.raises(ValueError):
            rec.write("/wide", H, x=np.full(7, np.inf))
        rec.write("/wide", H, x=np.zeros(7))  # the same time is still free
    df = read_run(path)["/wide"]
    assert df["t"].tolist() == [0.0, H]


def test_nonfinite_null_opt_in(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    with RunRecorder(path, channels(), RUN_META, host=FIXED_HOST, nonfinite="null") as rec:
        rec.write("/joint_state", 0.0, q=[1.0, math.nan, -math.inf], dq=[0.1, 0.2, 0.3])
        rec.write("/status", 0.0, code=1, s=math.nan, e=[1e308, 1e308, 1e308])  # sum overflows
    frames = read_run(path)
    js, status = frames["/joint_state"], frames["/status"]
    assert js["q[1]"][0] == 1.0 and math.isnan(js["q[2]"][0]) and math.isnan(js["q[3]"][0])
    assert math.isnan(status["s"][0]) and status["e[1]"][0] == 1e308
    with path.open("rb") as f:
        reader = make_reader(f)
        payloads = {ch.topic: m.data for _s, ch, m in reader.iter_messages()}
        summary = reader.get_summary()
    assert payloads["/joint_state"] == b'{"t":0.0,"q":[1.0,null,null],"dq":[0.1,0.2,0.3]}'
    assert payloads["/status"] == b'{"t":0.0,"code":1,"s":null,"e":[1e+308,1e+308,1e+308]}'
    assert summary is not None
    assert {ch.metadata["nonfinite"] for ch in summary.channels.values()} == {"null"}


@pytest.mark.parametrize(
    ("topic", "t", "fields", "pattern"),
    [
        ("/joint_state", 0.0, {"q": np.zeros(4), "dq": np.zeros(3)}, r"/joint_state: field 'q'"),
        ("/joint_state", 0.0, {"q": np.zeros(3), "dq": [0.0, 0.0]}, r"/joint_state: field 'dq'"),
        ("/joint_state", 0.0, {"q": np.zeros((3, 1)), "dq": np.zeros(3)}, r"field 'q'.*\(3, 1\)"),
        ("/wide", 0.0, {"x": 1.0}, r"/wide: field 'x'"),
        ("/wide", 0.0, {"x": ["a"] * 7}, r"/wide: field 'x'"),
        ("/joint_state", 0.0, {"q": np.zeros(3)}, r"/joint_state: missing field\(s\) \['dq'\]"),
        ("/wide", 0.0, {"x": np.zeros(7), "y": 1}, r"/wide: unknown field\(s\) \['y'\]"),
        ("/status", 0.0, {"code": 1.5, "s": 0.0, "e": np.zeros(3)}, r"/status: field 'code'"),
        ("/status", 0.0, {"code": 2**63, "s": 0.0, "e": np.zeros(3)}, r"field 'code'.*int64"),
        ("/status", 0.0, {"code": 1, "s": "0.5", "e": np.zeros(3)}, r"/status: field 's'"),
        ("/status", 0.0, {"code": 1, "s": [0.5], "e": np.zeros(3)}, r"/status: field 's'"),
        ("/nope", 0.0, {"x": np.zeros(7)}, r"unknown topic '/nope'"),
        ("/wide", math.nan, {"x": np.zeros(7)}, r"/wide: time t=nan"),
        ("/wide", -1.0, {"x": np.zeros(7)}, r"/wide: time t=-1.0 is negative"),
    ],
)
def test_bad_write_is_refused(rec, topic, t, fields, pattern) -> None:
    with pytest.raises(ValueError, match=pattern):
        rec.write(topic, t, **fields)


def test_time_must_increase_per_topic(rec) -> None:
    rec.write("/wide", 1.0, x=np.zeros(7))
    rec.write("/joint_state", 0.5, q=np.zeros(3), dq=np.zeros(3))  # other topics are separate
    for t in (1.0, 0.999, 1.0 + 1e-12):  # the last rounds to the same nanosecond
        with pytest.raises(ValueError, match="/wide: time .* does not increase"):
            rec.write("/wide", t, x=np.zeros(7))


@pytest.mark.parametrize(
    ("kwargs", "pattern"),
    [
        ({"topic": "joint_state", "fields": {"q": 3}}, "topic"),
        ({"topic": "/a.b", "fields": {"q": 3}}, "topic"),
        ({"topic": "/a", "fields": {}}, "at least one field"),
        ({"topic": "/a", "fields": {"t": 3}}, "field name 't'"),
        ({"topic": "/a", "fields": {"q[1]": 3}}, "field name"),
        ({"topic": "/a", "fields": {"q": 0}}, "kind 0"),
        ({"topic": "/a", "fields": {"q": True}}, "kind True"),
        ({"topic": "/a", "fields": {"q": "vector"}}, "kind 'vector'"),
        ({"topic": "/a", "fields": {"q": 3}, "units": {"p": "m"}}, "unknown field 'p'"),
    ],
)
def test_bad_channel_is_refused(kwargs, pattern) -> None:
    with pytest.raises(ValueError, match=pattern):
        Channel(**kwargs)


def test_bad_recorder_arguments_create_nothing(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    bad: list[tuple[dict[str, Any], type[Exception], str]] = [
        ({"channels": channels() * 2}, ValueError, "duplicate"),
        ({"metadata": {"n": 3}}, TypeError, "key 'n'.*str or dict"),
        ({"metadata": {"s": "{not json}"}}, ValueError, "key 's'.*'\\{'"),
        ({"metadata": {"d": {"x": math.nan}}}, ValueError, "key 'd'"),
        ({"metadata": {"d": {"x": object()}}}, TypeError, "key 'd'"),
        ({"nonfinite": "zero"}, ValueError, "nonfinite"),
    ]
    for override, exc, pattern in bad:
        kwargs: dict[str, Any] = {"channels": channels(), "metadata": RUN_META, **override}
        with pytest.raises(exc, match=pattern):
            RunRecorder(path, host=FIXED_HOST, **kwargs)
    assert list(tmp_path.iterdir()) == []


def test_metadata_accepts_numpy_values(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    meta = {"scenario": {"n": np.int64(3), "x0": np.array([0.5, 1.0]), "s": np.float64(0.2)}}
    with RunRecorder(path, channels(), meta, host=FIXED_HOST):
        pass
    assert read_metadata(path)[RUN_RECORD] == {"scenario": {"n": 3, "x0": [0.5, 1.0], "s": 0.2}}


# --------------------------------------------------------------------------- determinism


def message_payloads(path: Path) -> list[tuple[str, int, bytes]]:
    with path.open("rb") as f:
        return [
            (ch.topic, m.log_time, m.data)
            for _s, ch, m in make_reader(f).iter_messages(log_time_order=False)
        ]


def test_identical_runs_give_identical_files(tmp_path: Path) -> None:
    data = make_data(seed=5, steps=100)
    a = record(tmp_path / "a.mcap", data)
    b = record(tmp_path / "b.mcap", make_data(seed=5, steps=100))
    assert a.read_bytes() == b.read_bytes()
    # With the real host record (wall clock) only that record may differ.
    c = record(tmp_path / "c.mcap", data, host=None)
    assert message_payloads(c) == message_payloads(a)
    assert read_metadata(c)[RUN_RECORD] == read_metadata(a)[RUN_RECORD]


def test_metadata_key_order_does_not_matter(tmp_path: Path) -> None:
    data = make_data(seed=6, steps=3)
    reordered = {k: RUN_META[k] for k in reversed(RUN_META)}
    reordered["scenario"] = {k: RUN_META["scenario"][k] for k in reversed(RUN_META["scenario"])}
    a = record(tmp_path / "a.mcap", data)
    with RunRecorder(tmp_path / "b.mcap", channels(), reordered, host=FIXED_HOST) as rec:
        for k in range(3):
            for topic, rows in data.items():
                rec.write(topic, k * H, **rows[k])
    assert a.read_bytes() == (tmp_path / "b.mcap").read_bytes()


# --------------------------------------------------------------------------- helpers


def test_package_versions() -> None:
    versions = package_versions(["numpy", "mcap", "surely-not-a-package-fxsmc"])
    assert versions["numpy"] == np.__version__
    assert versions["surely-not-a-package-fxsmc"] == "not installed"


def test_git_commit_outside_a_repository(tmp_path: Path) -> None:
    assert git_commit(tmp_path) == "unknown"
    assert git_commit(tmp_path / "missing") == "unknown"


@pytest.mark.skipif(shutil.which("git") is None, reason="git not installed")
def test_git_commit_clean_and_dirty(tmp_path: Path) -> None:
    def git(*args: str) -> str:
        return subprocess.run(
            ["git", "-C", str(tmp_path), "-c", "user.name=t", "-c", "user.email=t@t", *args],
            check=True,
            capture_output=True,
            text=True,
        ).stdout.strip()

    git("init", "-q")
    (tmp_path / "a.txt").write_text("1\n")
    git("add", "a.txt")
    git("commit", "-q", "-m", "init")
    head = git("rev-parse", "HEAD")
    assert git_commit(tmp_path) == head
    (tmp_path / "a.txt").write_text("2\n")
    assert git_commit(tmp_path) == head + "+dirty"
    git("checkout", "-q", "a.txt")
    (tmp_path / "new.py").write_text("")
    assert git_commit(tmp_path) == head + "+dirty"  # untracked files count


# --------------------------------------------------------------------------- benchmark


def test_write_benchmark(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The cost of one 8-channel, n = 3 step, written message by message as the recorder's
    users do: printed, never asserted (timings on a shared machine flake). What is asserted
    is what the figures are of: every message is in the file (the summary's statistics and
    mcap's own reader count them per channel), it reads back bit for bit, and the printed
    bytes per message are the file's size over that count."""
    n_steps, n_channels = 2000, 8
    chans = [Channel(f"/c{i}", {"a": 3, "b": 3}) for i in range(n_channels)]
    topics = [c.topic for c in chans]
    values = np.random.default_rng(0).standard_normal((n_steps, n_channels, 2, 3))
    path = tmp_path / "bench.mcap"
    start = time.perf_counter()
    with RunRecorder(path, chans, {"bench": "1"}, host=FIXED_HOST) as rec:
        for k in range(n_steps):
            t = k * H
            row = values[k]
            for i, topic in enumerate(topics):
                rec.write(topic, t, a=row[i, 0], b=row[i, 1])
    elapsed = time.perf_counter() - start
    start = time.perf_counter()
    frames = read_run(path)
    read_s = time.perf_counter() - start
    n_messages = n_steps * n_channels
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        stats = reader.get_summary().statistics
        counted: dict[str, int] = {}
        for _, channel, _ in reader.iter_messages():
            counted[channel.topic] = counted.get(channel.topic, 0) + 1
    assert counted == {topic: n_steps for topic in topics}
    by_id = {ch.id: ch.topic for ch in reader.get_summary().channels.values()}
    assert {by_id[i]: c for i, c in stats.channel_message_counts.items()} == counted
    assert stats.message_count == n_messages
    for i, topic in enumerate(topics):
        df = frames[topic]
        assert np.array_equal(bits(df["t"]), bits(np.arange(n_steps) * H))
        for j, name in enumerate(("a", "b")):
            got = df[[f"{name}[{m}]" for m in (1, 2, 3)]].to_numpy()
            assert np.array_equal(bits(got), bits(values[:, i, j])), (topic, name)
    per_msg = elapsed / n_messages
    size_per_msg = path.stat().st_size / n_messages
    with capsys.disabled():
        print(
            f"\n[recorder] write: {per_msg * 1e6:.1f} us/message, "
            f"{per_msg * n_channels * 1e6:.0f} us per 8-channel step "
            f"(~{per_msg * n_channels * 20_000:.1f} s per 20 000 steps); "
            f"read: {read_s / n_messages * 1e6:.1f} us/message; "
            f"{size_per_msg:.0f} B/message on disk"
        )


# --------------------------------------------------------------------------- write_rows


def _float_channels() -> list[Channel]:
    return [
        Channel("/joint_state", {"q": 3, "dq": 3}, "joint state", {"q": "rad", "dq": "rad/s"}),
        Channel("/wide", {"x": 7}, "a 7-vector"),
        Channel("/mixed", {"s": SCALAR, "e": 3}, "scalar and vector"),
    ]


def _float_data(seed: int, steps: int, nonfinite: bool = False) -> dict[str, dict[str, Any]]:
    rng = np.random.default_rng(seed)
    data = {
        "/joint_state": {"q": awkward_floats(rng, (steps, 3)),
                         "dq": rng.standard_normal((steps, 3))},
        "/wide": {"x": awkward_floats(rng, (steps, 7))},
        "/mixed": {"s": awkward_floats(rng, (steps,)), "e": awkward_floats(rng, (steps, 3))},
    }
    if nonfinite:
        data["/wide"]["x"][steps // 2, 4] = math.nan
        data["/mixed"]["s"][steps // 3] = -math.inf
    return data


def _by_rows(path: Path, t, data, **kw) -> bytes:
    with RunRecorder(path, _float_channels(), RUN_META, host=FIXED_HOST, **kw) as rec:
        rec.write_rows(t, data)
    return path.read_bytes()


def _by_messages(path: Path, t, data, **kw) -> bytes:
    with RunRecorder(path, _float_channels(), RUN_META, host=FIXED_HOST, **kw) as rec:
        for k, tk in enumerate(t):
            for topic, fields in data.items():
                rec.write(topic, tk, **{nm: v[k] for nm, v in fields.items()})
    return path.read_bytes()


@pytest.mark.parametrize("chunk_size", [1 << 20, 3000])
@pytest.mark.parametrize("nonfinite", [False, True])
def test_write_rows_equals_message_by_message(tmp_path: Path, chunk_size, nonfinite) -> None:
    steps = 700
    t = (np.arange(steps) * H).tolist()
    data = _float_data(7, steps, nonfinite)
    kw = {"chunk_size": chunk_size, "nonfinite": "null" if nonfinite else "raise"}
    a = _by_rows(tmp_path / "rows.mcap", t, data, **kw)
    b = _by_messages(tmp_path / "msgs.mcap", t, data, **kw)
    assert a == b
    frames = read_run(tmp_path / "rows.mcap")
    assert len(frames["/wide"]) == steps


def test_write_rows_in_pieces_equals_one_call(tmp_path: Path) -> None:
    steps = 300
    t = np.arange(steps) * H
    data = _float_data(3, steps)
    whole = _by_rows(tmp_path / "a.mcap", t, data)
    with RunRecorder(tmp_path / "b.mcap", _float_channels(), RUN_META, host=FIXED_HOST) as rec:
        for lo, hi in [(0, 1), (1, 120), (120, 120), (120, steps)]:
            rec.write_rows(t[lo:hi], {tp: {nm: v[lo:hi] for nm, v in f.items()}
                                      for tp, f in data.items()})
    assert (tmp_path / "b.mcap").read_bytes() == whole


@pytest.mark.parametrize("change, pattern", [
    (lambda t, d: (t, {**d, "/nope": {}}), r"unknown topic '/nope'"),
    (lambda t, d: (t, {**d, "/wide": {}}), r"/wide: missing field\(s\) \['x'\]"),
    (lambda t, d: (t, {**d, "/wide": {"x": d["/wide"]["x"][:, :6]}}),
     r"/wide: field 'x': expected shape \(50, 7\), got \(50, 6\)"),
    (lambda t, d: (t, {**d, "/wide": {"x": np.where(np.eye(50, 7) > 0, np.nan, 1.0)}}),
     r"/wide: field 'x' at t=0\.0 has non-finite value\(s\) x\[1\]=nan"),
    (lambda t, d: (np.r_[t[:10], t[9], t[11:]], d), r"does not increase"),
    (lambda t, d: (np.r_[t[:10], np.inf, t[11:]], d), r"time t=inf is not finite"),
    (lambda t, d: (t - 1.0, d), r"is negative"),
])
def test_write_rows_rejects_bad_calls_and_writes_nothing(tmp_path: Path, change, pattern) -> None:
    t = np.arange(50) * H
    data = _float_data(5, 50)
    bad_t, bad_data = change(t, data)
    path = tmp_path / "run.mcap"
    with RunRecorder(path, _float_channels(), RUN_META, host=FIXED_HOST) as rec:
        with pytest.raises(ValueError, match=pattern):
            rec.write_rows(bad_t, bad_data)
        rec.write_rows(t, data)  # still usable, and the refused call left nothing behind
    assert path.read_bytes() == _by_rows(tmp_path / "ref.mcap", t, data)


def test_write_rows_refuses_integer_fields(rec) -> None:
    with pytest.raises(ValueError, match="integer fields"):
        rec.write_rows([0.0], {"/status": {"code": [1], "s": [0.0], "e": [[0.0] * 3]}})


# --------------------------------------------------------------------------- ros1 encoding


def _frames_equal_bits(a: dict, b: dict) -> None:
    assert list(a) == list(b)
    for topic in a:
        assert list(a[topic].columns) == list(b[topic].columns), topic
        for col in a[topic].columns:
            x, y = a[topic][col].to_numpy(), b[topic][col].to_numpy()
            assert x.dtype == y.dtype, (topic, col)
            assert np.array_equal(x.view(np.uint64) if x.dtype == np.float64 else x,
                                  y.view(np.uint64) if y.dtype == np.float64 else y), (topic, col)


@pytest.mark.parametrize("chunk_size", [1 << 20, 5000])
def test_ros1_reads_back_the_same_frames_as_json(tmp_path: Path, chunk_size) -> None:
    data = make_data(seed=11, steps=300)
    js = record(tmp_path / "a.mcap", data, chunk_size=chunk_size)
    r1 = record(tmp_path / "b.mcap", data, chunk_size=chunk_size, encoding="ros1")
    _frames_equal_bits(read_run(js), read_run(r1))
    assert read_metadata(js) == read_metadata(r1)
    assert r1.stat().st_size < js.stat().st_size


def test_ros1_write_rows_equals_message_by_message(tmp_path: Path) -> None:
    steps = 500
    t = (np.arange(steps) * H).tolist()
    data = _float_data(9, steps)
    a = _by_rows(tmp_path / "rows.mcap", t, data, encoding="ros1", chunk_size=4000)
    b = _by_messages(tmp_path / "msgs.mcap", t, data, encoding="ros1", chunk_size=4000)
    assert a == b


def test_ros1_write_rows_takes_integers_exactly(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    codes = np.array([0, -1, 2**62 + 1, -(2**63), 2**63 - 1])
    with RunRecorder(path, channels(), RUN_META, host=FIXED_HOST, encoding="ros1") as rec:
        rec.write_rows(np.arange(5) * H, {"/status": {"code": codes, "s": np.ones(5),
                                                      "e": np.zeros((5, 3))}})
        with pytest.raises(ValueError, match="field 'code'.*integers expected"):
            rec.write_rows([1.0], {"/status": {"code": [0.5], "s": [0.0], "e": [[0.0] * 3]}})
    assert read_run(path)["/status"]["code"].tolist() == codes.tolist()


def test_ros1_schema_is_the_ros1msg_foxglove_parses(tmp_path: Path) -> None:
    ch = Channel("/x", {"q": 3, "s": SCALAR, "code": INTEGER}, "two\nlines", {"q": "rad"})
    assert ch.ros1_name == "fxsmc/x"
    assert ch.ros1_schema() == ("# two\n# lines\nfloat64 t  # simulation time [s]\n"
                                "float64[3] q  # [rad]\nfloat64 s\nint64 code\n")
    assert ch.ros1_dtype().itemsize == 8 * 6


def test_ros1_nonfinite_raise_and_null(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    with RunRecorder(path, channels(), RUN_META, host=FIXED_HOST, encoding="ros1") as rec:
        with pytest.raises(ValueError, match=r"/wide: field 'x' at t=0\.0 has non-finite"):
            rec.write("/wide", 0.0, x=[0, 1, 2, math.nan, 4, 5, 6])
        with pytest.raises(ValueError, match=r"/wide: field 'x' at t=0\.002 has non-finite"):
            rec.write_rows([0.001, 0.002], {"/wide": {"x": [[0.0] * 7, [math.inf] + [0.0] * 6]}})
        rec.write("/wide", 0.0, x=np.arange(7.0))
    assert len(read_run(path)["/wide"]) == 1
    path = tmp_path / "null.mcap"
    with RunRecorder(path, channels(), RUN_META, host=FIXED_HOST, encoding="ros1",
                     nonfinite="null") as rec:
        rec.write_rows([0.0, 0.001], {"/wide": {"x": [[math.nan] * 7, [math.inf] * 7]}})
    x = read_run(path)["/wide"]
    assert np.isnan(x["x[1]"][0]) and np.isnan(x["x[1]"][1])  # as JSON: null -> NaN


def test_ros1_damaged_files_are_refused(tmp_path: Path) -> None:
    path = record(tmp_path / "run.mcap", make_data(seed=2, steps=100), encoding="ros1")
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(RecordingError, match="cut.mcap"):
        read_run(cut)
    flipped = bytearray(data)
    flipped[len(data) // 3] ^= 0x10
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(flipped))
    with pytest.raises(RecordingError, match="bad.mcap"):
        read_run(bad)


def test_unknown_encoding_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"encoding must be one of \['json', 'ros1'\], got 'cbor'"):
        RunRecorder(tmp_path / "x.mcap", channels(), RUN_META, encoding="cbor")  # type: ignore
    assert not list(tmp_path.iterdir())


def test_ros1_nonfinite_reads_back_as_json_does(tmp_path: Path) -> None:
    t = np.arange(4) * H
    data = _float_data(4, 4)
    data["/wide"]["x"][1, :3] = [math.inf, -math.inf, math.nan]
    data["/mixed"]["s"][2] = math.inf
    frames = {}
    for enc in ("json", "ros1"):
        _by_rows(tmp_path / f"{enc}.mcap", t, data, encoding=enc, nonfinite="null")
        frames[enc] = read_run(tmp_path / f"{enc}.mcap")
        with RunRecorder(tmp_path / f"{enc}-w.mcap", _float_channels(), RUN_META,
                         host=FIXED_HOST, encoding=enc, nonfinite="null") as rec:
            rec.write("/wide", 0.0, x=[math.inf, 1, 2, 3, 4, 5, 6])
        assert np.isnan(read_run(tmp_path / f"{enc}-w.mcap")["/wide"]["x[1]"][0])
    _frames_equal_bits(frames["json"], frames["ros1"])


@pytest.mark.parametrize("channels_, pattern", [
    ([Channel("/a/b", {"x": 1}), Channel("/a_b", {"x": 1})], "share the ros1 datatype name"),
    ([Channel("/a", {"_x": 1})], "may not begin with '_'"),
    ([Channel("/a", {"x": 1}, units={"x": "m\nfloat64 y"})], "spans lines"),
])
def test_ros1_refuses_what_ros1msg_cannot_carry(tmp_path: Path, channels_, pattern) -> None:
    with pytest.raises(ValueError, match=pattern):
        RunRecorder(tmp_path / "x.mcap", channels_, RUN_META, encoding="ros1")
    assert not list(tmp_path.iterdir())


def test_ros1_description_with_odd_line_breaks_reads_back(tmp_path: Path) -> None:
    ch = Channel("/a", {"x": 2}, "one\u2028two\r\nthree\rfour")
    path = tmp_path / "a.mcap"
    with RunRecorder(path, [ch], RUN_META, host=FIXED_HOST, encoding="ros1") as rec:
        rec.write("/a", 0.0, x=[1.0, 2.0])
    assert read_run(path)["/a"]["x[2]"].tolist() == [2.0]


def test_write_rows_refuses_strings_as_write_does(rec) -> None:
    with pytest.raises(ValueError, match="/wide: field 'x': a str is not a number"):
        rec.write_rows([0.0], {"/wide": {"x": [["1.5"] * 7]}})
