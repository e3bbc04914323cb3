"""The paper's analytic fixed-time bounds (Theorem 1, Eqs. 19, 22, 23; reaching phase, Eq. 35).

On the surface s_i = 0 (Eq. 13) the variable x = arctan(e1_i) obeys (Eq. 16)
    dx/dt = -Gamma_i^(-1/gamma) sig(x)^(1/gamma),
with gamma = q/eta while |e1_i| > 1 (|x| > pi/4) and gamma = eta/q after.

- Eq. 19: time from |x| <= pi/2 down to pi/4, gamma = q/eta (exponent eta/q > 1):
      t1s <= Gamma^(eta/q) q/(q - eta) ((pi/2)^(1 - eta/q) - (pi/4)^(1 - eta/q)).
- Eq. 22: time from |x| to 0, gamma = eta/q (exponent q/eta < 1):
      t2s <= Gamma^(q/eta) / (1 - q/eta) |x|^(1 - q/eta) <= ... (pi/2)^(1 - q/eta).
  (For |e1| <= 1, |x| <= pi/4, so the printed pi/2 is conservative; we keep it as printed
  in `sliding_time_bound` and give the exact time in `sliding_time`.)
- Eq. 23: t_s <= max_i (t1s_i + t2s_i), a constant of the design: the fixed-time claim.
- Eq. 35: reaching time t_ri <= 2/(Z1 (beta - 1)) + 2/Z2, Z1 = 2^((beta+1)/2) gamma K Phi_i,
  Z2 = sqrt(2) mu, mu = gamma (B - |delta1_i|) Phi_i. It depends on Phi_i =
  Gamma_i |e2_i|^(gamma-1), a state, which the proof treats as a positive constant. Phi_i
  -> 0 as e2_i -> 0 when gamma > 1, and the bound then grows without limit: it is not a
  constant of the design. `reaching_time_bound` evaluates it for a given Phi.

In code the exponent q of Eq. 12 is `q_exp` (q is the joint position elsewhere).
"""

from __future__ import annotations

import math


def _check(name: str, value: float, positive: bool = True) -> float:
    v = float(value)
    if not math.isfinite(v) or (positive and v <= 0.0):
        raise ValueError(f"{name} must be finite{' and > 0' if positive else ''}, got {value!r}")
    return v


def t1s_bound(gamma_gain: float, q_exp: float = 3.0, eta: float = 5.0) -> float:
    """Eq. 19 (s): sliding time from |x| = pi/2 down to pi/4 (|e1| from inf to 1)."""
    g, q_exp, eta = _check("Gamma", gamma_gain), _check("q", q_exp), _check("eta", eta)
    r = eta / q_exp
    return g**r * q_exp / (q_exp - eta) * ((math.pi / 2) ** (1 - r) - (math.pi / 4) ** (1 - r))


def t2s_bound(gamma_gain: float, q_exp: float = 3.0, eta: float = 5.0) -> float:
    """Eq. 22 as printed (s): Gamma^(q/eta) / (1 - q/eta) (pi/2)^(1 - q/eta)."""
    g, q_exp, eta = _check("Gamma", gamma_gain), _check("q", q_exp), _check("eta", eta)
    r = q_exp / eta
    return g**r / (1 - r) * (math.pi / 2) ** (1 - r)


def sliding_time_bound(gammas, q_exp: float = 3.0, eta: float = 5.0) -> float:
    """Eq. 23 (s): max_i (t1s_i + t2s_i) over the per-joint Gamma_i."""
    return max(t1s_bound(g, q_exp, eta) + t2s_bound(g, q_exp, eta) for g in gammas)


def sliding_time(e1_0: float, gamma_gain: float, q_exp: float = 3.0, eta: float = 5.0) -> float:
    """Exact time (s) for e1 to reach 0 on s = 0 from e1(0) (the integral behind Eqs. 19, 22)."""
    g = _check("Gamma", gamma_gain)
    q_exp, eta = _check("q", q_exp), _check("eta", eta)
    x0 = abs(math.atan(_check("e1_0", e1_0, positive=False)))
    quarter = math.pi / 4
    t = 0.0
    if x0 > quarter:  # phase 1, dx/dt = -Gamma^(-eta/q) x^(eta/q)
        r = eta / q_exp
        t += g**r * (x0 ** (1 - r) - quarter ** (1 - r)) / (1 - r)
        x0 = quarter
    r = q_exp / eta  # phase 2, dx/dt = -Gamma^(-q/eta) x^(q/eta)
    return t + g**r * x0 ** (1 - r) / (1 - r)


def reaching_time_bound(K: float, B: float, beta: float, gamma: float, phi: float,
                        delta1_bound: float = 0.0) -> float:
    """Eq. 35 (s) for one joint at a given Phi_i; inf where mu <= 0 (B <= |delta1|)."""
    K, B, gamma = _check("K", K), _check("B", B), _check("gamma", gamma)
    beta = _check("beta", beta)
    if beta <= 1.0:
        raise ValueError(f"beta must be > 1 for Eq. 35, got {beta}")
    phi = _check("Phi", phi, positive=False)
    if phi <= 0.0:
        return math.inf
    mu = gamma * (B - abs(float(delta1_bound))) * phi
    if mu <= 0.0:
        return math.inf
    z1 = 2 ** ((beta + 1) / 2) * gamma * K * phi
    z2 = math.sqrt(2) * mu
    return 2 / (z1 * (beta - 1)) + 2 / z2
