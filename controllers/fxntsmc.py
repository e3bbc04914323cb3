"""FxNTSMC (Eqs. 11, 12, 29, 30) with the fixed-time disturbance observer (Eqs. 24, 25).

Signals (per joint i, vectors of n):
    e1 = q - q_d (rad), e2 = dq - dq_d (rad/s)                          errors (Section 2.1)
    gamma_i = q/eta if |e1_i| > 1 else eta/q                            Eq. 12
    zeta_i = (1 + e1_i^2)^gamma_i arctan(e1_i)                          Eq. 11
    s_i = zeta_i + Gamma_i sig(e2_i)^gamma_i                            Eq. 11, sliding variable
    Phi_i = Gamma_i |e2_i|^(gamma_i - 1)                                Eq. 29
    F_i = (1+e1_i^2)^(gamma_i-1) / (Gamma_i gamma_i)
          (1 + 2 gamma_i e1_i arctan e1_i) sig(e2_i)^(2 - gamma_i)      Eq. 30
    u = -Z^-1 (H + F + delta_hat) - Z^-1 (K sig(s)^beta + B sign(Phi s))  Eq. 30
State x = (v2_hat (rad/s), delta_hat (rad/s^2)), the observer (Eq. 24):
    delta0 = v2_hat - dq
    d v2_hat/dt = Z u + A + delta_hat - kappa1 psi1(delta0)
    d delta_hat/dt = -kappa2 psi2(delta0)
    psi1 = sig(delta0)^(1/2) + omega sig(delta0)^(3/2)                  Eq. 25
    psi2 = 1/2 sign(delta0) + 2 omega delta0 + 3/2 omega^2 sig(delta0)^2
integrated by explicit Euler over the communication step h, with the torque u of that
step; x(0) = (dq(0), 0). Parameters: `controllers.params.FxNTSMCParams`.

Interpretation of the printed equations (each is also listed in the report):
- Powers. eta, q odd, so gamma and 2 - gamma are ratios of odd integers: e2^gamma and
  e2^(2-gamma) are odd real functions, written sig(e2)^gamma and sig(e2)^(2-gamma).
  gamma - 1 has an even numerator (2/3 or -2/5): e2^(gamma-1) = |e2|^(gamma-1) >= 0, so
  Phi >= 0 and sign(Phi s) = sign(s) wherever Phi > 0.
- |e1_i| = 1 exactly: Eq. 12 with sign(0) = 0 would give gamma = (eta/q + q/eta)/2, which
  is neither branch; we follow the note under Eq. 12 (gamma = eta/q for |e1_i| <= 1).
- F by derivation. d/dt zeta_i = (1+e1^2)^(gamma-1) (1 + 2 gamma e1 arctan e1) e2 (gamma
  piecewise constant), and ds/dt = d zeta/dt + gamma Phi de2/dt. F must satisfy
  gamma Phi F = d zeta/dt, i.e. F = d zeta/dt / (gamma Gamma |e2|^(gamma-1))
  = (1+e1^2)^(gamma-1) / (Gamma gamma) (1 + 2 gamma e1 arctan e1) sig(e2)^(2-gamma):
  the printed F, with e2^(2-gamma) read as the odd power. It is finite everywhere.
- Phi at e2 = 0: infinite for gamma < 1 and zero for gamma > 1. Phi appears in the law only
  through sign(Phi s), computed as sign(s) times [Phi > 0] with [Phi > 0] = (gamma < 1 or
  e2 != 0), so the law never forms Phi and stays finite for every finite input.
- Eq. 31 as printed has B sign(s); with Phi > 0 it is the same as Eq. 30's sign(Phi s).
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
from controllers.params import FxNTSMCParams

LAW = "FxNTSMC"


def _gamma(e1, p):
    # Eq. 12's note: q/eta for |e1| > 1, eta/q for |e1| <= 1 (|e1| = 1 included).
    q_exp = p["q"]  # the exponent q of Eq. 12 (field `q`, FMU variable `q_exp`)
    return cs.if_else(cs.fabs(e1) > 1, q_exp / p["eta"], p["eta"] / q_exp)


def _surface(e1, e2, p):
    g = _gamma(e1, p)
    zeta = (1 + e1**2) ** g * cs.atan(e1)
    return zeta + p["Gamma"] * sig(e2, g)


def _f_term(e1, e2, p):
    g = _gamma(e1, p)
    return ((1 + e1**2) ** (g - 1) / (p["Gamma"] * g)
            * (1 + 2 * g * e1 * cs.atan(e1)) * sig(e2, 2 - g))


def _phi_positive(e1, e2, p):
    g = _gamma(e1, p)
    return cs.if_else(cs.logic_or(g < 1, e2 != 0), 1, 0)


def psi1(d0, omega):
    return sig(d0, 0.5) + omega * sig(d0, 1.5)


def psi2(d0, omega):
    return 0.5 * cs.sign(d0) + 2 * omega * d0 + 1.5 * omega**2 * sig(d0, 2)


def observer_update(v2_hat, delta_hat, v2, a_nominal, h, kappa1, kappa2, omega):
    """One explicit-Euler step of Eq. 24 over h. a_nominal = Z u + A (rad/s^2)."""
    d0 = v2_hat - v2
    v2_next = v2_hat + h * (a_nominal + delta_hat - kappa1 * psi1(d0, omega))
    delta_next = delta_hat - h * kappa2 * psi2(d0, omega)
    return v2_next, delta_next


def observer_function(n: int) -> cs.Function:
    """The FxDO alone: (v2_hat, delta_hat, v2, a_nominal, h, kappa1, kappa2, omega)
    -> (v2_hat_next, delta_hat_next); the same expressions the law uses."""
    args = [cs.SX.sym(name, n) for name in ("v2_hat", "delta_hat", "v2", "a_nominal")]
    h = cs.SX.sym("h")
    gains = [cs.SX.sym(name, n) for name in ("kappa1", "kappa2", "omega")]
    out = observer_update(*args, h, *gains)
    return cs.Function("FxDO_step", [*args, h, *gains], list(out),
                       ["v2_hat", "delta_hat", "v2", "a_nominal", "h", "kappa1", "kappa2",
                        "omega"], ["v2_hat_next", "delta_hat_next"])


def build(nominal) -> LawFunctions:
    n = nominal.n_dof
    nx = 2 * n
    sym = Symbols.make(n, nx, n_params(FxNTSMCParams, n))
    p = unpack(sym.theta, FxNTSMCParams, n)
    v2_hat, delta_hat = sym.x[:n], sym.x[n:]

    e1 = sym.q - sym.q_d
    e2 = sym.dq - sym.dq_d
    s = _surface(e1, e2, p)
    f = _f_term(e1, e2, p)
    switching = p["B"] * cs.sign(s) * _phi_positive(e1, e2, p)
    a_cmd = sym.ddq_d - f - delta_hat - p["K"] * sig(s, p["beta"]) - switching
    tau = computed_torque(nominal, sym.q, sym.dq, p["uncertainty_scale"], a_cmd)

    v2_next, delta_next = observer_update(v2_hat, delta_hat, sym.dq, a_cmd, sym.h,
                                          p["kappa1"], p["kappa2"], p["omega"])
    x_next = cs.vertcat(v2_next, delta_next)
    diag = cs.vertcat(s, v2_hat, delta_hat, a_cmd)

    step = cs.Function(f"{LAW}_step", sym.inputs(), [x_next, tau, diag],
                       list(STEP_INPUTS), list(STEP_OUTPUTS),
                       {"cse": True})
    init = cs.Function(f"{LAW}_init", [sym.q, sym.dq, sym.theta],
                       [cs.vertcat(sym.dq, cs.DM.zeros(n))], ["q", "dq", "theta"], ["x0"])

    ea, eb = cs.SX.sym("e1", n), cs.SX.sym("e2", n)
    g = _gamma(ea, p)
    d_factor = g * p["Gamma"] * cs.fabs(eb) ** (g - 1)  # gamma Phi; only for e2 != 0
    surface = cs.Function(f"{LAW}_surface", [ea, eb, sym.theta], [_surface(ea, eb, p)],
                          ["e1", "e2", "theta"], ["s"])
    rate = cs.Function(f"{LAW}_surface_rate_terms", [ea, eb, sym.theta],
                       [d_factor, _f_term(ea, eb, p)], ["e1", "e2", "theta"], ["D", "R"])
    return LawFunctions(
        law=LAW, n_dof=n, nx=nx, step=step, init=init, surface=surface,
        surface_rate_terms=rate,
        state_names=tuple(vector_names("v2_hat", n) + vector_names("delta_hat", n)),
        diag_names=tuple(vector_names("s", n) + vector_names("v2_hat", n)
                         + vector_names("delta_hat", n) + vector_names("a_cmd", n)),
        param_names=tuple(FxNTSMCParams().for_n_dof(n).names()),
    )
