"""Reference plant: pinocchio's ABA integrated by classical RK4, torque held over the step.

Same interface as `plant.pybullet_plant.PyBulletPlant` (reset / step / q / dq / t /
last_ddq / last_tau_applied), written independently of PyBullet so that the two check
each other. The disturbance f(t, q, dq) is evaluated at every RK4 stage, so the state
dependent friction is integrated to fourth order where it is smooth (its Coulomb term
sign(dq) is not smooth at dq = 0, where the order drops locally).

Accuracy at the default internal step (h = 1 ms, 10 substeps -> 0.1 ms): on the paper's
open-loop test case the RK4 state error against a 4x finer RK4 solution is below 1e-12 rad
over 1 s (measured in tests/test_plants.py::test_reference_plant_own_error).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin

from plant._common import (
    Disturbance,
    JointState,
    check_step,
    check_vector,
    load_pinocchio,
)
from plant.disturbance import PaperDisturbance
from plant.robot import GRAVITY_MPS2


class ReferencePlant(JointState):
    """RK4 on pin.aba. urdf: a URDF path or text; disturbance as for PyBulletPlant."""

    def __init__(
        self,
        urdf: str | Path,
        *,
        disturbance: Disturbance | None = None,
        gravity_mps2: float = GRAVITY_MPS2,
    ) -> None:
        self._model = load_pinocchio(urdf, gravity_mps2)
        self._data = self._model.createData()
        self.n_dof = self._model.nv
        self.disturbance = disturbance
        self.t = 0.0
        self.last_ddq = np.zeros((0, self.n_dof))
        self.last_tau_applied = np.zeros((0, self.n_dof))
        self.reset(np.zeros(self.n_dof), np.zeros(self.n_dof))

    def reset(self, q0, dq0, t0: float = 0.0) -> None:
        self._q = check_vector("q0", q0, self.n_dof).copy()
        self._dq = check_vector("dq0", dq0, self.n_dof).copy()
        self.t = float(t0)

    def _tau_applied(self, t: float, q, dq, tau) -> np.ndarray:
        if self.disturbance is None:
            return tau
        if isinstance(self.disturbance, PaperDisturbance):  # the same values, faster
            return self.disturbance.applied(t, q, dq, tau)
        return tau - self.disturbance(t, q, dq)

    def _acc(self, t: float, q, dq, tau) -> np.ndarray:
        return pin.aba(self._model, self._data, q, dq, self._tau_applied(t, q, dq, tau))

    def step(self, tau, h: float, substeps: int = 1, *, accelerations: str = "all") -> None:
        """Hold `tau` (N m) for `h` s, integrated by `substeps` RK4 steps.

        accelerations: accepted for interface symmetry; RK4 needs every stage anyway, so
        `last_ddq` is always complete.
        """
        tau = check_vector("tau", tau, self.n_dof)
        h, substeps = check_step(h, substeps)
        dt = h / substeps
        ddq = np.empty((substeps, self.n_dof))
        applied = np.empty((substeps, self.n_dof))
        q, v = self._q, self._dq
        for k in range(substeps):
            t = self.t + k * dt
            applied[k] = self._tau_applied(t, q, v, tau)
            a1 = pin.aba(self._model, self._data, q, v, applied[k])
            ddq[k] = a1
            k1q, k1v = v, a1
            q2, v2 = q + 0.5 * dt * k1q, v + 0.5 * dt * k1v
            k2q, k2v = v2, self._acc(t + 0.5 * dt, q2, v2, tau)
            q3, v3 = q + 0.5 * dt * k2q, v + 0.5 * dt * k2v
            k3q, k3v = v3, self._acc(t + 0.5 * dt, q3, v3, tau)
            q4, v4 = q + dt * k3q, v + dt * k3v
            k4q, k4v = v4, self._acc(t + dt, q4, v4, tau)
            q = q + dt / 6.0 * (k1q + 2.0 * k2q + 2.0 * k3q + k4q)
            v = v + dt / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
            raise FloatingPointError(
                f"the reference plant's state became non-finite at t = {self.t + h} s"
            )
        self._q, self._dq = q, v
        self.t += h
        self.last_ddq = ddq
        self.last_tau_applied = applied

    # model queries, for symmetry with PyBulletPlant
    def mass_matrix(self, q) -> np.ndarray:
        q = check_vector("q", q, self.n_dof)
        m = pin.crba(self._model, self._data, q)
        return np.triu(m) + np.triu(m, 1).T

    def inverse_dynamics(self, q, dq, ddq) -> np.ndarray:
        return pin.rnea(self._model, self._data, check_vector("q", q, self.n_dof),
                        check_vector("dq", dq, self.n_dof), check_vector("ddq", ddq, self.n_dof))

    def ee_position(self, q=None) -> np.ndarray:
        q = self._q if q is None else check_vector("q", q, self.n_dof)
        pin.framesForwardKinematics(self._model, self._data, q)
        return self._data.oMf[self._model.getFrameId("ee")].translation.copy()

    def close(self) -> None:  # nothing to release; present for interface symmetry
        pass

    def __enter__(self) -> ReferencePlant:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
