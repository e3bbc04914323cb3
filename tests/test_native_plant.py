"""The native substep loop (plant/_native_plant.c) against PyBulletPlant's Python loop.

Both run PyBullet's own physics, the native loop on a DIRECT client of its own, the Python
loop on pybullet's; the disturbance is evaluated at every internal step in the same
floating-point operations. So the two must agree to the bit, not to a tolerance: q, dq, the
applied torques, the reported accelerations, and the state after a refused step.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from plant import native
from plant._common import PlantInputError, load_pinocchio
from plant.disturbance import PaperDisturbance, paper_disturbance
from plant.pybullet_plant import STEP_WORKAROUNDS, WORKAROUNDS, PyBulletPlant
from tests.conftest import PAPER_Q0

H, SUBSTEPS = 1e-3, 10


def _six_joint_disturbance(scale: float = 1.0) -> PaperDisturbance:
    """The paper's per-joint form on six joints (its three coefficient sets, twice)."""
    return PaperDisturbance(coulomb_nm=(0.1,) * 6, viscous_nms=(2.0,) * 6,
                            modulated_nms=(2.5, 2.3, 3.5) * 2, cubic_nm=(-2.2, -4.2, 3.2) * 2,
                            scale=scale)


class _ValuesOnly:
    """The same disturbance in a wrapper PyBulletPlant does not hand to C: the Python loop."""

    def __init__(self, d: PaperDisturbance) -> None:
        self.values = d.values
        self._d = d

    def __call__(self, t, q, dq):
        return self._d(t, q, dq)


def _pair(urdf, dist):
    fast = PyBulletPlant(urdf, disturbance=dist, native=True)
    slow = PyBulletPlant(urdf, disturbance=dist, native=False)
    assert fast.native and not slow.native
    return fast, slow


def _closed_loop_torque(model, data, dist, q, dq, t):
    """Computed torque around a moving target, cancelling the disturbance as sampled at the
    start of the step (as an observer-based law would): torques that depend on the state as
    a controller's do. The disturbance still acts within every step; on generic_arm(6)'s
    light distal links its modulated term is anti-damping, which an uncompensated loop at
    h = 1 ms does not survive."""
    phase = np.arange(model.nv)
    q_d = 0.4 * np.sin(2.0 * t + phase)
    dq_d = 0.8 * np.cos(2.0 * t + phase)
    ddq_d = -1.6 * np.sin(2.0 * t + phase)
    v = ddq_d + 100.0 * (q_d - q) + 20.0 * (dq_d - dq)
    tau = pin.rnea(model, data, q, dq, v).copy()
    return tau if dist is None else tau + dist(t, q, dq)


def _run_both(urdf, dist, q0, dq0, steps, accelerations):
    model = load_pinocchio(urdf)
    data = model.createData()
    fast, slow = _pair(urdf, dist)
    for p in (fast, slow):
        p.reset(q0, dq0)
    worst_within = 0.0
    for k in range(steps):
        tau = _closed_loop_torque(model, data, dist, slow.q, slow.dq, slow.t)
        fast.step(tau, H, SUBSTEPS, accelerations=accelerations)
        slow.step(tau, H, SUBSTEPS, accelerations=accelerations)
        assert np.array_equal(fast.q, slow.q) and np.array_equal(fast.dq, slow.dq), (
            f"step {k}: q differs by {np.max(np.abs(fast.q - slow.q)):.3g} rad, "
            f"dq by {np.max(np.abs(fast.dq - slow.dq)):.3g} rad/s")
        assert np.array_equal(fast.last_tau_applied, slow.last_tau_applied), f"step {k}"
        assert np.array_equal(fast.last_ddq, slow.last_ddq, equal_nan=True), f"step {k}"
        assert fast.t == slow.t
        within = np.max(np.abs(slow.last_tau_applied - slow.last_tau_applied[0]))
        worst_within = max(worst_within, within)
    moved = float(np.max(np.abs(slow.q - np.asarray(q0))))
    assert np.max(np.abs(slow.q)) < 2.0 and np.max(np.abs(slow.dq)) < 10.0  # a sane run
    if dist is not None:  # the disturbance changes within steps: substepping it matters
        assert worst_within > 0.1
    fast.close()
    slow.close()
    return moved


# --- (a), (b): bit-identical to the Python loop ------------------------------------------

def test_table2_arm_bit_identical_over_2s(arm3_urdf):
    moved = _run_both(arm3_urdf, paper_disturbance(1.0), PAPER_Q0, (0.0, 0.0, 0.0),
                      steps=2000, accelerations="first")
    assert moved > 0.5  # the run goes somewhere: the comparison is not between two rests


def test_six_joint_arm_bit_identical_over_2s(arm6_urdf):
    q0 = np.linspace(-0.8, 0.8, 6)
    moved = _run_both(arm6_urdf, _six_joint_disturbance(1.0), q0, np.zeros(6),
                      steps=2000, accelerations="all")
    assert moved > 0.3


def test_no_disturbance_bit_identical(arm6_urdf):
    _run_both(arm6_urdf, None, np.linspace(0.5, -0.5, 6), np.linspace(-1, 1, 6),
              steps=200, accelerations="all")


def test_applied_torque_is_tau_minus_the_disturbance_at_each_substep(arm3_urdf):
    """With one substep per step, each row's state is known: check it against `values`."""
    d = paper_disturbance()
    p = PyBulletPlant(arm3_urdf, disturbance=d, native=True)
    p.reset(PAPER_Q0, (0.3, 0.0, -0.2), t0=1.9)
    rng = np.random.default_rng(3)
    for _ in range(50):
        tau = rng.uniform(-30, 30, 3) + np.array([0.0, 150.0, 40.0])
        t, q, dq = p.t, p.q.tolist(), p.dq.tolist()
        p.step(tau, 1e-4, 1)
        expected = [tau[i] - d.values(t, q, dq)[i] for i in range(3)]
        assert np.array_equal(p.last_tau_applied[0], expected)
    p.close()


def test_accelerations_are_aba_at_each_substeps_state(arm6_urdf):
    """last_ddq rows from the native loop's per-substep states, checked against the Euler
    update of the velocity (as test_handled_plant_follows_aba_exactly does)."""
    p = PyBulletPlant(arm6_urdf, disturbance=_six_joint_disturbance(), native=True)
    p.reset(np.linspace(-0.5, 0.5, 6), np.linspace(0.2, -0.2, 6))
    v0 = p.dq
    p.step(np.full(6, 3.0), 1e-3, 4)
    assert np.max(np.abs(p.dq - (v0 + 2.5e-4 * p.last_ddq.sum(axis=0)))) < 1e-12
    p.close()


def test_switching_between_loops_keeps_bit_identity(arm3_urdf):
    """Python-loop steps in the middle of a native run (a disturbance C is not given), and
    the tool position after native steps: both clients are kept on the same state."""
    d = paper_disturbance()
    fast, slow = _pair(arm3_urdf, d)
    slow.disturbance = _ValuesOnly(d)
    for p in (fast, slow):
        p.reset(PAPER_Q0, (0.1, -0.1, 0.2))
    tau = np.array([5.0, 120.0, 35.0])
    for k in range(300):
        fast.disturbance = _ValuesOnly(d) if 100 <= k < 200 else d
        assert fast.native == (not 100 <= k < 200)
        fast.step(tau, H, SUBSTEPS)
        slow.step(tau, H, SUBSTEPS)
        assert np.array_equal(fast.q, slow.q) and np.array_equal(fast.dq, slow.dq), k
        if k % 50 == 0:
            assert np.array_equal(fast.ee_position(), slow.ee_position())
            assert fast.contact_count() == slow.contact_count() == 0
    fast.close()
    slow.close()


# --- (c): a non-finite torque ------------------------------------------------------------

def _exploding(scale: float) -> PaperDisturbance:
    # finite coefficients whose product overflows: q^3 times 1e308 is inf for |q| > 1
    return PaperDisturbance(coulomb_nm=(0.0,) * 3, viscous_nms=(0.0,) * 3,
                            modulated_nms=(0.0,) * 3, cubic_nm=(1e308, 0.0, 0.0), scale=scale)


@pytest.mark.parametrize("use_native", [True, False])
def test_nonfinite_torque_at_the_first_substep(arm3_urdf, use_native):
    p = PyBulletPlant(arm3_urdf, disturbance=_exploding(1.0), native=use_native)
    p.reset((2.0, 0.0, 0.0), (0.0, 0.0, 0.0), t0=0.5)
    with pytest.raises(PlantInputError, match=r"at t = 0.5 s gave a non-finite torque"):
        p.step([0.0, 0.0, 0.0], H, SUBSTEPS)
    assert np.array_equal(p.q, [2.0, 0.0, 0.0]) and np.all(p.dq == 0.0) and p.t == 0.5
    p.close()


def test_nonfinite_torque_mid_step_is_refused_alike_and_rolled_back(arm3_urdf):
    """Substep 0's huge (finite) torque blows the state up; substep 1's is then not finite.
    Both loops refuse the step with the same message and put the engine back."""
    q0, dq0 = (0.5, -0.4, 0.3), (0.2, 0.1, -0.1)
    plants = [PyBulletPlant(arm3_urdf, disturbance=_exploding(1.0), native=n)
              for n in (True, False)]
    messages = []
    for p in plants:
        p.reset(q0, dq0)
        with pytest.raises(PlantInputError) as info:
            p.step([0.0, 0.0, 0.0], H, SUBSTEPS)
        messages.append(str(info.value))
        assert np.array_equal(p.q, q0) and np.array_equal(p.dq, dq0) and p.t == 0.0
    assert messages[0] == messages[1]
    assert "t = 0.0 s" not in messages[0]  # not substep 0: the refusal came mid-step
    # the engines were rolled back: a sane step from here is the same on both, and the
    # same as a fresh plant's
    fresh = PyBulletPlant(arm3_urdf, disturbance=paper_disturbance(), native=False)
    fresh.reset(q0, dq0)
    for p in (*plants, fresh):
        p.disturbance = paper_disturbance()
        p.step([10.0, 100.0, 30.0], H, SUBSTEPS)
    assert np.array_equal(plants[0].q, fresh.q) and np.array_equal(plants[1].q, fresh.q)
    assert np.array_equal(plants[0].dq, fresh.dq) and np.array_equal(plants[1].dq, fresh.dq)
    for p in (*plants, fresh):
        p.close()


def test_c_refuses_bad_input_without_crashing(arm3_urdf):
    """The C entry points checked below the Python argument checks."""
    p = PyBulletPlant(arm3_urdf, native=True)
    client = p._native
    client.reset(PAPER_Q0, (0.0, 0.0, 0.0))
    assert client.step(np.array([0.0, np.nan, 0.0]), 0.0, H, SUBSTEPS) == 0
    assert client.step(np.array([np.inf, 0.0, 0.0]), 0.0, H, SUBSTEPS) == 0
    assert np.array_equal(client.q, PAPER_Q0) and np.all(client.dq == 0.0)
    for h, substeps, t0 in ((0.0, 1, 0.0), (np.nan, 1, 0.0), (H, 0, 0.0), (H, 1, np.inf)):
        with pytest.raises(native.NativeError, match="argument"):
            client.step(np.zeros(3), t0, h, substeps)
    with pytest.raises(native.NativeError, match="argument"):
        client.reset((np.nan, 0.0, 0.0), (0.0, 0.0, 0.0))
    p.close()


# --- (d): lifecycle ----------------------------------------------------------------------

def _rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * 4096 / 2**20


def test_many_create_destroy_cycles(arm3_urdf):
    def cycle(k):
        p = PyBulletPlant(arm3_urdf, disturbance=paper_disturbance(), native=True)
        p.reset(PAPER_Q0, (0.0, 0.0, 0.0))
        p.step([10.0, 120.0, 40.0], H, SUBSTEPS)
        if k % 2:
            p.close()  # the others are left to the garbage collector
        return p.q

    first = cycle(0)
    for k in range(100):  # warm the allocators
        cycle(k)
    before = _rss_mb()
    for k in range(200):
        assert np.array_equal(cycle(k), first)
    growth = _rss_mb() - before
    print(f"resident memory over 200 plant lifecycles: {growth:+.1f} MB")
    assert growth < 20.0


def test_close_is_idempotent_and_disconnects(arm3_urdf):
    p = PyBulletPlant(arm3_urdf, native=True)
    client = p._native
    p.close()
    p.close()
    assert p._native is None and client._h is None
    client.close()


# --- selection, build ------------------------------------------------------------------

def test_python_loop_when_a_stepping_workaround_is_off(arm3_urdf):
    for name in STEP_WORKAROUNDS:
        with PyBulletPlant(arm3_urdf, workarounds=WORKAROUNDS - {name}) as p:
            assert not p.native
        with pytest.raises(ValueError, match=name):
            PyBulletPlant(arm3_urdf, workarounds=WORKAROUNDS - {name}, native=True)
    for name in WORKAROUNDS - STEP_WORKAROUNDS:  # model-query workarounds: loop unaffected
        with PyBulletPlant(arm3_urdf, workarounds=WORKAROUNDS - {name}) as p:
            assert p.native


def test_native_only_for_the_papers_disturbance_of_the_right_size(arm3_urdf):
    with PyBulletPlant(arm3_urdf, disturbance=paper_disturbance()) as p:
        assert p.native
        p.disturbance = None
        assert p.native
        p.disturbance = lambda t, q, dq: np.zeros(3)
        assert not p.native
        p.disturbance = _six_joint_disturbance()  # 6 coefficients, 3 joints: Python decides
        assert not p.native


def test_one_copy_of_pybullet_in_the_process(arm3_urdf):
    """The library binds to the pybullet module Python imported, not a second copy."""
    with PyBulletPlant(arm3_urdf, native=True):
        with open("/proc/self/maps") as f:
            paths = {line.split()[-1] for line in f if "pybullet" in line and ".so" in line}
    assert paths == {str(native.pybullet_module())}


def test_missing_compiler_is_a_clear_error(monkeypatch, tmp_path):
    monkeypatch.setenv("CC", "no-such-compiler-fxsmc")
    with pytest.raises(native.NativeBuildError, match="install gcc"):
        native.build(tmp_path / "lib.so")
    assert not list(tmp_path.iterdir())  # nothing half-written


def test_cache_key_follows_the_source(monkeypatch, tmp_path):
    key = native.cache_key()
    assert native.cache_key() == key
    src = tmp_path / "_native_plant.c"
    src.write_bytes(native.SOURCE.read_bytes() + b"\n/* changed */\n")
    monkeypatch.setattr(native, "SOURCE", src)
    assert native.cache_key() != key


def test_cache_key_follows_the_compiler(monkeypatch):
    monkeypatch.delenv("CC", raising=False)
    key = native.cache_key()
    monkeypatch.setenv("CC", "clang")
    assert native.cache_key() != key


def test_unwritable_cache_is_a_build_error_the_plant_falls_back_on(tmp_path):
    blocked = tmp_path / "file"
    blocked.write_text("not a directory")
    with pytest.raises(native.NativeBuildError, match="FXSMC_NATIVE_CACHE"):
        native.library_path(blocked / "cache")
