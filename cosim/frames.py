"""The link frames of a run: each URDF link's pose relative to its parent link, for Foxglove.

    tree = LinkTree.from_urdf(urdf_text)
    tr, quat = tree.local_transforms(q)      # (K, F, 3) m, (K, F, 4) x, y, z, w

Foxglove's 3-D panel places a URDF's links by the transforms it receives, one per link
(frame id = the URDF link name, parent = the parent link, the root's parent ``"world"``), so
a recording that carries these at 50 Hz shows the arm moving with no set-up.

Computed from the run's own URDF with pinocchio's *joint-local* placements (``data.liMi``,
the placement of joint j in its parent joint's frame after the joint's motion) and each link
frame's fixed placement in its joint; tests/test_frames.py composes the chain and compares it
with pinocchio's world placements of the frames (``data.oMf``), a different path.
"""

from __future__ import annotations

import dataclasses
from typing import Final

import numpy as np
import pinocchio as pin

from cosim.recording.robot import (
    FRAME_RATE_HZ,
    Frames,
    attachments_for,
    robot_channels,
    write_robot,
)
from plant._common import load_pinocchio

WORLD_FRAME: Final = "world"


@dataclasses.dataclass(frozen=True)
class LinkTree:
    """The URDF's links in parent-before-child order.

    Attributes:
        model: the pinocchio model of the URDF.
        frames: link names (Foxglove frame ids), e.g. ``("base_link", "link1", ..., "ee")``.
        parents: each link's parent link, ``"world"`` for the root.
        frame_ids: pinocchio frame id of each link (a BODY frame).
    """

    model: pin.Model
    frames: tuple[str, ...]
    parents: tuple[str, ...]
    frame_ids: tuple[int, ...]

    @classmethod
    def from_urdf(cls, urdf_text: str) -> LinkTree:
        model = load_pinocchio(urdf_text)
        body_ids = [i for i, f in enumerate(model.frames) if f.type == pin.FrameType.BODY]
        if not body_ids:
            raise ValueError("URDF has no links")
        body_set = set(body_ids)

        def parent_link(fid: int) -> int | None:
            # BODY <- JOINT (or FIXED_JOINT) <- BODY ...: the nearest BODY frame up the tree
            p = model.frames[fid].parentFrame
            while p not in body_set:
                if p == 0 or p == model.frames[p].parentFrame:
                    return None
                p = model.frames[p].parentFrame
            return p

        parent_of = {fid: parent_link(fid) for fid in body_ids}
        ordered: list[int] = []
        placed: set[int | None] = {None}
        while len(ordered) < len(body_ids):  # parents first (pinocchio's order already is)
            ready = [f for f in body_ids if f not in placed and parent_of[f] in placed]
            if not ready:
                raise ValueError("URDF links do not form a tree")
            ordered.extend(ready)
            placed.update(ready)
        names = tuple(model.frames[f].name for f in ordered)
        if WORLD_FRAME in names or len(set(names)) != len(names):
            raise ValueError(f"URDF link names {list(names)} must be distinct and not "
                             f"{WORLD_FRAME!r}")
        parents = tuple(WORLD_FRAME if parent_of[f] is None else model.frames[parent_of[f]].name
                        for f in ordered)
        return cls(model, names, parents, tuple(ordered))

    def local_transforms(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Each link's pose in its parent link at every row of ``q`` (K, n) [rad].

        Returns translations (K, F, 3) [m] and unit quaternions (K, F, 4) as x, y, z, w.
        """
        model = self.model
        q = np.asarray(q, dtype=np.float64)
        if q.ndim != 2 or q.shape[1] != model.nq:
            raise ValueError(f"q must have shape (K, {model.nq}), got {q.shape}")
        data = model.createData()
        K, F = q.shape[0], len(self.frames)
        tr = np.empty((K, F, 3))
        quat = np.empty((K, F, 4))
        index = {fid: i for i, fid in enumerate(self.frame_ids)}
        for k in range(K):
            pin.forwardKinematics(model, data, q[k])
            for i, fid in enumerate(self.frame_ids):
                frame = model.frames[fid]
                parent_fid = self._parent_fid(fid, index)
                if parent_fid is None:  # root: its placement in the universe joint
                    local = data.oMi[frame.parentJoint] * frame.placement
                else:
                    parent = model.frames[parent_fid]
                    if frame.parentJoint == parent.parentJoint:  # a fixed joint between them
                        local = parent.placement.inverse() * frame.placement
                    else:  # the child's joint moves relative to the parent's joint
                        local = (parent.placement.inverse() * data.liMi[frame.parentJoint]
                                 * frame.placement)
                tr[k, i] = local.translation
                quat[k, i] = pin.Quaternion(local.rotation).coeffs()  # x, y, z, w
        return tr, quat

    def _parent_fid(self, fid: int, index: dict[int, int]) -> int | None:
        parent = self.parents[index[fid]]
        return None if parent == WORLD_FRAME else self.frame_ids[self.frames.index(parent)]


def decimation(step_s: float, rate_hz: float) -> int:
    """The stride that samples a run of step ``step_s`` [s] at about ``rate_hz`` (>= 1)."""
    if not (step_s > 0 and rate_hz > 0):
        raise ValueError(f"step_s {step_s!r} and rate_hz {rate_hz!r} must be positive")
    return max(1, int(round(1.0 / (rate_hz * step_s))))


def robot_frames(urdf_text: str, t: np.ndarray, q: np.ndarray,
                 rate_hz: float = FRAME_RATE_HZ) -> Frames:
    """The link frames of a run at about ``rate_hz``: every stride-th row of ``t`` (K,) [s]
    and ``q`` (K, n) [rad], starting at the first."""
    t = np.asarray(t, dtype=np.float64)
    stride = decimation(float(t[1] - t[0]), rate_hz) if t.shape[0] > 1 else 1
    tree = LinkTree.from_urdf(urdf_text)
    tr, quat = tree.local_transforms(np.asarray(q)[::stride])
    return Frames(t[::stride], tree.frames, tree.parents, tr, quat)


def recorder_extras(urdf_text: str, encoding: str) -> dict:
    """The `RunRecorder` keyword arguments that add the robot channels and the URDF."""
    return {"encoded": robot_channels(encoding), "attachments": attachments_for(urdf_text)}


def record_robot(rec, urdf_text: str, t: np.ndarray, signals) -> None:
    """Write the robot channels of a run (``signals`` with q, x, x_d) after its rows."""
    if np.asarray(t).shape[0] == 0:
        return
    write_robot(rec, urdf_text, robot_frames(urdf_text, t, signals["q"]), t,
                signals["x"], signals["x_d"])
