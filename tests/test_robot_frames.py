"""The robot channels of a recording: link frames equal pinocchio's FK of the recorded q, the
URDF is the run's, the numeric channels are untouched, older recordings still read.

The frames are written from pinocchio's joint-local placements (`cosim.frames`); here they are
read back from the file, composed along the chain with pinocchio's SE3 and compared with
pinocchio's world placement of each link frame (`framesForwardKinematics`, ``oMf``) at the
recorded q, for the Table 2 arm and a 6-DOF generated arm, in both encodings.
"""

from __future__ import annotations

import io

import numpy as np
import pinocchio as pin
import pytest
from mcap.reader import make_reader

from cosim.frames import LinkTree, decimation
from cosim.loop import RECORDED_GROUPS, channels_for, run_metadata, simulate, write_run
from cosim.parts import robot_for
from cosim.recording import RunRecorder, read_run
from cosim.recording.robot import (
    DESCRIPTION_TOPIC,
    FRAME_RATE_HZ,
    TF_TOPIC,
    read_frames,
    read_robot_description,
)
from cosim.scenario import Scenario
from plant.urdf import write_urdf

HOST = {"wall_clock_utc": "2000-01-01T00:00:00.000+00:00", "hostname": "test"}
SCENARIOS = {
    "arm3": Scenario(duration_s=0.3, via="python"),
    "arm6": Scenario(law="NFTSMC1", robot="arm6", reference="joint-sine", ic="on-path",
                     duration_s=0.3, via="python"),
}


@pytest.fixture(scope="module", params=[(r, e) for r in SCENARIOS for e in ("json", "ros1")],
                ids=lambda p: f"{p[0]}-{p[1]}")
def recorded(request, tmp_path_factory):
    robot, encoding = request.param
    result = simulate(SCENARIOS[robot], progress=False)
    path = write_run(result, tmp_path_factory.mktemp("frames") / "run.mcap", host=HOST,
                     encoding=encoding)
    return result, path


def _old_style(result, path, encoding):
    """The recording as write_run made it before the robot channels existed."""
    s = result.signals
    has_observer = "v2_hat" in s
    groups = {t: n for t, n in RECORDED_GROUPS.items() if has_observer or t != "/observer"}
    with RunRecorder(path, channels_for(s["q"].shape[1], has_observer),
                     run_metadata(result.scenario), host=HOST, encoding=encoding) as rec:
        rec.write_rows(result.t, {t: {nm: s[nm] for nm in names} for t, names in groups.items()})
    return path


def test_frames_compose_to_pinocchio_fk_of_the_recorded_q(recorded):
    result, path = recorded
    urdf = write_urdf(robot_for(result.scenario))
    model = pin.buildModelFromXML(urdf)
    data = model.createData()
    frames = read_frames(path)
    q_rec = read_run(path, ["/joint_state"])["/joint_state"]
    n = model.nq
    assert frames.names[0] == "base_link" and frames.names[-1] == "ee"
    assert frames.parents[0] == "world"
    link_names = {f.name for f in model.frames if f.type == pin.FrameType.BODY}
    assert set(frames.names) == link_names and len(frames.names) == n + 2
    stride = decimation(result.scenario.step_s, FRAME_RATE_HZ)
    # the frames' log times are those of every stride-th joint-state message
    np.testing.assert_array_equal(np.rint(frames.t * 1e9),
                                  np.rint(q_rec["t"].to_numpy()[::stride] * 1e9))
    assert 50 <= 1 / np.diff(frames.t).mean() <= 100
    for k in range(0, len(frames.t), 3):
        q = q_rec[[f"q[{i + 1}]" for i in range(n)]].to_numpy()[k * stride]
        pin.framesForwardKinematics(model, data, q)
        world = {"world": pin.SE3.Identity()}
        for i, (name, parent) in enumerate(zip(frames.names, frames.parents, strict=True)):
            x, y, z, w = frames.rotation[k, i]
            assert abs(x * x + y * y + z * z + w * w - 1) < 1e-12
            local = pin.SE3(pin.Quaternion(w, x, y, z).toRotationMatrix(),
                            frames.translation[k, i])
            world[name] = world[parent] * local
            expected = data.oMf[model.getFrameId(name)]
            err_pos = np.abs(world[name].translation - expected.translation).max()
            err_rot = np.linalg.norm(pin.log3(world[name].rotation.T @ expected.rotation))
            assert err_pos < 1e-9 and err_rot < 1e-9, (name, k, err_pos, err_rot)
    # the tool frame is the recorded tool point
    ee = frames.world_positions()[:, -1]
    x_rec = read_run(path, ["/ee"])["/ee"][["x[1]", "x[2]", "x[3]"]].to_numpy()[::stride]
    np.testing.assert_allclose(ee, x_rec, atol=1e-9, rtol=0)


def test_urdf_is_attached_and_on_its_topic(recorded):
    result, path = recorded
    urdf = write_urdf(robot_for(result.scenario))
    assert read_robot_description(path) == urdf
    reader = make_reader(io.BytesIO(path.read_bytes()))
    msgs = list(reader.iter_messages(topics=[DESCRIPTION_TOPIC]))
    assert len(msgs) == 1
    schema, channel, message = msgs[0]
    assert schema.name == "std_msgs/String"
    if channel.message_encoding == "json":
        import json

        assert json.loads(message.data) == {"data": urdf}
    else:  # ros1 string: uint32 length, then the bytes
        assert message.data[4:].decode() == urdf
        assert int.from_bytes(message.data[:4], "little") == len(urdf.encode())


def test_numeric_channels_are_bit_identical_to_a_recording_without_the_robot(recorded,
                                                                             tmp_path):
    result, path = recorded
    encoding = "ros1" if "ros1" in make_reader(io.BytesIO(path.read_bytes())).get_summary(
    ).schemas[1].encoding else "json"
    old = _old_style(result, tmp_path / "old.mcap", encoding)

    def payloads(p):
        out: dict[str, list[tuple[int, int, bytes]]] = {}
        for _s, ch, m in make_reader(io.BytesIO(p.read_bytes())).iter_messages(
                log_time_order=False):
            out.setdefault(ch.topic, []).append((m.log_time, m.sequence, m.data))
        return out

    new_p, old_p = payloads(path), payloads(old)
    assert set(new_p) - set(old_p) == {DESCRIPTION_TOPIC, TF_TOPIC, "/scene/reference",
                                       "/scene/trail"}
    for topic, msgs in old_p.items():
        assert new_p[topic] == msgs, topic
    new_frames, old_frames = read_run(path), read_run(old)
    assert list(new_frames) == list(old_frames)
    for topic, df in old_frames.items():
        assert df.equals(new_frames[topic]) and df.attrs == new_frames[topic].attrs, topic
    # the older file: no frames, no URDF, and it still reads
    assert read_frames(old) is None
    assert read_robot_description(old) is None


def test_link_tree_of_a_six_dof_arm_and_bad_input():
    urdf = write_urdf(robot_for(SCENARIOS["arm6"]))
    tree = LinkTree.from_urdf(urdf)
    assert tree.frames == ("base_link", *(f"link{i}" for i in range(1, 7)), "ee")
    assert tree.parents == ("world", "base_link", *(f"link{i}" for i in range(1, 7)))
    with pytest.raises(ValueError, match=r"shape \(K, 6\)"):
        tree.local_transforms(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="must be positive"):
        decimation(0.0, 50.0)


def test_encoded_channel_refuses_times_that_do_not_increase(tmp_path):
    from cosim.recording import Channel
    from cosim.recording.robot import attachments_for, robot_channels

    rec = RunRecorder(tmp_path / "x.mcap", [Channel("/a", {"v": 1})], {"case": "x"}, host=HOST,
                      encoded=robot_channels("json"), attachments=attachments_for("<robot/>"))
    rec.write_encoded(TF_TOPIC, [5], [b'{"transforms":[]}'])
    with pytest.raises(ValueError, match="increasing"):
        rec.write_encoded(TF_TOPIC, [5], [b'{"transforms":[]}'])
    with pytest.raises(ValueError, match="one payload per log time"):
        rec.write_encoded(TF_TOPIC, [6, 7], [b"{}"])
    with pytest.raises(ValueError, match="unknown encoded topic"):
        rec.write_encoded("/nope", [6], [b"{}"])
    rec.write("/a", 0.0, v=[1.0])
    rec.close()
    assert read_robot_description(tmp_path / "x.mcap") == "<robot/>"
    assert list(read_run(tmp_path / "x.mcap")) == ["/a"]
