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
from cosim.scenario import CIRCLE_FIELDS, Scenario
from plant.disturbance import PaperDisturbance
from plant.robot import GRAVITY_MPS2, TABLE2_ARM, SerialArm, generic_arm
from plant.trajectory import (
    PAPER_DURATION_S,
    CirclePath,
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
    """q_d(t): the circle through the IK (arm3; the paper's unless the scenario's circle_*
    fields say otherwise), else a joint-space sine."""
    if scenario.reference == "circle":
        custom = any(getattr(scenario, k) is not None for k in CIRCLE_FIELDS)
        if (scenario.ik_branch == "nearest" and scenario.duration_s <= PAPER_DURATION_S
                and not custom):
            return paper_reference()
        branch = None
        if scenario.ik_branch != "nearest":
            from plant.kinematics import IKBranch

            shoulder, elbow = scenario.ik_branch.split("-")
            branch = IKBranch(shoulder, elbow)
        return JointReference(circle_path(scenario),
                              t1_s=max(PAPER_DURATION_S, scenario.duration_s), branch=branch)
    n = robot.n_dof
    return JointSineReference(center_rad=np.linspace(0.3, -0.3, n), amplitude_rad=0.4,
                              omega_rps=np.linspace(0.5, 1.2, n))


def circle_path(scenario: Scenario) -> CirclePath:
    """The scenario's circle: the paper's `CirclePath()` with the circle_* fields given
    (centre at t = 0, radius in Y and Z, angular speed, the centre's drift along X)."""
    paper = CirclePath()
    x0, y0, z0 = scenario.circle_center_m or (paper.x0_m, paper.y0_m, paper.z0_m)
    r_y = paper.y_amp_m if scenario.circle_radius_m is None else scenario.circle_radius_m
    r_z = paper.z_amp_m if scenario.circle_radius_m is None else scenario.circle_radius_m
    w = paper.omega_radps if scenario.circle_omega_rps is None else scenario.circle_omega_rps
    v = paper.x_rate_mps if scenario.circle_drift_mps is None else scenario.circle_drift_mps
    return CirclePath(x0_m=x0, x_rate_mps=v, y0_m=y0, y_amp_m=r_y, z0_m=z0, z_amp_m=r_z,
                      omega_radps=w)


def disturbance_for(scenario: Scenario, n: int) -> PaperDisturbance:
    """f_r + tau_d of the scenario's n-joint arm: the model's coefficients (`paper`: the
    paper's, joint i taking joint (i mod 3)'s; `none`: zeros; the default is `paper` on the
    Table 2 arm and `none` on any other, `Scenario.disturbance_model`), each coefficient the
    scenario gives in their place, then a sampled robot's factors on friction and external
    torque and its phase offset on top (`plant.disturbance.with_factors`)."""
    model = scenario.disturbance_model or ("paper" if scenario.robot == "arm3" else "none")
    base = PaperDisturbance()
    pick = [i % 3 for i in range(n)]

    def coef(field: str, paper: tuple[float, ...]) -> tuple[float, ...]:
        given = getattr(scenario, field)
        if given is not None:
            if len(given) != n:
                raise ValueError(f"{field}: {len(given)} values for a {n}-joint arm: one per "
                                 f"joint")
            return tuple(given)
        return tuple(paper[i] for i in pick) if model == "paper" else (0.0,) * n

    dist = PaperDisturbance(
        coulomb_nm=coef("friction_coulomb_nm", base.coulomb_nm),
        viscous_nms=coef("friction_viscous_nms", base.viscous_nms),
        modulated_nms=coef("tau_ext_modulated_nms", base.modulated_nms),
        cubic_nm=coef("tau_ext_cubic_nm", base.cubic_nm),
        omega_rps=(base.omega_rps if scenario.tau_ext_omega_rps is None
                   else scenario.tau_ext_omega_rps),
        phase_rad=(base.phase_rad if scenario.tau_ext_phase_rad is None
                   else scenario.tau_ext_phase_rad),
        scale=scenario.disturbance_scale,
    )
    if (scenario.friction_factors is None and scenario.tau_ext_factors is None
            and scenario.tau_ext_phase_offset_rad is None):
        return dist
    from plant.disturbance import with_factors

    return with_factors(dist, friction=scenario.friction_factors,
                        tau_ext=scenario.tau_ext_factors,
                        phase_offset_rad=scenario.tau_ext_phase_offset_rad or 0.0)


def check_parts(scenario: Scenario) -> None:
    """ValueError (naming the field) if the scenario's disturbance or circle cannot be made:
    a coefficient per joint for another number of joints, a circle out of reach."""
    from cosim.scenario import DISTURBANCE_SCALARS, DISTURBANCE_VECTORS

    arm = arm_for(scenario)
    if any(getattr(scenario, k) is not None for k in DISTURBANCE_VECTORS + DISTURBANCE_SCALARS):
        disturbance_for(scenario, arm.n_dof)
    given = [k for k in CIRCLE_FIELDS if getattr(scenario, k) is not None]
    if scenario.reference == "circle" and not given:
        # the paper's circle drifts along X: past 20 s it is a reference of its own, checked
        # over the whole duration (it leaves the arm's reach at t = 199.7 s), as is another
        # IK branch; each named by its field when it does not hold
        given = [k for k, own in (("duration_s", scenario.duration_s > PAPER_DURATION_S),
                                  ("ik_branch", scenario.ik_branch != "nearest")) if own]
    if given:
        try:
            reference_for(scenario, arm)
        except ValueError as exc:
            raise ValueError(f"{', '.join(given)}: {exc}") from None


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
