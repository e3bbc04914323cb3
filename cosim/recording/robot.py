"""The robot in a recording, for Foxglove's 3-D panel: URDF, link frames, reference and trail.

    RunRecorder(..., encoded=robot_channels(enc), attachments=attachments_for(urdf_text))
    write_robot(rec, urdf_text, frames, x, x_d)              # after the numeric rows
    frames = read_frames(path)                               # None for an older recording
    urdf = read_robot_description(path)                      # None for an older recording

Channels (Foxglove's types, in the recording's encoding; `cosim.recording.foxglove`):
- ``/robot_description`` (``std_msgs/String``): one message at t = 0, the URDF text in
  ``data``; Foxglove's URDF layer takes this topic as its source. The same text is the
  attachment ``robot.urdf`` (media type ``application/xml``).
- ``/tf`` (``foxglove.FrameTransforms``): at every frame time, one transform per URDF link,
  child = the link name, parent = its parent link (the root's parent ``"world"``), the
  link's pose in its parent (translation in m, quaternion x, y, z, w) with full float64
  precision. 50 Hz by default (`FRAME_RATE_HZ`), at times of the numeric channels.
- ``/scene/reference`` (``foxglove.SceneUpdate``): one message at t = 0, entity
  ``reference`` in frame ``world``: the tool-point reference as a line strip.
- ``/scene/trail`` (``foxglove.SceneUpdate``): at 10 Hz (`TRAIL_RATE_HZ`), entity ``trail``:
  the tool point over the last `TRAIL_S` seconds as a line strip (replacing the last one).
Line points are rounded to 1 µm: they are for display, and the rounding lets zstd shrink them.
"""

from __future__ import annotations

import dataclasses
import json
import os
import struct
from typing import Any, Final

import numpy as np

from cosim.recording.channel import EncodedChannel, Encoding, RecordingError
from cosim.recording.foxglove import (
    FRAME_TRANSFORMS,
    SCENE_UPDATE,
    STRING,
    encode,
    frame_transforms_ros1,
    schema_of,
    stamp,
)

FRAME_RATE_HZ: Final = 50.0
TRAIL_RATE_HZ: Final = 10.0
TRAIL_S: Final = 2.0
TF_TOPIC: Final = "/tf"
DESCRIPTION_TOPIC: Final = "/robot_description"
REFERENCE_TOPIC: Final = "/scene/reference"
TRAIL_TOPIC: Final = "/scene/trail"
URDF_ATTACHMENT: Final = "robot.urdf"
_REFERENCE_RGBA: Final = (0.55, 0.55, 0.55, 1.0)
_TRAIL_RGBA: Final = (0.95, 0.45, 0.1, 1.0)


@dataclasses.dataclass(frozen=True)
class Frames:
    """Link frames over time, as recorded on ``/tf``.

    Attributes:
        t: (K,) frame times [s].
        names: F link names (child frame ids), parents before children.
        parents: F parent frame ids (``"world"`` for the root).
        translation: (K, F, 3) each link's origin in its parent [m].
        rotation: (K, F, 4) each link's orientation in its parent, unit quaternion x, y, z, w.
    """

    t: np.ndarray
    names: tuple[str, ...]
    parents: tuple[str, ...]
    translation: np.ndarray
    rotation: np.ndarray

    def world_positions(self) -> np.ndarray:
        """(K, F, 3) each link origin in ``world`` [m], the chain composed."""
        K, F = self.translation.shape[:2]
        pos = np.zeros((K, F, 3))
        rot = np.zeros((K, F, 3, 3))
        index = {name: i for i, name in enumerate(self.names)}
        for i, parent in enumerate(self.parents):
            R = quaternion_matrix(self.rotation[:, i])
            if parent not in index:  # a root: its parent is the fixed world frame
                pos[:, i], rot[:, i] = self.translation[:, i], R
                continue
            p = index[parent]
            pos[:, i] = pos[:, p] + np.einsum("kab,kb->ka", rot[:, p], self.translation[:, i])
            rot[:, i] = rot[:, p] @ R
        return pos


def quaternion_matrix(quat: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices of unit quaternions (..., 4) given as x, y, z, w."""
    x, y, z, w = np.moveaxis(np.asarray(quat, dtype=np.float64), -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def robot_channels(encoding: Encoding) -> list[EncodedChannel]:
    """The four robot channels in ``encoding`` (the URDF attachment: `attachments_for`)."""
    return [
        EncodedChannel(DESCRIPTION_TOPIC, schema_of(STRING, encoding),
                       "the URDF of the run's robot (Foxglove URDF layer source)"),
        EncodedChannel(TF_TOPIC, schema_of(FRAME_TRANSFORMS, encoding),
                       "every URDF link's pose in its parent link, from the recorded q"),
        EncodedChannel(REFERENCE_TOPIC, schema_of(SCENE_UPDATE, encoding),
                       "the tool-point reference path"),
        EncodedChannel(TRAIL_TOPIC, schema_of(SCENE_UPDATE, encoding),
                       f"the tool point over the last {TRAIL_S:g} s"),
    ]


def attachments_for(urdf_text: str) -> list[tuple[str, str, bytes]]:
    return [(URDF_ATTACHMENT, "application/xml", urdf_text.encode("utf-8"))]


def _ns(t: np.ndarray) -> list[int]:
    return [int(v) for v in np.rint(np.asarray(t, dtype=np.float64) * 1e9)]  # write()'s rule


def _line(entity_id: str, ns: int, points: np.ndarray, rgba) -> dict[str, Any]:
    pts = np.round(np.asarray(points, dtype=np.float64), 6)
    return {"timestamp": stamp(ns), "frame_id": "world", "id": entity_id,
            "frame_locked": True,
            "lines": [{"type": 0, "pose": {"orientation": {"w": 1.0}}, "thickness": 0.005,
                       "points": [{"x": x, "y": y, "z": z} for x, y, z in pts.tolist()],
                       "color": dict(zip("rgba", rgba, strict=True))}]}


def write_robot(rec, urdf_text: str, frames: Frames, t: np.ndarray, x: np.ndarray,
                x_d: np.ndarray) -> None:
    """Write the robot channels of `robot_channels` to ``rec`` (a `RunRecorder`).

    frames: the link frames at their times; t (K,) [s], x and x_d (K, 3) [m]: the tool point
    and its reference at the numeric channels' times.
    """
    enc = rec.encoding
    if len(t) == 0:
        return
    t0 = _ns(t[:1])[0]
    rec.write_encoded(DESCRIPTION_TOPIC, [t0], [encode(STRING, {"data": urdf_text}, enc)])
    ns = _ns(frames.t)
    if enc == "ros1":  # all messages at once, the same bytes as `encode` of each
        payloads = frame_transforms_ros1(ns, frames.parents, frames.names,
                                         frames.translation, frames.rotation)
        ns_loop: list[int] = []
    else:
        payloads, ns_loop = [], ns
    for k, n in enumerate(ns_loop):
        ts = stamp(n)
        payloads.append(encode(FRAME_TRANSFORMS, {"transforms": [
            {"timestamp": ts, "parent_frame_id": parent, "child_frame_id": name,
             "translation": dict(zip("xyz", frames.translation[k, i].tolist(), strict=True)),
             "rotation": dict(zip("xyzw", frames.rotation[k, i].tolist(), strict=True))}
            for i, (name, parent) in enumerate(zip(frames.names, frames.parents, strict=True))
        ]}, enc))
    rec.write_encoded(TF_TOPIC, ns, payloads)
    step = float(t[1] - t[0]) if len(t) > 1 else 1.0
    dense = max(1, int(round(1.0 / (FRAME_RATE_HZ * step))))
    rec.write_encoded(REFERENCE_TOPIC, [t0], [encode(SCENE_UPDATE, {"entities": [
        _line("reference", t0, x_d[::dense], _REFERENCE_RGBA)]}, enc)])
    every = max(1, int(round(1.0 / (TRAIL_RATE_HZ * step))))
    window = int(round(TRAIL_S / step))
    trail_ns, trail = [], []
    for k in range(0, len(t), every):
        n = _ns(t[k:k + 1])[0]
        pts = x[max(0, k - window):k + 1][::-1][::dense][::-1]  # ends at the current point
        trail_ns.append(n)
        trail.append(encode(SCENE_UPDATE, {"entities": [_line("trail", n, pts, _TRAIL_RGBA)]},
                            enc))
    rec.write_encoded(TRAIL_TOPIC, trail_ns, trail)


# ------------------------------------------------------------------------------ reading
def _decode_tf_ros1(data: bytes) -> list[tuple[str, str, tuple, tuple]]:
    """(parent, child, translation, rotation) of each transform of a ros1 FrameTransforms."""
    out = []
    view = memoryview(data)
    (count,), pos = struct.unpack_from("<I", view, 0), 4
    for _ in range(count):
        pos += 8  # time
        ids = []
        for _ in range(2):
            (n,) = struct.unpack_from("<I", view, pos)
            ids.append(bytes(view[pos + 4:pos + 4 + n]).decode("utf-8"))
            pos += 4 + n
        values = struct.unpack_from("<7d", view, pos)
        pos += 56
        out.append((ids[0], ids[1], values[:3], values[3:]))
    if pos != len(data):
        raise ValueError(f"{len(data) - pos} bytes left over")
    return out


def _decode_tf_json(data: bytes) -> list[tuple[str, str, tuple, tuple]]:
    msg = json.loads(data)
    return [(tr["parent_frame_id"], tr["child_frame_id"],
             tuple(tr["translation"][a] for a in "xyz"),
             tuple(tr["rotation"][a] for a in "xyzw")) for tr in msg["transforms"]]


def read_frames(path: str | os.PathLike[str]) -> Frames | None:
    """The ``/tf`` link frames of a recording, or None if it has none (an older file).

    Raises RecordingError if the file is damaged or the frames are inconsistent (a link
    missing at one time, a changed parent)."""
    from cosim.recording import chunk_reader
    from cosim.recording.reader import _DECODE_ERRORS, _describe, _open_data

    path, reader, summary, data = _open_data(path)
    channel = next((c for c in summary.channels.values() if c.topic == TF_TOPIC), None)
    if channel is None:
        return None
    decode = _decode_tf_ros1 if channel.message_encoding == "ros1" else _decode_tf_json
    times, rows = [], []
    try:
        if chunk_reader.usable(summary):  # the chunks decoded once, no record objects
            got = chunk_reader.messages(path, data, summary, [channel.id])[0][channel.id]
            times = got.log_times.tolist()
            rows = [decode(p) for p in got.payloads()]
        else:
            for _s, _c, message in reader.iter_messages(topics=[TF_TOPIC],
                                                        log_time_order=False):
                times.append(message.log_time)
                rows.append(decode(message.data))
    except (*_DECODE_ERRORS, UnicodeDecodeError) as exc:
        raise RecordingError(f"{path}: unreadable {TF_TOPIC} ({_describe(exc)})") from exc
    if not rows:
        return None
    links = tuple((p, c) for p, c, _, _ in rows[0])
    if any(tuple((p, c) for p, c, _, _ in row) != links for row in rows):
        raise RecordingError(f"{path}: {TF_TOPIC}: the links change between messages")
    return Frames(
        t=np.array(times, dtype=np.float64) * 1e-9,
        names=tuple(c for _, c in links), parents=tuple(p for p, _ in links),
        translation=np.array([[tr for _, _, tr, _ in row] for row in rows], dtype=np.float64),
        rotation=np.array([[q for _, _, _, q in row] for row in rows], dtype=np.float64))


def read_robot_description(path: str | os.PathLike[str]) -> str | None:
    """The URDF attached to a recording (``robot.urdf``), or None for an older recording.

    The file's CRCs (the data section holds the attachment) are checked first, by `_open`."""
    from cosim.recording.reader import _DECODE_ERRORS, _describe, _open

    path, reader, _summary = _open(path)
    try:
        for attachment in reader.iter_attachments():
            if attachment.name == URDF_ATTACHMENT:
                return attachment.data.decode("utf-8")
    except (*_DECODE_ERRORS, UnicodeDecodeError) as exc:
        raise RecordingError(f"{path}: unreadable attachment ({_describe(exc)})") from exc
    return None
