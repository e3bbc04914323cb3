"""The sensor FMU: the measurement chain and the torque's delay line between plant and law.

    spec, body = sensor_component(urdf_text, delay_capacity=8)   # then fmus.build.package_fmu

At communication point t_k (k counted by the FMU's steps from 0) of an n-joint arm:

    q_m, dq_m = measure(q_k, dq_k; k)     noise of the counter-based generator, then the
                                          encoder (fmus/c/fxsmc_noise.h)
    tau_out   = tau_in of step k - d      (d = delay_steps; 0.0 for k < d, as a Jacobi
                                          master's connectors before the law's first output)

so wired plant.q, dq -> sensor.q, dq; sensor.q_m, dq_m -> law.q, dq; law.tau ->
sensor.tau_in; sensor.tau_out -> plant.tau, the law steps on the measurement and the plant
integrates over [t_k, t_k+1] with tau_{k-d}. With every parameter at its default (no noise,
no encoder, d = 0) the FMU passes q, dq and tau through unchanged.

The generator works on 64-bit unsigned integers, which CasADi cannot express: the chain is
hand-written C (fmus/c/fxsmc_noise.h, put into Sensor.c here) under the glue every other
FMU uses (fmus/c/fxsmc_core.c), and the structure is written out below. The seed, an integer
in [0, 2^63), does not fit an FMI 2.0 Integer (32 bits): it is two Integer parameters,
`noise_seed_hi` = seed >> 32 (0 .. 2^31 - 1) and `noise_seed_lo` = the low 32 bits read as a
signed 32-bit integer (two's complement, -2^31 .. 2^31 - 1); `seed_parts` splits a seed.

Internal state (doubles, so that FMU states and their serialized form are the core's):
k, the previous step h_prev, the previous q_m (the encoder's backward difference) and the
last `delay_capacity` torques tau_in (newest first). The capacity is a constant of the
build; `delay_steps` may be set up to it.

Variables (vr order): inputs q[i] (rad), dq[i] (rad/s), tau_in[i] (N.m); outputs q_m[i]
(rad), dq_m[i] (rad/s), tau_out[i] (N.m); parameters (fixed) noise_q (rad), noise_dq
(rad/s), noise_seed_hi, noise_seed_lo, encoder_counts (0: no encoder), delay_steps.
"""

from __future__ import annotations

from pathlib import Path

from fmus.codegen import simple_rule_checks
from fmus.component import ArmModel, SpecBuilder
from fmus.spec import FMUSpec

MODEL_IDENTIFIER = "Sensor"
DEFAULT_DELAY_CAPACITY = 8
MAX_DELAY_CAPACITY = 1000       # the state holds capacity x n torques
SEED_LIMIT = 2 ** 63
NOISE_SOURCE = Path(__file__).parent / "c" / "fxsmc_noise.h"
INT32_MIN, INT32_MAX = -2 ** 31, 2 ** 31 - 1

CONVENTION = """
<p>Between the plant and the law: set the true q, dq at t<sub>k</sub> (from the plant) and
read the measured q_m, dq_m (to the law); set the law's torque tau_in for t<sub>k</sub> and
read tau_out, the torque of step k - delay_steps (0 before the first delay_steps steps), for
the plant over [t<sub>k</sub>, t<sub>k+1</sub>]; then fmi2DoStep(t<sub>k</sub>, h). Noise:
q' = q + noise_q n(seed, k, j), dq' = dq + noise_dq n(seed, k, n + j) from a counter-based
generator (the same numbers as fxsmc's own loop); with encoder_counts N &gt; 0, q_m is q'
rounded to 2 pi / N and dq_m the backward difference of q_m over the previous step (0 at
k = 0). The seed is noise_seed_hi 2<sup>32</sup> + (noise_seed_lo mod 2<sup>32</sup>).</p>
"""


def seed_parts(seed: int) -> tuple[int, int]:
    """(noise_seed_hi, noise_seed_lo) of a seed in [0, 2^63): the high 32 bits, and the low
    32 bits as a signed 32-bit integer. ValueError outside the range."""
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < SEED_LIMIT:
        raise ValueError(f"noise seed {seed!r}: an integer in [0, 2^63) is needed")
    lo = seed & 0xFFFFFFFF
    return seed >> 32, lo - 2 ** 32 if lo > INT32_MAX else lo


def seed_of(hi: int, lo: int) -> int:
    """The seed of (noise_seed_hi, noise_seed_lo), the inverse of seed_parts."""
    return (int(hi) << 32) | (int(lo) & 0xFFFFFFFF)


def _builder(arm: ArmModel, capacity: int) -> SpecBuilder:
    n = arm.n_dof
    b = SpecBuilder(MODEL_IDENTIFIER, "sensor", arm)
    b.vector("q", n, "input", "rad", "true position of joint {i} at this communication point "
             "(from the plant)")
    b.vector("dq", n, "input", "rad/s", "true velocity of joint {i} at this communication "
             "point (from the plant)")
    b.vector("tau_in", n, "input", "N.m", "torque of joint {i} the law computed at this "
             "communication point")
    b.vector("q_m", n, "output", "rad", "measured position of joint {i} (noise, then the "
             "encoder's rounding)")
    b.vector("dq_m", n, "output", "rad/s", "measured velocity of joint {i} (noise; with an "
             "encoder the backward difference of q_m)")
    b.vector("tau_out", n, "output", "N.m", "torque of joint {i} for the plant over the "
             "step: tau_in of delay_steps steps earlier (0 before that)")
    b.add("noise_q", "parameter", "rad", "standard deviation of the noise on each measured "
          "position", start=0.0)
    b.add("noise_dq", "parameter", "rad/s", "standard deviation of the noise on each "
          "measured velocity (unused with an encoder)", start=0.0)
    b.add("noise_seed_hi", "parameter", None, "the noise seed's high 32 bits (seed = hi 2^32 "
          "+ (lo mod 2^32), in [0, 2^63))", start=0, type_="Integer", min_max=(0, INT32_MAX))
    b.add("noise_seed_lo", "parameter", None, "the noise seed's low 32 bits as a signed "
          "32-bit integer (two's complement)", start=0, type_="Integer",
          min_max=(INT32_MIN, INT32_MAX))
    b.add("encoder_counts", "parameter", None, "encoder counts per revolution (0: no "
          "encoder; else at least 2)", start=0, type_="Integer", min_max=(0, INT32_MAX))
    b.add("delay_steps", "parameter", None, "delay d of the torque in communication steps "
          f"(0 .. {capacity}, the build's capacity)", start=0, type_="Integer",
          min_max=(0, capacity))
    b.rule("at_least", "noise_q", "noise_q must be >= 0", lo=0.0)
    b.rule("at_least", "noise_dq", "noise_dq must be >= 0", lo=0.0)
    b.rule("integer", "noise_seed_hi", "noise_seed_hi must be an integer from 0 to 2^31 - 1",
           lo=0.0, hi=float(INT32_MAX))
    b.rule("integer", "noise_seed_lo", "noise_seed_lo must be a 32-bit integer",
           lo=float(INT32_MIN), hi=float(INT32_MAX))
    b.rule("integer", "encoder_counts", "encoder_counts must be 0 (no encoder) or an integer "
           "from 2 to 2^31 - 1", lo=0.0, hi=float(INT32_MAX))
    b.rule("integer", "delay_steps", f"delay_steps must be an integer from 0 to {capacity} "
           f"(the capacity this Sensor.fmu was built with)", lo=0.0, hi=float(capacity))
    return b


def state_names(n: int, capacity: int) -> tuple[str, ...]:
    return (("k", "h_prev") + tuple(f"q_m_prev[{i + 1}]" for i in range(n))
            + tuple(f"tau_in[k-{j + 1}][{i + 1}]" for j in range(capacity) for i in range(n)))


def _structure(b: SpecBuilder) -> tuple[dict, dict]:
    """(Outputs, InitialUnknowns) dependencies: q_m[i] on q[i]; dq_m[i] on q[i] (encoder)
    and dq[i]; tau_out[i] on tau_in[i] (d = 0); at initialization also on the parameters
    that shape them."""
    v = {x.name: x.vr for x in b.variables}
    n = b.arm.n_dof
    seeds = [v["noise_seed_hi"], v["noise_seed_lo"]]
    out, init = {}, {}
    for i in range(1, n + 1):
        q, dq, tau = v[f"q[{i}]"], v[f"dq[{i}]"], v[f"tau_in[{i}]"]
        out[v[f"q_m[{i}]"]] = (q,)
        out[v[f"dq_m[{i}]"]] = (q, dq)
        out[v[f"tau_out[{i}]"]] = (tau,)
        init[v[f"q_m[{i}]"]] = tuple(sorted([q, v["noise_q"], *seeds, v["encoder_counts"]]))
        init[v[f"dq_m[{i}]"]] = tuple(sorted([q, dq, v["noise_q"], v["noise_dq"], *seeds,
                                              v["encoder_counts"]]))
        init[v[f"tau_out[{i}]"]] = (tau, v["delay_steps"])
    return out, init


def sensor_component(urdf_text: str, delay_capacity: int = DEFAULT_DELAY_CAPACITY
                     ) -> tuple[FMUSpec, str]:
    """(FMUSpec, C body) of the sensor FMU for the arm of `urdf_text` (its joint count), with
    room for `delay_capacity` steps of torque (1 .. MAX_DELAY_CAPACITY)."""
    if isinstance(delay_capacity, bool) or not isinstance(delay_capacity, int) or \
            not 1 <= delay_capacity <= MAX_DELAY_CAPACITY:
        raise ValueError(f"delay_capacity {delay_capacity!r}: an integer from 1 to "
                         f"{MAX_DELAY_CAPACITY}")
    arm = ArmModel.from_urdf(urdf_text)
    n = arm.n_dof
    b = _builder(arm, delay_capacity)
    out_dep, init_dep = _structure(b)
    spec = FMUSpec(
        law=MODEL_IDENTIFIER, model_identifier=MODEL_IDENTIFIER, robot_name=arm.robot_name,
        n_dof=n, nx=2 + n + delay_capacity * n, params=None, variables=tuple(b.variables),
        state_names=state_names(n, delay_capacity), diag_names=(),
        output_dependencies=out_dep, initial_dependencies=init_dep, kind="sensor",
        convention=CONVENTION, description=(
            f"Measurement chain and torque delay of the {n}-DOF arm '{arm.robot_name}' "
            f"(fxsmc reproduction): q, dq from the plant in, q_m, dq_m to the law out "
            f"(seeded Gaussian noise, an encoder); the law's tau in, the tau of "
            f"delay_steps steps earlier out; see documentation/index.html."))
    return spec, _body(spec, b, delay_capacity)


def _body(spec: FMUSpec, b: SpecBuilder, capacity: int) -> str:
    k = {v.name: i for i, v in enumerate(spec.parameters)}
    return f"""\
#define FX_N {spec.n_dof}
#define FX_CAP {capacity}
#define FX_P_NOISE_Q {k["noise_q"]}
#define FX_P_NOISE_DQ {k["noise_dq"]}
#define FX_P_SEED_HI {k["noise_seed_hi"]}
#define FX_P_SEED_LO {k["noise_seed_lo"]}
#define FX_P_COUNTS {k["encoder_counts"]}
#define FX_P_DELAY {k["delay_steps"]}
/* the state: k, h_prev, q_m_prev[FX_N], then FX_CAP torques, tau_in of step k-1 first */
#define FX_X_K 0
#define FX_X_H 1
#define FX_X_QM 2
#define FX_X_BUF (2 + FX_N)

/* ---- fmus/c/fxsmc_noise.h ---- */
{NOISE_SOURCE.read_text(encoding="utf-8")}
/* ---- the component's functions ---- */

static uint64_t fx_seed(const double* p) {{
    /* both parts are checked integers: hi in [0, 2^31), lo a signed 32-bit value */
    uint64_t hi = (uint64_t)(long)p[FX_P_SEED_HI];
    uint64_t lo = (uint64_t)(uint32_t)(int32_t)(long)p[FX_P_SEED_LO];
    return (hi << 32) | lo;
}}

/* x0: step 0, no previous measurement, no torque yet (0 until the law's first output has
   been delayed d steps) */
static int fx_eval_init(const double* u, const double* p, double t0, double t1, double* x0,
                        fx_report_fn report, void* ctx) {{
    int i;
    (void)u; (void)p; (void)t0; (void)t1; (void)report; (void)ctx;
    for (i = 0; i < FX_NX; i++) x0[i] = 0.0;
    return 0;
}}

/* y = (q_m, dq_m, tau_out) at step k, and the state after the step h */
static int fx_eval_outputs(const double* x, const double* u, double t, double h,
                           const double* p, double* y, double* x_next) {{
    uint64_t k = (uint64_t)x[FX_X_K];
    long d = (long)p[FX_P_DELAY];
    int i;
    (void)t;
    fx_measure(FX_N, fx_seed(p), k, p[FX_P_NOISE_Q], p[FX_P_NOISE_DQ], (long)p[FX_P_COUNTS],
               u, u + FX_N, x + FX_X_QM, x[FX_X_H], y, y + FX_N);
    for (i = 0; i < FX_N; i++)
        y[2 * FX_N + i] = d == 0 ? u[2 * FX_N + i] : x[FX_X_BUF + (d - 1) * FX_N + i];
    x_next[FX_X_K] = x[FX_X_K] + 1.0;
    x_next[FX_X_H] = h;
    memcpy(x_next + FX_X_QM, y, FX_N * sizeof(double));
    memmove(x_next + FX_X_BUF + FX_N, x + FX_X_BUF, (FX_CAP - 1) * FX_N * sizeof(double));
    memcpy(x_next + FX_X_BUF, u + 2 * FX_N, FX_N * sizeof(double));
    return 1;
}}

/* never called: fx_eval_outputs always gives x_next */
static int fx_eval_advance(const double* x, const double* u, double t, double h,
                           const double* p, double* x_next, fx_report_fn report, void* ctx) {{
    double y[FX_NY];
    (void)report; (void)ctx;
    return fx_eval_outputs(x, u, t, h, p, y, x_next) == 1 ? 0 : 3;
}}

/* any finite input is a measurement or a torque */
static int fx_check_inputs(const double* u, const double* p, fx_report_fn report, void* ctx) {{
    (void)u; (void)p; (void)report; (void)ctx;
    return 0;
}}

static int fx_check_simple(const double* p, fx_report_fn report, void* ctx, int* n_warn) {{
{simple_rule_checks(spec, b.rules)}
}}

/* the simple rules, then: an encoder of one count per revolution is no encoder */
static int fx_check_params(const double* p, fx_report_fn report, void* ctx, int* n_warn) {{
    int n_err = fx_check_simple(p, report, ctx, n_warn);
    if (n_err == 0 && p[FX_P_COUNTS] == 1.0)
        n_err += fx_violation(report, ctx, FX_MODEL, "encoder_counts", p[FX_P_COUNTS],
                              "encoder_counts must be 0 (no encoder) or an integer from 2 to "
                              "2^31 - 1", "");
    return n_err;
}}
"""
