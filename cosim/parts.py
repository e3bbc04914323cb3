"""What a scenario is made of: its arm, reference, disturbance, parameters, and the
in-process controller; the pieces both closed-loop paths share.

    arm = arm_for(scenario)                       # Arm: name, urdf_text, n_dof, gravity_mps2
    plant_urdf = plant_urdf_for(scenario, arm)    # the plant's (a sampled robot's) URDF
    robot = robot_for(scenario)                   # plant.robot.SerialArm (generated arms)
    ref = reference_for(scenario, arm)            # .sample(t) -> q_d, dq_d, ddq_d (K, n)
    params = law_params(scenario, arm.n_dof)      # the law's parameter dataclass
    controller = PythonController(law, urdf_text, params, h, gravity_mps2=arm.gravity_mps2)

`cosim.loop` (the loop) and `cosim.master` (the FMU controller) both build on this module,
so neither needs the other's internals: the loop picks the controller, the master only
drives an FMU.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from controllers import build_law, named_params
from cosim.scenario import Scenario
from plant.disturbance import PaperDisturbance
from plant.robot import GRAVITY_MPS2, TABLE2_ARM, SerialArm, generic_arm
from plant.trajectory import (
    PAPER_DURATION_S,
    JointReference,
    JointSineReference,
    paper_reference,
)


class StepRefused(RuntimeError):
    """A controller refused one step mid-run (an FMU's fmi2Discard or fmi2Error): the loop
    stops the run as diverged with this message as the reason, keeping the steps before."""


def robot_for(scenario: Scenario) -> SerialArm:
    """The scenario's arm: Table 2 for "arm3", else a generated n-joint arm. A URDF arm
    (robot "urdf") is known only through its URDF: see `arm_for`."""
    if scenario.robot == "urdf":
        raise ValueError("robot 'urdf' is an arm from a URDF file: use cosim.parts.arm_for")
    n = int(scenario.robot[3:])
    return TABLE2_ARM if scenario.robot == "arm3" else generic_arm(n)


@dataclass(frozen=True)
class Arm:
    """What a run needs of its arm: the URDF every piece reads, and the facts it implies."""

    name: str
    urdf_text: str
    n_dof: int
    gravity_mps2: float  # m/s^2, along -z of the root link


def arm_for(scenario: Scenario) -> Arm:
    """The scenario's arm: a generated one (`robot_for`, written as URDF), or the URDF text
    of robot "urdf" (its moving joints counted along the chain, the plants' gravity)."""
    if scenario.robot != "urdf":
        from plant.urdf import write_urdf

        robot = robot_for(scenario)
        return Arm(robot.name, write_urdf(robot), robot.n_dof, robot.gravity_mps2)
    import xml.etree.ElementTree as ET

    from controllers.nominal import read_chain

    text = scenario.urdf_text
    assert text is not None  # the scenario checks it
    n = len(read_chain(text).joint_names)
    name = ET.fromstring(text).get("name") or "arm"
    return Arm(name, text, n, GRAVITY_MPS2)


def reference_for(scenario: Scenario, robot: SerialArm | Arm):
    """q_d(t): the paper's circle through the IK (arm3), else a joint-space sine."""
    if scenario.reference == "circle":
        if scenario.ik_branch == "nearest" and scenario.duration_s <= PAPER_DURATION_S:
            return paper_reference()
        branch = None
        if scenario.ik_branch != "nearest":
            from plant.kinematics import IKBranch

            shoulder, elbow = scenario.ik_branch.split("-")
            branch = IKBranch(shoulder, elbow)
        return JointReference(t1_s=max(PAPER_DURATION_S, scenario.duration_s), branch=branch)
    n = robot.n_dof
    return JointSineReference(center_rad=np.linspace(0.3, -0.3, n), amplitude_rad=0.4,
                              omega_rps=np.linspace(0.5, 1.2, n))


def disturbance_for(scenario: Scenario, n: int) -> PaperDisturbance:
    """The paper's per-joint coefficients; for n != 3 joint i takes joint (i mod 3)'s; a
    sampled robot's factors on friction and external torque and its phase offset on top
    (`plant.disturbance.with_factors`; without them the coefficients are the paper's)."""
    base = PaperDisturbance()
    pick = [i % 3 for i in range(n)]
    dist = PaperDisturbance(
        coulomb_nm=tuple(base.coulomb_nm[i] for i in pick),
        viscous_nms=tuple(base.viscous_nms[i] for i in pick),
        modulated_nms=tuple(base.modulated_nms[i] for i in pick),
        cubic_nm=tuple(base.cubic_nm[i] for i in pick),
        scale=scenario.disturbance_scale,
    )
    if (scenario.friction_factors is None and scenario.tau_ext_factors is None
            and scenario.tau_ext_phase_offset_rad is None):
        return dist
    from plant.disturbance import with_factors

    return with_factors(dist, friction=scenario.friction_factors,
                        tau_ext=scenario.tau_ext_factors,
                        phase_offset_rad=scenario.tau_ext_phase_offset_rad or 0.0)


def plant_urdf_for(scenario: Scenario, arm: Arm) -> str:
    """The URDF the plant simulates: the scenario's own plant arm (a sampled robot), which
    must have the arm's joints, else the arm's (the one the controller's model is made of)."""
    text = scenario.plant_urdf_text
    if text is None:
        return arm.urdf_text
    from controllers.nominal import read_chain

    plant_joints = read_chain(text).joint_names
    arm_joints = read_chain(arm.urdf_text).joint_names
    if plant_joints != arm_joints:
        raise ValueError(f"plant_urdf_text has the joints {list(plant_joints)}; the arm "
                         f"{arm.name} has {list(arm_joints)}")
    return text


def law_params(scenario: Scenario, n: int):
    """The scenario's parameter set: the named set, its overrides, the scenario's s."""
    from dataclasses import fields

    from controllers import PARAM_CLASSES, ParameterError

    cls = PARAM_CLASSES[scenario.law]
    known = {f.name for f in fields(cls)}
    overrides: dict[str, Any] = {}
    for name, value in scenario.param_overrides.items():
        if name not in known or name == "uncertainty_scale":
            raise ParameterError(
                f"{scenario.law} has no parameter {name!r} to override (known: "
                f"{', '.join(sorted(known - {'uncertainty_scale'}))}; the uncertainty scale "
                f"is the scenario's own)")
        overrides[name] = (float(value),) * n if name in cls.per_joint else float(value)
    overrides["uncertainty_scale"] = scenario.uncertainty_scale
    return named_params(scenario.law, scenario.params, n_dof=n, **overrides)


class PythonController:
    """The law's CasADi step function called in process (the `--via python` path)."""

    def __init__(self, law: str, urdf_text: str, params, step_s: float, *,
                 gravity_mps2: float) -> None:
        self.functions = build_law(law, urdf_text, gravity_mps2=gravity_mps2)
        self.theta = np.array(params.to_vector())
        self.h = float(step_s)
        self.n = self.functions.n_dof
        self.x = np.zeros(self.functions.nx)
        self.diag_names = self.functions.diag_names

    def reset(self, q0, dq0) -> None:
        self.x = np.asarray(self.functions.init(q0, dq0, self.theta)).reshape(-1)

    def step(self, t, q, dq, q_d, dq_d, ddq_d):
        x_next, tau, diag = self.functions.step(self.x, q, dq, q_d, dq_d, ddq_d, t, self.h,
                                                self.theta)
        self.x = np.asarray(x_next).reshape(-1)
        return np.asarray(tau).reshape(-1), np.asarray(diag).reshape(-1)

    def close(self) -> None:
        pass
