"""What the three laws share: real-valued powers, the step-function signature, assembly.

Every law is a discrete-time step built as one `casadi.Function`:

    step(x, q, dq, q_d, dq_d, ddq_d, t, h, theta) -> (x_next, tau, diag)

    x       (nx,)  internal state (the observer's v2_hat, delta_hat; empty for baselines)
    q, dq   (n,)   measured joint positions (rad) and velocities (rad/s)
    q_d, dq_d, ddq_d (n,)  reference position, velocity, acceleration (rad, rad/s, rad/s^2)
    t       ()     time (s); no law depends on it, it is part of the signature for generality
    h       ()     communication step (s): the observer is integrated over [t, t + h]
    theta   (np,)  parameters, in the order of the law's parameter dataclass
    tau     (n,)   joint torque (N m), held over [t, t + h]
    diag    (nd,)  diagnostics, named by `LawFunctions.diag_names`

All three laws are written in computed-torque form. With the nominal model
M^ = (1-s)M, C^ = (1-s)C, G^ = (1-s)G, Z = M^^-1, A = -M^^-1 (C^ dq + G^), H = A - ddq_d,
a law u = -Z^-1 (H + X) is the same as
    a_cmd = ddq_d - X,        tau = M^ a_cmd + C^ dq + G^,
and Z u + A = a_cmd exactly: the nominal acceleration the law commands. The observer
(Eq. 24) needs Z u + A and uses a_cmd, so no matrix inverse appears anywhere.

Each law also exposes its sliding surface s(e1, e2) and the pieces the derivative check
needs: ds/dt = D(e1, e2) * (de2/dt + R(e1, e2)), where R is exactly the term the law uses
to cancel ds/dt's drift (F of Eq. 30; the derivative terms of Eqs. 37, 38) and D the
factor in front of de2/dt (gamma Phi for FxNTSMC, 1 for the baselines).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as cs

STEP_INPUTS = ("x", "q", "dq", "q_d", "dq_d", "ddq_d", "t", "h", "theta")
STEP_OUTPUTS = ("x_next", "tau", "diag")


def sig(x, a):
    """sig(x)^a = |x|^a sign(x): the real odd power; 0 at x = 0 for a > 0."""
    return cs.fabs(x) ** a * cs.sign(x)


def unpack(theta: cs.SX, params_cls, n: int) -> dict[str, cs.SX]:
    """Split the parameter vector into the dataclass's fields (per-joint fields -> (n,))."""
    from dataclasses import fields

    out, i = {}, 0
    for f in fields(params_cls):
        if f.name in params_cls.per_joint:
            out[f.name] = theta[i:i + n]
            i += n
        else:
            out[f.name] = theta[i]
            i += 1
    if i != theta.numel():
        raise AssertionError(f"theta has {theta.numel()} entries, {params_cls.law} needs {i}")
    return out


def n_params(params_cls, n: int) -> int:
    from dataclasses import fields

    return sum(n if f.name in params_cls.per_joint else 1 for f in fields(params_cls))


@dataclass(frozen=True)
class Symbols:
    """The step function's symbolic inputs."""

    x: cs.SX
    q: cs.SX
    dq: cs.SX
    q_d: cs.SX
    dq_d: cs.SX
    ddq_d: cs.SX
    t: cs.SX
    h: cs.SX
    theta: cs.SX

    @classmethod
    def make(cls, n: int, nx: int, n_theta: int) -> Symbols:
        return cls(
            x=cs.SX.sym("x", nx), q=cs.SX.sym("q", n), dq=cs.SX.sym("dq", n),
            q_d=cs.SX.sym("q_d", n), dq_d=cs.SX.sym("dq_d", n), ddq_d=cs.SX.sym("ddq_d", n),
            t=cs.SX.sym("t"), h=cs.SX.sym("h"), theta=cs.SX.sym("theta", n_theta),
        )

    def inputs(self) -> list[cs.SX]:
        return [getattr(self, name) for name in STEP_INPUTS]


@dataclass(frozen=True, eq=False)
class LawFunctions:
    """A law's CasADi functions and the names of their vectors.

    step:    see the module docstring.
    init:    (q, dq, theta) -> x0, the internal state at the first sample.
    surface: (e1, e2, theta) -> s (n,)
    surface_rate_terms: (e1, e2, theta) -> (D, R), ds/dt = D * (de2/dt + R).
    """

    law: str
    n_dof: int
    nx: int
    step: cs.Function
    init: cs.Function
    surface: cs.Function
    surface_rate_terms: cs.Function
    state_names: tuple[str, ...]
    diag_names: tuple[str, ...]
    param_names: tuple[str, ...]


def computed_torque(nominal, q, dq, uncertainty_scale, a_cmd):
    """tau = M^ a_cmd + C^ dq + G^ with the (1 - s)-scaled nominal model."""
    m, cdq, g = nominal.scaled(q, dq, uncertainty_scale)
    return cs.mtimes(m, a_cmd) + cdq + g


def vector_names(base: str, n: int) -> list[str]:
    return [f"{base}[{i + 1}]" for i in range(n)]


def build_baseline(law: str, nominal, params_cls, surface, rate_term, k_name: str
                   ) -> LawFunctions:
    """Assemble a stateless sliding-mode baseline (Eqs. 37, 38) from its surface s(e, de, p)
    and its derivative term R(e, de, p): a_cmd = ddq_d - R - K s - (qbar + B) sign(s)."""
    def command(ddq_d, e, de, s, p):
        return ddq_d - (rate_term(e, de, p) + p[k_name] * s + (p["qbar"] + p["B"]) * cs.sign(s))

    return build_stateless(law, nominal, params_cls, surface, rate_term, command)


def build_stateless(law: str, nominal, params_cls, surface, rate_term, command
                    ) -> LawFunctions:
    """Assemble a law without internal state from its surface s(e, de, p), the derivative
    term R(e, de, p) of ds/dt = D de/dt + R (D = 1) and its commanded acceleration
    command(ddq_d, e, de, s, p); tau = M^ a_cmd + C^ dq + G^ with the (1 - s) nominal model.
    Diagnostics: (s[i], a_cmd[i]). The baselines and CTC are built here."""
    n = nominal.n_dof
    sym = Symbols.make(n, 0, n_params(params_cls, n))
    p = unpack(sym.theta, params_cls, n)
    e = sym.q - sym.q_d
    de = sym.dq - sym.dq_d
    s = surface(e, de, p)
    a_cmd = command(sym.ddq_d, e, de, s, p)
    tau = computed_torque(nominal, sym.q, sym.dq, p["uncertainty_scale"], a_cmd)
    step = cs.Function(f"{law}_step", sym.inputs(), [cs.SX(0, 1), tau, cs.vertcat(s, a_cmd)],
                       list(STEP_INPUTS), list(STEP_OUTPUTS), {"cse": True})
    init = cs.Function(f"{law}_init", [sym.q, sym.dq, sym.theta], [cs.SX(0, 1)],
                       ["q", "dq", "theta"], ["x0"])
    ea, eb = cs.SX.sym("e1", n), cs.SX.sym("e2", n)
    surface_f = cs.Function(f"{law}_surface", [ea, eb, sym.theta], [surface(ea, eb, p)],
                            ["e1", "e2", "theta"], ["s"])
    rate = cs.Function(f"{law}_surface_rate_terms", [ea, eb, sym.theta],
                       [cs.DM.ones(n), rate_term(ea, eb, p)], ["e1", "e2", "theta"],
                       ["D", "R"])
    return LawFunctions(
        law=law, n_dof=n, nx=0, step=step, init=init, surface=surface_f,
        surface_rate_terms=rate, state_names=(),
        diag_names=tuple(vector_names("s", n) + vector_names("a_cmd", n)),
        param_names=tuple(params_cls().names()),
    )
