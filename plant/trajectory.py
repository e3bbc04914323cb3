"""The reference of Section 4: a Cartesian circle, its closed-form IK and analytic p_d, ṗ_d, p̈_d.

Signals (SI units; N = number of sample times):
    t            time (s), shape (N,) for `JointReference.sample`, a float for `.at`
    x_d(t)       tool-point position in the world frame (m),            shape (N, 3)
    ẋ_d, ẍ_d     its velocity (m/s) and acceleration (m/s^2),            shape (N, 3)
    q_d = p_d    joint reference (q1, q2, q3) (rad),                     shape (N, 3)
    ṗ_d, p̈_d     its rates (rad/s) and accelerations (rad/s^2),         shape (N, 3)

Path (the paper, Section 4), t in [0, 20] s:
    X = 0.85 - 0.01 t,   Y = 0.2 + 0.2 sin(0.5 t),   Z = 0.7 + 0.2 cos(0.5 t)   (m)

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

The branch is chosen once, at the reference's start time (t = 0 for the paper), as the one
of the four solutions (principal angles, not wrapped onto p(0)) nearest in Euclidean norm to
the paper's initial state p(0) = (-1.6, -1, -0.5) rad; the controller sees raw joint
differences, so wrapping the distance would pick a branch that only looks near. The same
branch formula is then used for every t, and q1, q2 are unwrapped (continuous in t).

For the paper's path and arm the chosen branch is shoulder "back", elbow "up" (q3 < 0):
    p_d(0)                = (-2.910502, -1.971797, -1.160578) rad
    e1(0) = p(0) - p_d(0) = ( 1.310502,  0.971797,  0.660578) rad,   |e1(0)| = 1.7602 rad
The other three at t = 0, with their distance from p(0):
    front/up   ( 0.231091, -1.169796,  1.160578) rad   2.4777 rad
    front/down ( 0.231091, -0.109991, -1.160578) rad   2.1404 rad
    back/down  (-2.910502, -3.031602,  1.160578) rad   2.9330 rad
Along [0, 20] s this branch stays far from singular: |det J| / (l2 l3 (l2 + l3)) >= 0.46. The
start is not at rest: ṗ_d(0) = (0.114098, -0.020515, 0.029858) rad/s.

Joint rates are exact, not finite differences: with J the analytic 3×3 position Jacobian
of the FK above and J̇ its analytic time derivative,
    ṗ_d = J⁻¹ ẋ_d,   p̈_d = J⁻¹ (ẍ_d - J̇ ṗ_d).
det J = r l2 l3 sin q3: singular on the shoulder axis (r = 0) and with the elbow
stretched or folded (sin q3 = 0). A point farther from S than l2 + l3 or nearer than |l2 - l3|,
or one where |det J| / (l2 l3 (l2 + l3)) < `DET_REL_TOL`, raises `TrajectoryError` naming t and
the point; this is checked on a grid over the whole span at construction and again for every
time `sample` is given.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from plant.robot import TABLE2_ARM, SerialArm

FloatArray = NDArray[np.float64]

PAPER_INITIAL_STATE_RAD: tuple[float, float, float] = (-1.6, -1.0, -0.5)
PAPER_DURATION_S = 20.0

# |det J| / (l2 l3 (l2 + l3)) = (|r| / (l2 + l3)) · |sin q3| lies in [0, 1], and J⁻¹ (hence
# ṗ_d, and p̈_d doubly) grows like its inverse. On the paper's path it stays >= 0.46; below 1e-3
# the reference would demand rates hundreds of times larger: treat as singular. For Table 2
# this is |r| < 1.3 mm with the elbow square, or |q3| (or |π - q3|) < 1e-3 rad with r ~ l2 + l3.
DET_REL_TOL = 1e-3

# Largest change of an unwrapped angle between grid points that we trust to follow the
# branch continuously (a jump of π is where the branch flips; this stays well below it).
_MAX_GRID_STEP_RAD = math.pi / 4

_REACH_SLACK = 1e-12  # relative to l2 + l3


class TrajectoryError(ValueError):
    """A reference the arm cannot follow: out of reach, singular, or outside its time span."""


class UnsupportedArmError(ValueError):
    """An arm whose structure is not the z-y-y arm the closed-form IK is written for."""


class CartesianPath(Protocol):
    """Tool-point path: each method maps times (s), shape S, to an array of shape S + (3,)."""

    def position(self, t: ArrayLike) -> FloatArray: ...

    def velocity(self, t: ArrayLike) -> FloatArray: ...

    def acceleration(self, t: ArrayLike) -> FloatArray: ...


@dataclass(frozen=True)
class CirclePath:
    """X = x0 + x_rate t, Y = y0 + y_amp sin(ω t), Z = z0 + z_amp cos(ω t); defaults = paper.

    Methods take times t (s) of any shape S and return shape S + (3,) (m, m/s, m/s^2).
    """

    x0_m: float = 0.85
    x_rate_mps: float = -0.01
    y0_m: float = 0.2
    y_amp_m: float = 0.2
    z0_m: float = 0.7
    z_amp_m: float = 0.2
    omega_radps: float = 0.5

    def __post_init__(self) -> None:
        for name in ("x0_m", "x_rate_mps", "y0_m", "y_amp_m", "z0_m", "z_amp_m", "omega_radps"):
            v = float(getattr(self, name))
            if not math.isfinite(v):
                raise ValueError(f"CirclePath.{name} must be finite, got {getattr(self, name)!r}")
            object.__setattr__(self, name, v)

    def position(self, t: ArrayLike) -> FloatArray:
        t = np.asarray(t, dtype=float)
        wt = self.omega_radps * t
        return np.stack(
            [
                self.x0_m + self.x_rate_mps * t,
                self.y0_m + self.y_amp_m * np.sin(wt),
                self.z0_m + self.z_amp_m * np.cos(wt),
            ],
            axis=-1,
        )

    def velocity(self, t: ArrayLike) -> FloatArray:
        t = np.asarray(t, dtype=float)
        w = self.omega_radps
        return np.stack(
            [
                np.full_like(t, self.x_rate_mps),
                self.y_amp_m * w * np.cos(w * t),
                -self.z_amp_m * w * np.sin(w * t),
            ],
            axis=-1,
        )

    def acceleration(self, t: ArrayLike) -> FloatArray:
        t = np.asarray(t, dtype=float)
        w = self.omega_radps
        return np.stack(
            [
                np.zeros_like(t),
                -self.y_amp_m * w * w * np.sin(w * t),
                -self.z_amp_m * w * w * np.cos(w * t),
            ],
            axis=-1,
        )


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


def _lengths(arm: ArmLike) -> ZYYArm:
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
    g = _lengths(arm)
    q = _joint_array(q, "q")
    q1, q2, q23 = q[..., 0], q[..., 1], q[..., 1] + q[..., 2]
    r = g.l2_m * np.cos(q2) + g.l3_m * np.cos(q23)
    h = g.l2_m * np.sin(q2) + g.l3_m * np.sin(q23)
    return np.stack([np.cos(q1) * r, np.sin(q1) * r, g.l1_m - h], axis=-1)


def jacobian(q: ArrayLike, arm: ArmLike = TABLE2_ARM) -> FloatArray:
    """∂fk/∂q (m/rad), shape (..., 3, 3): rows x, y, z; columns q1, q2, q3."""
    g = _lengths(arm)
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
    g = _lengths(arm)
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
    g = _lengths(arm)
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


def _first_out_of_reach(x: FloatArray, g: ZYYArm) -> tuple[int, float] | None:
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


def _reach_message(x: ArrayLike, rho: float, g: ZYYArm) -> str:
    return (
        f"the point {_fmt_point(x)} is out of reach: {rho:.6g} m from the shoulder "
        f"(0, 0, {g.l1_m:g}) m, reachable {abs(g.l2_m - g.l3_m):g} to {g.l2_m + g.l3_m:g} m"
    )


def ik(x: ArrayLike, branch: IKBranch, arm: ArmLike = TABLE2_ARM) -> FloatArray:
    """Joint angles (rad, principal values in (-π, π]) of tool points x (m), shape (..., 3).

    Raises `TrajectoryError` for a point out of reach; singular points are not refused here
    (the solution exists; `JointReference` refuses them because its rates would not).
    """
    g = _lengths(arm)
    x = _joint_array(x, "x")
    found = _first_out_of_reach(x, g)
    if found is not None:
        raise TrajectoryError(_reach_message(x.reshape(-1, 3)[found[0]], found[1], g))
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


def _fmt_point(p: ArrayLike) -> str:
    x, y, z = (float(c) for c in np.asarray(p).reshape(3))
    return f"({x:.6g}, {y:.6g}, {z:.6g}) m"


class JointReference:
    """p_d, ṗ_d, p̈_d of a Cartesian path through the closed-form IK of a z-y-y arm.

    path: the tool-point path (default: the paper's `CirclePath()`).
    arm: the arm (default `TABLE2_ARM`).
    t0_s, t1_s: the time span (s) the reference is defined and validated on.
    dt_s: grid step (s) for the validation and for following the branch continuously.
    initial_state_rad: p(0); the branch nearest to it at t0_s is chosen (if `branch` is None).
    branch: force a branch instead.

    Construction validates the whole span on the grid (reach, `DET_REL_TOL`) and raises
    `TrajectoryError` naming the first bad time and point.
    """

    def __init__(
        self,
        path: CartesianPath | None = None,
        arm: ArmLike = TABLE2_ARM,
        *,
        t0_s: float = 0.0,
        t1_s: float = PAPER_DURATION_S,
        dt_s: float = 1e-3,
        initial_state_rad: ArrayLike = PAPER_INITIAL_STATE_RAD,
        branch: IKBranch | None = None,
    ) -> None:
        self._path: CartesianPath = CirclePath() if path is None else path
        self._arm = _lengths(arm)
        t0, t1, dt = float(t0_s), float(t1_s), float(dt_s)
        if not (math.isfinite(t0) and math.isfinite(t1) and t1 >= t0):
            raise ValueError(f"need finite t0_s <= t1_s, got t0_s = {t0_s!r}, t1_s = {t1_s!r}")
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt_s must be finite and > 0, got {dt_s!r}")
        p0 = np.asarray(initial_state_rad, dtype=float)
        if p0.shape != (3,) or not np.isfinite(p0).all():
            raise ValueError(f"initial_state_rad must be three finite angles, got {p0!r}")
        self._t0, self._t1 = t0, t1
        self._initial_state = p0.copy()

        x0 = self._path.position(np.array([t0]))
        try:
            candidates = ik_solutions(x0, self._arm)[0]
        except TrajectoryError as exc:
            raise TrajectoryError(f"at t = {t0:.6g} s {exc}") from None
        if branch is None:
            dist = np.linalg.norm(candidates - p0, axis=-1)
            branch = BRANCHES[int(np.argmin(dist))]
        self._branch = branch

        # The unwrapped q1, q2 on the grid anchor every later query to the same continuous
        # branch: a query takes the 2π-representative nearest to the grid's interpolation.
        self._grid_t = self._grid(t0, t1, dt)
        q = self._principal(self._grid_t)
        unwrapped = np.unwrap(q[:, :2], axis=0)
        steps = np.abs(np.diff(unwrapped, axis=0))
        if steps.size and steps.max() > _MAX_GRID_STEP_RAD:
            k = int(np.argmax(steps.max(axis=1)))
            t_bad = float(self._grid_t[k + 1])
            raise TrajectoryError(
                f"at t = {t_bad:.6g} s (point {_fmt_point(self._path.position(t_bad))}) the "
                f"branch turns by {float(steps[k].max()):.3g} rad in one grid step of "
                f"{dt:g} s: cannot follow it continuously (refine dt_s, or the path passes "
                f"a branch switch)"
            )
        self._grid_q12 = unwrapped

    @staticmethod
    def _grid(t0: float, t1: float, dt: float) -> FloatArray:
        n = max(1, math.ceil((t1 - t0) / dt - 1e-9)) + 1
        return np.linspace(t0, t1, n)

    def _principal(self, t: FloatArray) -> FloatArray:
        """The branch's principal-value angles at times t (N,), checked for reach and det J."""
        x = self._path.position(t)
        found = _first_out_of_reach(x, self._arm)
        if found is not None:
            i, rho = found
            raise TrajectoryError(
                f"at t = {float(t[i]):.6g} s {_reach_message(x[i], rho, self._arm)}"
            )
        q = ik(x, self._branch, self._arm)
        measure = det_rel(q, self._arm)
        bad = ~(measure >= DET_REL_TOL)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            radial = math.hypot(float(x[i, 0]), float(x[i, 1]))
            q3 = float(q[i, 2])
            # det_rel is the product of these two factors; name the smaller one.
            if radial / (self._arm.l2_m + self._arm.l3_m) < abs(math.sin(q3)):
                where = f"on the shoulder axis (r = {radial:.3g} m)"
            else:
                kind = "stretched" if math.cos(q3) > 0.0 else "folded"
                where = f"with the elbow {kind} (q3 = {q3:.6g} rad)"
            raise TrajectoryError(
                f"at t = {float(t[i]):.6g} s the point {_fmt_point(x[i])} is singular {where}: "
                f"|det J| / (l2 l3 (l2 + l3)) = {float(measure[i]):.3g} < {DET_REL_TOL:g}"
            )
        return q

    # --- public API --------------------------------------------------------------------------

    @property
    def path(self) -> CartesianPath:
        return self._path

    @property
    def arm(self) -> ZYYArm:
        return self._arm

    @property
    def branch(self) -> IKBranch:
        return self._branch

    @property
    def span_s(self) -> tuple[float, float]:
        return self._t0, self._t1

    @property
    def initial_state_rad(self) -> FloatArray:
        return self._initial_state.copy()

    def validate(self, t0_s: float, t1_s: float, dt_s: float) -> None:
        """Check reach and `DET_REL_TOL` on an even grid over [t0_s, t1_s], step <= dt_s (s).

        Raises `TrajectoryError` naming the first bad time and point.
        """
        t0, t1, dt = float(t0_s), float(t1_s), float(dt_s)
        if not (math.isfinite(t0) and math.isfinite(t1) and t1 >= t0 and math.isfinite(dt)
                and dt > 0.0):
            raise ValueError(f"need finite t0_s <= t1_s and dt_s > 0, got {t0_s}, {t1_s}, {dt_s}")
        self._principal(self._grid(t0, t1, dt))

    def sample(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(q_d, dq_d, ddq_d) at times t (s), shape (N,): each (N, 3) in rad, rad/s, rad/s^2.

        Every time must lie in `span_s`; each is checked for reach and singularity.
        """
        t = np.asarray(t, dtype=float).reshape(-1)
        tol = 1e-9 * max(1.0, abs(self._t0), abs(self._t1))
        outside = ~((t >= self._t0 - tol) & (t <= self._t1 + tol))
        if outside.any():
            bad = float(t[np.flatnonzero(outside)[0]])
            raise TrajectoryError(
                f"t = {bad!r} s is outside the reference's span [{self._t0:g}, {self._t1:g}] s"
            )
        q = self._principal(t)
        anchor = np.stack(
            [np.interp(t, self._grid_t, self._grid_q12[:, j]) for j in range(2)], axis=-1
        )
        q[:, :2] += 2.0 * math.pi * np.round((anchor - q[:, :2]) / (2.0 * math.pi))

        dx = self._path.velocity(t)
        ddx = self._path.acceleration(t)
        jac = jacobian(q, self._arm)
        dq = np.linalg.solve(jac, dx[..., None])[..., 0]
        jdot_dq = np.einsum("nij,nj->ni", jacobian_dot(q, dq, self._arm), dq)
        ddq = np.linalg.solve(jac, (ddx - jdot_dq)[..., None])[..., 0]
        return q, dq, ddq

    def at(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(q_d, dq_d, ddq_d) at one time t (s), each shape (3,)."""
        q, dq, ddq = self.sample(np.array([float(t)]))
        return q[0], dq[0], ddq[0]

    def on_path_initial_state(self) -> FloatArray:
        """p_d at the span's start (rad), shape (3,): start here for zero joint error e1(0)."""
        return self.at(self._t0)[0]


def paper_reference(dt_s: float = 1e-3) -> JointReference:
    """The paper's reference: `CirclePath()` on `TABLE2_ARM` over [0, 20] s, branch nearest p(0)."""
    return JointReference(CirclePath(), TABLE2_ARM, t0_s=0.0, t1_s=PAPER_DURATION_S, dt_s=dt_s)


def on_path_initial_state() -> FloatArray:
    """p_d(0) of the paper's reference (rad), shape (3,): an initial state with e1(0) = 0.

    ṗ_d(0) is not zero (`paper_reference().at(0.0)[1]`): starting at rest still leaves e2(0).
    """
    return paper_reference().on_path_initial_state()


class JointSineReference:
    """A joint-space reference for any n: q_d,i(t) = c_i + a_i sin(w_i t + phi_i).

    For arms without a Cartesian path (the n-DOF checks); same `sample`/`at` interface as
    `JointReference`, with exact derivatives.
    """

    def __init__(self, center_rad, amplitude_rad, omega_rps, phase_rad=None) -> None:
        self.center = np.asarray(center_rad, dtype=float)
        n = self.center.shape[0]
        self.amplitude = np.broadcast_to(np.asarray(amplitude_rad, dtype=float), (n,)).copy()
        self.omega = np.broadcast_to(np.asarray(omega_rps, dtype=float), (n,)).copy()
        phase = 0.0 if phase_rad is None else phase_rad
        self.phase = np.broadcast_to(np.asarray(phase, dtype=float), (n,)).copy()
        for name in ("center", "amplitude", "omega", "phase"):
            v = getattr(self, name)
            if not np.all(np.isfinite(v)):
                raise ValueError(f"JointSineReference {name} must be finite, got {v}")

    @property
    def n_dof(self) -> int:
        return self.center.shape[0]

    def sample(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        t = np.asarray(t, dtype=float).reshape(-1, 1)
        arg = self.omega * t + self.phase
        q = self.center + self.amplitude * np.sin(arg)
        dq = self.amplitude * self.omega * np.cos(arg)
        ddq = -self.amplitude * self.omega**2 * np.sin(arg)
        return q, dq, ddq

    def at(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        q, dq, ddq = self.sample(np.array([float(t)]))
        return q[0], dq[0], ddq[0]

    def on_path_initial_state(self) -> FloatArray:
        return self.at(0.0)[0]
