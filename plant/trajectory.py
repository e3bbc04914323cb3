"""The reference of Section 4: a Cartesian circle, its closed-form IK and analytic p_d, ṗ_d, p̈_d.

Signals (SI units; N = number of sample times):
    t            time (s), shape (N,) for `JointReference.sample`, a float for `.at`
    x_d(t)       tool-point position in the world frame (m),            shape (N, 3)
    ẋ_d, ẍ_d     its velocity (m/s) and acceleration (m/s^2),            shape (N, 3)
    q_d = p_d    joint reference (q1, q2, q3) (rad),                     shape (N, 3)
    ṗ_d, p̈_d     its rates (rad/s) and accelerations (rad/s^2),         shape (N, 3)

Path (the paper, Section 4), t in [0, 20] s:
    X = 0.85 - 0.01 t,   Y = 0.2 + 0.2 sin(0.5 t),   Z = 0.7 + 0.2 cos(0.5 t)   (m)

The arm's kinematics (FK, Jacobians, the closed-form IK and its four branches) are in
`plant.kinematics`; this module holds the reference signals built on them.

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

Joint rates are exact, not finite differences: with J the analytic position Jacobian and J̇
its time derivative (`plant.kinematics`),
    ṗ_d = J⁻¹ ẋ_d,   p̈_d = J⁻¹ (ẍ_d - J̇ ṗ_d).
A point out of reach, or one where |det J| / (l2 l3 (l2 + l3)) < `DET_REL_TOL`, raises
`TrajectoryError` naming t and the point; this is checked on a grid over the whole span at
construction and again for every time `sample` is given.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike

from plant.kinematics import (
    BRANCHES,
    DET_REL_TOL,
    ArmLike,
    FloatArray,
    IKBranch,
    TrajectoryError,
    ZYYArm,
    arm_lengths,
    det_rel,
    first_out_of_reach,
    fmt_point,
    ik,
    ik_solutions,
    jacobian,
    jacobian_dot,
    reach_message,
)
from plant.robot import TABLE2_ARM

PAPER_INITIAL_STATE_RAD: tuple[float, float, float] = (-1.6, -1.0, -0.5)
PAPER_DURATION_S = 20.0  # the experiment's span (s): Scenario's, the FMUs' and the system's
PAPER_STEP_S = 1e-3      # the communication step h (s), 1 ms: the same readers
# Plant steps per communication step: 0.1 ms substeps. Not in the paper (its Simscape solver
# picks its own steps): chosen, and listed in reports/deviations.py. Scenario and the Plant
# FMU read it.
DEFAULT_SUBSTEPS = 10


# Largest change of an unwrapped angle between grid points that we trust to follow the
# branch continuously (a jump of π is where the branch flips; this stays well below it).
_MAX_GRID_STEP_RAD = math.pi / 4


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
        self._arm = arm_lengths(arm)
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
                f"at t = {t_bad:.6g} s (point {fmt_point(self._path.position(t_bad))}) the "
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
        found = first_out_of_reach(x, self._arm)
        if found is not None:
            i, rho = found
            raise TrajectoryError(
                f"at t = {float(t[i]):.6g} s {reach_message(x[i], rho, self._arm)}"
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
                f"at t = {float(t[i]):.6g} s the point {fmt_point(x[i])} is singular {where}: "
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


def paper_reference(dt_s: float = PAPER_STEP_S) -> JointReference:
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


__all__ = [
    "PAPER_DURATION_S", "PAPER_INITIAL_STATE_RAD", "CartesianPath", "CirclePath", "IKBranch",
    "JointReference", "JointSineReference", "TrajectoryError", "ZYYArm", "on_path_initial_state",
    "paper_reference",
]
