"""The plant FMU: the arm's true dynamics with the paper's friction and external torque.

    spec, functions, body = plant_component(urdf_text)     # then fmus.build.package_fmu

Dynamics (n joints; the rigid-body terms from adam, as the laws' nominal model, but exact):
    M(q) ddq + C(q, dq) dq + G(q) = tau - (f_r + tau_d)(t, q, dq)
    f_r + tau_d = scale (c sign(dq) + (v + m sin(w t + phi)) dq + k q^3)     (per joint)
with the coefficients of plant/disturbance.py (joint i of an n-joint arm takes the paper's
joint (i mod 3)), so ddq = M^-1 (tau - f_r - tau_d - C dq - G), solved by Cholesky.

Step (fmi2DoStep(t_k, h)): tau held, `substeps` classical RK4 steps of dt = h / substeps,
substep j starting at t_k + j dt, the disturbance evaluated at every RK4 stage -- the
scheme of plant/reference_plant.py. Outputs at t_k: q_k, dq_k, the true acceleration
ddq_k = ddq(t_k, q_k, dq_k, tau_k) (what the closed loop logs as the plant's ddq), and the
tool point x_k. G is linear in the gravity g, so g is a parameter: G(q; g) = g G(q; 1).

Variables (vr order): inputs tau[i] (N.m); outputs q[i] (rad), dq[i] (rad/s), ddq[i]
(rad/s2), x[1..3] (m); parameters q0[i], dq0[i], disturbance_scale, substeps (Integer),
gravity (m/s2), tau_max (N.m), dq_max (rad/s), coulomb[i], viscous[i], modulated[i],
cubic[i], omega_d (rad/s), phase_d (rad).
"""

from __future__ import annotations

import casadi as cs

from fmus.codegen import call_block, simple_rule_checks, work_sizes
from fmus.component import ArmModel, SpecBuilder
from plant.robot import GRAVITY_MPS2, MAX_VELOCITY_RPS
from plant.trajectory import DEFAULT_SUBSTEPS

MODEL_IDENTIFIER = "Plant"
DEFAULT_TAU_MAX_NM = 1e6      # |tau| beyond this is refused as an input (not a torque)
DEFAULT_DQ_MAX_RPS = MAX_VELOCITY_RPS  # |dq| beyond this after a step: blown up (the loop's)

CONVENTION = """
<p>The arm: set tau at t<sub>k</sub> (held over the step), read q, dq, the true
acceleration ddq at t<sub>k</sub> and the tool point x, call fmi2DoStep(t<sub>k</sub>, h):
<code>substeps</code> RK4 steps of h / substeps with the paper's friction and external
torque evaluated at every stage. The initial state is (q0, dq0). A non-finite input, or one
beyond tau_max, is refused (fmi2Error, naming it); a step after which a velocity exceeds
dq_max is refused with fmi2Discard, one whose state is not finite with fmi2Error; the state
then stays at t<sub>k</sub>.</p>
"""


def _cholesky_solve(m: cs.SX, b: cs.SX) -> cs.SX:
    """x with M x = b for a symmetric positive definite M (n, n): L L^T x = b."""
    n = m.shape[0]
    lo = [[None] * n for _ in range(n)]
    for j in range(n):
        s = m[j, j] - sum((lo[j][k] * lo[j][k] for k in range(j)), cs.SX(0))
        lo[j][j] = cs.sqrt(s)
        for i in range(j + 1, n):
            s = m[i, j] - sum((lo[i][k] * lo[j][k] for k in range(j)), cs.SX(0))
            lo[i][j] = s / lo[j][j]
    z = [None] * n
    for i in range(n):
        z[i] = (b[i] - sum((lo[i][k] * z[k] for k in range(i)), cs.SX(0))) / lo[i][i]
    x = [None] * n
    for i in reversed(range(n)):
        x[i] = (z[i] - sum((lo[k][i] * x[k] for k in range(i + 1, n)), cs.SX(0))) / lo[i][i]
    return cs.vertcat(*x)


def _builder(arm: ArmModel) -> SpecBuilder:
    from plant.disturbance import PaperDisturbance

    n = arm.n_dof
    d = PaperDisturbance()
    pick = [i % 3 for i in range(n)]
    b = SpecBuilder(MODEL_IDENTIFIER, "plant", arm)
    b.vector("tau", n, "input", "N.m", "torque at joint {i}, held over the step")
    b.vector("q", n, "output", "rad", "position of joint {i} at this communication point")
    b.vector("dq", n, "output", "rad/s", "velocity of joint {i} at this communication point")
    b.vector("ddq", n, "output", "rad/s2",
             "true acceleration of joint {i} at this communication point, with the torque "
             "set for the step and the disturbance at this time")
    for axis in "xyz":
        b.add(f"x[{'xyz'.index(axis) + 1}]", "output", "m",
              f"tool-point position, {axis} in the base frame")
    b.vector("q0", n, "parameter", "rad", "initial position of joint {i}", starts=[0.0] * n)
    b.vector("dq0", n, "parameter", "rad/s", "initial velocity of joint {i}", starts=[0.0] * n)
    tun = {"variability": "tunable"}
    b.add("disturbance_scale", "parameter", None,
          "factor on the friction and external torque f_r + tau_d (1 = the paper)", start=1.0,
          **tun)
    b.add("substeps", "parameter", None, "RK4 steps per communication step",
          start=DEFAULT_SUBSTEPS, type_="Integer", **tun)
    b.add("gravity", "parameter", "m/s2", "gravity along -z of the base", start=GRAVITY_MPS2, **tun)
    b.add("tau_max", "parameter", "N.m", "largest |tau| accepted as an input",
          start=DEFAULT_TAU_MAX_NM, **tun)
    b.add("dq_max", "parameter", "rad/s", "largest |dq| after a step before it is refused as "
          "blown up", start=DEFAULT_DQ_MAX_RPS, **tun)
    b.vector("coulomb", n, "parameter", "N.m", "Coulomb friction of joint {i} (times sign dq)",
             starts=[d.coulomb_nm[k] for k in pick], **tun)
    b.vector("viscous", n, "parameter", "N.m.s", "viscous friction of joint {i} (times dq)",
             starts=[d.viscous_nms[k] for k in pick], **tun)
    b.vector("modulated", n, "parameter", "N.m.s",
             "modulated term of joint {i} (times sin(omega_d t + phase_d) dq)",
             starts=[d.modulated_nms[k] for k in pick], **tun)
    b.vector("cubic", n, "parameter", "N.m",
             "position term of joint {i} (times q^3, q in rad)",
             starts=[d.cubic_nm[k] for k in pick], **tun)
    b.add("omega_d", "parameter", "rad/s", "angular frequency of the modulated term",
          start=d.omega_rps, **tun)
    b.add("phase_d", "parameter", "rad", "phase of the modulated term", start=d.phase_rad, **tun)
    b.rule("at_least", "disturbance_scale", "disturbance_scale must be >= 0", lo=0.0)
    b.rule("integer", "substeps", "substeps must be an integer from 1 to 1000000", lo=1.0,
           hi=1e6)
    b.rule("at_least", "gravity", "gravity must be >= 0 (along -z of the base)", lo=0.0)
    b.rule("positive", "tau_max", "tau_max must be > 0")
    b.rule("positive", "dq_max", "dq_max must be > 0")
    return b


def plant_component(urdf_text: str):
    """(FMUSpec, [casadi.Function], C body) of the plant FMU for the arm of `urdf_text`."""
    from controllers.nominal import NominalModel

    arm = ArmModel.from_urdf(urdf_text)
    n = arm.n_dof
    b = _builder(arm)
    params = b.of("parameter")
    k = {v.name: i for i, v in enumerate(params)}
    nominal = NominalModel.from_urdf(urdf_text, gravity_mps2=1.0)  # G linear in g

    x = cs.SX.sym("x", 2 * n)
    tau = cs.SX.sym("tau", n)
    t = cs.SX.sym("t")
    dt = cs.SX.sym("dt")
    p = cs.SX.sym("p", len(params))

    def vec(base):
        return cs.vertcat(*[p[k[f"{base}[{i + 1}]"]] for i in range(n)])

    coulomb, viscous, modulated, cubic = (vec(s) for s in ("coulomb", "viscous", "modulated",
                                                           "cubic"))

    def acc(tt, q, dq):
        s = cs.sin(p[k["omega_d"]] * tt + p[k["phase_d"]])
        dist = p[k["disturbance_scale"]] * (coulomb * cs.sign(dq) + (viscous + modulated * s)
                                            * dq + cubic * q ** 3)
        rhs = tau - dist - nominal.coriolis(q, dq) - p[k["gravity"]] * nominal.gravity(q)
        return _cholesky_solve(nominal.mass(q), rhs)

    q, v = x[:n], x[n:]
    # one RK4 substep, as plant/reference_plant.py (stages at t, t + dt/2, t + dt/2, t + dt)
    a1 = acc(t, q, v)
    k1q, k1v = v, a1
    q2, v2 = q + 0.5 * dt * k1q, v + 0.5 * dt * k1v
    k2q, k2v = v2, acc(t + 0.5 * dt, q2, v2)
    q3, v3 = q + 0.5 * dt * k2q, v + 0.5 * dt * k2v
    k3q, k3v = v3, acc(t + 0.5 * dt, q3, v3)
    q4, v4 = q + dt * k3q, v + dt * k3v
    k4q, k4v = v4, acc(t + dt, q4, v4)
    q_next = q + dt / 6.0 * (k1q + 2.0 * k2q + 2.0 * k3q + k4q)
    v_next = v + dt / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
    opts = {"cse": True}
    rk4 = cs.Function("plant_rk4", [x, tau, t, dt, p], [cs.vertcat(q_next, v_next)],
                      ["x", "tau", "t", "dt", "p"], ["x_next"], opts)
    out = cs.Function("plant_outputs", [x, tau, t, p],
                      [cs.vertcat(q, v, a1, arm.tool_position(q))],
                      ["x", "tau", "t", "p"], ["y"], opts)
    u_sym = cs.SX.sym("u", n)
    init = cs.Function("plant_init", [u_sym, p], [cs.vertcat(vec("q0"), vec("dq0"))])

    names = tuple(f"q[{i + 1}]" for i in range(n)) + tuple(f"dq[{i + 1}]" for i in range(n))
    spec = b.spec(nx=2 * n, state_names=names, convention=CONVENTION, out_fn=out,
                  init_fn=init, description=(
                      f"True dynamics of the {n}-DOF arm '{arm.robot_name}' with the paper's "
                      f"friction and external torque (fxsmc reproduction): set tau at t_k, "
                      f"read q, dq, ddq, x, then fmi2DoStep(t_k, h) integrates `substeps` RK4 "
                      f"steps with tau held; see documentation/index.html."))
    return spec, [rk4, out], _body(spec, b, rk4, out, k)


def _body(spec, b: SpecBuilder, rk4: cs.Function, out: cs.Function, k: dict[str, int]) -> str:
    n = spec.n_dof
    sz = work_sizes(rk4, out)
    return f"""\
#define FX_N {n}
#define FX_P_Q0 {k["q0[1]"]}
#define FX_P_DQ0 {k["dq0[1]"]}
#define FX_P_SUBSTEPS {k["substeps"]}
#define FX_P_TAU_MAX {k["tau_max"]}
#define FX_P_DQ_MAX {k["dq_max"]}

/* x0 = (q0, dq0) from the parameters */
static int fx_eval_init(const double* u, const double* p, double t0, double t1, double* x0,
                        fx_report_fn report, void* ctx) {{
    int i;
    (void)u; (void)t0; (void)t1; (void)report; (void)ctx;
    for (i = 0; i < FX_N; i++) {{
        x0[i] = p[FX_P_Q0 + i];
        x0[FX_N + i] = p[FX_P_DQ0 + i];
    }}
    return 0;
}}

/* y = (q, dq, ddq(t, q, dq, tau), tool point) at the communication point */
static int fx_eval_outputs(const double* x, const double* u, double t, double h,
                           const double* p, double* y, double* x_next) {{
    int rc;
    (void)h; (void)x_next;
    {{
{call_block(out, ["x", "u", "&t", "p"], ["y"], sz)}
    }}
    return rc == 0 ? 0 : -1;
}}

/* `substeps` RK4 steps over [t, t + h] with tau = u held; substep j starts at t + j dt */
static int fx_eval_advance(const double* x, const double* u, double t, double h,
                           const double* p, double* x_next, fx_report_fn report, void* ctx) {{
    char msg[FX_MSG_LEN];
    double xa[2 * FX_N], xb[2 * FX_N];
    long j, m = (long)p[FX_P_SUBSTEPS];
    double dt = h / (double)m;
    int i, rc;
    memcpy(xa, x, sizeof xa);
    for (j = 0; j < m; j++) {{
        double tj = t + (double)j * dt;
        {{
{call_block(rk4, ["xa", "u", "&tj", "&dt", "p"], ["xb"], sz)}
        }}
        if (rc != 0) {{
            report(ctx, FX_REPORT_ERROR, "evaluating the plant's RK4 step failed");
            return 3;
        }}
        for (i = 0; i < 2 * FX_N; i++) {{
            if (!isfinite(xb[i])) {{
                snprintf(msg, sizeof msg, "the plant's state %s became %s in the RK4 step from "
                         "t = %.17g s (it blew up); the step is refused and the state stays at "
                         "t = %.17g s", fx_state_names[i], isnan(xb[i]) ? "nan" : "infinite",
                         tj, t);
                report(ctx, FX_REPORT_ERROR, msg);
                return 3;
            }}
        }}
        memcpy(xa, xb, sizeof xa);
    }}
    for (i = 0; i < FX_N; i++) {{
        if (fabs(xa[FX_N + i]) > p[FX_P_DQ_MAX]) {{
            snprintf(msg, sizeof msg, "the plant's velocity dq[%d] = %g rad/s at t = %.17g s "
                     "exceeds dq_max = %g rad/s (it blew up); the step is discarded and the "
                     "state stays at t = %.17g s", i + 1, xa[FX_N + i], t + h, p[FX_P_DQ_MAX], t);
            report(ctx, FX_REPORT_DISCARD, msg);
            return 2;
        }}
    }}
    memcpy(x_next, xa, sizeof xa);
    return 0;
}}

/* a finite torque beyond tau_max is no torque a plant is driven with: refused by name */
static int fx_check_inputs(const double* u, const double* p, fx_report_fn report, void* ctx) {{
    char msg[FX_MSG_LEN];
    int i;
    for (i = 0; i < FX_N; i++) {{
        if (fabs(u[i]) > p[FX_P_TAU_MAX]) {{
            snprintf(msg, sizeof msg, "input tau[%d] = %g N.m exceeds tau_max = %g N.m; the "
                     "call is refused and the state stays at its last value", i + 1, u[i],
                     p[FX_P_TAU_MAX]);
            report(ctx, FX_REPORT_ERROR, msg);
            return 1;
        }}
    }}
    return 0;
}}

static int fx_check_params(const double* p, fx_report_fn report, void* ctx, int* n_warn) {{
{simple_rule_checks(spec, b.rules)}
}}
"""
