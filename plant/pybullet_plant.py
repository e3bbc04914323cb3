"""Torque-controlled PyBullet plant (DIRECT mode) for a fixed-base serial arm.

Interface (shared with `plant.reference_plant.ReferencePlant`):
    reset(q0, dq0, t0=0)              joint positions (rad), velocities (rad/s), time (s)
    step(tau, h, substeps)            hold tau (N m) for h seconds over `substeps` internal steps
    q, dq, t                          state after the last step (copies)
    last_ddq                          (substeps, n) true joint accelerations (rad/s^2), one per
                                      internal step: pin.aba(q_k, v_k, tau_applied_k)
    last_tau_applied                  (substeps, n) torque that acted on each internal step
Only tau and the disturbance act: tau_applied = tau - disturbance(t_k, q_k, dq_k).

PyBullet's defaults are wrong for this use in several ways. Each is handled below and named
in `WORKAROUNDS`; tests switch one off at a time to show that it matters:
    fixed_base           useFixedBase=True (else the arm falls as a free body)
    inertia_from_file    URDF_USE_INERTIA_FROM_FILE (else inertia comes from collision shapes)
    motors_off           default velocity motors disabled (VELOCITY_CONTROL with force 0)
    zero_damping         linear/angular/joint damping set to 0 on every link (default 0.04)
    gravity              gravity set explicitly (PyBullet's default is 0)
    torque_every_step    TORQUE_CONTROL re-sent before every internal step (it lasts one step)
    max_joint_velocity   maxJointVelocity raised (silently capped at 100 rad/s)
    no_self_collision    no self-collision, and every link's collision mask cleared
    list_arguments       calculateMassMatrix / calculateInverseDynamics get Python lists of
                         floats (numpy arrays can crash the process)
    ee_from_com          tool position read from the zero-offset `ee` link's CoM (double
                         precision), not its link-frame pose (single precision, ~1e-7 m)
PyBullet integrates by semi-implicit Euler (first order), hence `substeps`.

The substep loop runs in C (`plant.native`) when the disturbance is a `PaperDisturbance` (or
None) and the stepping workarounds are on: a second DIRECT client, set up with the same
workarounds, on PyBullet's own physics, with the disturbance still evaluated at every
internal step with that step's state, in the same floating-point operations, so that q, dq
and the applied torques equal the Python loop's bit for bit (tests/test_native_plant.py).
The Python loop below stays for any other disturbance, for plants with a stepping workaround
switched off, and with `native=False`. The model queries use the Python client, which is
brought to the current state before anything that reads its state.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin

from plant._common import (
    Disturbance,
    JointState,
    PlantInputError,
    check_step,
    check_vector,
    load_pinocchio,
)
from plant.disturbance import PaperDisturbance
from plant.native import import_pybullet
from plant.robot import GRAVITY_MPS2

pb = import_pybullet()  # without the banner its C module prints on every run's stdout

# The workarounds that shape stepping; the native loop applies each of them itself.
STEP_WORKAROUNDS = frozenset(
    {
        "fixed_base",
        "inertia_from_file",
        "motors_off",
        "zero_damping",
        "gravity",
        "torque_every_step",
        "max_joint_velocity",
        "no_self_collision",
    }
)
# ... and the two that concern the model queries only.
WORKAROUNDS = STEP_WORKAROUNDS | {"list_arguments", "ee_from_com"}

_MAX_JOINT_VELOCITY_RPS = 1e6
_warned_native = False
_F64 = np.dtype(np.float64)
_UNSET = object()


def _floats(x) -> list[float]:
    return [float(v) for v in np.asarray(x, dtype=float).reshape(-1)]


class PyBulletPlant(JointState):
    """A PyBullet DIRECT-mode plant; one physics client per instance (instances are independent).

    urdf_path: URDF file of a fixed-base serial arm with revolute joints and an `ee` link.
    disturbance: f(t, q, dq) -> f_r + tau_d (N m), or None for no disturbance.
    workarounds: which pitfall handlings are active (default: all). Only tests remove any.
    native: run the substep loop in C when it can (None: if it builds here, else the Python
        loop with a warning; True: required; False: always the Python loop).
    """

    # |dq| (rad/s) PyBullet clamps each joint to (the workaround): cosim.loop names it
    max_joint_velocity_rps = _MAX_JOINT_VELOCITY_RPS

    def __init__(
        self,
        urdf_path: str | Path,
        *,
        disturbance: Disturbance | None = None,
        gravity_mps2: float = GRAVITY_MPS2,
        workarounds: frozenset[str] = WORKAROUNDS,
        native: bool | None = None,
    ) -> None:
        unknown = set(workarounds) - WORKAROUNDS
        if unknown:
            raise ValueError(f"unknown workarounds {sorted(unknown)}; known: {sorted(WORKAROUNDS)}")
        self._w = frozenset(workarounds)
        self.urdf_path = Path(urdf_path)
        if not self.urdf_path.is_file():
            raise FileNotFoundError(f"URDF not found: {self.urdf_path}")
        self._model = load_pinocchio(self.urdf_path, gravity_mps2)
        self._data = self._model.createData()
        self.n_dof = self._model.nv
        self.disturbance = disturbance
        self._gravity = float(gravity_mps2)

        self._cid = pb.connect(pb.DIRECT)
        if self._cid < 0:
            raise RuntimeError("could not start a PyBullet DIRECT client")
        flags = pb.URDF_USE_INERTIA_FROM_FILE if "inertia_from_file" in self._w else 0
        if "no_self_collision" not in self._w:
            flags |= pb.URDF_USE_SELF_COLLISION
        self._body = pb.loadURDF(
            str(self.urdf_path),
            useFixedBase="fixed_base" in self._w,
            flags=flags,
            physicsClientId=self._cid,
        )
        self._joints: list[int] = []
        self._ee_link: int | None = None
        for j in range(pb.getNumJoints(self._body, physicsClientId=self._cid)):
            info = pb.getJointInfo(self._body, j, physicsClientId=self._cid)
            if info[2] == pb.JOINT_REVOLUTE:
                self._joints.append(j)
            elif info[2] != pb.JOINT_FIXED:
                raise ValueError(f"joint {info[1].decode()} is neither revolute nor fixed")
            if info[12].decode() == "ee":
                self._ee_link = j
        if len(self._joints) != self.n_dof:
            raise ValueError(
                f"PyBullet sees {len(self._joints)} revolute joints, pinocchio {self.n_dof}"
            )
        if self._ee_link is None:
            raise ValueError(f"{self.urdf_path} has no link named 'ee'")

        c = self._cid
        pb.setGravity(0, 0, -self._gravity if "gravity" in self._w else 0.0, physicsClientId=c)
        for link in [-1, *range(pb.getNumJoints(self._body, physicsClientId=c))]:
            if "zero_damping" in self._w:
                pb.changeDynamics(self._body, link, linearDamping=0.0, angularDamping=0.0,
                                  jointDamping=0.0, physicsClientId=c)
            if "max_joint_velocity" in self._w:
                pb.changeDynamics(self._body, link, maxJointVelocity=_MAX_JOINT_VELOCITY_RPS,
                                  physicsClientId=c)
            if "no_self_collision" in self._w:
                pb.setCollisionFilterGroupMask(self._body, link, 0, 0, physicsClientId=c)
        if "motors_off" in self._w:
            pb.setJointMotorControlArray(self._body, self._joints, pb.VELOCITY_CONTROL,
                                         forces=[0.0] * self.n_dof, physicsClientId=c)
        self._h_internal: float | None = None
        self._torque_sent = False
        self.t = 0.0
        self.last_ddq = np.zeros((0, self.n_dof))
        self.last_tau_applied = np.zeros((0, self.n_dof))
        # Which client lags behind self._q, self._dq after the other one stepped.
        self._native = None
        # step's checks, cached: the (h, substeps) objects last validated, their values;
        self._step_ok: tuple = (_UNSET, _UNSET, 0.0, 0)
        self._judged, self._native_fits = _UNSET, False  # the disturbance last judged
        self._nan_rows: dict[int, np.ndarray] = {}  # last_ddq's NaN template per substeps
        self._native_stale = False
        self._python_stale = False
        if native is not False:
            self._native = self._start_native(required=bool(native))
        self.reset(np.zeros(self.n_dof), np.zeros(self.n_dof))

    def _start_native(self, *, required: bool):
        from plant.native import NativeBuildError, NativeClient, NativeError

        global _warned_native
        if not STEP_WORKAROUNDS <= self._w:
            if required:
                raise ValueError(f"native=True needs every stepping workaround; off: "
                                 f"{sorted(STEP_WORKAROUNDS - self._w)}")
            return None
        try:
            return NativeClient.like(self._cid, self._body, self._joints, self.urdf_path,
                                     gravity_z=-self._gravity,
                                     max_joint_velocity=_MAX_JOINT_VELOCITY_RPS)
        except (NativeBuildError, NativeError) as exc:
            if required:
                raise
            if not _warned_native:
                warnings.warn(f"PyBulletPlant: the native substep loop is unavailable, using "
                              f"the Python loop (much slower): {exc}", RuntimeWarning,
                              stacklevel=3)
                _warned_native = True
            return None

    def _native_applies(self) -> bool:
        d = self.disturbance
        if d is not self._judged:  # a PaperDisturbance is frozen: judged once per object
            self._judged, self._native_fits = d, d is None or (
                type(d) is PaperDisturbance and d.n_dof == self.n_dof)
        return self._native is not None and self._native_fits

    def _sync_python_client(self) -> None:
        """Bring the Python client to self._q, self._dq after native steps."""
        if self._python_stale:
            for j, qi, vi in zip(self._joints, self._q, self._dq, strict=True):
                pb.resetJointState(self._body, j, float(qi), float(vi), physicsClientId=self._cid)
            self._python_stale = False

    # -- state -------------------------------------------------------------------------
    def reset(self, q0, dq0, t0: float = 0.0) -> None:
        q0 = check_vector("q0", q0, self.n_dof)
        dq0 = check_vector("dq0", dq0, self.n_dof)
        for j, qi, vi in zip(self._joints, q0, dq0, strict=True):
            pb.resetJointState(self._body, j, float(qi), float(vi), physicsClientId=self._cid)
        self.t = float(t0)
        self._read_state()
        self._python_stale = False
        if self._native is not None:
            self._native.reset(q0, dq0)
            self._native_stale = False
            if not (np.array_equal(self._native.q, self._q)
                    and np.array_equal(self._native.dq, self._dq)):
                raise RuntimeError("the native and the Python PyBullet clients disagree on "
                                   "the state just set")

    def _read_state(self) -> None:
        states = pb.getJointStates(self._body, self._joints, physicsClientId=self._cid)
        self._q = np.array([s[0] for s in states])
        self._dq = np.array([s[1] for s in states])

    # -- integration -------------------------------------------------------------------
    def step(self, tau, h: float, substeps: int = 1, *, accelerations: str = "all") -> None:
        """Hold `tau` (N m) for `h` s, integrated in `substeps` semi-implicit Euler steps.

        accelerations: "all" fills `last_ddq` for every internal step; "first" only its
        first row (the others are NaN), which is what the closed loop records and saves
        substeps - 1 ABA evaluations per step.
        """
        # The common case checked cheaply (a finite sum: finite entries), else in full.
        if not (type(tau) is np.ndarray and tau.dtype is _F64 and tau.shape == (self.n_dof,)
                and math.isfinite(sum(tau.tolist()))):
            tau = check_vector("tau", tau, self.n_dof)
        ok = self._step_ok
        if not (h is ok[0] and substeps is ok[1]):  # not the very objects validated last
            ok = self._step_ok = (h, substeps, *check_step(h, substeps))
        h, substeps = ok[2], ok[3]
        if accelerations not in ("all", "first"):
            raise ValueError(f"accelerations must be 'all' or 'first', got {accelerations!r}")
        if self._native_applies():
            self._step_native(tau, h, substeps, accelerations == "all")
            return
        self._sync_python_client()
        dt = h / substeps
        c = self._cid
        if dt != self._h_internal:
            pb.setPhysicsEngineParameter(fixedTimeStep=dt, numSubSteps=0, physicsClientId=c)
            self._h_internal = dt
        # The hot loop works on Python floats: numpy's per-call overhead on 3-vectors costs
        # more than the arithmetic, and PyBullet wants lists anyway.
        n = self.n_dof
        tau_l = [float(v) for v in tau]
        q, dq = self._q.tolist(), self._dq.tolist()
        dist = self.disturbance
        values = getattr(dist, "values", None)
        ddq = np.full((substeps, n), np.nan)
        applied = []
        body, joints, resend = self._body, self._joints, "torque_every_step" in self._w
        for k in range(substeps):
            t_k = self.t + k * dt
            if dist is None:
                tau_k = tau_l
            else:
                d = values(t_k, q, dq) if values is not None else dist(t_k, np.array(q),
                                                                        np.array(dq))
                tau_k = [tau_l[i] - float(d[i]) for i in range(n)]
            if not all(map(math.isfinite, tau_k)):  # (a sum could overflow for huge values)
                # the engine has taken k internal steps: put it back to the state kept
                for j, qi, vi in zip(joints, self._q, self._dq, strict=True):
                    pb.resetJointState(body, j, float(qi), float(vi), physicsClientId=c)
                raise PlantInputError(
                    f"the disturbance at t = {t_k} s gave a non-finite torque {tau_k}"
                )
            applied.append(tau_k)
            if k == 0 or accelerations == "all":
                ddq[k] = pin.aba(self._model, self._data, np.array(q), np.array(dq),
                                 np.array(tau_k))
            if resend or not self._torque_sent:
                pb.setJointMotorControlArray(body, joints, pb.TORQUE_CONTROL, forces=tau_k,
                                             physicsClientId=c)
                self._torque_sent = True
            pb.stepSimulation(physicsClientId=c)
            states = pb.getJointStates(body, joints, physicsClientId=c)
            q = [st[0] for st in states]
            dq = [st[1] for st in states]
        self._q, self._dq = np.array(q), np.array(dq)
        self.t += h
        self.last_ddq = ddq
        self.last_tau_applied = np.array(applied)
        self._native_stale = self._native is not None

    def _step_native(self, tau: np.ndarray, h: float, substeps: int, all_rows: bool) -> None:
        nat = self._native
        if self._native_stale:
            nat.reset(self._q, self._dq)
            self._native_stale = False
        # A call that fails (not a refused torque) leaves the engine part-way: reset it
        # from self._q, self._dq next time.
        self._native_stale = True
        bad = nat.step(tau, self.t, h, substeps, self.disturbance, history=all_rows)
        self._native_stale = False
        if bad is not None:
            t_k = self.t + bad * (h / substeps)
            raise PlantInputError(f"the disturbance at t = {t_k} s gave a non-finite torque "
                                  f"{nat.tau_applied[bad].tolist()}")
        applied = nat.tau_applied[:substeps].copy()
        rows = self._nan_rows.get(substeps)
        if rows is None:
            rows = self._nan_rows[substeps] = np.full((substeps, self.n_dof), np.nan)
        ddq = rows.copy()
        ddq[0] = pin.aba(self._model, self._data, self._q, self._dq, applied[0])
        if all_rows:
            for k in range(1, substeps):
                ddq[k] = pin.aba(self._model, self._data, nat.q_hist[k], nat.dq_hist[k],
                                 applied[k])
        self._q, self._dq = nat.q.copy(), nat.dq.copy()
        self.t += h
        self.last_ddq = ddq
        self.last_tau_applied = applied
        self._python_stale = True

    @property
    def native(self) -> bool:
        """Whether steps with the current disturbance run the native substep loop."""
        return self._native_applies()

    # -- model queries (PyBullet's own computation) --------------------------------------
    def _args(self, x):
        return _floats(x) if "list_arguments" in self._w else np.asarray(x, dtype=float)

    def mass_matrix(self, q) -> np.ndarray:
        q = check_vector("q", q, self.n_dof)
        m = pb.calculateMassMatrix(self._body, self._args(q), physicsClientId=self._cid)
        return np.array(m)

    def inverse_dynamics(self, q, dq, ddq) -> np.ndarray:
        """tau = M(q) ddq + C(q, dq) dq + G(q), computed by PyBullet (N m)."""
        q = check_vector("q", q, self.n_dof)
        dq = check_vector("dq", dq, self.n_dof)
        ddq = check_vector("ddq", ddq, self.n_dof)
        tau = pb.calculateInverseDynamics(self._body, self._args(q), self._args(dq),
                                          self._args(ddq), physicsClientId=self._cid)
        return np.array(tau)

    def gravity(self, q) -> np.ndarray:
        z = [0.0] * self.n_dof
        return self.inverse_dynamics(q, z, z)

    def ee_position(self, q=None) -> np.ndarray:
        """Tool-point position in the world (m) at q (default: the current state).

        Sets the joint positions temporarily when q is given; the state is restored.
        """
        self._sync_python_client()
        if q is not None:
            q = check_vector("q", q, self.n_dof)
            saved = (self._q.copy(), self._dq.copy())
            for j, qi in zip(self._joints, q, strict=True):
                pb.resetJointState(self._body, j, float(qi), 0.0, physicsClientId=self._cid)
        ls = pb.getLinkState(self._body, self._ee_link, computeForwardKinematics=True,
                             physicsClientId=self._cid)
        pos = np.array(ls[0] if "ee_from_com" in self._w else ls[4])
        if q is not None:
            for j, qi, vi in zip(self._joints, *saved, strict=True):
                pb.resetJointState(self._body, j, float(qi), float(vi), physicsClientId=self._cid)
            self._read_state()
        return pos

    def contact_count(self) -> int:
        self._sync_python_client()
        pb.performCollisionDetection(physicsClientId=self._cid)
        return len(pb.getContactPoints(self._body, physicsClientId=self._cid))

    def base_position(self) -> np.ndarray:
        return np.array(pb.getBasePositionAndOrientation(self._body, physicsClientId=self._cid)[0])

    def close(self) -> None:
        native, self._native = getattr(self, "_native", None), None
        if native is not None:
            native.close()
        if self._cid is not None and self._cid >= 0:
            try:
                pb.disconnect(physicsClientId=self._cid)
            except pb.error:
                pass
            self._cid = -1

    def __enter__(self) -> PyBulletPlant:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass


__all__ = ["PyBulletPlant", "WORKAROUNDS", "STEP_WORKAROUNDS", "PlantInputError"]
