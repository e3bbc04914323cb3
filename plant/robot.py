"""Serial-arm descriptions in SI units; the paper's Table 2 arm is `TABLE2_ARM`.

A `SerialArm` is a fixed base, a chain of revolute joints each followed by one rigid
link, and a tool (end-effector) frame fixed to the last link. Everything is frozen and
validated on construction, so a description that exists is physically meaningful.

Frames (the design's kinematics for Table 2):
    base_link ──joint1 (about z, at z = l1)──► link1  (frame at the shoulder)
    link1     ──joint2 (about y, at origin)──► link2  (extends along +x, l2)
    link2     ──joint3 (about y, at x = l2)──► link3  (extends along +x, l3)
    link3     ──fixed  (at x = l3)───────────► ee
Each link's centre of mass is given in its own frame and its principal inertias are
taken about the centre of mass with axes parallel to the link frame (Table 2 gives
no products of inertia).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

GRAVITY_MPS2 = 9.81  # one constant for every plant and nominal model in the project
# |dq| (rad/s) beyond which a run has blown up: the closed loop's default bound
# (Scenario.max_velocity_rps) and the plant FMU's default dq_max, one value for both.
MAX_VELOCITY_RPS = 1e3

Vec3 = tuple[float, float, float]


class RobotDescriptionError(ValueError):
    """A robot description that cannot describe a physical arm."""


def _vec3(name: str, value) -> Vec3:
    try:
        v = tuple(float(x) for x in value)
    except (TypeError, ValueError) as exc:
        raise RobotDescriptionError(f"{name} must be three numbers, got {value!r}") from exc
    if len(v) != 3:
        raise RobotDescriptionError(f"{name} must have three components, got {value!r}")
    if not all(math.isfinite(x) for x in v):
        raise RobotDescriptionError(f"{name} must be finite, got {value!r}")
    return v  # type: ignore[return-value]


@dataclass(frozen=True)
class Link:
    """One rigid body.

    mass_kg: mass (kg), > 0.
    com_m: centre of mass in the link frame (m).
    inertia_kgm2: principal moments (Ixx, Iyy, Izz) about the CoM, link-frame axes (kg m^2);
        each > 0 and satisfying the triangle inequality (a real body).
    """

    name: str
    mass_kg: float
    com_m: Vec3
    inertia_kgm2: Vec3

    def __post_init__(self) -> None:
        object.__setattr__(self, "com_m", _vec3(f"{self.name}.com_m", self.com_m))
        object.__setattr__(
            self, "inertia_kgm2", _vec3(f"{self.name}.inertia_kgm2", self.inertia_kgm2)
        )
        m = float(self.mass_kg)
        if not math.isfinite(m) or m <= 0.0:
            raise RobotDescriptionError(
                f"{self.name}.mass_kg must be finite and > 0, got {self.mass_kg!r}"
            )
        object.__setattr__(self, "mass_kg", m)
        ixx, iyy, izz = self.inertia_kgm2
        if min(ixx, iyy, izz) <= 0.0:
            raise RobotDescriptionError(
                f"{self.name}.inertia_kgm2 must be positive definite "
                f"(every principal moment > 0), got {self.inertia_kgm2!r}"
            )
        # A rigid body's principal moments obey the triangle inequality.
        for a, b, c, label in ((ixx, iyy, izz, "Ixx+Iyy>=Izz"), (iyy, izz, ixx, "Iyy+Izz>=Ixx"),
                               (izz, ixx, iyy, "Izz+Ixx>=Iyy")):
            if a + b < c * (1.0 - 1e-12):
                raise RobotDescriptionError(
                    f"{self.name}.inertia_kgm2 {self.inertia_kgm2!r} is not a physical body: "
                    f"the rule {label} is violated"
                )


@dataclass(frozen=True)
class RevoluteJoint:
    """A revolute joint: its origin in the parent link's frame (m) and its unit axis."""

    name: str
    origin_m: Vec3
    axis: Vec3

    def __post_init__(self) -> None:
        object.__setattr__(self, "origin_m", _vec3(f"{self.name}.origin_m", self.origin_m))
        axis = _vec3(f"{self.name}.axis", self.axis)
        norm = math.sqrt(sum(a * a for a in axis))
        if abs(norm - 1.0) > 1e-12:
            raise RobotDescriptionError(f"{self.name}.axis must be a unit vector, got {axis!r}")
        object.__setattr__(self, "axis", axis)


@dataclass(frozen=True)
class SerialArm:
    """A fixed-base serial arm: joints[i] connects links[i-1] (or the base) to links[i]."""

    name: str
    joints: tuple[RevoluteJoint, ...]
    links: tuple[Link, ...]
    tool_offset_m: Vec3 = (0.0, 0.0, 0.0)  # tool frame in the last link's frame
    base: Link = field(
        default_factory=lambda: Link("base_link", 1.0, (0.0, 0.0, 0.0), (0.01, 0.01, 0.01))
    )
    gravity_mps2: float = GRAVITY_MPS2

    def __post_init__(self) -> None:
        object.__setattr__(self, "joints", tuple(self.joints))
        object.__setattr__(self, "links", tuple(self.links))
        if len(self.joints) == 0:
            raise RobotDescriptionError("a serial arm needs at least one joint")
        if len(self.joints) != len(self.links):
            raise RobotDescriptionError(
                f"{len(self.joints)} joints but {len(self.links)} links: need one link per joint"
            )
        names = [self.base.name, *(lk.name for lk in self.links), *(j.name for j in self.joints)]
        if len(set(names)) != len(names) or "ee" in names:
            raise RobotDescriptionError(
                f"link and joint names must be unique (and not 'ee'): {names}"
            )
        object.__setattr__(self, "tool_offset_m", _vec3("tool_offset_m", self.tool_offset_m))
        g = float(self.gravity_mps2)
        if not math.isfinite(g) or g < 0.0:
            raise RobotDescriptionError(f"gravity_mps2 must be finite and >= 0, got {g!r}")
        object.__setattr__(self, "gravity_mps2", g)

    @property
    def n_dof(self) -> int:
        return len(self.joints)

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)


def _mm(x: float) -> float:
    return x / 1000.0  # division keeps 700 mm -> 0.7 exactly (700 * 1e-3 is not)


# Table 2 of the paper (mm converted to m).
L1_M, L2_M, L3_M = _mm(250), _mm(700), _mm(600)

TABLE2_ARM = SerialArm(
    name="arm3",
    joints=(
        RevoluteJoint("joint1", (0.0, 0.0, L1_M), (0.0, 0.0, 1.0)),
        RevoluteJoint("joint2", (0.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
        RevoluteJoint("joint3", (L2_M, 0.0, 0.0), (0.0, 1.0, 0.0)),
    ),
    links=(
        Link("link1", 33.429, (0.0, 0.0, _mm(-74.610)), (0.7486, 0.5518, 0.5570)),
        Link("link2", 34.129, (_mm(347.7), 0.0, 0.0), (0.3080, 2.4655, 2.3938)),
        Link("link3", 15.612, (_mm(314.2), 0.0, 0.0), (0.0446, 0.7092, 0.7207)),
    ),
    tool_offset_m=(L3_M, 0.0, 0.0),
)


def generic_arm(n_dof: int, *, link_length_m: float = 0.3, link_mass_kg: float = 4.0) -> SerialArm:
    """A generated n-DOF arm (first joint about z, then alternating y/x axes), links along x.

    Used to prove that nothing in the project assumes three joints.
    """
    if n_dof < 1:
        raise RobotDescriptionError(f"n_dof must be >= 1, got {n_dof}")
    joints, links = [], []
    for i in range(n_dof):
        axis = (0.0, 0.0, 1.0) if i == 0 else ((0.0, 1.0, 0.0) if i % 2 else (1.0, 0.0, 0.0))
        origin = (0.0, 0.0, 0.2) if i == 0 else (link_length_m, 0.0, 0.0)
        m = link_mass_kg / (1.0 + 0.3 * i)
        r = 0.04
        ixx = 0.5 * m * r * r
        iyy = izz = m * (3 * r * r + link_length_m**2) / 12.0
        joints.append(RevoluteJoint(f"joint{i + 1}", origin, axis))
        links.append(
            Link(f"link{i + 1}", m, (0.5 * link_length_m, 0.0, 0.0), (ixx, iyy, izz))
        )
    return SerialArm(
        name=f"arm{n_dof}", joints=tuple(joints), links=tuple(links),
        tool_offset_m=(link_length_m, 0.0, 0.0),
    )
