"""The PyBullet plant against pinocchio and against the RK4 reference plant.

Every PyBullet pitfall handled in plant/pybullet_plant.py has a test here that switches
that one handling off and shows the plant going wrong, next to the handled plant being right.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pybullet as pb
import pytest

from plant._common import PlantInputError, load_pinocchio
from plant.disturbance import PaperDisturbance, no_disturbance, paper_disturbance
from plant.pybullet_plant import WORKAROUNDS, PyBulletPlant
from plant.reference_plant import ReferencePlant
from tests.conftest import PAPER_Q0

RNG_SEED = 20261212


def _states(n_states: int, n_dof: int = 3):
    rng = np.random.default_rng(RNG_SEED)
    for _ in range(n_states):
        yield (rng.uniform(-np.pi, np.pi, n_dof), rng.uniform(-4, 4, n_dof),
               rng.uniform(-10, 10, n_dof))


def _rel(a, b) -> float:
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / max(np.max(np.abs(b)), 1e-300))


@pytest.fixture
def plant(arm3_urdf):
    with PyBulletPlant(arm3_urdf) as p:
        yield p


def _without(arm3_urdf, name: str, **kw) -> PyBulletPlant:
    return PyBulletPlant(arm3_urdf, workarounds=WORKAROUNDS - {name}, **kw)


# --- dynamics identities -------------------------------------------------------------------

def test_dynamics_match_pinocchio_on_random_states(plant, arm3_urdf):
    model = load_pinocchio(arm3_urdf)
    data = model.createData()
    worst = dict(M=0.0, rnea=0.0, g=0.0, ee=0.0)
    for q, dq, ddq in _states(120):
        m = pin.crba(model, data, q)
        m = np.triu(m) + np.triu(m, 1).T
        worst["M"] = max(worst["M"], _rel(plant.mass_matrix(q), m))
        worst["rnea"] = max(worst["rnea"], _rel(plant.inverse_dynamics(q, dq, ddq),
                                                pin.rnea(model, data, q, dq, ddq)))
        worst["g"] = max(worst["g"], _rel(plant.gravity(q),
                                          pin.computeGeneralizedGravity(model, data, q)))
        pin.framesForwardKinematics(model, data, q)
        ee = data.oMf[model.getFrameId("ee")].translation
        worst["ee"] = max(worst["ee"], float(np.max(np.abs(plant.ee_position(q) - ee))))
    print("PyBullet vs pinocchio, worst relative difference:", worst)
    assert worst["M"] <= 1e-9 and worst["rnea"] <= 1e-9 and worst["g"] <= 1e-9
    assert worst["ee"] <= 1e-9  # metres


def test_reported_acceleration_is_the_one_pybullet_integrated(plant):
    """last_ddq = pin.aba(q_k, v_k, tau_k) must equal PyBullet's own (v_{k+1} - v_k) / dt."""
    plant.disturbance = paper_disturbance()
    plant.reset(PAPER_Q0, [0.4, -0.3, 0.2])
    dt = 1e-4
    for _ in range(5):
        v0 = plant.dq
        plant.step([20.0, 150.0, 40.0], dt, 1)
        fd = (plant.dq - v0) / dt
        assert _rel(fd, plant.last_ddq[0]) < 1e-9


# --- pitfalls, one by one ------------------------------------------------------------------

def _euler_consistency_error(p: PyBulletPlant, q0, dq0, tau, h=1e-3, substeps=4) -> float:
    """Largest mismatch between PyBullet's velocity update and pinocchio's ABA (rad/s)."""
    p.reset(q0, dq0)
    dt = h / substeps
    v0 = p.dq
    p.step(tau, h, substeps)
    return float(np.max(np.abs(p.dq - (v0 + dt * p.last_ddq.sum(axis=0)))))


Q_TEST = np.array([0.3, -0.8, 1.1])
DQ_TEST = np.array([0.5, 0.3, -0.2])
TAU_TEST = [5.0, 30.0, 10.0]


def test_handled_plant_follows_aba_exactly(plant):
    assert _euler_consistency_error(plant, Q_TEST, DQ_TEST, TAU_TEST) < 1e-12


def test_pitfall_fixed_base(plant, arm3_urdf):
    assert plant.mass_matrix(Q_TEST).shape == (3, 3)
    _euler_consistency_error(plant, Q_TEST, DQ_TEST, TAU_TEST)
    assert np.all(plant.base_position() == 0.0)
    with _without(arm3_urdf, "fixed_base") as loose:
        loose.reset(Q_TEST, DQ_TEST)
        loose.step(TAU_TEST, 1e-2, 10)
        assert np.max(np.abs(loose.base_position())) > 1e-6  # the free base fell/moved


def test_pitfall_inertia_from_file(plant, arm3_urdf):
    ref = ReferencePlant(arm3_urdf)
    assert _rel(plant.mass_matrix(Q_TEST), ref.mass_matrix(Q_TEST)) < 1e-12
    with _without(arm3_urdf, "inertia_from_file") as p:
        assert _rel(p.mass_matrix(Q_TEST), ref.mass_matrix(Q_TEST)) > 1e-2


@pytest.mark.parametrize("name, threshold", [
    ("motors_off", 1e-2), ("zero_damping", 1e-6), ("gravity", 1e-3),
    ("torque_every_step", 1e-4), ("no_self_collision", 1e-3),
])
def test_pitfall_breaks_the_dynamics_when_unhandled(plant, arm3_urdf, name, threshold):
    assert _euler_consistency_error(plant, Q_TEST, DQ_TEST, TAU_TEST) < 1e-12
    with _without(arm3_urdf, name) as p:
        err = _euler_consistency_error(p, Q_TEST, DQ_TEST, TAU_TEST)
        print(f"{name} unhandled: velocity mismatch {err:.3g} rad/s")
        assert err > threshold


def test_pitfall_self_collision_gives_contacts(plant, arm3_urdf):
    assert plant.contact_count() == 0
    with _without(arm3_urdf, "no_self_collision") as p:
        assert p.contact_count() > 0


def test_pitfall_max_joint_velocity(plant, arm3_urdf):
    fast = np.array([150.0, 0.5, -0.3])  # above PyBullet's silent 100 rad/s cap
    assert _euler_consistency_error(plant, Q_TEST, fast, TAU_TEST) < 1e-9
    assert plant.dq[0] > 140.0
    with _without(arm3_urdf, "max_joint_velocity") as p:
        assert _euler_consistency_error(p, Q_TEST, fast, TAU_TEST) > 10.0
        assert p.dq[0] <= 100.0 + 1e-9


def test_pitfall_list_arguments(plant, arm3_urdf, monkeypatch):
    """numpy arrays can crash PyBullet's C code, so the plant must hand it lists of floats.

    The real call is not made with arrays here (it may kill the test process); a spy checks
    what the plant passes.
    """
    seen = []

    def spy(body, *args, **kwargs):
        seen.append(args)
        ok = all(isinstance(a, list) and all(type(x) is float for x in a) for a in args)
        if not ok:
            raise AssertionError(f"PyBullet was passed {[type(a).__name__ for a in args]}")
        return [[0.0] * 3] * 3 if len(args) == 1 else [0.0] * 3

    monkeypatch.setattr(pb, "calculateMassMatrix", spy)
    monkeypatch.setattr(pb, "calculateInverseDynamics", spy)
    plant.mass_matrix(np.array([1, 2, 3], dtype=np.int64))
    plant.inverse_dynamics(np.zeros(3, np.float32), np.zeros(3), np.zeros(3))
    assert len(seen) == 2
    with _without(arm3_urdf, "list_arguments") as p, pytest.raises(AssertionError):
        p.mass_matrix(np.zeros(3))


def test_pitfall_ee_position_precision(plant, arm3_urdf):
    ref = ReferencePlant(arm3_urdf)
    worst_handled = worst_raw = 0.0
    with _without(arm3_urdf, "ee_from_com") as p:
        for q, _, _ in _states(50):
            exact = ref.ee_position(q)
            worst_handled = max(worst_handled, float(np.max(np.abs(plant.ee_position(q) - exact))))
            worst_raw = max(worst_raw, float(np.max(np.abs(p.ee_position(q) - exact))))
    print(f"tool position error: ee CoM {worst_handled:.2e} m, link frame {worst_raw:.2e} m")
    assert worst_handled <= 1e-12
    assert worst_raw > 1e-9  # the link-frame pose is single precision


def test_ee_position_query_leaves_state_untouched(plant):
    plant.reset(PAPER_Q0, [0.1, 0.2, 0.3])
    plant.ee_position([0.0, 0.0, 0.0])
    assert np.all(plant.q == np.array(PAPER_Q0)) and np.all(plant.dq == [0.1, 0.2, 0.3])


# --- integration accuracy ------------------------------------------------------------------

def _open_loop(plant_factory, substeps: int, duration_s: float = 0.5, h: float = 1e-3):
    p = plant_factory()
    p.reset(PAPER_Q0, [0.0, 0.0, 0.0])
    tau = np.array([10.0, 120.0, 40.0])  # constant torque, a bit off gravity compensation
    for _ in range(round(duration_s / h)):
        p.step(tau, h, substeps)
    state = np.concatenate([p.q, p.dq])
    p.close()
    return state


def test_reference_plant_own_error(arm3_urdf):
    """RK4's error at the default internal step (1 ms / 10 = 0.1 ms), against a 4x finer RK4.

    With a smooth disturbance (the paper's without its Coulomb term) RK4 is fourth order and
    its error is at round-off level. The Coulomb term 0.1 sign(dq) is discontinuous where a
    joint velocity crosses zero (and the run starts at rest): each crossing costs a local
    error of order 0.1 N m / M * dt, so the error with the paper's full disturbance is larger.
    Both are printed and bounded here; the bound with Coulomb friction is what the
    plant-vs-plant comparisons of closed-loop metrics must allow for.
    """
    smooth = PaperDisturbance(coulomb_nm=(0.0, 0.0, 0.0))
    full = paper_disturbance()
    errs = {}
    for label, dist in (("smooth", smooth), ("paper", full)):
        coarse = _open_loop(lambda d=dist: ReferencePlant(arm3_urdf, disturbance=d), 10)
        fine = _open_loop(lambda d=dist: ReferencePlant(arm3_urdf, disturbance=d), 40)
        errs[label] = float(np.max(np.abs(coarse - fine)))
    print(f"reference plant error at dt = 0.1 ms over 0.5 s: {errs}")
    assert errs["smooth"] < 1e-10
    assert errs["paper"] < 5e-5


def test_reference_plant_is_fourth_order_on_smooth_dynamics(arm3_urdf):
    smooth = PaperDisturbance(coulomb_nm=(0.0, 0.0, 0.0))
    make = lambda: ReferencePlant(arm3_urdf, disturbance=smooth)  # noqa: E731
    exact = _open_loop(make, 16, duration_s=0.2, h=4e-3)
    errors = [float(np.max(np.abs(_open_loop(make, n, duration_s=0.2, h=4e-3) - exact)))
              for n in (1, 2)]
    order = np.log2(errors[0] / errors[1])
    print(f"RK4 errors {errors}, measured order {order:.2f}")
    assert 3.6 < order < 4.4


def test_pybullet_converges_to_rk4_at_first_order(arm3_urdf):
    dist = paper_disturbance()
    exact = _open_loop(lambda: ReferencePlant(arm3_urdf, disturbance=dist), 20)
    errors = []
    for substeps in (5, 10, 20):  # internal steps 0.2, 0.1, 0.05 ms
        s = _open_loop(lambda: PyBulletPlant(arm3_urdf, disturbance=dist), substeps)
        errors.append(float(np.max(np.abs(s - exact))))
    orders = [np.log2(errors[i] / errors[i + 1]) for i in range(2)]
    print(f"PyBullet vs RK4 errors {errors}, measured orders {orders}")
    for order in orders:
        assert 0.85 < order < 1.15


# --- determinism and bad input -------------------------------------------------------------

def test_two_fresh_plants_are_bit_identical(arm3_urdf):
    rng = np.random.default_rng(7)
    torques = rng.uniform(-50, 50, (200, 3))
    states = []
    for _ in range(2):
        with PyBulletPlant(arm3_urdf, disturbance=paper_disturbance()) as p:
            p.reset(PAPER_Q0, [0, 0, 0])
            trace = []
            for tau in torques:
                p.step(tau, 1e-3, 10)
                trace.append(np.concatenate([p.q, p.dq, p.last_ddq[-1]]))
            states.append(np.array(trace))
    assert np.array_equal(states[0], states[1])


@pytest.mark.parametrize("plant_cls", [PyBulletPlant, ReferencePlant])
def test_bad_step_input_is_named(arm3_urdf, plant_cls):
    p = plant_cls(arm3_urdf)
    with pytest.raises(PlantInputError, match=r"tau\[2\] is nan"):
        p.step([0.0, float("nan"), 0.0], 1e-3, 1)
    with pytest.raises(PlantInputError, match=r"tau\[3\] is inf"):
        p.step([0.0, 0.0, float("inf")], 1e-3, 1)
    for h in (0.0, -1e-3, float("nan")):
        with pytest.raises(PlantInputError, match="step h"):
            p.step([0.0] * 3, h, 1)
    for n in (0, -2, 1.5):
        with pytest.raises(PlantInputError, match="substeps"):
            p.step([0.0] * 3, 1e-3, n)
    with pytest.raises(PlantInputError, match="3 entries"):
        p.step([0.0] * 2, 1e-3, 1)
    with pytest.raises(PlantInputError, match=r"q0\[1\]"):
        p.reset([float("nan"), 0, 0], [0, 0, 0])
    # a rejected step leaves the state untouched
    assert np.all(p.q == 0.0) and p.t == 0.0
    p.close()


def test_plants_agree_on_the_interface(arm3_urdf):
    a, b = PyBulletPlant(arm3_urdf), ReferencePlant(arm3_urdf)
    for p in (a, b):
        p.reset(PAPER_Q0, [0, 0, 0])
        p.step([1.0, 2.0, 3.0], 1e-3, 10)
        assert p.last_ddq.shape == (10, 3) and p.last_tau_applied.shape == (10, 3)
        assert p.t == pytest.approx(1e-3)
    # one 1 ms step from rest: semi-implicit Euler's error is ~ a * dt * h / 2 ~ 1e-6 rad
    assert np.max(np.abs(a.q - b.q)) < 1e-5
    a.close()


# --- the disturbance -----------------------------------------------------------------------

def test_disturbance_matches_the_paper_formula():
    d = paper_disturbance()
    t, q, dq = 1.3, np.array([0.4, -0.7, 1.2]), np.array([-0.5, 0.0, 2.0])
    s = np.sin(10 * t - 20)
    expected = [
        0.1 * np.sign(dq[0]) + 2 * dq[0] + 2.5 * s * dq[0] - 2.2 * q[0] ** 3,
        0.0 + 0.0 + 0.0 - 4.2 * q[1] ** 3,  # sign(0) = 0 as the paper defines it
        0.1 + 2 * dq[2] + 3.5 * s * dq[2] + 3.2 * q[2] ** 3,
    ]
    assert np.allclose(d(t, q, dq), expected, rtol=0, atol=1e-14)
    assert np.allclose(paper_disturbance(0.5)(t, q, dq), 0.5 * np.array(expected), atol=1e-14)
    assert np.all(no_disturbance(3)(t, q, dq) == 0.0)


def test_disturbance_is_applied_with_the_papers_sign(arm3_urdf):
    """tau_applied = tau - (f_r + tau_d): check what the plant integrated."""
    d = paper_disturbance()
    p = PyBulletPlant(arm3_urdf, disturbance=d)
    p.reset(PAPER_Q0, [0.3, -0.2, 0.1], t0=0.7)
    tau = np.array([1.0, 2.0, 3.0])
    p.step(tau, 1e-3, 1)
    assert np.array_equal(p.last_tau_applied[0], tau - d(0.7, np.array(PAPER_Q0),
                                                          np.array([0.3, -0.2, 0.1])))
    p.close()


def test_disturbance_rejects_mismatched_coefficients():
    with pytest.raises(ValueError, match="viscous_nms"):
        PaperDisturbance(coulomb_nm=(0.1, 0.1), viscous_nms=(1.0,), modulated_nms=(1, 1),
                         cubic_nm=(0, 0))


def test_disturbance_fast_path_equals_the_array_path():
    d = paper_disturbance(0.7)
    rng = np.random.default_rng(5)
    for _ in range(200):
        t, q, dq = rng.uniform(0, 20), rng.uniform(-3, 3, 3), rng.uniform(-3, 3, 3)
        dq[rng.integers(3)] = 0.0
        assert np.allclose(d.values(t, q.tolist(), dq.tolist()), d(t, q, dq), rtol=1e-14,
                           atol=1e-14)


def test_first_only_accelerations_match_all(arm3_urdf):
    a, b = (PyBulletPlant(arm3_urdf, disturbance=paper_disturbance()) for _ in range(2))
    for p in (a, b):
        p.reset(PAPER_Q0, [0.1, 0.2, -0.3])
    a.step([5.0, 100.0, 30.0], 1e-3, 10)
    b.step([5.0, 100.0, 30.0], 1e-3, 10, accelerations="first")
    assert np.array_equal(a.last_ddq[0], b.last_ddq[0]) and np.isnan(b.last_ddq[1:]).all()
    assert np.array_equal(a.q, b.q) and np.array_equal(a.dq, b.dq)
    with pytest.raises(ValueError, match="accelerations"):
        a.step([0.0] * 3, 1e-3, 1, accelerations="some")
    a.close()
    b.close()


def test_the_disturbances_fast_path_is_its_arrays_bit_for_bit():
    """PaperDisturbance.applied (the reference plant's hot path, Python floats) against
    tau - d(t, q, dq) on numpy arrays: the same bits for random states, for the zeros
    (also -0.0), large values, a NaN, and a Monte Carlo sample's factors."""
    from plant.disturbance import with_factors

    rng = np.random.default_rng(22)
    dists = [paper_disturbance(), paper_disturbance(0.37),
             with_factors(paper_disturbance(), friction=(0.8, 1.1, 1.3),
                          tau_ext=(1.2, 0.7, 0.9), phase_offset_rad=0.4)]
    special = [0.0, -0.0, 1e-300, -1e-300, 1e150, -3.7e100, float("nan")]
    for d in dists:
        for _ in range(3000):
            t = float(rng.uniform(0, 20))
            q, dq, tau = (rng.standard_normal(3) * 10.0 ** rng.integers(-3, 3) for _ in range(3))
            if rng.random() < 0.2:
                dq[rng.integers(3)] = rng.choice(special)
                q[rng.integers(3)] = rng.choice(special)
            with np.errstate(over="ignore", invalid="ignore"):
                want = tau - d(t, q, dq)
            got = d.applied(t, q, dq, tau)
            assert got.dtype == want.dtype and got.tobytes() == want.tobytes(), (t, q, dq)


def test_the_reference_plant_on_the_fast_path_keeps_its_states(arm3_urdf):
    """The reference plant with its PaperDisturbance (fast path) and with the same
    disturbance behind a plain callable (the arrays): the same states and applied
    torques, bit for bit, over 300 steps of a varying torque."""
    d = paper_disturbance()
    plants = [ReferencePlant(arm3_urdf, disturbance=d),
              ReferencePlant(arm3_urdf, disturbance=lambda t, q, dq: d(t, q, dq))]
    for p in plants:
        p.reset(np.array(PAPER_Q0), np.zeros(3))
    for k in range(300):
        tau = np.array([5 * np.sin(0.01 * k), 30.0 - 0.1 * k, -2.0])
        for p in plants:
            p.step(tau, 1e-3, 10)
        a, b = plants
        assert a.q.tobytes() == b.q.tobytes() and a.dq.tobytes() == b.dq.tobytes(), k
        assert a.last_tau_applied.tobytes() == b.last_tau_applied.tobytes(), k
