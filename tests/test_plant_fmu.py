"""The plant FMU (fmus/plant_fmu.py) against the RK4 reference plant, and at its boundary.

The reference plant (plant/reference_plant.py) integrates pinocchio's ABA by RK4; the FMU
integrates adam's M, C, G (Cholesky solve) by the same RK4 in generated C. Fed the same
torque sequence they must agree to 1e-9 rad over 1 s (measured: about 1e-15).
"""

from __future__ import annotations

import ctypes
import math
import subprocess
import sys
import zipfile

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from fmus.build import build_component_fmu
from fmus.session import FMUSession
from plant.disturbance import PaperDisturbance
from plant.reference_plant import ReferencePlant
from plant.robot import TABLE2_ARM, generic_arm
from plant.urdf import write_urdf
from tests.fmu_host import support

OK, DISCARD, ERROR = 0, 2, 3
H = 1e-3
Q0 = (-1.6, -1.0, -0.5)


@pytest.fixture(scope="module")
def plant3(tmp_path_factory):
    return build_component_fmu("plant", write_urdf(TABLE2_ARM),
                               tmp_path_factory.mktemp("plant3") / "Plant.fmu")


def _disturbance(n: int, scale: float) -> PaperDisturbance:
    """The paper's coefficients, joint i taking the paper's joint (i mod 3)."""
    d = PaperDisturbance()
    pick = [i % 3 for i in range(n)]
    return PaperDisturbance(tuple(d.coulomb_nm[k] for k in pick),
                            tuple(d.viscous_nms[k] for k in pick),
                            tuple(d.modulated_nms[k] for k in pick),
                            tuple(d.cubic_nm[k] for k in pick), scale=scale)


def _torques(n: int, steps: int, seed: int = 1, amplitude: float = 20.0) -> np.ndarray:
    """Smooth torques with noise on top (N m), (steps, n): both signs of dq, sign changes."""
    rng = np.random.default_rng(seed)
    t = np.arange(steps)[:, None] * H
    return amplitude * (np.sin(t * np.linspace(3.0, 7.0, n)[None, :])
                        + rng.normal(0.0, 0.25, (steps, n)))


def _names(n: int) -> list[str]:
    return [f"{b}[{i + 1}]" for b in ("q", "dq", "ddq") for i in range(n)] + \
        ["x[1]", "x[2]", "x[3]"]


def _start(s: FMUSession, q0, dq0, params: dict | None = None, integers: dict | None = None
           ) -> int:
    n = len(q0)
    s.fmu.setupExperiment(startTime=0.0)
    values = {f"q0[{i + 1}]": q0[i] for i in range(n)} | \
        {f"dq0[{i + 1}]": dq0[i] for i in range(n)} | (params or {})
    assert s.set_real(values) == OK
    for name, v in (integers or {}).items():
        s.fmu.setInteger([s.vr[name]], [v])
    s.fmu.enterInitializationMode()
    return s.status("fmi2ExitInitializationMode")


def _run(s: FMUSession, tau: np.ndarray, k0: int = 0) -> np.ndarray:
    n = tau.shape[1]
    vin = [s.vr[f"tau[{i + 1}]"] for i in range(n)]
    vout = [s.vr[nm] for nm in _names(n)]
    out = []
    for k, row in enumerate(tau):
        s.fmu.setReal(vin, list(row))
        out.append(s.fmu.getReal(vout))
        s.fmu.doStep((k0 + k) * H, H)
    return np.array(out)


def _reference(urdf: str, tau: np.ndarray, q0, dq0, *, substeps: int = 10, scale: float = 1.0,
               gravity: float = 9.81) -> np.ndarray:
    n = tau.shape[1]
    rp = ReferencePlant(urdf, disturbance=_disturbance(n, scale), gravity_mps2=gravity)
    rp.reset(q0, dq0)
    out = []
    for row in tau:
        q, dq, x = rp.q, rp.dq, rp.ee_position()
        rp.step(row, H, substeps)
        out.append(np.concatenate([q, dq, rp.last_ddq[0], x]))
    return np.array(out)


CASES = [  # (substeps, disturbance_scale, gravity)
    (10, 1.0, 9.81),   # the paper's plant
    (3, 0.5, 5.0),     # every parameter of the dynamics takes effect
]


@pytest.mark.parametrize("substeps, scale, gravity", CASES)
def test_open_loop_agrees_with_the_rk4_reference_plant(plant3, substeps, scale, gravity):
    steps = 1000  # 1 s
    tau = _torques(3, steps)
    dq0 = (0.1, -0.2, 0.3)
    ref = _reference(write_urdf(TABLE2_ARM), tau, Q0, dq0, substeps=substeps, scale=scale,
                     gravity=gravity)
    with FMUSession(plant3) as s:
        assert _start(s, Q0, dq0, {"disturbance_scale": scale, "gravity": gravity},
                      {"substeps": substeps}) == OK
        y = _run(s, tau)
        final = np.array(s.fmu.getReal([s.vr[f"q[{i}]"] for i in (1, 2, 3)]))
    rp = ReferencePlant(write_urdf(TABLE2_ARM), disturbance=_disturbance(3, scale),
                        gravity_mps2=gravity)
    rp.reset(Q0, dq0)
    for row in tau:
        rp.step(row, H, substeps)
    err_q = max(float(np.abs(y[:, :3] - ref[:, :3]).max()), float(np.abs(final - rp.q).max()))
    err = {"q": err_q, "dq": float(np.abs(y[:, 3:6] - ref[:, 3:6]).max()),
           "ddq": float(np.abs(y[:, 6:9] - ref[:, 6:9]).max()),
           "x": float(np.abs(y[:, 9:] - ref[:, 9:]).max())}
    print(f"\nsubsteps {substeps}, scale {scale}, g {gravity}: max |q_fmu - q_rk4| over 1 s = "
          f"{err['q']:.3g} rad; dq {err['dq']:.3g} rad/s, ddq {err['ddq']:.3g} rad/s2, "
          f"x {err['x']:.3g} m")
    assert err["q"] <= 1e-9
    assert err["dq"] <= 1e-8 and err["x"] <= 1e-9
    assert err["ddq"] <= 1e-8 * max(1.0, float(np.abs(ref[:, 6:9]).max()))
    assert np.ptp(ref[:, 3:6]) > 1.0  # the premise: the arm really moved


def test_six_dof_arm_builds_and_runs(tmp_path):
    arm = generic_arm(6)
    urdf = write_urdf(arm)
    path = build_component_fmu("plant", urdf, tmp_path / "Plant.fmu")
    assert validate_fmu(str(path)) == []
    steps = 300
    tau = _torques(6, steps, seed=3, amplitude=2.0)
    q0, dq0 = np.linspace(0.3, -0.3, 6), np.zeros(6)
    ref = _reference(urdf, tau, q0, dq0)
    with FMUSession(path) as s:
        assert _start(s, q0, dq0) == OK
        y = _run(s, tau)
    assert y.shape == (steps, 3 * 6 + 3)
    err = float(np.abs(y[:, :6] - ref[:, :6]).max())
    print(f"\n6-DOF arm, 0.3 s: max |q_fmu - q_rk4| = {err:.3g} rad")
    assert err <= 1e-9
    np.testing.assert_allclose(y[:, 18:], ref[:, 18:], rtol=0, atol=1e-9)


def test_fmpy_validate_and_own_validation(plant3):
    assert validate_fmu(str(plant3)) == []
    r = subprocess.run([sys.executable, "-m", "fmpy", "validate", str(plant3)],
                       capture_output=True, text=True)
    assert r.returncode == 0 and "No problems found" in r.stdout, r.stdout + r.stderr
    from fmus.validate import check_fmu

    report = check_fmu(plant3)
    assert report.ok, report.text()
    md = read_model_description(str(plant3))
    by = {v.name: v for v in md.modelVariables}
    assert [v.name for v in md.modelVariables if v.causality == "input"] == \
        ["tau[1]", "tau[2]", "tau[3]"]
    assert [v.name for v in md.modelVariables if v.causality == "output"] == _names(3)
    assert by["substeps"].type == "Integer" and by["substeps"].start == "10"
    assert (by["q[1]"].unit, by["ddq[1]"].unit, by["x[1]"].unit) == ("rad", "rad/s2", "m")
    # structure: only ddq feeds through from tau
    deps = {u.variable.name: [d.name for d in u.dependencies] for u in md.outputs}
    assert deps["q[1]"] == [] and deps["x[3]"] == []
    assert all(f"tau[{i}]" in deps[f"ddq[{i}]"] for i in (1, 2, 3))
    assert deps["ddq[2]"] == ["tau[2]", "tau[3]"]  # joint 1 (about z) is decoupled: M12 = 0


def test_no_libpython_and_fmpy_simulate_without_project_python(plant3, tmp_path):
    with zipfile.ZipFile(plant3) as zf:
        zf.extractall(tmp_path / "unz")
    lib = tmp_path / "unz" / "binaries" / "linux64" / "Plant.so"
    ldd = subprocess.run(["ldd", str(lib)], capture_output=True, text=True, check=True).stdout
    assert "python" not in ldd.lower()
    header, rows = support.fmpy_simulate_isolated(plant3, tmp_path, stop_time=2.0)
    assert "q[2]" in header and rows[-1, 0] == pytest.approx(2.0)
    assert np.all(np.isfinite(rows)) and np.ptp(rows[:, header.index("q[2]")]) > 0.1  # falls


def test_bad_inputs_are_refused_by_name_and_change_nothing(plant3):
    tau = _torques(3, 60)
    with FMUSession(plant3) as s:
        assert _start(s, Q0, (0.0, 0.0, 0.0), {"tau_max": 1e12, "dq_max": 50.0}) == OK
        y1 = _run(s, tau[:20])
        cases = [  # (tau, status, fragment)
            ((math.nan, 0.0, 0.0), ERROR, "input tau[1] = nan is not finite"),
            ((0.0, math.inf, 0.0), ERROR, "input tau[2] = inf is not finite"),
            ((0.0, 0.0, -1e200), ERROR, "input tau[3] = -1e+200 N.m exceeds tau_max = 1e+12"),
            ((1e6, 0.0, 0.0), DISCARD, "the plant's velocity dq[1] = "),
        ]
        for row, status, fragment in cases:
            n0 = len(s.messages)
            s.set_real({f"tau[{i + 1}]": row[i] for i in range(3)})
            assert s.status("fmi2DoStep", 20 * H, H, 1) == status, fragment
            new = [(st, m) for st, _, m in s.messages[n0:]]
            assert any(st == status and fragment in m for st, m in new), (fragment, new)
            if status == DISCARD:
                assert any("exceeds dq_max = 50 rad/s (it blew up)" in m for _, m in new)
                value = ctypes.c_double()
                assert s.status("fmi2GetRealStatus", 2, ctypes.byref(value)) == OK
                assert value.value == pytest.approx(20 * H)  # the last successful time
        y2 = _run(s, tau[20:], k0=20)  # nothing was advanced: the uninterrupted run
    with FMUSession(plant3) as s:
        assert _start(s, Q0, (0.0, 0.0, 0.0), {"tau_max": 1e12, "dq_max": 50.0}) == OK
        np.testing.assert_array_equal(np.vstack([y1, y2]), _run(s, tau))


def test_a_state_that_becomes_non_finite_is_an_error_with_the_reason(plant3):
    with FMUSession(plant3) as s:
        assert _start(s, Q0, (0.0, 0.0, 0.0), {"tau_max": 1.7e308}) == OK
        s.set_real({"tau[1]": 1.5e308, "tau[2]": -1.5e308})
        assert s.status("fmi2DoStep", 0.0, H, 1) == ERROR
        assert any("became" in m and "(it blew up)" in m and "stays at t = 0" in m
                   for m in s.errors()), s.errors()
        st, q = s.get_real(["q[1]", "q[2]", "q[3]"])
        assert q == list(Q0)


@pytest.mark.parametrize("name, value, fragment", [
    ("substeps", 0, "Plant.substeps = 0 violates the rule: substeps must be an integer"),
    ("gravity", -1.0, "Plant.gravity = -1 violates the rule: gravity must be >= 0"),
    ("disturbance_scale", math.nan, "Plant.disturbance_scale must be finite, got nan"),
    ("dq_max", 0.0, "Plant.dq_max = 0 violates the rule: dq_max must be > 0"),
])
def test_invalid_parameters_fail_initialization_by_name(plant3, name, value, fragment):
    with FMUSession(plant3) as s:
        if name == "substeps":
            st = _start(s, Q0, (0, 0, 0), integers={name: value})
        else:
            st = _start(s, Q0, (0, 0, 0), {name: value})
        assert st == ERROR
        assert any(fragment in m for m in s.errors()), s.errors()
        # fixed parameters stay fixed after initialization
        if name == "substeps":
            s.fmu.setInteger([s.vr[name]], [10])
        else:
            s.set_real({name: {"gravity": 9.81, "disturbance_scale": 1.0}.get(name, 1e3)})
        assert s.status("fmi2ExitInitializationMode") == OK
        assert s.set_real({"q0[1]": 0.0}) == ERROR
        assert "q0[1] is a fixed parameter" in s.errors()[-1]
        assert s.set_real({"substeps": 3}) == ERROR  # an Integer, not a Real
        assert "substeps is an Integer, not a Real variable" in s.errors()[-1]


def test_fmu_state_get_set_and_serialize(plant3):
    tau = _torques(3, 400)
    with FMUSession(plant3, instance_name="a") as a:
        assert _start(a, Q0, (0.2, 0.0, -0.1)) == OK
        _run(a, tau[:200])
        state = a.fmu.getFMUstate()
        blob = a.fmu.serializeFMUstate(state)
        y1 = _run(a, tau[200:], k0=200)
        a.fmu.setFMUstate(state)
        y2 = _run(a, tau[200:], k0=200)
        a.fmu.freeFMUstate(state)
    np.testing.assert_array_equal(y1, y2)
    with FMUSession(plant3, instance_name="b") as b:
        st = b.fmu.deSerializeFMUstate(blob)
        b.fmu.setFMUstate(st)
        y3 = _run(b, tau[200:], k0=200)
        b.fmu.freeFMUstate(st)
    np.testing.assert_array_equal(y1, y3)
