"""A user's law outside the project, as a plug-in test installs it: PD plus gravity.

    tau = G^(q) - Kp e1 - Kd e2         (N m; e1 = q - q_d, e2 = dq - dq_d)

Diagnostics in the other laws' layout: s = e2 + (Kp/Kd) e1, a_cmd = ddq_d (what it would
command through the model; it does not). Copied into a temporary package by
tests/test_law_plugin.py, with an entry point in the group `fxsmc.laws`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import casadi as cs

from controllers.common import (
    STEP_INPUTS,
    STEP_OUTPUTS,
    LawFunctions,
    Symbols,
    n_params,
    unpack,
    vector_names,
)
from controllers.params import LawParams, Rule

LAW = "ToyPD"


@dataclass(frozen=True)
class ToyPDParams(LawParams):
    Kp: float = 400.0  # N m / rad
    Kd: float = 40.0   # N m s / rad
    uncertainty_scale: float = 0.2

    law: ClassVar[str] = LAW
    module: ClassVar[str] = "toy_pd_law"
    per_joint: ClassVar[tuple[str, ...]] = ()
    rules: ClassVar[tuple[Rule, ...]] = (
        Rule("positive", ("Kp",), text="Kp must be > 0"),
        Rule("positive", ("Kd",), text="Kd must be > 0"),
        Rule("scale", ("uncertainty_scale",), text="0 <= s < 1"),
    )
    units: ClassVar[dict[str, str]] = {"Kp": "N.m", "Kd": "N.m.s"}
    descriptions: ClassVar[dict[str, str]] = {"Kp": "position gain", "Kd": "velocity gain",
                                              "uncertainty_scale": "nominal model scale s"}

    def __post_init__(self) -> None:
        self.check()


def build(nominal) -> LawFunctions:
    n = nominal.n_dof
    sym = Symbols.make(n, 0, n_params(ToyPDParams, n))
    p = unpack(sym.theta, ToyPDParams, n)
    e1, e2 = sym.q - sym.q_d, sym.dq - sym.dq_d
    _, _, g = nominal.scaled(sym.q, sym.dq, p["uncertainty_scale"])
    tau = g - p["Kp"] * e1 - p["Kd"] * e2
    s = e2 + p["Kp"] / p["Kd"] * e1
    step = cs.Function(f"{LAW}_step", sym.inputs(), [cs.SX(0, 1), tau, cs.vertcat(s, sym.ddq_d)],
                       list(STEP_INPUTS), list(STEP_OUTPUTS))
    init = cs.Function(f"{LAW}_init", [sym.q, sym.dq, sym.theta], [cs.SX(0, 1)])
    ea, eb = cs.SX.sym("e1", n), cs.SX.sym("e2", n)
    surface = cs.Function(f"{LAW}_surface", [ea, eb, sym.theta],
                          [eb + p["Kp"] / p["Kd"] * ea])
    rate = cs.Function(f"{LAW}_surface_rate_terms", [ea, eb, sym.theta],
                       [cs.DM.ones(n), p["Kp"] / p["Kd"] * eb])
    return LawFunctions(law=LAW, n_dof=n, nx=0, step=step, init=init, surface=surface,
                        surface_rate_terms=rate, state_names=(),
                        diag_names=tuple(vector_names("s", n) + vector_names("a_cmd", n)),
                        param_names=tuple(ToyPDParams().names()))
