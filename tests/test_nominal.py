"""The nominal model (adam, CasADi) against an independent implementation (pinocchio)."""

from __future__ import annotations

import inspect
import shutil
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import casadi as cs
import numpy as np
import pinocchio as pin
import pytest

from controllers.nominal import NominalModel, NominalModelError, read_chain
from plant._common import load_pinocchio
from plant.robot import GRAVITY_MPS2, TABLE2_ARM, SerialArm, generic_arm
from plant.urdf import write_urdf

N_STATES = 120
REL_TOL = 1e-9
PAPER_S = 0.2

ARMS = {"table2": TABLE2_ARM, "generic6": generic_arm(6)}


def _rel_diff(a: np.ndarray, b: np.ndarray) -> float:
    # Normwise, because single entries are legitimately zero (e.g. gravity on a z-axis joint).
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-12))


def _states(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    q = rng.uniform(-np.pi, np.pi, size=(N_STATES, n))
    dq = rng.uniform(-3.0, 3.0, size=(N_STATES, n))
    return q, dq


@pytest.fixture(scope="module", params=sorted(ARMS))
def arm_case(request) -> tuple[SerialArm, str, NominalModel]:
    arm = ARMS[request.param]
    urdf = write_urdf(arm)
    return arm, urdf, NominalModel.from_urdf(urdf)


def test_matches_pinocchio_on_random_states(arm_case) -> None:
    arm, urdf, model = arm_case
    pmodel = load_pinocchio(urdf)
    np.testing.assert_array_equal(pmodel.gravity.linear, [0.0, 0.0, -GRAVITY_MPS2])
    pdata = pmodel.createData()
    worst = {"M": 0.0, "Cdq": 0.0, "G": 0.0}
    for k, (q, dq) in enumerate(zip(*_states(arm.n_dof, seed=7), strict=True)):
        m_pin = pin.crba(pmodel, pdata, q)
        m_pin = np.triu(m_pin) + np.triu(m_pin, 1).T  # crba fills the upper triangle only
        g_pin = pin.computeGeneralizedGravity(pmodel, pdata, q)
        cdq_pin = pin.nonLinearEffects(pmodel, pdata, q, dq) - g_pin

        m = np.asarray(model.mass(q))
        cdq = np.asarray(model.coriolis(q, dq)).ravel()
        g = np.asarray(model.gravity(q)).ravel()
        assert m.shape == (arm.n_dof, arm.n_dof), k
        worst["M"] = max(worst["M"], _rel_diff(m, m_pin))
        worst["Cdq"] = max(worst["Cdq"], _rel_diff(cdq, cdq_pin))
        worst["G"] = max(worst["G"], _rel_diff(g, g_pin))
    assert max(worst.values()) <= REL_TOL, worst


def test_paper_scale_is_exactly_080_of_exact_model(arm_case) -> None:
    arm, _, model = arm_case
    n = arm.n_dof
    q_sym, dq_sym, s_sym = cs.SX.sym("q", n), cs.SX.sym("dq", n), cs.SX.sym("s")
    terms = model.scaled(q_sym, dq_sym, s_sym)
    assert all(isinstance(t, cs.SX) for t in terms)
    f = cs.Function("nominal_scaled", [q_sym, dq_sym, s_sym], list(terms))
    assert 1.0 - PAPER_S == 0.8  # so "exactly 0.8 x" is a statement about doubles
    for q, dq in zip(*_states(n, seed=11), strict=True):
        exact = [np.asarray(t) for t in f(q, dq, 0.0)]
        scaled = [np.asarray(t) for t in f(q, dq, PAPER_S)]
        np.testing.assert_array_equal(exact[0], np.asarray(model.mass(q)))
        for e, sc in zip(exact, scaled, strict=True):
            np.testing.assert_array_equal(sc, 0.8 * e)


def test_numeric_scale_gives_numbers_and_rejects_s_of_one_or_more() -> None:
    model = NominalModel.from_urdf(write_urdf(TABLE2_ARM))
    q, dq = np.array([0.1, -0.4, 0.9]), np.array([0.5, 0.2, -1.0])
    m_hat, cdq_hat, g_hat = model.scaled(q, dq, PAPER_S)
    assert isinstance(m_hat, cs.DM)
    np.testing.assert_array_equal(np.asarray(g_hat), 0.8 * np.asarray(model.gravity(q)))
    with pytest.raises(NominalModelError, match="< 1"):
        model.scaled(q, dq, 1.0)


def test_dof_and_joint_order_come_from_the_urdf(arm_case) -> None:
    arm, urdf, model = arm_case
    assert model.n_dof == arm.n_dof
    assert model.joint_names == arm.joint_names
    assert model.root_link == "base_link"
    assert tuple(load_pinocchio(urdf).names[1:]) == model.joint_names
    assert model.mass.size1_in(0) == arm.n_dof


def test_generic_arm_has_six_joints() -> None:
    model = NominalModel.from_urdf(write_urdf(generic_arm(6)))
    assert model.n_dof == 6
    assert model.joint_names == tuple(f"joint{i}" for i in range(1, 7))


def test_chain_order_not_document_order() -> None:
    # Reverse the <joint> elements: the chain (and the dynamics) must not change.
    arm = generic_arm(4)
    urdf = write_urdf(arm)
    robot = ET.fromstring(urdf)
    joints = robot.findall("joint")
    for j in joints:
        robot.remove(j)
    for j in reversed(joints):
        robot.append(j)
    shuffled = ET.tostring(robot, encoding="unicode")

    assert read_chain(shuffled).joint_names == arm.joint_names
    a, b = NominalModel.from_urdf(urdf), NominalModel.from_urdf(shuffled)
    q = np.array([0.3, -1.1, 0.7, 2.0])
    np.testing.assert_allclose(np.asarray(b.mass(q)), np.asarray(a.mass(q)), rtol=1e-14)


def test_branching_arm_is_rejected() -> None:
    robot = ET.fromstring(write_urdf(generic_arm(2)))
    extra = ET.SubElement(robot, "link", name="spare")
    extra.append(ET.fromstring('<inertial><mass value="1"/></inertial>'))
    ET.SubElement(robot, "joint", name="spare_joint", type="revolute").extend(
        [ET.Element("parent", link="base_link"), ET.Element("child", link="spare")]
    )
    with pytest.raises(NominalModelError, match="not a serial arm"):
        read_chain(ET.tostring(robot, encoding="unicode"))


def test_default_gravity_is_the_plants() -> None:
    default = inspect.signature(NominalModel.from_urdf).parameters["gravity_mps2"].default
    assert default == GRAVITY_MPS2
    assert NominalModel.from_urdf(write_urdf(TABLE2_ARM)).gravity_mps2 == GRAVITY_MPS2


def test_gravity_argument_is_used() -> None:
    urdf = write_urdf(TABLE2_ARM)
    q = np.array([0.2, 0.5, -0.3])
    g_981 = np.asarray(NominalModel.from_urdf(urdf).gravity(q))
    g_1 = np.asarray(NominalModel.from_urdf(urdf, gravity_mps2=1.0).gravity(q))
    np.testing.assert_allclose(g_981, GRAVITY_MPS2 * g_1, rtol=1e-13)


def test_scaled_expressions_generate_c(tmp_path: Path) -> None:
    # The laws are code-generated for the FMU: the nominal terms must be plain SX.
    model = NominalModel.from_urdf(write_urdf(TABLE2_ARM))
    q, dq, s = cs.SX.sym("q", 3), cs.SX.sym("dq", 3), cs.SX.sym("s")
    f = cs.Function("nominal_terms", [q, dq, s], list(model.scaled(q, dq, s)))
    assert not f.has_free()
    # A CodeGenerator writes under tmp_path; Function.generate would write into the cwd.
    gen = cs.CodeGenerator("nominal_terms.c")
    gen.add(f)
    gen.generate(f"{tmp_path}/")
    text = (tmp_path / "nominal_terms.c").read_text()
    assert "int nominal_terms(const casadi_real** arg" in text
    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.skip("no C compiler to check that the generated code compiles")
    subprocess.run(
        [gcc, "-std=c99", "-Wall", "-Werror", "-c", "nominal_terms.c", "-o", "nominal_terms.o"],
        cwd=tmp_path, check=True, capture_output=True,
    )
