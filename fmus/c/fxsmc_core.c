/* fxsmc_core.c - the part of the fxsmc FMUs that does not depend on the FMI version.
 *
 * Written for this project (fmus/ of the fxsmc reproduction). Included by the FMI 2.0 glue
 * (fxsmc_fmi2.c) and the FMI 3.0 glue (fxsmc_fmi3.c), never compiled on its own: one core
 * for both versions, so the two FMUs of a component evaluate, check and refuse the same
 * way. The glue defines before including it:
 *
 *   FX_API         "fmi2" or "fmi3": the prefix of the function names in messages
 *   FX_GLUE_FIELDS the version's logger and environment members of fx_inst
 *   fx_vr          the value-reference type (an unsigned 32-bit integer in both)
 *
 * and after it `fx_emit(c, status, category, message)`, which hands a formatted message to
 * the host's logger. Value references here are indices into fx_data.vars (FMI 2.0's value
 * references; the FMI 3.0 glue maps its array variables onto them). Statuses are FX_ST_*,
 * numerically the fmi2Status / fmi3Status values OK, Warning, Discard, Error.
 *
 * What it holds: the modes, the instance data, logging, the parameter checks
 * (fx_check_params of the component, generated from controllers/params.py), the lazy
 * evaluation of the outputs, setting variables, leaving initialization mode, the step,
 * and the FMU state (snapshot, checks, serialized form).
 */

#define FX_ST_OK 0
#define FX_ST_WARNING 1
#define FX_ST_DISCARD 2
#define FX_ST_ERROR 3

/* ---- modes of the co-simulation state machine (bit set, for "allowed in") ---- */
#define M_INSTANTIATED 1
#define M_INIT 2
#define M_STEP 4
#define M_TERMINATED 8
#define M_ANY (M_INSTANTIATED | M_INIT | M_STEP | M_TERMINATED)

/* fx_var_flags: an Integer (or Enumeration) variable, held as an exact double in vars[];
   a parameter that cannot change after initialization (variability fixed) */
#define FX_FLAG_INTEGER 1
#define FX_FLAG_FIXED 2
/* an Enumeration (FMI 3.0 reads and sets it as Int64, an Integer as Int32) */
#define FX_FLAG_ENUM 4
/* an output's value reference (unsigned arithmetic: no comparison with 0 when FX_VR_Y = 0) */
#define FX_IS_OUTPUT(v) ((fx_vr)((v) - FX_VR_Y) < (fx_vr)FX_NY)
#define FX_SERIAL_MAGIC "FXSMCST1"
#define FX_LOG_LEN 1024

/* Everything an FMU state holds: the mode, time, every variable and the observer state. */
typedef struct {
    int mode;
    int x_valid;      /* x holds the state established on leaving initialization mode */
    double time;      /* current communication point */
    double h_last;    /* step of the last DoStep: the h outputs are pre-evaluated with */
    double vars[FX_NV]; /* by value reference: inputs | outputs | parameters */
    double x[FX_NX1];
} fx_data;

/* A state of fmi2GetFMUstate / fmi2DeSerializeFMUstate (FMI 3.0: FMUState): a copy of
 * fx_data, on its instance's list of live states. A state belongs to the instance that
 * made it (its memory comes from that instance's allocator, and FMI 2.0 hosts may give
 * every instance its own): an instance takes only a pointer that is on its own list, found
 * by comparing pointers, so a foreign or stale pointer is never read, written or freed. */
typedef struct fx_snapshot {
    struct fx_snapshot* next; /* the instance's next live state */
    fx_data d;
} fx_snapshot;

typedef struct {
    fx_data d;
    /* cache of the last evaluation of the step function at (x, u, theta) with h = eval_h */
    int eval_valid;
    int next_valid; /* x_next (for h = eval_h) came with the outputs */
    double eval_h;
    double x_next[FX_NX1];
    double y[FX_NY];
    double x0[FX_NX1];
    /* environment */
    char* name;
    FX_GLUE_FIELDS
    /* the host's allocator pair (FMI 2.0, if it gives both), else calloc/free */
    void* (*alloc)(size_t n, size_t size);
    void (*dealloc)(void* p);
    fx_snapshot* states; /* the live states this instance made (see fx_snapshot) */
    int log_calls;
    int log_warnings;
    double t_stop; /* the experiment's end as set up (or start + FX_DEFAULT_STOP): what
                      fx_eval_init checks a reference over */
} fx_inst;

/* ---------------------------------------------------------------------------------------
 * logging */

static void fx_emit(fx_inst* c, int status, const char* category, const char* message);

static void fx_log(fx_inst* c, int status, const char* category, const char* fmt, ...) {
    char msg[FX_LOG_LEN];
    va_list ap;
    if (!c) return;
    if (strcmp(category, "logCalls") == 0 && !c->log_calls) return;
    if (strcmp(category, "logStatusWarning") == 0 && !c->log_warnings) return;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    fx_emit(c, status, category, msg);
}

#define FX_ERROR(c, ...) fx_log((c), FX_ST_ERROR, "logStatusError", __VA_ARGS__)
/* a refused query that leaves the FMU usable: logged with the status it returns */
#define FX_DISCARD(c, ...) fx_log((c), FX_ST_DISCARD, "logStatusDiscard", __VA_ARGS__)
#define FX_CALL(c, ...)                                                                    \
    do {                                                                                   \
        if ((c)->log_calls) fx_log((c), FX_ST_OK, "logCalls", __VA_ARGS__);               \
    } while (0)

/* fmi2SetDebugLogging / fmi3SetDebugLogging: nCategories = 0 switches every category
   (the refusals, logStatusError and logStatusDiscard, are always sent); else each named
   category, all or none: an unknown one is refused with an error naming it. */
static int fx_set_debug_logging(fx_inst* c, const char* fn, int loggingOn, size_t nCategories,
                                const char* const categories[]) {
    size_t i;
    int calls, warnings;
    if (nCategories == 0) {
        c->log_calls = loggingOn ? 1 : 0;
        c->log_warnings = loggingOn ? 1 : 0;
        return FX_ST_OK;
    }
    calls = c->log_calls;
    warnings = c->log_warnings;
    for (i = 0; i < nCategories; i++) {
        const char* cat = categories ? categories[i] : NULL;
        if (cat && strcmp(cat, "logCalls") == 0) calls = loggingOn ? 1 : 0;
        else if (cat && strcmp(cat, "logStatusWarning") == 0) warnings = loggingOn ? 1 : 0;
        else if (cat && (strcmp(cat, "logStatusError") == 0 ||
                         strcmp(cat, "logStatusDiscard") == 0)) continue; /* always on */
        else {
            FX_ERROR(c, "%s: unknown log category %s (known: logStatusError, "
                     "logStatusDiscard, logStatusWarning, logCalls)", fn, cat ? cat : "(null)");
            return FX_ST_ERROR;
        }
    }
    c->log_calls = calls;
    c->log_warnings = warnings;
    return FX_ST_OK;
}

static const char* fx_mode_name(int mode) {
    switch (mode) {
    case M_INSTANTIATED: return "the instantiated state";
    case M_INIT: return "initialization mode";
    case M_STEP: return "step mode";
    case M_TERMINATED: return "the terminated state";
    default: return "an unknown state";
    }
}

static void fx_allowed_names(int allowed, char* buf, size_t size) {
    static const int modes[4] = {M_INSTANTIATED, M_INIT, M_STEP, M_TERMINATED};
    static const char* names[4] = {"instantiated", "initialization mode", "step mode",
                                   "terminated"};
    int k, first = 1;
    buf[0] = 0;
    for (k = 0; k < 4; k++) {
        if (allowed & modes[k]) {
            strncat(buf, first ? "" : ", ", size - strlen(buf) - 1);
            strncat(buf, names[k], size - strlen(buf) - 1);
            first = 0;
        }
    }
}

static int fx_allowed(fx_inst* c, const char* fn, int allowed) {
    char buf[128];
    if (c->d.mode & allowed) return 1;
    fx_allowed_names(allowed, buf, sizeof buf);
    FX_ERROR(c, "%s: illegal call in %s (allowed in: %s)", fn, fx_mode_name(c->d.mode), buf);
    return 0;
}

/* the first statement of an FMI call on instance `comp`: NULL and the mode checked */
#define FX_ENTER(fn, allowed)                                                              \
    fx_inst* c = (fx_inst*)comp;                                                           \
    if (!c) return FX_ST_ERROR;                                                            \
    if (!fx_allowed(c, fn, allowed)) return FX_ST_ERROR

static const char* fx_num(double x, char* buf, size_t size) {
    if (isnan(x)) snprintf(buf, size, "nan");
    else if (isinf(x)) snprintf(buf, size, x > 0 ? "inf" : "-inf");
    else snprintf(buf, size, "%.17g", x);
    return buf;
}

/* ---------------------------------------------------------------------------------------
 * the component: start values, checks, evaluation */

static void fx_defaults(fx_inst* c) {
    memset(&c->d, 0, sizeof c->d);
    memcpy(c->d.vars, fx_start, sizeof c->d.vars);
    c->d.mode = M_INSTANTIATED;
    c->d.h_last = FX_DEFAULT_STEP;
    c->t_stop = FX_DEFAULT_STOP;
    c->eval_valid = 0;
}

static int fx_check_finite(fx_inst* c, const char* fn, const double* v, int n,
                           const char* const* names, const char* what) {
    char b[32];
    int i;
    for (i = 0; i < n; i++) {
        if (!isfinite(v[i])) {
            FX_ERROR(c, "%s: %s %s = %s is not finite; the call is refused and the outputs keep "
                     "their last finite values", fn, what, names[i],
                     fx_num(v[i], b, sizeof b));
            return 0;
        }
    }
    return 1;
}

typedef struct {
    fx_inst* c;
    const char* fn;
    int errors_only; /* re-checks (outputs in initialization mode, restored states): the
                        warnings were or will be given at fmi2ExitInitializationMode */
} fx_report_ctx;

/* level: FX_REPORT_WARNING, FX_REPORT_ERROR or FX_REPORT_DISCARD (fxsmc_rules.h) */
static void fx_report(void* ctx, int level, const char* message) {
    fx_report_ctx* r = (fx_report_ctx*)ctx;
    if (level == FX_REPORT_ERROR)
        fx_log(r->c, FX_ST_ERROR, "logStatusError", "%s: %s", r->fn, message);
    else if (level == FX_REPORT_DISCARD)
        fx_log(r->c, FX_ST_DISCARD, "logStatusDiscard", "%s: %s", r->fn, message);
    else if (!r->errors_only)
        fx_log(r->c, FX_ST_WARNING, "logStatusWarning", "%s: %s", r->fn, message);
}

static fx_report_ctx fx_ctx(fx_inst* c, const char* fn) {
    fx_report_ctx r;
    r.c = c;
    r.fn = fn;
    r.errors_only = 0;
    return r;
}

/* The parameter rules of controllers/params.py: returns FX_ST_OK, FX_ST_WARNING or FX_ST_ERROR
 * (with errors_only, FX_ST_OK or FX_ST_ERROR: a warning is neither logged nor returned). */
static int fx_check_theta(fx_inst* c, const double* theta, const char* fn,
                                 int errors_only) {
    fx_report_ctx r;
    int n_warn = 0, n_err;
    r.c = c;
    r.fn = fn;
    r.errors_only = errors_only;
    n_err = fx_check_params(theta, fx_report, &r, &n_warn);
    if (n_err) return FX_ST_ERROR;
    return (n_warn && !errors_only) ? FX_ST_WARNING : FX_ST_OK;
}

static int fx_validate(fx_inst* c, const double* theta, const char* fn) {
    return fx_check_theta(c, theta, fn, 0);
}

/* Evaluate the outputs at the current (x, u, t, theta) (initialization mode: at the x0 the
 * current inputs and parameters would give); on success the outputs are updated, and
 * x_next cached if the component gives it with the outputs (for step h). On failure
 * nothing changes. */
static int fx_evaluate(fx_inst* c, double h, const char* fn) {
    const double* u = c->d.vars + FX_VR_U;
    const double* p = c->d.vars + FX_VR_P;
    const double* x = c->d.x;
    fx_report_ctx r = fx_ctx(c, fn);
    char b[32];
    int i, rc;
    if (!fx_check_finite(c, fn, u, FX_NU, fx_var_names + FX_VR_U, "input")) return FX_ST_ERROR;
    if (fx_check_inputs(u, p, fx_report, &r)) return FX_ST_ERROR;
    /* Before fmi2ExitInitializationMode the parameters have not been checked yet (they may
     * be set in any order there): outputs from parameters that break a rule would be
     * numbers of no meaning, so they are refused as the exit would refuse them. */
    if (!c->d.x_valid && fx_check_theta(c, p, fn, 1) == FX_ST_ERROR) {
        FX_ERROR(c, "%s: invalid parameters (see above); the outputs are not evaluated", fn);
        return FX_ST_ERROR;
    }
    c->eval_valid = 0; /* x_next and y are overwritten below: a failure must not leave a
                          cached evaluation behind that fmi2DoStep would then use */
    if (!c->d.x_valid) { /* initialization mode: the state x0 the current values would give */
        if (fx_eval_init(u, p, c->d.time, c->t_stop, c->x0, fx_report, &r) != 0) {
            FX_ERROR(c, "%s: the initial state of %s could not be formed (see above)", fn,
                     FX_MODEL);
            return FX_ST_ERROR;
        }
        x = c->x0;
    }
    rc = fx_eval_outputs(x, u, c->d.time, h, p, c->y, c->x_next);
    if (rc < 0) {
        FX_ERROR(c, "%s: evaluating the outputs of %s failed", fn, FX_MODEL);
        return FX_ST_ERROR;
    }
    for (i = 0; i < FX_NY; i++) {
        if (!isfinite(c->y[i])) {
            FX_ERROR(c, "%s: the %s's output %s = %s is not finite for finite inputs at t = %g; "
                     "the call is refused and the outputs keep their last finite values", fn,
                     FX_KIND, fx_var_names[FX_VR_Y + i], fx_num(c->y[i], b, sizeof b),
                     c->d.time);
            return FX_ST_ERROR;
        }
    }
    for (i = 0; rc == 1 && i < FX_NX; i++) {
        if (!isfinite(c->x_next[i])) {
            FX_ERROR(c, "%s: the %s's next state %s = %s is not finite for finite inputs at "
                     "t = %g; the call is refused and the outputs keep their last finite values",
                     fn, FX_KIND, fx_state_names[i], fx_num(c->x_next[i], b, sizeof b),
                     c->d.time);
            return FX_ST_ERROR;
        }
    }
    memcpy(c->d.vars + FX_VR_Y, c->y, sizeof c->y);
    c->eval_valid = 1;
    c->next_valid = rc == 1;
    c->eval_h = h;
    return FX_ST_OK;
}

/* ---------------------------------------------------------------------------------------
 * variables */

/* Set variables (indices into vars[]) of one kind (Real, or Integer/Enumeration given as
 * doubles): outputs and, in step mode, fixed parameters refused; tunable parameters set in
 * step mode must pass the rules together, else the previous values stay. */
static int fx_set(fx_inst* c, const char* fn, const fx_vr vr[], size_t nvr,
                  const double* value, int integer) {
    double theta[FX_NP1];
    int params_changed = 0;
    int status = FX_ST_OK;
    size_t i;
    for (i = 0; i < nvr; i++) {
        int flags = fx_var_flags[vr[i]];
        if (FX_IS_OUTPUT(vr[i])) {
            FX_ERROR(c, "%s: %s is an output and cannot be set", fn, fx_var_names[vr[i]]);
            return FX_ST_ERROR;
        }
        if (((flags & FX_FLAG_INTEGER) != 0) != integer) {
            FX_ERROR(c, "%s: %s is %s variable", fn, fx_var_names[vr[i]],
                     integer ? "a Real, not an Integer" : "an Integer, not a Real");
            return FX_ST_ERROR;
        }
        if ((flags & FX_FLAG_FIXED) && c->d.mode == M_STEP) {
            FX_ERROR(c, "%s: %s is a fixed parameter: it can be set only before "
                     FX_API "ExitInitializationMode", fn, fx_var_names[vr[i]]);
            return FX_ST_ERROR;
        }
        if (vr[i] >= FX_VR_P) params_changed = 1;
    }
    if (params_changed && c->d.mode == M_STEP) {
        /* tunable parameters: the new set must pass the rules before it replaces the old */
        memcpy(theta, c->d.vars + FX_VR_P, FX_NP * sizeof(double));
        for (i = 0; i < nvr; i++)
            if (vr[i] >= FX_VR_P) theta[vr[i] - FX_VR_P] = value[i];
        status = fx_validate(c, theta, fn);
        if (status == FX_ST_ERROR) {
            FX_ERROR(c, "%s: the new parameter values are refused; the previous ones stay in "
                     "effect", fn);
            return FX_ST_ERROR;
        }
    }
    for (i = 0; i < nvr; i++) c->d.vars[vr[i]] = value[i];
    c->eval_valid = 0;
    return status;
}

/* ---------------------------------------------------------------------------------------
 * FMU state: the whole fx_data (mode, time, inputs, outputs, parameters, observer state) */

/* Whether `d` is a state this FMU could be in: what fmi2SetFMUstate and
 * fmi2DeSerializeFMUstate accept. The checks are those the live instance keeps by
 * construction: a finite time and step, finite outputs (refusals keep the last finite
 * ones), and once initialised (step mode, terminated) a finite internal state and
 * parameters that pass the rules. Inputs are not checked: a non-finite input may be set,
 * it is refused when it is used. */
static int fx_state_ok(fx_inst* c, const char* fn, const fx_data* d) {
    char b[32];
    int initialised = (d->mode & (M_STEP | M_TERMINATED)) != 0;
    if (!(d->mode == M_INSTANTIATED || d->mode == M_INIT || d->mode == M_STEP ||
          d->mode == M_TERMINATED)) {
        FX_ERROR(c, "%s: corrupt state (mode %d)", fn, d->mode);
        return 0;
    }
    if (d->x_valid != initialised) {
        FX_ERROR(c, "%s: corrupt state (%s with x_valid = %d)", fn, fx_mode_name(d->mode),
                 d->x_valid);
        return 0;
    }
    if (!isfinite(d->time)) {
        FX_ERROR(c, "%s: the state's time %s is not finite; the state is refused", fn,
                 fx_num(d->time, b, sizeof b));
        return 0;
    }
    if (!(isfinite(d->h_last) && d->h_last > 0.0)) {
        FX_ERROR(c, "%s: the state's last step %s is not a finite number > 0; the state is "
                 "refused", fn, fx_num(d->h_last, b, sizeof b));
        return 0;
    }
    if (!fx_check_finite(c, fn, d->vars + FX_VR_Y, FX_NY, fx_var_names + FX_VR_Y,
                         "the state's output"))
        return 0;
    if (!initialised) return 1;
    if (!fx_check_finite(c, fn, d->x, FX_NX, fx_state_names, "the state's internal state"))
        return 0;
    if (fx_check_theta(c, d->vars + FX_VR_P, fn, 1) == FX_ST_ERROR) {
        FX_ERROR(c, "%s: the state's parameters break the rules (see above); the state is "
                 "refused", fn);
        return 0;
    }
    return 1;
}

static size_t fx_serial_size(void) {
    return 8 + 4 + strlen(FX_GUID) + 4 * 4 + 2 * sizeof(double) +
           (FX_NV + FX_NX) * sizeof(double);
}

#define FX_PUT(p, v) (memcpy((p), &(v), sizeof(v)), (p) += sizeof(v))
#define FX_GET(p, v) (memcpy(&(v), (p), sizeof(v)), (p) += sizeof(v))

/* ---------------------------------------------------------------------------------------
 * the calls of both versions, less their argument unpacking */

static void* fx_calloc(size_t n, size_t size) { return calloc(n, size); }

/* startTime, and the span a reference is checked over at initialization; an unusable stop
   time (both versions ask for stopTime >= startTime) means the default experiment's length */
static int fx_setup(fx_inst* c, const char* fn, double start, int stop_defined, double stop) {
    if (!isfinite(start)) {
        FX_ERROR(c, "%s: startTime = %g is not finite", fn, start);
        return FX_ST_ERROR;
    }
    c->d.time = start;
    c->t_stop = (stop_defined && isfinite(stop) && stop >= start) ? stop
                                                                   : start + FX_DEFAULT_STOP;
    c->eval_valid = 0;
    return FX_ST_OK;
}

/* Leaving initialization mode: the parameters checked by the rules (every violation
 * logged, naming the parameter), the inputs finite, x_0 = init(u, theta). */
static int fx_exit_init(fx_inst* c, const char* fn) {
    const double* u = c->d.vars + FX_VR_U;
    const double* p = c->d.vars + FX_VR_P;
    fx_report_ctx r;
    int status = fx_validate(c, p, fn);
    if (status == FX_ST_ERROR) {
        FX_ERROR(c, "%s: invalid parameters (see above); the FMU stays in initialization mode",
                 fn);
        return FX_ST_ERROR;
    }
    if (!fx_check_finite(c, fn, u, FX_NU, fx_var_names + FX_VR_U, "input")) return FX_ST_ERROR;
    r = fx_ctx(c, fn);
    if (fx_eval_init(u, p, c->d.time, c->t_stop, c->x0, fx_report, &r) != 0 ||
        !fx_check_finite(c, fn, c->x0, FX_NX, fx_state_names, "initial state")) {
        FX_ERROR(c, "%s: the initial state of %s could not be evaluated; the FMU stays in "
                 "initialization mode", fn, FX_MODEL);
        return FX_ST_ERROR;
    }
    memcpy(c->d.x, c->x0, sizeof c->d.x);
    c->d.x_valid = 1;
    c->d.mode = M_STEP;
    c->eval_valid = 0;
    return status;
}

/* The step from t to t + h: checks t and h, evaluates (or reuses the evaluation for this
 * h), advances the state. A refused step changes nothing. */
static int fx_do_step(fx_inst* c, const char* fn, double t, double h) {
    double tol;
    int status;
    if (!(h > 0.0) || !isfinite(h)) {
        FX_ERROR(c, "%s: communicationStepSize = %g must be a finite number > 0", fn, h);
        return FX_ST_ERROR;
    }
    tol = 1e-9 * (fabs(c->d.time) > 1.0 ? fabs(c->d.time) : 1.0);
    if (!isfinite(t) || fabs(t - c->d.time) > tol) {
        FX_ERROR(c, "%s: currentCommunicationPoint = %.17g, but the FMU is at t = %.17g (the "
                 "previous point plus its step)", fn, t, c->d.time);
        return FX_ST_ERROR;
    }
    if (!isfinite(t + h)) {
        FX_ERROR(c, "%s: currentCommunicationPoint + communicationStepSize = %.17g + %.17g "
                 "overflows", fn, t, h);
        return FX_ST_ERROR;
    }
    if (!(c->eval_valid && c->eval_h == h)) {
        status = fx_evaluate(c, h, fn);
        if (status != FX_ST_OK) return status;
    }
    if (!c->next_valid) { /* the state update is a computation of its own (the plant's RK4) */
        fx_report_ctx r = fx_ctx(c, fn);
        char b[32];
        int i;
        status = fx_eval_advance(c->d.x, c->d.vars + FX_VR_U, t, h, c->d.vars + FX_VR_P,
                                 c->x_next, fx_report, &r);
        if (status != FX_ST_OK) return status; /* logged; the state stays at t */
        for (i = 0; i < FX_NX; i++) {
            if (!isfinite(c->x_next[i])) {
                FX_ERROR(c, "%s: the %s's state %s = %s at t = %.17g is not finite (it blew "
                         "up over the step); the step is refused and the state stays at t = "
                         "%.17g", fn, FX_KIND, fx_state_names[i],
                         fx_num(c->x_next[i], b, sizeof b), t + h, t);
                return FX_ST_ERROR;
            }
        }
    }
    memcpy(c->d.x, c->x_next, sizeof c->d.x);
    c->d.time = t + h;
    c->d.h_last = h;
    c->eval_valid = 0;
    return FX_ST_OK;
}

/* Whether `s` is a live state of this instance: a pointer comparison, `s` is not read. */
static int fx_own_state(const fx_inst* c, const void* s) {
    const fx_snapshot* k;
    for (k = c->states; k; k = k->next)
        if ((const void*)k == s) return 1;
    return 0;
}

#define FX_NOT_OURS "not a state of this instance (a state belongs to the instance that " \
    "made it, until it is freed)"

/* The snapshot to fill: `*state` if it is one of this instance's, else (NULL) a new one
 * from the instance's allocator; a non-NULL `*state` that is not ours is refused, never
 * overwritten. */
static fx_snapshot* fx_snapshot_for(fx_inst* c, const char* fn, void** state) {
    fx_snapshot* s;
    if (*state) {
        if (fx_own_state(c, *state)) return (fx_snapshot*)*state;
        FX_ERROR(c, "%s: *FMUState is not NULL and %s; it is left as it is", fn, FX_NOT_OURS);
        return NULL;
    }
    s = (fx_snapshot*)c->alloc(1, sizeof(fx_snapshot));
    if (!s) {
        FX_ERROR(c, "%s: out of memory", fn);
        return NULL;
    }
    s->next = c->states;
    c->states = s;
    return s;
}

/* fmi2FreeInstance / fmi3FreeInstance: the states the host did not free go with it */
static void fx_free_all_states(fx_inst* c) {
    while (c->states) {
        fx_snapshot* s = c->states;
        c->states = s->next;
        c->dealloc(s);
    }
}

static int fx_get_state(fx_inst* c, const char* fn, void** state) {
    fx_snapshot* s;
    if (!state) {
        FX_ERROR(c, "%s: FMUState is NULL", fn);
        return FX_ST_ERROR;
    }
    s = fx_snapshot_for(c, fn, state);
    if (!s) return FX_ST_ERROR;
    s->d = c->d;
    *state = s;
    return FX_ST_OK;
}

static int fx_set_state(fx_inst* c, const char* fn, void* state) {
    fx_snapshot* s = (fx_snapshot*)state;
    if (!fx_own_state(c, state)) {
        FX_ERROR(c, "%s: %s", fn, FX_NOT_OURS);
        return FX_ST_ERROR;
    }
    if (!fx_state_ok(c, fn, &s->d)) return FX_ST_ERROR;
    c->d = s->d;
    c->eval_valid = 0;
    return FX_ST_OK;
}

static int fx_free_state(fx_inst* c, const char* fn, void** state) {
    fx_snapshot** link;
    if (!state || !*state) return FX_ST_OK;
    for (link = &c->states; *link; link = &(*link)->next) {
        if ((void*)*link == *state) {
            fx_snapshot* s = *link;
            *link = s->next;
            c->dealloc(s);
            *state = NULL;
            return FX_ST_OK;
        }
    }
    FX_ERROR(c, "%s: %s; it is not freed", fn, FX_NOT_OURS);
    return FX_ST_ERROR;
}

/* fmi2SerializedFMUstateSize / fmi3SerializedFMUStateSize */
static int fx_serial_size_of(fx_inst* c, const char* fn, void* state, size_t* size) {
    if (!size) {
        FX_ERROR(c, "%s: size is NULL", fn);
        return FX_ST_ERROR;
    }
    if (!fx_own_state(c, state)) {
        FX_ERROR(c, "%s: %s", fn, FX_NOT_OURS);
        return FX_ST_ERROR;
    }
    *size = fx_serial_size();
    return FX_ST_OK;
}

static int fx_serialize(fx_inst* c, const char* fn, void* state, unsigned char* buf,
                        size_t size) {
    fx_snapshot* s = (fx_snapshot*)state;
    unsigned char* p = buf;
    unsigned int len = (unsigned int)strlen(FX_GUID), nv = FX_NV, nx = FX_NX;
    int mode, x_valid;
    if (!fx_own_state(c, state)) {
        FX_ERROR(c, "%s: %s", fn, FX_NOT_OURS);
        return FX_ST_ERROR;
    }
    if (!buf || size < fx_serial_size()) {
        FX_ERROR(c, "%s: buffer of %u bytes given, %u needed", fn, (unsigned)size,
                 (unsigned)fx_serial_size());
        return FX_ST_ERROR;
    }
    mode = s->d.mode;
    x_valid = s->d.x_valid;
    memcpy(p, FX_SERIAL_MAGIC, 8);
    p += 8;
    FX_PUT(p, len);
    memcpy(p, FX_GUID, len);
    p += len;
    FX_PUT(p, nv);
    FX_PUT(p, nx);
    FX_PUT(p, mode);
    FX_PUT(p, x_valid);
    FX_PUT(p, s->d.time);
    FX_PUT(p, s->d.h_last);
    memcpy(p, s->d.vars, FX_NV * sizeof(double));
    p += FX_NV * sizeof(double);
    memcpy(p, s->d.x, FX_NX * sizeof(double));
    return FX_ST_OK;
}

static int fx_deserialize(fx_inst* c, const char* fn, const unsigned char* buf, size_t size,
                          void** state) {
    const unsigned char* p = buf;
    unsigned int len, nv, nx;
    int mode, x_valid;
    fx_data d;
    fx_snapshot* s;
    if (!state || !buf) {
        FX_ERROR(c, "%s: NULL argument", fn);
        return FX_ST_ERROR;
    }
    if (size != fx_serial_size() || memcmp(p, FX_SERIAL_MAGIC, 8) != 0) {
        FX_ERROR(c, "%s: not a serialized state of this FMU (%u bytes, %u expected)", fn,
                 (unsigned)size, (unsigned)fx_serial_size());
        return FX_ST_ERROR;
    }
    p += 8;
    FX_GET(p, len);
    if (len != strlen(FX_GUID) || memcmp(p, FX_GUID, len) != 0) {
        FX_ERROR(c, "%s: the state was serialized by another FMU (%s differs)", fn,
                 FX_TOKEN_NAME);
        return FX_ST_ERROR;
    }
    p += len;
    FX_GET(p, nv);
    FX_GET(p, nx);
    FX_GET(p, mode);
    FX_GET(p, x_valid);
    if (nv != FX_NV || nx != FX_NX ||
        !(mode == M_INSTANTIATED || mode == M_INIT || mode == M_STEP || mode == M_TERMINATED)) {
        FX_ERROR(c, "%s: corrupt state (sizes %u, %u or mode %d)", fn, nv, nx, mode);
        return FX_ST_ERROR;
    }
    memset(&d, 0, sizeof d);
    d.mode = mode;
    d.x_valid = x_valid ? 1 : 0;
    FX_GET(p, d.time);
    FX_GET(p, d.h_last);
    memcpy(d.vars, p, FX_NV * sizeof(double));
    p += FX_NV * sizeof(double);
    memcpy(d.x, p, FX_NX * sizeof(double));
    if (!fx_state_ok(c, fn, &d)) return FX_ST_ERROR;
    s = fx_snapshot_for(c, fn, state);
    if (!s) return FX_ST_ERROR;
    s->d = d;
    *state = s;
    return FX_ST_OK;
}
