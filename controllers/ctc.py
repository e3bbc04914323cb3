"""CTC, computed-torque control: the classical reference (not in the paper).

Signals (per joint, vectors of n): e1 = q - q_d (rad), e2 = dq - dq_d (rad/s).
    a_cmd = ddq_d - K_d e2 - K_p e1,        tau = M^ a_cmd + C^ dq + G^
with the same nominal model M^ = (1-s)M, C^ = (1-s)C, G^ = (1-s)G as the other laws. On the
nominal plant (s = 0, no disturbance) ddq = a_cmd, so the error obeys
    de2/dt + K_d e2 + K_p e1 = 0,
which is the linear error dynamics dde + K_d de + K_p e = 0 (e = q - q_d; the issue's
"+ K_d de + K_p e" is the same law written with e = q_d - q). No internal state, no
switching term: with s > 0 nothing rejects the model error, which is what the comparison
with the sliding-mode laws shows. Parameters: `controllers.params.CTCParams`.

Diagnostics in the baselines' layout (s[i], a_cmd[i]): s = e2 + (K_p/K_d) e1, the filtered
error the law acts on (a_cmd = ddq_d - K_d s), so ds/dt = de2/dt + R with R = (K_p/K_d) e2
(D = 1), the same derivative check as the baselines' surfaces.
"""

from __future__ import annotations

import casadi as cs

from controllers.common import (
    STEP_INPUTS,
    STEP_OUTPUTS,
    LawFunctions,
    Symbols,
    computed_torque,
    n_params,
    unpack,
    vector_names,
)
from controllers.params import CTCParams

LAW = "CTC"


def _surface(e1, e2, p):
    return e2 + (p["Kp"] / p["Kd"]) * e1


def build(nominal) -> LawFunctions:
    n = nominal.n_dof
    sym = Symbols.make(n, 0, n_params(CTCParams, n))
    p = unpack(sym.theta, CTCParams, n)
    e1 = sym.q - sym.q_d
    e2 = sym.dq - sym.dq_d
    a_cmd = sym.ddq_d - p["Kd"] * e2 - p["Kp"] * e1
    tau = computed_torque(nominal, sym.q, sym.dq, p["uncertainty_scale"], a_cmd)
    step = cs.Function(f"{LAW}_step", sym.inputs(),
                       [cs.SX(0, 1), tau, cs.vertcat(_surface(e1, e2, p), a_cmd)],
                       list(STEP_INPUTS), list(STEP_OUTPUTS), {"cse": True})
    init = cs.Function(f"{LAW}_init", [sym.q, sym.dq, sym.theta], [cs.SX(0, 1)],
                       ["q", "dq", "theta"], ["x0"])
    ea, eb = cs.SX.sym("e1", n), cs.SX.sym("e2", n)
    surface = cs.Function(f"{LAW}_surface", [ea, eb, sym.theta], [_surface(ea, eb, p)],
                          ["e1", "e2", "theta"], ["s"])
    rate = cs.Function(f"{LAW}_surface_rate_terms", [ea, eb, sym.theta],
                       [cs.DM.ones(n), (p["Kp"] / p["Kd"]) * eb], ["e1", "e2", "theta"],
                       ["D", "R"])
    return LawFunctions(
        law=LAW, n_dof=n, nx=0, step=step, init=init, surface=surface,
        surface_rate_terms=rate, state_names=(),
        diag_names=tuple(vector_names("s", n) + vector_names("a_cmd", n)),
        param_names=tuple(CTCParams().names()),
    )
