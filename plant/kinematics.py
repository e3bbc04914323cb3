"""Kinematics of the z-y-y arm: FK, the analytic Jacobian and its rate, the four IK branches.

Shapes: joint angles q (rad) and tool points x (m) are (..., 3); Jacobians (..., 3, 3).

Arm (`plant.robot.TABLE2_ARM`, "z-y-y"): joint 1 about world z with the shoulder S = (0, 0, l1);
joints 2 and 3 about the local y axis; link 2 of length l2 and the tool at l3 along the local x
of link 3. A rotation by θ about +y maps local x to (cos θ, 0, -sin θ), hence

    r = l2 cos q2 + l3 cos(q2 + q3),   h = l2 sin q2 + l3 sin(q2 + q3)
    x = cos q1 · r,   y = sin q1 · r,   z = l1 - h.

l1, l2, l3 are read from the `SerialArm` (joint origins and tool offset); an arm of another
structure is refused with `UnsupportedArmError`.

Inverse kinematics. For a point (x, y, z) the in-plane problem is the planar 2R arm reaching
(r, h) = (±sqrt(x² + y²), l1 - z), so there are four solutions:
    shoulder "front": q1 = atan2(y, x),       r = +sqrt(x² + y²)
    shoulder "back":  q1 = atan2(y, x) ± π,   r = -sqrt(x² + y²)   (q1 taken in (-π, π])
    q3 = ±acos(D),  D = (r² + h² - l2² - l3²) / (2 l2 l3),
    q2 = atan2(h, r) - atan2(l3 sin q3, l2 + l3 cos q3).
"Elbow up" means the elbow lies above the straight line from shoulder to tool; since the
signed cross product of that line with the elbow is l2 l3 sin q3 along the signed radial
axis r, elbow up is q3 > 0 in the front family and q3 < 0 in the back family.

J is the analytic 3×3 position Jacobian of the FK above and J̇ its analytic time derivative
(`plant.trajectory` turns the Cartesian rates into joint rates with them).
det J = r l2 l3 sin q3: singular on the shoulder axis (r = 0) and with the elbow
stretched or folded (sin q3 = 0); `det_rel` is the measure |det J| / (l2 l3 (l2 + l3)) in
[0, 1] and `DET_REL_TOL` the level below which a reference treats a point as singular. `ik`
raises `TrajectoryError` for a point farther from S than l2 + l3 or nearer than |l2 - l3|.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from plant.robot import TABLE2_ARM, SerialArm

FloatArray = NDArray[np.float64]

# |det J| / (l2 l3 (l2 + l3)) = (|r| / (l2 + l3)) · |sin q3| lies in [0, 1], and J⁻¹ (hence
# ṗ_d, and p̈_d doubly) grows like its inverse. On the paper's path it stays >= 0.46; below 1e-3
# the reference would demand rates hundreds of times larger: treat as singular. For Table 2
# this is |r| < 1.3 mm with the elbow square, or |q3| (or |π - q3|) < 1e-3 rad with r ~ l2 + l3.
DET_REL_TOL = 1e-3

_REACH_SLACK = 1e-12  # relative to l2 + l3


class TrajectoryError(ValueError):
    """A reference the arm cannot follow: out of reach, singular, or outside its time span."""


class UnsupportedArmError(ValueError):
    """An arm whose structure is not the z-y-y arm the closed-form IK is written for."""


@dataclass(frozen=True)
class ZYYArm:
    """The three lengths (m) of a z-y-y arm: shoulder height l1, upper arm l2, forearm l3."""

    l1_m: float
    l2_m: float
    l3_m: float

    def __post_init__(self) -> None:
        for name in ("l1_m", "l2_m", "l3_m"):
            v = float(getattr(self, name))
            if not math.isfinite(v):
                raise UnsupportedArmError(f"ZYYArm.{name} must be finite, got {v!r}")
            object.__setattr__(self, name, v)
        if self.l2_m <= 0.0 or self.l3_m <= 0.0:
            raise UnsupportedArmError(
                f"link lengths must be > 0, got l2 = {self.l2_m} m, l3 = {self.l3_m} m"
            )

    @classmethod
    def from_arm(cls, arm: SerialArm) -> ZYYArm:
        """The lengths of `arm`, or `UnsupportedArmError` if it is not a z-y-y arm."""
        if arm.n_dof != 3:
            raise UnsupportedArmError(
                f"the closed-form IK is for the 3-joint z-y-y arm; {arm.name!r} has "
                f"{arm.n_dof} joints"
            )
        j1, j2, j3 = arm.joints
        expected = (
            (j1.axis, (0.0, 0.0, 1.0), f"{j1.name}.axis"),
            (j2.axis, (0.0, 1.0, 0.0), f"{j2.name}.axis"),
            (j3.axis, (0.0, 1.0, 0.0), f"{j3.name}.axis"),
            (j1.origin_m[:2], (0.0, 0.0), f"{j1.name}.origin_m (x, y)"),
            (j2.origin_m, (0.0, 0.0, 0.0), f"{j2.name}.origin_m"),
            (j3.origin_m[1:], (0.0, 0.0), f"{j3.name}.origin_m (y, z)"),
            (arm.tool_offset_m[1:], (0.0, 0.0), "tool_offset_m (y, z)"),
        )
        for got, want, label in expected:
            if any(abs(g - w) > 1e-12 for g, w in zip(got, want, strict=True)):
                raise UnsupportedArmError(
                    f"the closed-form IK is for a z-y-y arm (joint 1 about z above the base, "
                    f"joints 2, 3 about y, links along x); {arm.name!r} has {label} = {got}, "
                    f"expected {want}"
                )
        return cls(l1_m=j1.origin_m[2], l2_m=j3.origin_m[0], l3_m=arm.tool_offset_m[0])


ArmLike = SerialArm | ZYYArm


def arm_lengths(arm: ArmLike) -> ZYYArm:
    return arm if isinstance(arm, ZYYArm) else ZYYArm.from_arm(arm)


def _joint_array(q: ArrayLike, name: str) -> FloatArray:
    a = np.asarray(q, dtype=float)
    if a.ndim == 0 or a.shape[-1] != 3:
        raise ValueError(f"{name} must have shape (..., 3), got {a.shape}")
    return a


def _wrap(a: FloatArray) -> FloatArray:
    """Angles into (-π, π]."""
    return math.pi - np.mod(math.pi - a, 2.0 * math.pi)


def fk(q: ArrayLike, arm: ArmLike = TABLE2_ARM) -> FloatArray:
    """Tool-point position (m), shape (..., 3), of joint angles q (rad), shape (..., 3)."""
    g = arm_lengths(arm)
    q = _joint_array(q, "q")
    q1, q2, q23 = q[..., 0], q[..., 1], q[..., 1] + q[..., 2]
    r = g.l2_m * np.cos(q2) + g.l3_m * np.cos(q23)
    h = g.l2_m * np.sin(q2) + g.l3_m * np.sin(q23)
    return np.stack([np.cos(q1) * r, np.sin(q1) * r, g.l1_m - h], axis=-1)


def jacobian(q: ArrayLike, arm: ArmLike = TABLE2_ARM) -> FloatArray:
    """∂fk/∂q (m/rad), shape (..., 3, 3): rows x, y, z; columns q1, q2, q3."""
    g = arm_lengths(arm)
    q = _joint_array(q, "q")
    c1, s1 = np.cos(q[..., 0]), np.sin(q[..., 0])
    q23 = q[..., 1] + q[..., 2]
    l3s23, l3c23 = g.l3_m * np.sin(q23), g.l3_m * np.cos(q23)
    r = g.l2_m * np.cos(q[..., 1]) + l3c23
    h = g.l2_m * np.sin(q[..., 1]) + l3s23
    zero = np.zeros_like(r)
    return np.stack(
        [
            np.stack([-s1 * r, -c1 * h, -c1 * l3s23], axis=-1),
            np.stack([c1 * r, -s1 * h, -s1 * l3s23], axis=-1),
            np.stack([zero, -r, -l3c23], axis=-1),
        ],
        axis=-2,
    )


def jacobian_dot(q: ArrayLike, dq: ArrayLike, arm: ArmLike = TABLE2_ARM) -> FloatArray:
    """dJ/dt (m/(rad s)) along joint rates dq (rad/s), shape (..., 3, 3), by the chain rule."""
    g = arm_lengths(arm)
    q = _joint_array(q, "q")
    dq = _joint_array(dq, "dq")
    c1, s1 = np.cos(q[..., 0]), np.sin(q[..., 0])
    q23 = q[..., 1] + q[..., 2]
    l3s23, l3c23 = g.l3_m * np.sin(q23), g.l3_m * np.cos(q23)
    r = g.l2_m * np.cos(q[..., 1]) + l3c23
    h = g.l2_m * np.sin(q[..., 1]) + l3s23
    dq1, dq2, dq3 = dq[..., 0], dq[..., 1], dq[..., 2]
    w23 = dq2 + dq3
    dr = -h * dq2 - l3s23 * dq3
    dh = r * dq2 + l3c23 * dq3
    zero = np.zeros_like(r)
    return np.stack(
        [
            np.stack(
                [-c1 * dq1 * r - s1 * dr, s1 * dq1 * h - c1 * dh,
                 s1 * dq1 * l3s23 - c1 * l3c23 * w23],
                axis=-1,
            ),
            np.stack(
                [-s1 * dq1 * r + c1 * dr, -c1 * dq1 * h - s1 * dh,
                 -c1 * dq1 * l3s23 - s1 * l3c23 * w23],
                axis=-1,
            ),
            np.stack([zero, -dr, l3s23 * w23], axis=-1),
        ],
        axis=-2,
    )


def det_rel(q: ArrayLike, arm: ArmLike = TABLE2_ARM) -> FloatArray:
    """|det J| / (l2 l3 (l2 + l3)) in [0, 1], shape (...): the singularity measure."""
    g = arm_lengths(arm)
    q = _joint_array(q, "q")
    r = g.l2_m * np.cos(q[..., 1]) + g.l3_m * np.cos(q[..., 1] + q[..., 2])
    # det J = r l2 l3 sin q3 (expanding along the z row); the closed form avoids a 3×3 det.
    return np.abs(r * np.sin(q[..., 2])) / (g.l2_m + g.l3_m)


@dataclass(frozen=True)
class IKBranch:
    """One of the four IK solutions: shoulder family and elbow side (see the module docstring)."""

    shoulder: Literal["front", "back"]
    elbow: Literal["up", "down"]

    def __post_init__(self) -> None:
        if self.shoulder not in ("front", "back") or self.elbow not in ("up", "down"):
            raise ValueError(
                f"IKBranch needs shoulder in ('front', 'back') and elbow in ('up', 'down'), "
                f"got {self.shoulder!r}, {self.elbow!r}"
            )

    @property
    def q3_sign(self) -> float:
        # Elbow up has sin q3 of the same sign as the signed radial axis r (module docstring).
        same = (self.shoulder == "front") == (self.elbow == "up")
        return 1.0 if same else -1.0


BRANCHES: tuple[IKBranch, ...] = (
    IKBranch("front", "up"),
    IKBranch("front", "down"),
    IKBranch("back", "up"),
    IKBranch("back", "down"),
)


def first_out_of_reach(x: FloatArray, g: ZYYArm) -> tuple[int, float] | None:
    """(flat index, distance from the shoulder) of the first point of x (..., 3) out of reach."""
    rho = np.sqrt(x[..., 0] ** 2 + x[..., 1] ** 2 + (x[..., 2] - g.l1_m) ** 2).reshape(-1)
    # A point on the boundary sphere can land an ulp outside by rounding; it is reachable
    # (and then refused as singular, which is the truer diagnosis).
    slack = _REACH_SLACK * (g.l2_m + g.l3_m)
    bad = ~((rho >= abs(g.l2_m - g.l3_m) - slack) & (rho <= g.l2_m + g.l3_m + slack))  # and NaN
    if not bad.any():
        return None
    i = int(np.flatnonzero(bad)[0])
    return i, float(rho[i])


def reach_message(x: ArrayLike, rho: float, g: ZYYArm) -> str:
    return (
        f"the point {fmt_point(x)} is out of reach: {rho:.6g} m from the shoulder "
        f"(0, 0, {g.l1_m:g}) m, reachable {abs(g.l2_m - g.l3_m):g} to {g.l2_m + g.l3_m:g} m"
    )


def ik(x: ArrayLike, branch: IKBranch, arm: ArmLike = TABLE2_ARM) -> FloatArray:
    """Joint angles (rad, principal values in (-π, π]) of tool points x (m), shape (..., 3).

    Raises `TrajectoryError` for a point out of reach; singular points are not refused here
    (the solution exists; `JointReference` refuses them because its rates would not).
    """
    g = arm_lengths(arm)
    x = _joint_array(x, "x")
    found = first_out_of_reach(x, g)
    if found is not None:
        raise TrajectoryError(reach_message(x.reshape(-1, 3)[found[0]], found[1], g))
    azimuth = np.arctan2(x[..., 1], x[..., 0])
    radial = np.hypot(x[..., 0], x[..., 1])
    if branch.shoulder == "front":
        q1, r = azimuth, radial
    else:
        q1, r = _wrap(azimuth + math.pi), -radial
    h = g.l1_m - x[..., 2]
    # Rounding can put a reachable boundary point a few ulps beyond |D| = 1.
    d = np.clip((r * r + h * h - g.l2_m**2 - g.l3_m**2) / (2.0 * g.l2_m * g.l3_m), -1.0, 1.0)
    q3 = branch.q3_sign * np.arccos(d)
    q2 = _wrap(np.arctan2(h, r) - np.arctan2(g.l3_m * np.sin(q3), g.l2_m + g.l3_m * np.cos(q3)))
    return np.stack([q1, q2, q3], axis=-1)


def ik_solutions(x: ArrayLike, arm: ArmLike = TABLE2_ARM) -> FloatArray:
    """All four IK solutions (rad), shape (..., 4, 3), in the order of `BRANCHES`."""
    return np.stack([ik(x, b, arm) for b in BRANCHES], axis=-2)


def fmt_point(p: ArrayLike) -> str:
    x, y, z = (float(c) for c in np.asarray(p).reshape(3))
    return f"({x:.6g}, {y:.6g}, {z:.6g}) m"
