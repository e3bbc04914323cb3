"""NFTSMC1, the first baseline (Eq. 37).

Signals (per joint, vectors of n): e = q - q_d (rad), de = dq - dq_d (rad/s).
    s = de + varphi1 e + phi1 sig(e)^omega1                               Eq. 37, surface
    u = -Z^-1 (H + (varphi1 + phi1 omega1 |e|^(omega1-1)) de + K1 s + (qbar + B) sign(s))
No internal state. Parameters: `controllers.params.NFTSMC1Params` (Table 3).

Derivation check: ds/dt = dde + varphi1 de + phi1 omega1 |e|^(omega1-1) de, so the printed
derivative term is the exact drift of s (D = 1, R = (varphi1 + phi1 omega1 |e|^(omega1-1)) de).

Deviation (listed in the report): |e|^(omega1-1) has a negative exponent and is infinite
at e = 0, where the printed law is undefined. We evaluate it at max(|e|, e_min) with
e_min = 1e-9 rad (a parameter), which changes the law only while |e| < 1e-9 rad and keeps
the torque finite for every finite input.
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
    sig,
    unpack,
    vector_names,
)
from controllers.params import NFTSMC1Params

LAW = "NFTSMC1"


def _surface(e, de, p):
    return de + p["varphi1"] * e + p["phi1"] * sig(e, p["omega1"])


def _rate_term(e, de, p):
    floor = cs.fmax(cs.fabs(e), p["e_min"])
    return (p["varphi1"] + p["phi1"] * p["omega1"] * floor ** (p["omega1"] - 1)) * de


def build(nominal) -> LawFunctions:
    n = nominal.n_dof
    sym = Symbols.make(n, 0, n_params(NFTSMC1Params, n))
    p = unpack(sym.theta, NFTSMC1Params, n)
    e = sym.q - sym.q_d
    de = sym.dq - sym.dq_d
    s = _surface(e, de, p)
    x_term = _rate_term(e, de, p) + p["K1"] * s + (p["qbar"] + p["B"]) * cs.sign(s)
    a_cmd = sym.ddq_d - x_term
    tau = computed_torque(nominal, sym.q, sym.dq, p["uncertainty_scale"], a_cmd)
    step = cs.Function(f"{LAW}_step", sym.inputs(), [cs.SX(0, 1), tau, cs.vertcat(s, a_cmd)],
                       list(STEP_INPUTS), list(STEP_OUTPUTS), {"cse": True})
    init = cs.Function(f"{LAW}_init", [sym.q, sym.dq, sym.theta], [cs.SX(0, 1)],
                       ["q", "dq", "theta"], ["x0"])
    ea, eb = cs.SX.sym("e1", n), cs.SX.sym("e2", n)
    surface = cs.Function(f"{LAW}_surface", [ea, eb, sym.theta], [_surface(ea, eb, p)],
                          ["e1", "e2", "theta"], ["s"])
    rate = cs.Function(f"{LAW}_surface_rate_terms", [ea, eb, sym.theta],
                       [cs.DM.ones(n), _rate_term(ea, eb, p)], ["e1", "e2", "theta"],
                       ["D", "R"])
    return LawFunctions(
        law=LAW, n_dof=n, nx=0, step=step, init=init, surface=surface,
        surface_rate_terms=rate, state_names=(),
        diag_names=tuple(vector_names("s", n) + vector_names("a_cmd", n)),
        param_names=tuple(NFTSMC1Params().names()),
    )
