"""ros1 is the default encoding: recordings written that way read back (`read_run`) bit for
bit as the JSON ones, through the numpy chunk reader and through the mcap library's own
reader alike, and `mcap`'s reader decodes every message to the recorded values. (Foxglove's
reader: tests/test_foxglove_compat.py, both encodings.)"""

from __future__ import annotations

import inspect
import io
import re
import struct
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from mcap.reader import make_reader

import cosim.recording.chunk_reader as chunk_reader
from cosim.loop import RECORDED_GROUPS, run_scenario, simulate, write_run
from cosim.recording import read_run
from cosim.recording.robot import read_frames
from cosim.scenario import Scenario

REPO = Path(__file__).resolve().parents[1]
HOST = {"hostname": "test", "wall_clock_utc": "fixed"}


@pytest.fixture(scope="module")
def runs():
    return {"completed": simulate(Scenario(via="python", duration_s=0.3), progress=False),
            "diverged": simulate(Scenario(via="python", law="NFTSMC1", duration_s=0.3,
                                          max_velocity_rps=0.05), progress=False)}


def _same(a: dict[str, pd.DataFrame], b: dict[str, pd.DataFrame]) -> None:
    assert list(a) == list(b)
    for topic in a:
        pd.testing.assert_frame_equal(a[topic], b[topic], check_exact=True)
        assert a[topic].attrs == b[topic].attrs
        assert (a[topic].to_numpy().view("u8") == b[topic].to_numpy().view("u8")).all()


def test_ros1_is_the_default_everywhere():
    from fxsmc.cli import build_parser

    for fn in (write_run, run_scenario):
        assert inspect.signature(fn).parameters["encoding"].default == "ros1"
    cfg = yaml.safe_load((REPO / "workflows/config.yaml").read_text())
    assert cfg["recording"]["encoding"] == "ros1"
    smk = (REPO / "workflows/rules/simulate.smk").read_text()
    assert 'get("encoding", "ros1")' in smk
    args = build_parser().parse_args(["run", "--out", "x.mcap"])
    assert args.encoding == "ros1"
    args = build_parser().parse_args(["run", "--out", "x.mcap", "--encoding", "json"])
    assert args.encoding == "json"


def test_the_default_recording_is_ros1(runs, tmp_path):
    path = write_run(runs["completed"], tmp_path / "run.mcap", host=HOST)
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert {c.message_encoding for c in summary.channels.values()} == {"ros1"}
    # with MCAP's message indexes: Foxglove's indexed reader refuses chunks without them
    assert all(ci.message_index_offsets for ci in summary.chunk_indexes)


@pytest.mark.parametrize("name", ["completed", "diverged"])
def test_ros1_reads_back_bit_identical_to_json(runs, tmp_path, name, monkeypatch):
    result = runs[name]
    ros1 = write_run(result, tmp_path / "ros1.mcap", host=HOST, encoding="ros1")
    js = write_run(result, tmp_path / "json.mcap", host=HOST, encoding="json")
    fast = {enc: read_run(p) for enc, p in (("ros1", ros1), ("json", js))}
    _same(fast["ros1"], fast["json"])
    _same(fast["ros1"], result.frames())
    # the mcap library's reader underneath (what read_run did before the chunk reader)
    monkeypatch.setattr(chunk_reader, "usable", lambda summary: False)
    for enc, p in (("ros1", ros1), ("json", js)):
        _same(read_run(p), fast[enc])
        _same(read_run(p, topics=["/control", "/ee"]),
              {k: fast[enc][k] for k in ("/control", "/ee")})
    slow_frames = read_frames(ros1)
    monkeypatch.undo()
    frames = read_frames(ros1)
    assert frames.names == slow_frames.names and frames.parents == slow_frames.parents
    for a in ("t", "translation", "rotation"):
        assert np.array_equal(getattr(frames, a), getattr(slow_frames, a))


def _ros1_format(schema_text: str) -> tuple[list[tuple[str, int]], str]:
    """The fields (name, width) and the struct format of a flat ros1msg definition, parsed
    here on its own (not with cosim.recording's parser)."""
    fields, fmt = [], "<"
    for line in schema_text.splitlines():
        line = line.split("#")[0].strip()
        if not line:
            continue
        m = re.fullmatch(r"float64(?:\[(\d+)\])? (\w+)", line)
        assert m, line
        width = int(m[1] or 1)
        fields.append((m[2], width))
        fmt += "d" * width
    return fields, fmt


def test_mcaps_own_reader_decodes_the_recorded_values(runs, tmp_path):
    result = runs["completed"]
    path = write_run(result, tmp_path / "run.mcap", host=HOST)
    s = result.signals
    got: dict[str, list[tuple[float, ...]]] = {}
    layouts = {}
    with open(path, "rb") as f:
        reader = make_reader(io.BytesIO(f.read()), validate_crcs=True)
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            if channel.topic not in RECORDED_GROUPS:
                continue
            assert schema.encoding == "ros1msg" and channel.message_encoding == "ros1"
            layouts[channel.topic] = _ros1_format(schema.data.decode())
            got.setdefault(channel.topic, []).append(
                struct.unpack(layouts[channel.topic][1], message.data))
    assert set(got) == set(RECORDED_GROUPS)
    for topic, rows in got.items():
        arr = np.array(rows)
        fields, _ = layouts[topic]
        assert [name for name, _ in fields] == ["t", *RECORDED_GROUPS[topic]]
        assert np.array_equal(arr[:, 0], result.t)
        col = 1
        for name, width in fields[1:]:
            assert np.array_equal(arr[:, col:col + width].view("u8"),
                                  np.ascontiguousarray(s[name]).view("u8")), (topic, name)
            col += width


def test_a_file_without_message_indexes_reads_the_same(runs, tmp_path):
    """`read_run` does not use MCAP's message indexes: a file without them (the writer's
    option) reads as one with them."""
    from cosim.frames import record_robot, recorder_extras
    from cosim.loop import arm_for, channels_for, run_metadata
    from cosim.recording import RunRecorder

    result = runs["completed"]
    plain = write_run(result, tmp_path / "plain.mcap", host=HOST)
    urdf = arm_for(result.scenario).urdf_text
    s = result.signals
    meta = run_metadata(result.scenario)
    meta["status"] = result.status_record()
    with RunRecorder(tmp_path / "unindexed.mcap", channels_for(3, True), meta, host=HOST,
                     encoding="ros1", message_indexes=False,
                     **recorder_extras(urdf, "ros1")) as rec:
        rec.write_rows(result.t, {t: {n: s[n] for n in names}
                                  for t, names in RECORDED_GROUPS.items()})
        record_robot(rec, urdf, result.t, s)
    with open(tmp_path / "unindexed.mcap", "rb") as f:
        assert not any(ci.message_index_offsets
                       for ci in make_reader(f).get_summary().chunk_indexes)
    assert (tmp_path / "unindexed.mcap").stat().st_size < plain.stat().st_size
    _same(read_run(tmp_path / "unindexed.mcap"), read_run(plain))
