"""Foxglove compatibility: our recordings open in Foxglove's own MCAP reader, every field plots.

`tests/foxglove/check.mjs` reads a file with the TypeScript packages Foxglove uses
(``@mcap/core``'s McapIndexedReader, ``@mcap/support``'s zstd decompression), applies
Foxglove's rule for JSON-schema channels (object schemas of numbers, integers and number
arrays; no type lists) and checks every message against its schema and the counts against the
file's statistics. Nothing here goes through the Python mcap library that wrote the file,
except to craft broken files for the negative tests.

Needs ``node`` and ``tests/foxglove/node_modules`` (``.ci/setup`` runs ``npm ci`` there);
skipped otherwise.
"""

from __future__ import annotations

import json
import math
import shutil
import subprocess
from pathlib import Path
from typing import Any

import pytest

from cosim.recording import INTEGER, SCALAR, Channel, RunRecorder

FOXGLOVE_DIR = Path(__file__).resolve().parent / "foxglove"
CHECK = FOXGLOVE_DIR / "check.mjs"
NODE = shutil.which("node")
FIXED_HOST = {"wall_clock_utc": "2000-01-01T00:00:00.000+00:00", "hostname": "test"}

pytestmark = [
    pytest.mark.skipif(NODE is None, reason="node is not installed (needed for Foxglove's reader)"),
    pytest.mark.skipif(
        not (FOXGLOVE_DIR / "node_modules" / "@mcap" / "core").is_dir(),
        reason="tests/foxglove/node_modules is missing: run `npm ci` in tests/foxglove "
        "(.ci/setup does)",
    ),
]


def run_check(path: Path) -> subprocess.CompletedProcess[str]:
    assert NODE is not None
    return subprocess.run(
        [NODE, str(CHECK), str(path)], capture_output=True, text=True, timeout=300, check=False
    )


def check_ok(path: Path) -> dict[str, Any]:
    proc = run_check(path)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.strip().splitlines()
    assert len(lines) == 1, proc.stdout
    summary = json.loads(lines[0])
    assert summary["ok"] is True
    return summary


def plot_paths(channel: Channel) -> list[str]:
    """Foxglove message paths (0-based) of every numeric field, ``t`` first."""
    paths = [f"{channel.topic}.t"]
    for name, kind in channel.fields.items():
        if isinstance(kind, int):
            paths.extend(f"{channel.topic}.{name}[{i}]" for i in range(kind))
        else:
            paths.append(f"{channel.topic}.{name}")
    return paths


def assert_plottable(summary: dict[str, Any], channels: list[Channel], counts: dict[str, int]):
    assert set(summary["topics"]) == {ch.topic for ch in channels}
    for ch in channels:
        got = summary["topics"][ch.topic]
        assert got["count"] == counts[ch.topic], ch.topic
        assert got["fields"] == plot_paths(ch), ch.topic
        assert got["schema"] in (ch.schema_name, ch.ros1_name)
    assert summary["message_count"] == sum(counts.values())
    assert summary["metadata"] == ["fxsmc.run", "fxsmc.host"]


# --------------------------------------------------------------------------- a real run


@pytest.fixture(scope="module", params=["json", "ros1"])
def real_run(tmp_path_factory, request):
    from cosim.loop import channels_for, simulate, write_run
    from cosim.scenario import Scenario

    result = simulate(Scenario(duration_s=0.2), progress=False)
    path = write_run(result, tmp_path_factory.mktemp("foxglove") / "run.mcap", host=FIXED_HOST,
                     encoding=request.param)
    channels = channels_for(result.signals["q"].shape[1], "v2_hat" in result.signals)
    return path, channels, int(result.t.shape[0])


def test_real_run_opens_and_every_field_is_plottable(real_run):
    path, channels, steps = real_run
    assert steps > 0
    summary = check_ok(path)
    assert_plottable(summary, channels, {ch.topic: steps for ch in channels})
    assert all(t["nulls"] == 0 for t in summary["topics"].values())
    assert summary["library"].startswith("fxsmc.recorder/1 ")


def test_truncated_copy_is_refused(real_run, tmp_path):
    path = real_run[0]
    data = path.read_bytes()
    bad = tmp_path / "truncated.mcap"
    bad.write_bytes(data[: len(data) // 2])
    proc = run_check(bad)
    assert proc.returncode == 1
    assert proc.stdout == ""
    assert "check.mjs:" in proc.stderr and str(bad) in proc.stderr


def test_damaged_chunk_is_refused(real_run, tmp_path):
    data = bytearray(real_run[0].read_bytes())
    data[len(data) // 4] ^= 0x40  # inside the (only) zstd chunk
    bad = tmp_path / "flipped.mcap"
    bad.write_bytes(bytes(data))
    proc = run_check(bad)
    assert proc.returncode == 1, proc.stdout
    assert proc.stderr.strip()


# --------------------------------------------------------------------------- every field kind


@pytest.mark.parametrize("encoding", ["json", "ros1"])
def test_scalar_integer_null_and_many_chunks(tmp_path, encoding):
    channels = [
        Channel("/a", {"v": 2, "e": SCALAR, "status": INTEGER}, "all kinds", {"v": "m"}),
        Channel("/b/c", {"w": 1}),
    ]
    path = tmp_path / "kinds.mcap"
    with RunRecorder(
        path, channels, {"case": "kinds"}, host=FIXED_HOST, nonfinite="null", chunk_size=2048,
        encoding=encoding,
    ) as rec:
        for k in range(300):
            t = k * 1e-3
            rec.write("/a", t, v=[k, math.nan if k == 7 else -k],
                      e=math.inf if k == 3 else 0.5, status=-1 if k == 9 else k % 3)
            if k % 3 == 0:
                rec.write("/b/c", t, w=[1.0])
    summary = check_ok(path)
    assert_plottable(summary, channels, {"/a": 300, "/b/c": 100})
    assert summary["topics"]["/a"]["nulls"] == 2
    assert summary["topics"]["/b/c"]["nulls"] == 0
    assert summary["chunk_count"] > 1


# --------------------------------------------------------------------------- what Foxglove refuses


def _write_raw(path: Path, schema: dict[str, Any], messages: list[bytes]) -> None:
    """A well-formed MCAP file with one json/jsonschema channel, written with mcap directly."""
    from mcap.writer import CompressionType, Writer

    with path.open("wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD)
        w.start(profile="", library="test")
        sid = w.register_schema("fxsmc.x", "jsonschema", json.dumps(schema).encode())
        cid = w.register_channel("/x", "json", sid)
        for k, data in enumerate(messages):
            w.add_message(cid, log_time=k * 1_000_000, publish_time=k * 1_000_000, data=data,
                          sequence=k)
        w.finish()


def _schema(**props: Any) -> dict[str, Any]:
    return {"type": "object", "properties": {"t": {"type": "number"}, **props}}


VEC2 = {"type": "array", "items": {"type": "number"}, "minItems": 2, "maxItems": 2}


@pytest.mark.parametrize(
    ("schema", "message", "problem"),
    [
        (_schema(v=VEC2), '{"t":0,"v":[1,2]}', None),
        (_schema(e={"type": ["number", "null"]}), '{"t":0,"e":1}', "type list"),
        (_schema(v={"type": "array", "items": {"type": "number"}}), '{"t":0,"v":[1]}',
         "minItems"),
        (_schema(s={"type": "string"}), '{"t":0,"s":"a"}', "not numeric"),
        ({"properties": {"t": {"type": "number"}}}, '{"t":0}', '"type": "object"'),
        (_schema(v=VEC2), '{"t":0,"v":[1]}', "has 1 items"),
        (_schema(v=VEC2), '{"t":0,"v":[1,null]}', "null"),
        (_schema(v=VEC2), '{"t":0}', "keys"),
        (_schema(e={"type": "integer"}), '{"t":0,"e":1.5}', "not an integer"),
        (_schema(v=VEC2), '{"t":0.5,"v":[1,2]}', "log time differs"),
    ],
    ids=["control", "type-list", "unsized-array", "string", "no-object-type", "short-array",
         "null-not-allowed", "missing-field", "non-integer", "t-vs-log-time"],
)
def test_foxglove_rule_is_enforced(tmp_path, schema, message, problem):
    path = tmp_path / "raw.mcap"
    _write_raw(path, schema, [message.encode()])
    proc = run_check(path)
    if problem is None:
        assert proc.returncode == 0, proc.stderr
    else:
        assert proc.returncode == 1, proc.stdout
        assert problem in proc.stderr


# --------------------------------------------------------------------------- the robot channels


def test_robot_channels_decode_with_foxglove_schemas_and_urdf_is_attached(real_run):
    """Frames, scene and URDF text read with @foxglove/schemas' own definitions (robot.mjs)."""
    from cosim.parts import robot_for
    from cosim.recording import read_metadata
    from cosim.scenario import Scenario
    from plant.urdf import write_urdf

    path, _channels, steps = real_run
    summary = check_ok(path)
    scenario = Scenario(**read_metadata(path)["fxsmc.run"]["scenario"])
    urdf = write_urdf(robot_for(scenario))
    robot = summary["robot"]
    json_names = {"/tf": "foxglove.FrameTransforms", "/scene/reference": "foxglove.SceneUpdate",
                  "/scene/trail": "foxglove.SceneUpdate", "/robot_description": "std_msgs/String"}
    ros1 = robot["/tf"]["schema"].startswith("foxglove_msgs/")
    assert {t: r["schema"] for t, r in robot.items()} == {
        t: (n.replace("foxglove.", "foxglove_msgs/") if ros1 else n)
        for t, n in json_names.items()}
    assert robot["/robot_description"]["count"] == 1
    assert robot["/robot_description"]["text"] == urdf
    assert summary["attachments"] == [{"name": "robot.urdf", "media_type": "application/xml",
                                       "size": len(urdf.encode()), "text": urdf}]
    # one transform per link per message, the chain world -> base_link -> ... -> ee
    chain = ["base_link", "link1", "link2", "link3", "ee"]
    assert robot["/tf"]["frames"] == sorted(f"{p}>{c}" for p, c in
                                            zip(["world", *chain[:-1]], chain, strict=True))
    assert robot["/tf"]["count"] == (steps + 19) // 20  # 50 Hz of a 1 kHz run
    assert robot["/tf"]["transforms"] == 5 * robot["/tf"]["count"]
    assert robot["/scene/reference"]["count"] == 1 and robot["/scene/reference"]["points"] > 1
    assert robot["/scene/trail"]["count"] == (steps + 99) // 100  # 10 Hz
    assert summary["robot_message_count"] == sum(r["count"] for r in robot.values())


@pytest.mark.parametrize("encoding", ["json", "ros1"])
def test_a_schema_that_differs_from_foxglove_is_refused(tmp_path, monkeypatch, encoding):
    import cosim.recording.foxglove as fx
    from cosim.recording.robot import TF_TOPIC, robot_channels

    title, ros1_name, fields = fx.TYPES["FrameTransform"]
    renamed = [("child_frame", k, c) if n == "child_frame_id" else (n, k, c)
               for n, k, c in fields]
    monkeypatch.setitem(fx.TYPES, "FrameTransform", (title, ros1_name, renamed))
    path = tmp_path / "bad.mcap"
    with RunRecorder(path, [Channel("/a", {"v": 1})], {"case": "bad"}, host=FIXED_HOST,
                     encoding=encoding, encoded=robot_channels(encoding)) as rec:
        rec.write("/a", 0.0, v=[1.0])
        rec.write_encoded(TF_TOPIC, [0], [fx.encode("FrameTransforms", {"transforms": [
            {"parent_frame_id": "world", "child_frame": "base_link"}]}, encoding)])
    proc = run_check(path)
    assert proc.returncode == 1, proc.stdout
    assert "differs from Foxglove's" in proc.stderr
