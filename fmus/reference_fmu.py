"""The reference FMU: q_d, dq_d, ddq_d and the tool point x_d as functions of time.

    spec, functions, body = reference_component(urdf_text)   # then fmus.build.package_fmu

On the paper's z-y-y arm (joint 1 about z above the base, joints 2, 3 about y, links along
x; lengths l1, l2, l3 read from the URDF) it is the Section 4 circle
    X = x0 + x_rate t,  Y = y0 + y_amp sin(w t),  Z = z0 + z_amp cos(w t)     (m)
through the closed-form IK (written here again, from the geometry, not imported):
    q1 = atan2(Y, X) (front) or that + pi wrapped into (-pi, pi] (back), r = +-hypot(X, Y),
    h = l1 - Z,  D = (r^2 + h^2 - l2^2 - l3^2) / (2 l2 l3) clipped to [-1, 1],
    q3 = sigma acos(D) (sigma = +1 for front-up and back-down, -1 otherwise),
    q2 = wrap(atan2(h, r) - atan2(l3 sin q3, l2 + l3 cos q3)),
    dq = J^-1 dx,  ddq = J^-1 (ddx - dJ/dt dq)   with J the analytic 3x3 position Jacobian.
The branch is the parameter ik_branch (nearest, front-up, front-down, back-up, back-down);
"nearest" takes the solution at the start time nearest (Euclidean, principal angles) to q0.
q1 and q2 are followed continuously in t (the 2 pi multiple nearest to the previous value,
on a grid of at most GRID_S). At initialization the whole experiment [start, stop] is
checked on that grid: a point out of reach, one where |det J| / (l2 l3 (l2 + l3)) <
DET_REL_TOL, or a branch that turns by more than pi/4 between grid points is refused with
a message naming t and the point.

On any other arm it is the joint-sine reference q_d,i = c_i + a_i sin(w_i t + phi_i).
x_d is the forward kinematics of q_d in both cases (what the closed loop records as x_d).
"""

from __future__ import annotations

import math
from dataclasses import replace

import casadi as cs
import numpy as np

from fmus.codegen import c_double, call_block, simple_rule_checks, work_sizes
from fmus.component import ArmModel, SpecBuilder
from plant.kinematics import DET_REL_TOL
from plant.trajectory import PAPER_INITIAL_STATE_RAD as PAPER_Q0_RAD

MODEL_IDENTIFIER = "Reference"
IK_BRANCHES = ("nearest", "front-up", "front-down", "back-up", "back-down")
# (shoulder sign: +1 front, -1 back; q3 sign) of front-up, front-down, back-up, back-down
BRANCH_SIGNS = ((1.0, 1.0), (1.0, -1.0), (-1.0, -1.0), (-1.0, 1.0))
CIRCLE = (("circle_x0", "m", 0.85, "X at t = 0"),
          ("circle_x_rate", "m/s", -0.01, "rate of X"),
          ("circle_y0", "m", 0.2, "centre of Y"),
          ("circle_y_amp", "m", 0.2, "amplitude of Y (times sin(circle_omega t))"),
          ("circle_z0", "m", 0.7, "centre of Z"),
          ("circle_z_amp", "m", 0.2, "amplitude of Z (times cos(circle_omega t))"),
          ("circle_omega", "rad/s", 0.5, "angular frequency of the circle"))
GRID_S = 1e-3
MAX_TURN_RAD = math.pi / 4
REACH_SLACK = 1e-12  # relative to l2 + l3: a boundary point may round an ulp outside

CONVENTION = """
<p>A signal generator without inputs: the outputs at t<sub>k</sub> are the reference at
t<sub>k</sub>; fmi2DoStep(t<sub>k</sub>, h) moves to t<sub>k</sub> + h (following the IK
branch continuously). The circle's IK branch is the parameter ik_branch; an experiment
(fmi2SetupExperiment's start and stop time, else 20 s) that passes a point out of reach or
a singular one is refused at fmi2ExitInitializationMode with a message naming t and the
point.</p>
"""


def _outputs(b: SpecBuilder, n: int) -> None:
    b.vector("q_d", n, "output", "rad", "reference position of joint {i}")
    b.vector("dq_d", n, "output", "rad/s", "reference velocity of joint {i}")
    b.vector("ddq_d", n, "output", "rad/s2", "reference acceleration of joint {i}")
    for k, axis in enumerate("xyz"):
        b.add(f"x_d[{k + 1}]", "output", "m",
              f"tool-point reference, {axis} in the base frame (forward kinematics of q_d)")


def _mod(a, b):
    """numpy's float mod (the result has the sign of b), from C's fmod."""
    m = cs.fmod(a, b)
    return cs.if_else(cs.logic_and(m != 0, (m < 0) != (b < 0)), m + b, m)


def _wrap(a):
    """Angles into (-pi, pi], as plant/trajectory.py writes it: pi - mod(pi - a, 2 pi)."""
    return math.pi - _mod(math.pi - a, 2.0 * math.pi)


def circle_point(arm: ArmModel, params: cs.SX, k: dict[str, int]) -> cs.Function:
    """(t, shoulder sign, q3 sign, p) -> (q principal (3), dq, ddq, x_d, det_rel, rho)."""
    l1, l2, l3 = arm.zyy_lengths
    t, sh, s3 = cs.SX.sym("t"), cs.SX.sym("shoulder"), cs.SX.sym("q3_sign")
    c = {name: params[k[name]] for name, *_ in CIRCLE}
    w = c["circle_omega"]
    pos = cs.vertcat(c["circle_x0"] + c["circle_x_rate"] * t,
                     c["circle_y0"] + c["circle_y_amp"] * cs.sin(w * t),
                     c["circle_z0"] + c["circle_z_amp"] * cs.cos(w * t))
    vel = cs.vertcat(c["circle_x_rate"], c["circle_y_amp"] * w * cs.cos(w * t),
                     -c["circle_z_amp"] * w * cs.sin(w * t))
    acc = cs.vertcat(0.0, -c["circle_y_amp"] * w * w * cs.sin(w * t),
                     -c["circle_z_amp"] * w * w * cs.cos(w * t))
    x, y, z = pos[0], pos[1], pos[2]
    rho = cs.sqrt(x ** 2 + y ** 2 + (z - l1) ** 2)
    azimuth, radial = cs.atan2(y, x), cs.hypot(x, y)
    q1 = cs.if_else(sh > 0, azimuth, _wrap(azimuth + math.pi))
    r = sh * radial
    h = l1 - z
    d = cs.fmin(cs.fmax((r * r + h * h - l2 ** 2 - l3 ** 2) / (2.0 * l2 * l3), -1.0), 1.0)
    q3 = s3 * cs.acos(d)
    q2 = _wrap(cs.atan2(h, r) - cs.atan2(l3 * cs.sin(q3), l2 + l3 * cs.cos(q3)))
    q = cs.vertcat(q1, q2, q3)
    # J and dJ/dt of the forward kinematics x = cos q1 R, y = sin q1 R, z = l1 - H
    c1, s1, q23 = cs.cos(q1), cs.sin(q1), q2 + q3
    l3s23, l3c23 = l3 * cs.sin(q23), l3 * cs.cos(q23)
    rr = l2 * cs.cos(q2) + l3c23
    hh = l2 * cs.sin(q2) + l3s23
    jac = cs.vertcat(cs.horzcat(-s1 * rr, -c1 * hh, -c1 * l3s23),
                     cs.horzcat(c1 * rr, -s1 * hh, -s1 * l3s23),
                     cs.horzcat(0.0, -rr, -l3c23))
    dq = cs.solve(jac, vel)
    dq1, dq2, dq3 = dq[0], dq[1], dq[2]
    w23 = dq2 + dq3
    dr = -hh * dq2 - l3s23 * dq3
    dh = rr * dq2 + l3c23 * dq3
    jdot = cs.vertcat(
        cs.horzcat(-c1 * dq1 * rr - s1 * dr, s1 * dq1 * hh - c1 * dh,
                   s1 * dq1 * l3s23 - c1 * l3c23 * w23),
        cs.horzcat(-s1 * dq1 * rr + c1 * dr, -c1 * dq1 * hh - s1 * dh,
                   -c1 * dq1 * l3s23 - s1 * l3c23 * w23),
        cs.horzcat(0.0, -dr, l3s23 * w23))
    ddq = cs.solve(jac, acc - cs.mtimes(jdot, dq))
    det_rel = cs.fabs(rr * cs.sin(q3)) / (l2 + l3)
    return cs.Function("reference_circle", [t, sh, s3, params],
                       [q, dq, ddq, arm.tool_position(q), det_rel, rho],
                       ["t", "shoulder", "q3_sign", "p"],
                       ["q", "dq", "ddq", "x_d", "det_rel", "rho"], {"cse": True})


def reference_component(urdf_text: str):
    """(FMUSpec, [casadi.Function], C body) of the reference FMU for the arm of `urdf_text`."""
    arm = ArmModel.from_urdf(urdf_text)
    return _circle(arm) if arm.zyy_lengths is not None else _joint_sine(arm)


def _circle(arm: ArmModel):
    b = SpecBuilder(MODEL_IDENTIFIER, "reference", arm)
    _outputs(b, 3)
    # an Integer, not an Enumeration: libcosim ignores FMI 2.0 Enumeration variables and
    # aborts on an ssc:Enumeration connector, so the items are named in the description
    b.add("ik_branch", "parameter", None,
          "IK branch of the circle: " + ", ".join(f"{i} {name}" for i, name in
                                                  enumerate(IK_BRANCHES))
          + " (nearest: to q0 at the start time)", start=0, type_="Integer",
          min_max=(0, len(IK_BRANCHES) - 1))
    b.vector("q0", 3, "parameter", "rad",
             "initial position of joint {i} of the arm: ik_branch = nearest picks the "
             "branch nearest to it", starts=PAPER_Q0_RAD)
    for name, unit, start, text in CIRCLE:
        b.add(name, "parameter", unit, f"circle: {text}", start=start)
    b.rule("integer", "ik_branch", "ik_branch must be 0 (nearest), 1 (front-up), "
           "2 (front-down), 3 (back-up) or 4 (back-down)", lo=0.0, hi=4.0)
    params = b.of("parameter")
    k = {v.name: i for i, v in enumerate(params)}
    p = cs.SX.sym("p", len(params))
    point = circle_point(arm, p, k)
    x = cs.SX.sym("x", 3)
    u = cs.SX.sym("u", 0)
    t = cs.SX.sym("t")
    # structure: no inputs; at initialization every parameter may matter (the branch that
    # "nearest" picks depends on q0, the unwrapping on the whole path), listed as such below
    q, dq, ddq, xd, _, _ = point(t, 1.0, 1.0, p)
    out = cs.Function("s", [x, u, t, p], [cs.vertcat(q, dq, ddq, xd)])
    init = cs.Function("i", [u, p], [cs.SX.zeros(3)])
    spec = b.spec(nx=3, state_names=("branch", "q_d[1] (unwrapped)", "q_d[2] (unwrapped)"),
                  convention=CONVENTION, out_fn=out, init_fn=init, description=(
                      f"The Section 4 reference for the arm '{arm.robot_name}' (fxsmc "
                      f"reproduction): the circle through the closed-form IK on the branch "
                      f"ik_branch; outputs q_d, dq_d, ddq_d, x_d at each communication point; "
                      f"see documentation/index.html."))
    every = tuple(v.vr for v in params)
    spec = replace(spec, initial_dependencies={vr: every for vr in spec.initial_dependencies})
    return spec, [point], _circle_body(spec, b, point, k, arm)


def _circle_body(spec, b: SpecBuilder, point: cs.Function, k: dict[str, int],
                 arm: ArmModel) -> str:
    l1, l2, l3 = arm.zyy_lengths
    sz = work_sizes(point)
    signs = ", ".join(f"{{{a:.1f}, {s:.1f}}}" for a, s in BRANCH_SIGNS)
    return f"""\
#define FX_P_BRANCH {k["ik_branch"]}
#define FX_P_Q0 {k["q0[1]"]}
#define FX_L1 {c_double(l1)}
#define FX_L2 {c_double(l2)}
#define FX_L3 {c_double(l3)}
#define FX_GRID {c_double(GRID_S)}
#define FX_DET_REL_TOL {c_double(DET_REL_TOL)}
#define FX_MAX_TURN {c_double(MAX_TURN_RAD)}
#define FX_REACH_SLACK {c_double(REACH_SLACK)}
#define FX_PI {c_double(math.pi)}

/* (shoulder sign, q3 sign) of the branches 1..4 (front-up, front-down, back-up, back-down) */
static const double fx_branch_signs[4][2] = {{{signs}}};
static const char* const fx_branch_names[5] = {{"nearest", "front-up", "front-down",
                                              "back-up", "back-down"}};

/* the circle through the IK of `branch` (1..4) at t: principal q, dq, ddq, x_d, det, rho */
static int fx_point(double t, int branch, const double* p, double* q, double* dq, double* ddq,
                    double* xd, double* det_rel, double* rho) {{
    double sh = fx_branch_signs[branch - 1][0], s3 = fx_branch_signs[branch - 1][1];
    int rc;
    {{
{call_block(point, ["&t", "&sh", "&s3", "p"], ["q", "dq", "ddq", "xd", "det_rel", "rho"], sz)}
    }}
    return rc;
}}

static void fx_circle_position(double t, const double* p, double* pos) {{
    double w = p[{k["circle_omega"]}];
    pos[0] = p[{k["circle_x0"]}] + p[{k["circle_x_rate"]}] * t;
    pos[1] = p[{k["circle_y0"]}] + p[{k["circle_y_amp"]}] * sin(w * t);
    pos[2] = p[{k["circle_z0"]}] + p[{k["circle_z_amp"]}] * cos(w * t);
}}

/* 0 if the point at t is reachable and not singular on `branch`; else the reason, reported */
static int fx_point_ok(double t, int branch, const double* p, const double* q, double det_rel,
                       double rho, fx_report_fn report, void* ctx) {{
    char msg[FX_MSG_LEN];
    double pos[3], slack = FX_REACH_SLACK * (FX_L2 + FX_L3);
    fx_circle_position(t, p, pos);
    if (!(rho >= fabs(FX_L2 - FX_L3) - slack && rho <= FX_L2 + FX_L3 + slack)) {{
        snprintf(msg, sizeof msg, "at t = %.6g s the point (%.6g, %.6g, %.6g) m is out of "
                 "reach: %.6g m from the shoulder (0, 0, %g) m, reachable %g to %g m; the "
                 "%s branch of the circle cannot be followed", t, pos[0], pos[1], pos[2], rho,
                 FX_L1, fabs(FX_L2 - FX_L3), FX_L2 + FX_L3, fx_branch_names[branch]);
        report(ctx, FX_REPORT_ERROR, msg);
        return 1;
    }}
    if (!(det_rel >= FX_DET_REL_TOL)) {{
        double radial = hypot(pos[0], pos[1]);
        char where[96];
        if (radial / (FX_L2 + FX_L3) < fabs(sin(q[2])))
            snprintf(where, sizeof where, "on the shoulder axis (r = %.3g m)", radial);
        else
            snprintf(where, sizeof where, "with the elbow %s (q3 = %.6g rad)",
                     cos(q[2]) > 0.0 ? "stretched" : "folded", q[2]);
        snprintf(msg, sizeof msg, "at t = %.6g s the point (%.6g, %.6g, %.6g) m is singular "
                 "%s on the %s branch: |det J| / (l2 l3 (l2 + l3)) = %.3g < %g", t, pos[0],
                 pos[1], pos[2], where, fx_branch_names[branch], det_rel, FX_DET_REL_TOL);
        report(ctx, FX_REPORT_ERROR, msg);
        return 1;
    }}
    return 0;
}}

/* q1, q2 of the principal solution moved by the multiple of 2 pi nearest to `anchor`
 * (round half to even, as numpy's round) */
static void fx_unwrap(double* q, const double* anchor) {{
    int i;
    for (i = 0; i < 2; i++)
        q[i] += 2.0 * FX_PI * nearbyint((anchor[i] - q[i]) / (2.0 * FX_PI));
}}

/* Follow the branch over [ta, tb] on a grid of <= FX_GRID from the unwrapped (q1, q2) at ta
 * in `q12`; every grid point checked. 0 or 1 (reported). */
static int fx_follow(double ta, double tb, int branch, const double* p, double* q12,
                     fx_report_fn report, void* ctx) {{
    char msg[FX_MSG_LEN];
    double q[3], dq[3], ddq[3], xd[3], det, rho, pos[3];
    long j, m = (long)ceil((tb - ta) / FX_GRID - 1e-9);
    if (m < 1) m = 1;
    for (j = 1; j <= m; j++) {{
        double t = j == m ? tb : ta + (tb - ta) * ((double)j / (double)m);
        if (fx_point(t, branch, p, q, dq, ddq, xd, &det, &rho) != 0) return 1;
        if (fx_point_ok(t, branch, p, q, det, rho, report, ctx)) return 1;
        fx_unwrap(q, q12);
        if (fabs(q[0] - q12[0]) > FX_MAX_TURN || fabs(q[1] - q12[1]) > FX_MAX_TURN) {{
            fx_circle_position(t, p, pos);
            snprintf(msg, sizeof msg, "at t = %.6g s (point (%.6g, %.6g, %.6g) m) the %s "
                     "branch turns by %.3g rad in one grid step of %g s: cannot follow it "
                     "continuously", t, pos[0], pos[1], pos[2], fx_branch_names[branch],
                     fmax(fabs(q[0] - q12[0]), fabs(q[1] - q12[1])), (tb - ta) / (double)m);
            report(ctx, FX_REPORT_ERROR, msg);
            return 1;
        }}
        q12[0] = q[0];
        q12[1] = q[1];
    }}
    return 0;
}}

/* x0 = (branch, q1, q2 at t0): the branch resolved ("nearest": to q0 at t0), and the whole
 * experiment [t0, t1] checked */
static int fx_eval_init(const double* u, const double* p, double t0, double t1, double* x0,
                        fx_report_fn report, void* ctx) {{
    double q[3], dq[3], ddq[3], xd[3], det, rho, q12[2];
    int branch = (int)p[FX_P_BRANCH], b;
    (void)u;
    if (branch == 0) {{
        double best = INFINITY;
        for (b = 1; b <= 4; b++) {{
            double dist = 0.0;
            int i;
            if (fx_point(t0, b, p, q, dq, ddq, xd, &det, &rho) != 0) return 1;
            if (b == 1 && fx_point_ok(t0, b, p, q, 1.0, rho, report, ctx)) return 1;
            for (i = 0; i < 3; i++) dist += (q[i] - p[FX_P_Q0 + i]) * (q[i] - p[FX_P_Q0 + i]);
            if (sqrt(dist) < best) {{
                best = sqrt(dist);
                branch = b;
            }}
        }}
    }}
    if (fx_point(t0, branch, p, q, dq, ddq, xd, &det, &rho) != 0) return 1;
    if (fx_point_ok(t0, branch, p, q, det, rho, report, ctx)) return 1;
    x0[0] = (double)branch;
    x0[1] = q12[0] = q[0];
    x0[2] = q12[1] = q[1];
    return t1 > t0 ? fx_follow(t0, t1, branch, p, q12, report, ctx) : 0;
}}

static int fx_eval_outputs(const double* x, const double* u, double t, double h,
                           const double* p, double* y, double* x_next) {{
    double det, rho;
    (void)u; (void)h; (void)x_next;
    if (fx_point(t, (int)x[0], p, y, y + 3, y + 6, y + 9, &det, &rho) != 0) return -1;
    fx_unwrap(y, x + 1);
    return 0;
}}

static int fx_eval_advance(const double* x, const double* u, double t, double h,
                           const double* p, double* x_next, fx_report_fn report, void* ctx) {{
    double q12[2];
    (void)u;
    q12[0] = x[1];
    q12[1] = x[2];
    if (fx_follow(t, t + h, (int)x[0], p, q12, report, ctx)) return 3;
    x_next[0] = x[0];
    x_next[1] = q12[0];
    x_next[2] = q12[1];
    return 0;
}}

static int fx_check_inputs(const double* u, const double* p, fx_report_fn report, void* ctx) {{
    (void)u; (void)p; (void)report; (void)ctx;
    return 0;
}}

static int fx_check_params(const double* p, fx_report_fn report, void* ctx, int* n_warn) {{
{simple_rule_checks(spec, b.rules)}
}}
"""


def _joint_sine(arm: ArmModel):
    n = arm.n_dof
    b = SpecBuilder(MODEL_IDENTIFIER, "reference", arm)
    _outputs(b, n)
    b.vector("center", n, "parameter", "rad", "centre of joint {i}'s sine",
             starts=np.linspace(0.3, -0.3, n))
    b.vector("amplitude", n, "parameter", "rad", "amplitude of joint {i}'s sine",
             starts=[0.4] * n)
    b.vector("omega", n, "parameter", "rad/s", "angular frequency of joint {i}'s sine",
             starts=np.linspace(0.5, 1.2, n))
    b.vector("phase", n, "parameter", "rad", "phase of joint {i}'s sine", starts=[0.0] * n)
    params = b.of("parameter")
    p = cs.SX.sym("p", len(params))
    t = cs.SX.sym("t")
    c, a, w, ph = (p[j * n:(j + 1) * n] for j in range(4))
    arg = w * t + ph
    q = c + a * cs.sin(arg)
    y = cs.vertcat(q, a * w * cs.cos(arg), -a * w ** 2 * cs.sin(arg), arm.tool_position(q))
    sine = cs.Function("reference_sine", [t, p], [y], ["t", "p"], ["y"], {"cse": True})
    x, u = cs.SX.sym("x", 0), cs.SX.sym("u", 0)
    out = cs.Function("s", [x, u, t, p], [sine(t, p)])
    init = cs.Function("i", [u, p], [cs.SX(0, 1)])
    spec = b.spec(nx=0, state_names=(), convention=CONVENTION.replace(
        "The circle's IK", "(On the z-y-y arm: the circle.) Its IK"), out_fn=out, init_fn=init,
        description=(f"Joint-sine reference for the {n}-DOF arm '{arm.robot_name}' (fxsmc "
                     f"reproduction): q_d,i = center_i + amplitude_i sin(omega_i t + phase_i), "
                     f"with dq_d, ddq_d and x_d (forward kinematics) at each communication "
                     f"point; see documentation/index.html."))
    sz = work_sizes(sine)
    body = f"""\
static int fx_eval_init(const double* u, const double* p, double t0, double t1, double* x0,
                        fx_report_fn report, void* ctx) {{
    (void)u; (void)p; (void)t0; (void)t1; (void)x0; (void)report; (void)ctx;
    return 0;
}}

static int fx_eval_outputs(const double* x, const double* u, double t, double h,
                           const double* p, double* y, double* x_next) {{
    int rc;
    (void)x; (void)u; (void)h; (void)x_next;
    {{
{call_block(sine, ["&t", "p"], ["y"], sz)}
    }}
    return rc == 0 ? 0 : -1;
}}

static int fx_eval_advance(const double* x, const double* u, double t, double h,
                           const double* p, double* x_next, fx_report_fn report, void* ctx) {{
    (void)x; (void)u; (void)t; (void)h; (void)p; (void)x_next; (void)report; (void)ctx;
    return 0;
}}

static int fx_check_inputs(const double* u, const double* p, fx_report_fn report, void* ctx) {{
    (void)u; (void)p; (void)report; (void)ctx;
    return 0;
}}

static int fx_check_params(const double* p, fx_report_fn report, void* ctx, int* n_warn) {{
{simple_rule_checks(spec, b.rules)}
}}
"""
    return spec, [sine], body
