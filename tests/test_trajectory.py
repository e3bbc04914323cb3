"""The reference trajectory: FK/IK against pinocchio on the generated URDF, analytic rates
against finite differences (with their truncation order), branch choice and continuity,
and the errors for unreachable and singular paths."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import pytest

from plant.kinematics import (
    BRANCHES,
    DET_REL_TOL,
    IKBranch,
    TrajectoryError,
    UnsupportedArmError,
    ZYYArm,
    det_rel,
    fk,
    ik,
    ik_solutions,
    jacobian,
    jacobian_dot,
)
from plant.robot import TABLE2_ARM, generic_arm
from plant.trajectory import (
    PAPER_INITIAL_STATE_RAD,
    CirclePath,
    JointReference,
    on_path_initial_state,
    paper_reference,
)
from plant.urdf import write_urdf

L1, L2, L3 = 0.25, 0.7, 0.6
T_PATH = np.linspace(0.0, 20.0, 2001)


@pytest.fixture(scope="module")
def pin_arm():
    model = pin.buildModelFromXML(write_urdf(TABLE2_ARM))
    return model, model.createData(), model.getFrameId("ee")


@pytest.fixture(scope="module")
def ref() -> JointReference:
    return paper_reference()


def pin_fk(pin_arm, q: np.ndarray) -> np.ndarray:
    model, data, ee = pin_arm
    out = np.empty((len(q), 3))
    for k, qk in enumerate(q):
        pin.framesForwardKinematics(model, data, qk)
        out[k] = data.oMf[ee].translation
    return out


# --- kinematics against pinocchio ------------------------------------------------------------

def test_lengths_come_from_the_description():
    assert ZYYArm.from_arm(TABLE2_ARM) == ZYYArm(L1, L2, L3)


def test_fk_and_jacobian_match_pinocchio_on_random_states(pin_arm):
    model, data, ee = pin_arm
    q = np.random.default_rng(1).uniform(-2 * np.pi, 2 * np.pi, (500, 3))
    assert np.abs(fk(q) - pin_fk(pin_arm, q)).max() <= 1e-12
    for qk in q[:100]:
        j_pin = pin.computeFrameJacobian(model, data, qk, ee, pin.LOCAL_WORLD_ALIGNED)[:3]
        assert np.abs(jacobian(qk) - j_pin).max() <= 1e-12
    # det J = r l2 l3 sin q3: the closed form behind the singularity measure
    r = L2 * np.cos(q[:, 1]) + L3 * np.cos(q[:, 1] + q[:, 2])
    assert np.allclose(np.linalg.det(jacobian(q)), r * L2 * L3 * np.sin(q[:, 2]), atol=1e-13)
    assert np.allclose(det_rel(q), np.abs(r * np.sin(q[:, 2])) / (L2 + L3), atol=1e-15)


def test_jacobian_dot_matches_pinocchio_classical_acceleration(pin_arm):
    model, data, ee = pin_arm
    rng = np.random.default_rng(2)
    for _ in range(100):
        q, v, a = rng.uniform(-3, 3, 3), rng.uniform(-2, 2, 3), rng.uniform(-5, 5, 3)
        pin.forwardKinematics(model, data, q, v, a)
        acc = pin.getFrameClassicalAcceleration(model, data, ee, pin.LOCAL_WORLD_ALIGNED).linear
        assert np.abs(jacobian(q) @ a + jacobian_dot(q, v) @ v - acc).max() <= 1e-12


def test_fk_of_ik_is_the_path_for_all_four_branches(pin_arm, ref):
    x = CirclePath().position(T_PATH)
    q_d, _, _ = ref.sample(T_PATH)
    assert np.abs(pin_fk(pin_arm, q_d) - x).max() <= 1e-10
    for branch in BRANCHES:
        assert np.abs(pin_fk(pin_arm, ik(x, branch)) - x).max() <= 1e-10


def test_joint_rates_reproduce_the_cartesian_velocity_and_acceleration(pin_arm, ref):
    # pinocchio's tool velocity and classical acceleration at (p_d, ṗ_d, p̈_d) must be the path's
    model, data, ee = pin_arm
    path = CirclePath()
    t = T_PATH[::10]
    q_d, dq_d, ddq_d = ref.sample(t)
    dx, ddx = path.velocity(t), path.acceleration(t)
    for k in range(len(t)):
        pin.forwardKinematics(model, data, q_d[k], dq_d[k], ddq_d[k])
        v = pin.getFrameVelocity(model, data, ee, pin.LOCAL_WORLD_ALIGNED).linear
        a = pin.getFrameClassicalAcceleration(model, data, ee, pin.LOCAL_WORLD_ALIGNED).linear
        assert np.abs(v - dx[k]).max() <= 1e-12
        assert np.abs(a - ddx[k]).max() <= 1e-12


# --- analytic rates against finite differences -----------------------------------------------

def _observed_orders(errors: list[float]) -> list[float]:
    return [math.log2(a / b) for a, b in zip(errors, errors[1:], strict=False)]


def test_path_derivatives_against_central_differences():
    path, t, h = CirclePath(), np.linspace(0.0, 20.0, 41), 1e-4
    fd_v = (path.position(t + h) - path.position(t - h)) / (2 * h)
    fd_a = (path.velocity(t + h) - path.velocity(t - h)) / (2 * h)
    assert np.abs(fd_v - path.velocity(t)).max() < 1e-8
    assert np.abs(fd_a - path.acceleration(t)).max() < 1e-8


def test_rates_agree_with_central_differences_at_second_order(ref):
    # Steps chosen where truncation (~h²·1e-3 rad) dominates round-off (~1e-16/h² rad):
    # every error below is > 1e-9 and the round-off bound < 1e-11.
    t = np.linspace(1.0, 19.0, 181)
    q, dq, ddq = ref.sample(t)
    err_dq, err_ddq, err_ddq_from_dq = [], [], []
    for h in (0.08, 0.04, 0.02):
        qp, dqp, _ = ref.sample(t + h)
        qm, dqm, _ = ref.sample(t - h)
        err_dq.append(np.abs((qp - qm) / (2 * h) - dq).max())
        err_ddq.append(np.abs((qp - 2 * q + qm) / h**2 - ddq).max())
        err_ddq_from_dq.append(np.abs((dqp - dqm) / (2 * h) - ddq).max())
    for errors in (err_dq, err_ddq, err_ddq_from_dq):
        assert min(errors) > 1e-9  # truncation, not round-off, is being measured
        for order in _observed_orders(errors):
            assert 1.8 <= order <= 2.2, (errors, _observed_orders(errors))


# --- branch choice and continuity ------------------------------------------------------------

def test_chosen_branch_is_nearest_to_the_paper_initial_state(ref):
    p0 = np.array(PAPER_INITIAL_STATE_RAD)
    candidates = ik_solutions(CirclePath().position(0.0))
    distances = np.linalg.norm(candidates - p0, axis=-1)  # raw differences, no wrapping
    assert BRANCHES[int(np.argmin(distances))] == ref.branch == IKBranch("back", "up")
    q0 = ref.on_path_initial_state()
    assert np.array_equal(q0, candidates[int(np.argmin(distances))])
    # the values the module docstring states
    assert q0 == pytest.approx([-2.910502, -1.971797, -1.160578], abs=1e-6)
    assert p0 - q0 == pytest.approx([1.310502, 0.971797, 0.660578], abs=1e-6)
    assert np.array_equal(on_path_initial_state(), q0)
    assert np.abs(fk(q0) - CirclePath().position(0.0)).max() <= 1e-12


def test_elbow_up_means_the_elbow_is_above_the_shoulder_tool_line():
    x = CirclePath().position(T_PATH[::50])
    shoulder = np.array([0.0, 0.0, L1])
    for branch in BRANCHES:
        q = ik(x, branch)
        elbow = shoulder + L2 * np.stack(
            [np.cos(q[:, 0]) * np.cos(q[:, 1]), np.sin(q[:, 0]) * np.cos(q[:, 1]),
             -np.sin(q[:, 1])], axis=-1)
        # height of the shoulder-tool line at the elbow's horizontal distance from the axis
        frac = np.hypot(elbow[:, 0], elbow[:, 1]) / np.hypot(x[:, 0], x[:, 1])
        line_z = L1 + frac * (x[:, 2] - L1)
        above = elbow[:, 2] > line_z
        assert above.all() if branch.elbow == "up" else (~above).all(), branch


def test_branch_is_continuous_along_the_path(ref):
    t = np.arange(0.0, 20.0 + 1e-9, 0.01)
    q, dq, _ = ref.sample(t)
    steps = np.abs(np.diff(q, axis=0))
    # a 10 ms step moves each joint by about |ṗ_d|·10 ms; a branch or 2π jump would be >> 0.1
    assert steps.max() < 1.5 * np.abs(dq).max() * 0.01 + 1e-12
    assert steps.max() < 1e-2
    assert det_rel(q).min() > 0.4


@dataclass(frozen=True)
class HorizontalCircle:
    """A circle about the shoulder axis: q1 winds past ±π, so unwrapping is exercised."""

    radius_m: float = 0.8
    z_m: float = 0.6
    omega_radps: float = 0.5

    def position(self, t):
        wt = self.omega_radps * np.asarray(t, dtype=float)
        return np.stack([self.radius_m * np.cos(wt), self.radius_m * np.sin(wt),
                         np.full_like(wt, self.z_m)], axis=-1)

    def velocity(self, t):
        w, wt = self.omega_radps, self.omega_radps * np.asarray(t, dtype=float)
        return np.stack([-self.radius_m * w * np.sin(wt), self.radius_m * w * np.cos(wt),
                         np.zeros_like(wt)], axis=-1)

    def acceleration(self, t):
        w, wt = self.omega_radps, self.omega_radps * np.asarray(t, dtype=float)
        return np.stack([-self.radius_m * w * w * np.cos(wt), -self.radius_m * w * w * np.sin(wt),
                         np.zeros_like(wt)], axis=-1)


def test_q1_is_unwrapped_also_for_isolated_queries():
    reference = JointReference(HorizontalCircle(), branch=IKBranch("front", "up"))
    t = np.linspace(0.0, 20.0, 2001)
    q, dq, _ = reference.sample(t)
    assert q[:, 0] == pytest.approx(0.5 * t, abs=1e-12)  # 10 rad at 20 s: past π twice
    assert dq[:, 0] == pytest.approx(np.full_like(t, 0.5), abs=1e-12)
    assert reference.at(15.0)[0][0] == pytest.approx(7.5, abs=1e-12)
    assert reference.sample([19.0, 3.0])[0][:, 0] == pytest.approx([9.5, 1.5], abs=1e-12)


# --- errors ----------------------------------------------------------------------------------

def _reported_time(exc: pytest.ExceptionInfo) -> float:
    return float(re.search(r"at t = ([-0-9.e+]+) s", str(exc.value)).group(1))


def test_path_out_of_reach_names_the_time_and_point():
    with pytest.raises(TrajectoryError, match="out of reach") as exc:
        JointReference(CirclePath(x0_m=0.85 + 2.0))
    assert _reported_time(exc) == 0.0
    assert "(2.85, 0.2, 0.9) m" in str(exc.value)
    assert issubclass(TrajectoryError, ValueError)


def test_path_leaving_reach_midway_is_caught_at_the_first_bad_time():
    path = CirclePath(x_rate_mps=0.05)  # X grows until the point leaves the 1.3 m sphere
    t = np.linspace(0.0, 20.0, 200001)
    rho = np.linalg.norm(path.position(t) - [0.0, 0.0, L1], axis=-1)
    t_exit = t[np.argmax(rho > L2 + L3)]
    with pytest.raises(TrajectoryError, match="out of reach") as exc:
        JointReference(path, dt_s=1e-3)
    assert t_exit <= _reported_time(exc) <= t_exit + 1.1e-3
    x_bad = path.position(_reported_time(exc))
    assert f"({x_bad[0]:.6g}, {x_bad[1]:.6g}, {x_bad[2]:.6g}) m" in str(exc.value)


def test_point_on_the_shoulder_axis_is_singular():
    on_axis = CirclePath(x0_m=0.0, x_rate_mps=0.0, y0_m=0.0, y_amp_m=0.3, z0_m=0.9, z_amp_m=0.0)
    with pytest.raises(TrajectoryError, match="shoulder axis") as exc:
        JointReference(on_axis)
    assert _reported_time(exc) == 0.0 and "(0, 0, 0.9) m" in str(exc.value)
    # crossing the axis midway: X = 0.3 - 0.03 t is 0 at t = 10 s
    crossing = CirclePath(x0_m=0.3, x_rate_mps=-0.03, y0_m=0.0, y_amp_m=0.0, z0_m=0.9,
                          z_amp_m=0.0)
    with pytest.raises(TrajectoryError, match="shoulder axis") as exc:
        JointReference(crossing)
    t = np.linspace(9.0, 10.0, 100001)  # |det J| is the same on all four branches
    t_enter = t[np.argmax(det_rel(ik(crossing.position(t), BRANCHES[0])) < DET_REL_TOL)]
    assert 9.9 < t_enter <= _reported_time(exc) <= t_enter + 1.1e-3


def fixed_point(x: float, y: float, z: float) -> CirclePath:
    return CirclePath(x0_m=x, x_rate_mps=0.0, y0_m=y, y_amp_m=0.0, z0_m=z, z_amp_m=0.0)


def test_stretched_and_folded_arm_are_singular():
    # exactly l2 + l3 away: on the boundary sphere (not beyond it), sin q3 = 0
    with pytest.raises(TrajectoryError, match="elbow stretched"):
        JointReference(fixed_point(L2 + L3, 0.0, L1))
    near = (L2 + L3) * (1.0 - 1e-8)  # reachable, but |q3| ≈ 3e-4 rad
    with pytest.raises(TrajectoryError, match="elbow stretched") as exc:
        JointReference(fixed_point(near, 0.0, L1))
    assert _reported_time(exc) == 0.0 and f"({near:.6g}, 0, 0.25) m" in str(exc.value)
    with pytest.raises(TrajectoryError, match="elbow folded"):
        JointReference(fixed_point(abs(L2 - L3) * (1.0 + 1e-8), 0.0, L1))
    with pytest.raises(TrajectoryError, match="out of reach"):
        JointReference(fixed_point(0.05, 0.0, L1))  # inside the |l2 - l3| hole


def test_sample_checks_the_times_it_is_given():
    # The tool touches the outer sphere at t = π s only, between grid points 0.1 s apart, so
    # construction passes; sampling at the touching time must not.
    path = CirclePath(x0_m=0.3, x_rate_mps=0.0, y0_m=0.0, y_amp_m=math.sqrt(1.3**2 - 0.09),
                      z0_m=L1, z_amp_m=0.5, omega_radps=0.5)
    reference = JointReference(path, t1_s=6.0, dt_s=0.1)
    reference.sample([3.0, 3.3])
    with pytest.raises(TrajectoryError, match="elbow stretched") as exc:
        reference.sample([1.0, math.pi, 4.0])
    assert _reported_time(exc) == pytest.approx(math.pi, abs=1e-5)
    with pytest.raises(TrajectoryError, match="elbow stretched"):
        reference.validate(3.0, 3.3, 1e-4)


def test_sample_refuses_times_outside_the_span(ref):
    ref.sample([0.0, 20.0])
    with pytest.raises(TrajectoryError, match="outside"):
        ref.sample([0.0, 20.5])
    with pytest.raises(TrajectoryError, match="outside"):
        ref.at(float("nan"))


def test_other_arm_structures_are_refused():
    for arm in (generic_arm(3), generic_arm(4)):  # z-y-x axes, and four joints
        with pytest.raises(UnsupportedArmError, match="z-y-y"):
            fk(np.zeros(3), arm)
        with pytest.raises(UnsupportedArmError):
            JointReference(arm=arm)


def test_shapes_and_types(ref):
    path = CirclePath()
    assert path.position(0.0).shape == (3,)
    assert path.acceleration(np.zeros((4, 5))).shape == (4, 5, 3)
    q, dq, ddq = ref.sample(np.linspace(0, 1, 7))
    assert q.shape == dq.shape == ddq.shape == (7, 3)
    assert all(a.shape == (3,) for a in ref.at(1.0))
    assert fk(np.zeros((2, 4, 3))).shape == (2, 4, 3)
    assert ik_solutions(path.position([0.0, 1.0])).shape == (2, 4, 3)
    with pytest.raises(ValueError, match="finite"):
        CirclePath(omega_radps=float("inf"))
    with pytest.raises(ValueError, match=r"\(\.\.\., 3\)"):
        fk(np.zeros(2))
