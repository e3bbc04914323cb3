"""What the plant and reference FMUs share: the arm read from the URDF, the variable table.

    arm = ArmModel.from_urdf(urdf_text)      # joints, tool frame, z-y-y lengths (or None)
    b = SpecBuilder("Plant", "plant", arm)   # add inputs, outputs, parameters in vr order
    spec = b.spec(nx=..., state_names=..., out_fn=..., init_fn=..., ...)

The laws' specs (fmus/spec.py) are derived from the laws' own CasADi functions and
dataclasses; the plant and reference have no Python dataclass of parameters, so their
variables are listed here, in the FMU's value-reference order, with units and rules.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import casadi as cs
import numpy as np

from fmus.spec import FMUSpec, FMUSpecError, Variable

TOOL_FRAME = "ee"


@dataclass(frozen=True)
class ArmModel:
    """A fixed-base serial arm as the FMUs need it.

    joint_names: moving joints, root to tip; tool_frame: the link whose origin is the tool
    point ("ee" if the URDF has it, else the last moving joint's child link);
    zyy_lengths: (l1, l2, l3) in m if the arm is the z-y-y arm of the paper's Section 4
    (joint 1 about z above the base, joints 2, 3 about y, links along x), else None.
    """

    urdf_text: str
    robot_name: str
    joint_names: tuple[str, ...]
    tool_frame: str
    zyy_lengths: tuple[float, float, float] | None

    @property
    def n_dof(self) -> int:
        return len(self.joint_names)

    @classmethod
    def from_urdf(cls, urdf_text: str) -> ArmModel:
        """Raises controllers.nominal.NominalModelError for a URDF that is not a serial arm."""
        from controllers.nominal import read_chain

        chain = read_chain(urdf_text)
        robot = ET.fromstring(urdf_text)
        joints = {j.get("name"): j for j in robot.findall("joint")}
        links = {lk.get("name") for lk in robot.findall("link")}
        last_child = joints[chain.joint_names[-1]].find("child").get("link")
        tool = TOOL_FRAME if TOOL_FRAME in links else last_child
        return cls(urdf_text=urdf_text, robot_name=robot.get("name") or "robot",
                   joint_names=chain.joint_names, tool_frame=tool,
                   zyy_lengths=_zyy_lengths(joints, chain.joint_names, tool, last_child))

    def kindyn(self, gravity_mps2: float):
        from adam.casadi import KinDynComputations

        return KinDynComputations(self.urdf_text, list(self.joint_names),
                                  gravity=np.array([0.0, 0.0, -gravity_mps2, 0.0, 0.0, 0.0]))

    def tool_position(self, q: cs.SX) -> cs.SX:
        """The tool point's position in the base frame (m), (3, 1), of joint angles q."""
        return self.kindyn(0.0).forward_kinematics(self.tool_frame, cs.SX.eye(4), q)[:3, 3]


def _floats(text: str | None, default: str) -> tuple[float, ...]:
    return tuple(float(v) for v in (text or default).split())


def _zyy_lengths(joints: dict, names: tuple[str, ...], tool: str,
                 last_child: str) -> tuple[float, float, float] | None:
    """(l1, l2, l3) if the chain is the paper's z-y-y arm, else None."""
    if len(names) != 3:
        return None

    def origin(j):
        o = j.find("origin")
        xyz = _floats(o.get("xyz") if o is not None else None, "0 0 0")
        rpy = _floats(o.get("rpy") if o is not None else None, "0 0 0")
        return xyz, rpy

    def axis(j):
        a = j.find("axis")
        return _floats(a.get("xyz") if a is not None else None, "1 0 0")

    def near(a, b):
        return all(abs(x - y) <= 1e-12 for x, y in zip(a, b, strict=True))

    (o1, r1), (o2, r2), (o3, r3) = (origin(joints[n]) for n in names)
    if not (near(axis(joints[names[0]]), (0, 0, 1)) and near(axis(joints[names[1]]), (0, 1, 0))
            and near(axis(joints[names[2]]), (0, 1, 0))):
        return None
    if not (near(o1[:2], (0, 0)) and near(o2, (0, 0, 0)) and near(o3[1:], (0, 0))
            and near(r1 + r2 + r3, (0,) * 9)):
        return None
    tool_offset = (0.0, 0.0, 0.0)
    if tool != last_child:
        fixed = [j for j in joints.values() if j.find("child").get("link") == tool]
        if len(fixed) != 1 or fixed[0].get("type") != "fixed" or \
                fixed[0].find("parent").get("link") != last_child:
            return None
        tool_offset, rpy = origin(fixed[0])
        if not near(rpy, (0, 0, 0)):
            return None
    if not near(tool_offset[1:], (0, 0)):
        return None
    l1, l2, l3 = o1[2], o3[0], tool_offset[0]
    if not (l2 > 0.0 and l3 > 0.0 and math.isfinite(l1)):
        return None
    return l1, l2, l3


class SpecBuilder:
    """The variables of a component FMU, added in value-reference order."""

    def __init__(self, model_identifier: str, kind: str, arm: ArmModel) -> None:
        self.model_identifier = model_identifier
        self.kind = kind
        self.arm = arm
        self.variables: list[Variable] = []
        self.rules: list[tuple[str, str, float, float, str]] = []
        self.enumerations: dict[str, tuple[str, ...]] = {}

    def add(self, name: str, causality: str, unit: str | None, description: str, *,
            start: float | None = None, variability: str | None = None, type_: str = "Real",
            declared_type: str | None = None,
            min_max: tuple[int, int] | None = None) -> Variable:
        if causality == "input":
            variability, initial, start = "continuous", None, 0.0 if start is None else start
        elif causality == "output":
            variability, initial = variability or "continuous", "calculated"
        else:
            variability, initial = variability or "fixed", "exact"
            if start is None or not math.isfinite(float(start)):
                raise FMUSpecError(f"{self.model_identifier}: parameter {name} needs a finite "
                                   f"start value, got {start!r}")
            start = float(start)
        v = Variable(name=name, vr=len(self.variables), causality=causality,
                     variability=variability, unit=unit, description=description, start=start,
                     initial=initial, base=name.partition("[")[0], type=type_,
                     declared_type=declared_type, min_max=min_max)
        self.variables.append(v)
        return v

    def vector(self, base: str, n: int, causality: str, unit: str | None, text: str, *,
               starts=None, **kw) -> list[Variable]:
        """base[1] .. base[n]; `text` may use {i} (1-based)."""
        return [self.add(f"{base}[{i + 1}]", causality, unit, text.format(i=i + 1),
                         start=None if starts is None else float(starts[i]), **kw)
                for i in range(n)]

    def rule(self, kind: str, name: str, text: str, lo: float = 0.0, hi: float = 0.0) -> None:
        self.rules.append((kind, name, lo, hi, text))

    def of(self, causality: str) -> list[Variable]:
        return [v for v in self.variables if v.causality == causality]

    def spec(self, *, nx: int, state_names: tuple[str, ...], description: str, convention: str,
             out_fn: cs.Function, init_fn: cs.Function) -> FMUSpec:
        """The FMUSpec. Structure from the Jacobian sparsity of the CasADi functions:
        out_fn(x, u, t, p) -> y (all outputs, vr order), init_fn(u, p) -> x0."""
        inputs, outputs, params = self.of("input"), self.of("output"), self.of("parameter")
        x = cs.SX.sym("x", nx)
        u = cs.SX.sym("u", len(inputs))
        t = cs.SX.sym("t")
        p = cs.SX.sym("p", len(params))
        y = out_fn(x, u, t, p)
        y0 = out_fn(init_fn(u, p), u, t, p)

        def table(expr, wrt, knowns):
            rows, cols = cs.jacobian_sparsity(expr, wrt).get_triplet()
            deps: dict[int, set[int]] = {v.vr: set() for v in outputs}
            for r, c in zip(rows, cols, strict=True):
                deps[outputs[r].vr].add(knowns[c].vr)
            return {vr: tuple(sorted(d)) for vr, d in deps.items()}

        return FMUSpec(
            law=self.model_identifier, model_identifier=self.model_identifier,
            robot_name=self.arm.robot_name, n_dof=self.arm.n_dof, nx=nx, params=None,
            variables=tuple(self.variables), state_names=state_names, diag_names=(),
            output_dependencies=table(y, u, inputs),
            initial_dependencies=table(y0, cs.vertcat(u, p), inputs + params),
            kind=self.kind, description=description, enumerations=dict(self.enumerations),
            convention=convention)
