"""The reference FMU (fmus/reference_fmu.py) against plant.trajectory's references.

The FMU's IK is written again in CasADi from the geometry; plant/trajectory.py's is numpy.
Over the paper's 20 s both must give the same q_d, dq_d, ddq_d on every branch, and x_d
must be the tool point of q_d (pinocchio's forward kinematics, as the closed loop records).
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
from plant.reference_plant import ReferencePlant
from plant.robot import TABLE2_ARM, generic_arm
from plant.trajectory import IKBranch, JointSineReference, paper_reference
from plant.urdf import write_urdf
from tests.fmu_host import support

OK, ERROR = 0, 3
H = 1e-3
BRANCHES = {1: IKBranch("front", "up"), 2: IKBranch("front", "down"),
            3: IKBranch("back", "up"), 4: IKBranch("back", "down")}
# Table 2: shoulder height, upper arm, forearm (m)
L1, L2, L3 = (TABLE2_ARM.joints[0].origin_m[2], TABLE2_ARM.joints[2].origin_m[0],
              TABLE2_ARM.tool_offset_m[0])


@pytest.fixture(scope="module")
def ref3(tmp_path_factory):
    return build_component_fmu("reference", write_urdf(TABLE2_ARM),
                               tmp_path_factory.mktemp("ref3") / "Reference.fmu")


def _start(s: FMUSession, stop: float = 20.0, params: dict | None = None,
           branch: int | None = None) -> int:
    s.fmu.setupExperiment(startTime=0.0, stopTime=stop)
    if params:
        assert s.set_real(params) == OK
    if branch is not None:
        s.fmu.setInteger([s.vr["ik_branch"]], [branch])
    s.fmu.enterInitializationMode()
    return s.status("fmi2ExitInitializationMode")


def _run(s: FMUSession, steps: int, n: int = 3) -> np.ndarray:
    names = [f"{b}[{i + 1}]" for b in ("q_d", "dq_d", "ddq_d") for i in range(n)] + \
        ["x_d[1]", "x_d[2]", "x_d[3]"]
    vout = [s.vr[nm] for nm in names]
    out = []
    for k in range(steps):
        out.append(s.fmu.getReal(vout))
        s.fmu.doStep(k * H, H)
    return np.array(out)


def _fk(urdf: str, q: np.ndarray) -> np.ndarray:
    plant = ReferencePlant(urdf)
    return np.array([plant.ee_position(row) for row in q])


@pytest.mark.parametrize("branch", [0, 1, 2, 3, 4],
                         ids=["nearest", "front-up", "front-down", "back-up", "back-down"])
def test_every_branch_matches_plant_trajectory(ref3, branch):
    steps = 20000  # the paper's 20 s
    t = np.arange(steps) * H
    nearest = paper_reference()
    # a forced branch: the same class as the paper's reference, with the branch given
    ref = nearest if branch == 0 else type(nearest)(branch=BRANCHES[branch])
    q, dq, ddq = ref.sample(t)
    with FMUSession(ref3) as s:
        assert _start(s, branch=branch if branch else None) == OK
        y = _run(s, steps)
    err = [float(np.abs(y[:, 3 * j:3 * j + 3] - a).max()) for j, a in enumerate((q, dq, ddq))]
    print(f"\nbranch {branch} ({ref.branch}): max |diff| over 20 s: q_d {err[0]:.3g} rad, "
          f"dq_d {err[1]:.3g} rad/s, ddq_d {err[2]:.3g} rad/s2")
    assert err[0] <= 1e-12 and err[1] <= 1e-12 and err[2] <= 1e-12
    # x_d is the tool point of q_d, and on the circle
    np.testing.assert_allclose(y[::100, 9:], _fk(write_urdf(TABLE2_ARM), q[::100]), rtol=0,
                               atol=1e-12)
    circle = np.stack([0.85 - 0.01 * t, 0.2 + 0.2 * np.sin(0.5 * t),
                       0.7 + 0.2 * np.cos(0.5 * t)], axis=-1)
    np.testing.assert_allclose(y[:, 9:], circle, rtol=0, atol=1e-12)


def test_nearest_follows_q0(ref3):
    """ik_branch = nearest picks the solution nearest to q0 at t = 0: front-up near it."""
    front_up = type(paper_reference())(branch=BRANCHES[1]).at(0.0)[0]
    with FMUSession(ref3) as s:
        q0 = {f"q0[{i + 1}]": float(front_up[i]) + 0.05 for i in range(3)}
        assert _start(s, stop=1.0, params=q0) == OK
        y = _run(s, 10)
    np.testing.assert_allclose(y[0, :3], front_up, rtol=0, atol=1e-12)


def test_joint_sine_reference_for_another_arm(tmp_path):
    arm = generic_arm(6)
    urdf = write_urdf(arm)
    path = build_component_fmu("reference", urdf, tmp_path / "Reference.fmu")
    assert validate_fmu(str(path)) == []
    md = read_model_description(str(path))
    assert "ik_branch" not in {v.name for v in md.modelVariables}
    ref = JointSineReference(center_rad=np.linspace(0.3, -0.3, 6), amplitude_rad=0.4,
                             omega_rps=np.linspace(0.5, 1.2, 6))
    steps = 2000
    q, dq, ddq = ref.sample(np.arange(steps) * H)
    with FMUSession(path) as s:
        assert _start(s, stop=2.0) == OK
        y = _run(s, steps, n=6)
    for j, a in enumerate((q, dq, ddq)):
        np.testing.assert_allclose(y[:, 6 * j:6 * j + 6], a, rtol=0, atol=1e-13)
    np.testing.assert_allclose(y[::50, 18:], _fk(urdf, q[::50]), rtol=0, atol=1e-12)


def test_fmpy_validate_simulate_and_no_libpython(ref3, tmp_path):
    assert validate_fmu(str(ref3)) == []
    r = subprocess.run([sys.executable, "-m", "fmpy", "validate", str(ref3)],
                       capture_output=True, text=True)
    assert r.returncode == 0 and "No problems found" in r.stdout, r.stdout + r.stderr
    from fmus.validate import check_fmu

    report = check_fmu(ref3)
    assert report.ok, report.text()
    md = read_model_description(str(ref3))
    by = {v.name: v for v in md.modelVariables}
    # an Integer 0..4 (libcosim ignores Enumeration variables), the items in the description
    branch = by["ik_branch"]
    assert (branch.type, branch.declaredType, branch.min, branch.max) == \
        ("Integer", None, "0", "4")
    assert "0 nearest, 1 front-up, 2 front-down, 3 back-up, 4 back-down" in branch.description
    assert [v.name for v in md.modelVariables if v.causality == "input"] == []
    with zipfile.ZipFile(ref3) as zf:
        zf.extractall(tmp_path / "unz")
    ldd = subprocess.run(["ldd", str(tmp_path / "unz" / "binaries" / "linux64" /
                                     "Reference.so")], capture_output=True, text=True).stdout
    assert "python" not in ldd.lower()
    header, rows = support.fmpy_simulate_isolated(ref3, tmp_path, stop_time=1.0)
    q, _, _ = paper_reference().sample(rows[:, 0])
    cols = [header.index(f"q_d[{i}]") for i in (1, 2, 3)]
    np.testing.assert_allclose(rows[:, cols], q, rtol=0, atol=1e-12)


def _first_bad_time(reach: bool, **circle) -> tuple[float, np.ndarray]:
    """The first time on the 1 ms grid (and its point) that is out of reach / singular."""
    c = {"x0": 0.85, "x_rate": -0.01, "y0": 0.2, "y_amp": 0.2, "z0": 0.7, "z_amp": 0.2,
         "omega": 0.5} | circle
    t = np.linspace(0.0, 20.0, 20001)
    p = np.stack([c["x0"] + c["x_rate"] * t, c["y0"] + c["y_amp"] * np.sin(c["omega"] * t),
                  c["z0"] + c["z_amp"] * np.cos(c["omega"] * t)], axis=-1)
    if reach:
        rho = np.sqrt(p[:, 0] ** 2 + p[:, 1] ** 2 + (p[:, 2] - L1) ** 2)
        bad = rho > L2 + L3
    else:  # |det J| / (l2 l3 (l2 + l3)) = |r sin q3| / (l2 + l3), cos q3 = D of the IK
        r, h = np.hypot(p[:, 0], p[:, 1]), L1 - p[:, 2]
        d = (r * r + h * h - L2 ** 2 - L3 ** 2) / (2.0 * L2 * L3)
        bad = r * np.sqrt(1.0 - d * d) / (L2 + L3) < 1e-3
    k = int(np.flatnonzero(bad)[0])
    return float(t[k]), p[k]


@pytest.mark.parametrize("case", ["unreachable", "singular"])
def test_unreachable_or_singular_point_is_refused_at_initialization(ref3, case):
    if case == "unreachable":  # the circle grows out of reach during the experiment
        params, what = {"circle_x_rate": 0.05}, "is out of reach"
        t_bad, point = _first_bad_time(True, x_rate=0.05)
    else:  # the circle moved into the plane x = 0: it touches the shoulder axis at y = 0
        params = {"circle_x0": 0.0, "circle_x_rate": 0.0}
        what = "is singular on the shoulder axis"
        t_bad, point = _first_bad_time(False, x0=0.0, x_rate=0.0)
    named = f"at t = {t_bad:.6g} s the point ({point[0]:.6g}, {point[1]:.6g}, " \
            f"{point[2]:.6g}) m {what}"
    with FMUSession(ref3) as s:
        assert _start(s, params=params) == ERROR
        errs = s.errors()
        assert any(m.startswith("fmi2ExitInitializationMode: " + named) for m in errs), \
            (named, errs)
        assert "stays in initialization mode" in errs[-1]
        # a shorter experiment that ends before the bad point initialises; stepping onto
        # it is refused with the same reason
    with FMUSession(ref3) as s:
        stop = math.floor(t_bad * 1e3 - 1) / 1e3
        assert _start(s, stop=stop, params=params) == OK
        k_bad = int(round(t_bad / H))
        _run(s, k_bad - 1)
        assert s.status("fmi2DoStep", (k_bad - 1) * H, H, 1) == ERROR
        assert any(named[:14] in m and what in m for m in s.errors()), s.errors()


def test_invalid_branch_and_wrong_types_are_refused(ref3):
    with FMUSession(ref3) as s:
        assert _start(s, branch=7) == ERROR
        assert any("Reference.ik_branch = 7 violates the rule: ik_branch must be 0 (nearest)"
                   in m for m in s.errors()), s.errors()
        assert s.set_real({"ik_branch": 1.0}) == ERROR
        assert "ik_branch is an Integer, not a Real variable" in s.errors()[-1]
        s.fmu.setInteger([s.vr["ik_branch"]], [3])
        assert s.status("fmi2ExitInitializationMode") == OK
        vr = (ctypes.c_uint * 1)(s.vr["ik_branch"])
        val = (ctypes.c_int * 1)(1)
        assert s.status("fmi2SetInteger", vr, 1, val) == ERROR  # fixed after initialization
        assert "ik_branch is a fixed parameter" in s.errors()[-1]


def test_fmu_state_round_trip(ref3):
    with FMUSession(ref3, instance_name="a") as a:
        assert _start(a, params={"circle_omega": 3.0}) == OK  # q1 wraps: the unwrapping is state
        _run(a, 3000)
        state = a.fmu.getFMUstate()
        blob = a.fmu.serializeFMUstate(state)
        names = ["q_d[1]", "q_d[2]", "q_d[3]", "dq_d[1]"]
        vout = [a.vr[n] for n in names]

        def more(fmu, k0):
            out = []
            for k in range(k0, k0 + 500):
                out.append(fmu.getReal(vout))
                fmu.doStep(k * H, H)
            return out

        y1 = more(a.fmu, 3000)
        a.fmu.setFMUstate(state)
        assert more(a.fmu, 3000) == y1
        a.fmu.freeFMUstate(state)
    with FMUSession(ref3, instance_name="b") as b:
        st = b.fmu.deSerializeFMUstate(blob)
        b.fmu.setFMUstate(st)
        assert more(b.fmu, 3000) == y1
        b.fmu.freeFMUstate(st)
