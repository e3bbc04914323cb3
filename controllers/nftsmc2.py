"""NFTSMC2, the second baseline (Eq. 38).

Signals (per joint, vectors of n): e = q - q_d (rad), de = dq - dq_d (rad/s).
    a(e) = 2 varphi2 / (1 + exp(-theta2 (|e| - eps2)))        gain of the linear term
    b(e) = 2 phi2 / (1 + exp(sigma2 (|e| - eps2)))            gain of the power term
    eps2 = (phi2 / varphi2)^(1 / (1 - omega2))
    s = de + a(e) e + b(e) sig(e)^omega2                      Eq. 38, surface
    u = -Z^-1 (H + R + K2 s + (qbar + B) sign(s)),
    R = a de + a'(|e|) |e| de + b omega2 |e|^(omega2-1) de + b'(|e|) |e|^omega2 de
with a' = 2 varphi2 theta2 E1 / (1 + E1)^2, E1 = exp(-theta2 (|e| - eps2)), and
b' = -2 phi2 sigma2 E2 / (1 + E2)^2, E2 = exp(sigma2 (|e| - eps2)).
No internal state. Parameters: `controllers.params.NFTSMC2Params` (Table 3).

Interpretation of the printed equation (listed in the report):
- Eq. 38's second derivative term is printed with phi2 (2 phi2 theta2 ...). Differentiating
  a(e) e gives varphi2 there (a's own coefficient). We use the derivation, varphi2; with
  Table 3's varphi2 = phi2 = 5 the two agree numerically in the paper's experiment.
- sign(e) e in that term is |e|.
- Numerics: E/(1+E)^2 is computed as L (1 - L) with L = 1/(1 + exp(-z)) and
  1 - L = 1/(1 + exp(z)), so huge |e| gives 0 instead of inf/inf = NaN.
- |e|^(omega2-1) is evaluated at max(|e|, e_min), e_min = 1e-9 rad, as in NFTSMC1.
"""

from __future__ import annotations

import casadi as cs

from controllers.common import LawFunctions, build_baseline, sig
from controllers.params import NFTSMC2Params

LAW = "NFTSMC2"


def _logistic_pair(z):
    """(1/(1+exp(-z)), 1/(1+exp(z))): a sigmoid and its complement, both NaN-free."""
    return 1 / (1 + cs.exp(-z)), 1 / (1 + cs.exp(z))


def epsilon2(p):
    return (p["phi2"] / p["varphi2"]) ** (1 / (1 - p["omega2"]))


def _gains(e, p):
    ae = cs.fabs(e)
    eps2 = epsilon2(p)
    la, la_c = _logistic_pair(p["theta2"] * (ae - eps2))
    lb_c, lb = _logistic_pair(p["sigma2"] * (ae - eps2))  # lb = 1/(1+exp(sigma2 (|e|-eps2)))
    a = 2 * p["varphi2"] * la
    da = 2 * p["varphi2"] * p["theta2"] * la * la_c
    b = 2 * p["phi2"] * lb
    db = -2 * p["phi2"] * p["sigma2"] * lb * lb_c
    return a, da, b, db


def _surface(e, de, p):
    a, _, b, _ = _gains(e, p)
    return de + a * e + b * sig(e, p["omega2"])


def _rate_term(e, de, p):
    a, da, b, db = _gains(e, p)
    ae = cs.fabs(e)
    floor = cs.fmax(ae, p["e_min"])
    return (a * de + da * ae * de + b * p["omega2"] * floor ** (p["omega2"] - 1) * de
            + db * ae ** p["omega2"] * de)


def build(nominal) -> LawFunctions:
    return build_baseline(LAW, nominal, NFTSMC2Params, _surface, _rate_term, "K2")
