"""The controllers' nominal model M̂(q), Ĉ(q, dq)·dq, Ĝ(q) from a URDF, via adam-robotics.

The arm is fixed-base and serial, with n revolute (or continuous) joints; n and the joint
order come from the URDF.

Signals (column vectors; joint i is the i-th moving joint counted from the root link):
    q    (n, 1)  joint positions, rad
    dq   (n, 1)  joint velocities, rad/s
    s    scalar  uncertainty scale, dimensionless, s < 1 (the paper uses s = 0.2)

Model terms (the rigid-body dynamics M(q)·ddq + C(q, dq)·dq + G(q) = tau):
    M(q)         (n, n)  joint-space mass matrix, kg m^2
    C(q, dq)·dq  (n, 1)  Coriolis and centrifugal torques, N m (the bias force minus gravity)
    G(q)         (n, 1)  gravity torques, N m, gravity of `gravity_mps2` along -z of the root

Uncertainty convention (the paper's Section 4): the controller knows only
    M̂ = (1 − s)·M,   Ĉ = (1 − s)·C,   Ĝ = (1 − s)·G,
so s = 0 is the exact model and s = 0.2 underestimates every term by 20 %.

adam builds floating-base quantities of size 6 + n with the URDF's root link as the base.
The base is fixed here, so we evaluate them at the identity base pose with zero base velocity
and keep only the joint-space blocks (rows/columns 6:). At zero base velocity the joint
blocks are the same in all of adam's velocity representations, so its default (mixed) is fine.

SX, not MX: adam's CasADi backend builds every quantity from `casadi.SX` symbols, and the
control laws are code-generated to C (`casadi.Function.generate`) for the FMU, where a flat
SX graph gives straight-line code without function-call overhead. The functions here are SX
functions with common-subexpression elimination on; `NominalModel.scaled` calls them on the
caller's symbols, so SX symbols give SX expressions (inlined into the law) and MX symbols
give MX call nodes.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import casadi as cs
import numpy as np
from adam.casadi import KinDynComputations

# Must equal plant.robot.GRAVITY_MPS2; `controllers` may not import `plant`, so a test checks.
# adam's own default (9.80665) would put a 0.03 % gravity mismatch between plant and model.
DEFAULT_GRAVITY_MPS2 = 9.81

_MOVING_JOINT_TYPES = frozenset({"revolute", "continuous"})
_FIXED_JOINT_TYPE = "fixed"

# CSE shrinks the 3-DOF mass matrix by a few instructions and the 6-DOF one by ~8 %.
_FUNCTION_OPTIONS = {"cse": True}

SymOrNum = cs.SX | cs.MX | cs.DM | np.ndarray | float


class NominalModelError(ValueError):
    """A URDF that does not describe a fixed-base serial arm of revolute joints."""


@dataclass(frozen=True)
class ChainInfo:
    """What the URDF says about the kinematic chain."""

    root_link: str
    joint_names: tuple[str, ...]  # moving joints, root to tip


def read_chain(urdf_text: str) -> ChainInfo:
    """The root link and the moving joints in chain order, from URDF text.

    Document order of `<joint>` elements is not chain order in general, so the chain is
    walked from the root. Fixed joints are allowed anywhere (tool frames, sensor mounts);
    moving joints must form one path, and be revolute or continuous.
    """
    try:
        robot = ET.fromstring(urdf_text)
    except ET.ParseError as exc:
        raise NominalModelError(f"not well-formed URDF: {exc}") from exc
    if robot.tag != "robot":
        raise NominalModelError(f"URDF root element must be <robot>, got <{robot.tag}>")

    links = [lk.get("name") for lk in robot.findall("link")]
    children_of: dict[str, list[tuple[str, str, str]]] = {name: [] for name in links}
    child_links: set[str] = set()
    for joint in robot.findall("joint"):
        name, jtype = joint.get("name"), joint.get("type")
        parent_el, child_el = joint.find("parent"), joint.find("child")
        if name is None or jtype is None or parent_el is None or child_el is None:
            raise NominalModelError("every <joint> needs a name, a type, a parent and a child")
        parent, child = parent_el.get("link"), child_el.get("link")
        if parent not in children_of or child not in children_of:
            raise NominalModelError(f"joint {name!r} connects unknown links {parent!r}, {child!r}")
        if jtype != _FIXED_JOINT_TYPE and jtype not in _MOVING_JOINT_TYPES:
            raise NominalModelError(
                f"joint {name!r} has type {jtype!r}: only revolute, continuous and fixed joints "
                "are supported"
            )
        if child in child_links:
            raise NominalModelError(f"link {child!r} has two parent joints: not a tree")
        child_links.add(child)
        children_of[parent].append((name, jtype, child))

    roots = [name for name in links if name not in child_links]
    if len(roots) != 1:
        raise NominalModelError(f"URDF must have exactly one root link, found {roots}")

    def moving_path(link: str) -> list[str]:
        branches = []
        for name, jtype, child in children_of[link]:
            branch = ([name] if jtype in _MOVING_JOINT_TYPES else []) + moving_path(child)
            if branch:
                branches.append(branch)
        if len(branches) > 1:
            raise NominalModelError(
                f"link {link!r} carries moving joints on {len(branches)} branches: not a serial arm"
            )
        return branches[0] if branches else []

    joint_names = tuple(moving_path(roots[0]))
    if not joint_names:
        raise NominalModelError("URDF has no revolute or continuous joint")
    return ChainInfo(root_link=roots[0], joint_names=joint_names)


@dataclass(frozen=True, eq=False)
class NominalModel:
    """Exact (s = 0) joint-space dynamics of a fixed-base arm as SX `casadi.Function`s.

    mass(q) -> M           q (n, 1) rad             M (n, n) kg m^2
    coriolis(q, dq) -> Cdq q (n, 1) rad, dq rad/s   Cdq = C(q, dq)·dq (n, 1) N m
    gravity(q) -> G        q (n, 1) rad             G (n, 1) N m
    """

    joint_names: tuple[str, ...]
    root_link: str
    gravity_mps2: float
    mass: cs.Function
    coriolis: cs.Function
    gravity: cs.Function

    @property
    def n_dof(self) -> int:
        return len(self.joint_names)

    @classmethod
    def from_urdf(
        cls, urdf_text: str, *, gravity_mps2: float = DEFAULT_GRAVITY_MPS2
    ) -> NominalModel:
        """Build the model from URDF text; gravity of `gravity_mps2` (m/s^2) acts along -z."""
        g = float(gravity_mps2)
        if not math.isfinite(g) or g < 0.0:
            raise NominalModelError(f"gravity_mps2 must be finite and >= 0, got {gravity_mps2!r}")
        chain = read_chain(urdf_text)
        n = len(chain.joint_names)

        # The joint list is passed explicitly: without it adam takes URDF document order (and
        # prints a notice). adam's gravity is a spatial acceleration (linear, angular).
        kindyn = KinDynComputations(
            urdf_text,
            list(chain.joint_names),
            gravity=np.array([0.0, 0.0, -g, 0.0, 0.0, 0.0]),
        )
        # adam chooses the parentless link itself (its root_link argument is deprecated);
        # a disagreement would mean the two parsers read different trees.
        adam_root = kindyn.rbdalgos.root_link
        if adam_root != chain.root_link or kindyn.NDoF != n:
            raise NominalModelError(
                f"adam read root {adam_root!r} with {kindyn.NDoF} joints, expected "
                f"{chain.root_link!r} with {n}"
            )

        q = cs.SX.sym("q", n)
        dq = cs.SX.sym("dq", n)
        # Constant base pose and velocity fold away, leaving pure joint-space expressions.
        base_pose = cs.SX.eye(4)
        base_velocity = cs.SX.zeros(6)
        joints = slice(6, 6 + n)
        m_joint = kindyn.mass_matrix(base_pose, q)[joints, joints]
        # adam's Coriolis term is its RNEA with gravity switched off: exactly C(q, dq)·dq.
        cdq_joint = kindyn.coriolis_term(base_pose, q, base_velocity, dq)[joints]
        g_joint = kindyn.gravity_term(base_pose, q)[joints]

        opts = dict(_FUNCTION_OPTIONS)
        return cls(
            joint_names=chain.joint_names,
            root_link=chain.root_link,
            gravity_mps2=g,
            mass=cs.Function("nominal_mass", [q], [m_joint], ["q"], ["M"], opts),
            coriolis=cs.Function(
                "nominal_coriolis", [q, dq], [cdq_joint], ["q", "dq"], ["Cdq"], opts
            ),
            gravity=cs.Function("nominal_gravity", [q], [g_joint], ["q"], ["G"], opts),
        )

    def scaled(
        self, q: SymOrNum, dq: SymOrNum, uncertainty_scale: SymOrNum
    ) -> tuple[cs.SX | cs.MX | cs.DM, cs.SX | cs.MX | cs.DM, cs.SX | cs.MX | cs.DM]:
        """(M̂, Ĉ·dq, Ĝ) = (1 − s)·(M(q), C(q, dq)·dq, G(q)); shapes (n, n), (n, 1), (n, 1).

        q, dq: (n, 1) rad, rad/s; uncertainty_scale: the scalar s. SX arguments give SX
        expressions for the laws to build on; numbers give DM values.
        """
        if isinstance(uncertainty_scale, int | float | np.floating | np.integer):
            if not math.isfinite(float(uncertainty_scale)) or float(uncertainty_scale) >= 1.0:
                # s >= 1 makes M̂ singular or negative definite: no control law survives that.
                raise NominalModelError(
                    f"uncertainty scale s must be finite and < 1, got {uncertainty_scale!r}")
        factor = 1 - uncertainty_scale
        return (
            factor * self.mass(q),
            factor * self.coriolis(q, dq),
            factor * self.gravity(q),
        )
