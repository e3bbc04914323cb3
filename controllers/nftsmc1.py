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

from controllers.common import LawFunctions, build_baseline, sig
from controllers.params import NFTSMC1Params

LAW = "NFTSMC1"


def _surface(e, de, p):
    return de + p["varphi1"] * e + p["phi1"] * sig(e, p["omega1"])


def _rate_term(e, de, p):
    floor = cs.fmax(cs.fabs(e), p["e_min"])
    return (p["varphi1"] + p["phi1"] * p["omega1"] * floor ** (p["omega1"] - 1)) * de


def build(nominal) -> LawFunctions:
    return build_baseline(LAW, nominal, NFTSMC1Params, _surface, _rate_term, "K1")
