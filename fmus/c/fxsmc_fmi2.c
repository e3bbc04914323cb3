/* fxsmc_fmi2.c - FMI 2.0 co-simulation interface of the fxsmc FMUs (laws, plant, reference).
 *
 * Written for this project (fmus/ of the fxsmc reproduction). It is not compiled on its
 * own: the generated <modelIdentifier>.c first defines the component and its tables
 *
 *   FX_MODEL, FX_KIND, FX_GUID, FX_NU, FX_NY, FX_NP, FX_NX, FX_NX1, FX_VR_U, FX_VR_Y,
 *   FX_VR_P, FX_NV, FX_DEFAULT_STEP, FX_DEFAULT_STOP, fx_var_names[], fx_var_flags[],
 *   fx_start[], fx_state_names[],
 *   fx_eval_init(), fx_eval_outputs(), fx_eval_advance(), fx_check_inputs(),
 *   fx_check_params()
 *
 * and then includes this file, so the FMU is a single translation unit in which only the
 * fmi2* functions are exported. One discrete-time convention serves every component:
 *   - x_0 = init(u, theta) at fmi2ExitInitializationMode, from the inputs and parameters
 *     set by then (a law: its observer from q, dq; the plant: q0, dq0; the reference: its
 *     IK branch, after checking the whole experiment for reach and singularity);
 *   - the outputs at communication point t_k are y_k = g(x_k, u(t_k), t_k; theta),
 *     computed lazily by the first fmi2GetReal of an output after a change (a law's tau is
 *     the torque to hold over [t_k, t_k + h]; the plant's ddq its acceleration at t_k);
 *   - fmi2DoStep(t_k, h) advances the internal state, x_{k+1} = f(x_k, u(t_k), t_k, h;
 *     theta), with the inputs held over the step (a law: its explicit-Euler observer; the
 *     plant: `substeps` RK4 steps; the reference: its IK branch followed continuously).
 * A master that sets u(t_k), gets the outputs and then calls fmi2DoStep(t_k, h) obtains
 * exactly the sequence of the in-process step functions.
 *
 * Failure behaviour: a refused call returns fmi2Error (fmi2Discard where FMI 2.0 asks for
 * it), logs why (categories logStatusError / logStatusDiscard, always sent) and changes
 * nothing, so the FMU stays in the state it was in (a master may also restore a saved FMU
 * state or call fmi2Reset, as FMI 2.0 prescribes after an error).
 */

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

/* ---- modes of the FMI 2.0 co-simulation state machine (bit set, for "allowed in") ---- */
#define M_INSTANTIATED 1
#define M_INIT 2
#define M_STEP 4
#define M_TERMINATED 8
#define M_ANY (M_INSTANTIATED | M_INIT | M_STEP | M_TERMINATED)

#define FX_STATE_MAGIC 0x46585354u /* "FXST" */
/* fx_var_flags: an Integer (or Enumeration) variable, held as an exact double in vars[];
   a parameter that cannot change after initialization (variability fixed) */
#define FX_FLAG_INTEGER 1
#define FX_FLAG_FIXED 2
/* an output's value reference (unsigned arithmetic: no comparison with 0 when FX_VR_Y = 0) */
#define FX_IS_OUTPUT(v) ((fmi2ValueReference)((v) - FX_VR_Y) < (fmi2ValueReference)FX_NY)
#define FX_SERIAL_MAGIC "FXSMCST1"
#define FX_LOG_LEN 1024

/* Everything an FMU state holds: the mode, time, every variable and the observer state. */
typedef struct {
    int mode;
    int x_valid;      /* x holds the state established at fmi2ExitInitializationMode */
    double time;      /* current communication point */
    double h_last;    /* step of the last fmi2DoStep: the h outputs are pre-evaluated with */
    double vars[FX_NV]; /* by value reference: inputs | outputs | parameters */
    double x[FX_NX1];
} fx_data;

typedef struct {
    unsigned magic;
    char guid[sizeof FX_GUID]; /* the FMU the state belongs to: every fxsmc FMU has the same
                                  magic, and another FMU's fx_data has another size */
    fx_data d;
} fx_snapshot;

/* a live state of this FMU (any instance of it); states of other FMUs are refused */
static int fx_own_state(const fx_snapshot* s) {
    return s && s->magic == FX_STATE_MAGIC && memcmp(s->guid, FX_GUID, sizeof s->guid) == 0;
}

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
    fmi2CallbackLogger logger;
    fmi2CallbackAllocateMemory alloc;
    fmi2CallbackFreeMemory dealloc;
    fmi2ComponentEnvironment env;
    int log_calls;
    int log_warnings;
    double t_stop; /* the experiment's end as set up (or start + FX_DEFAULT_STOP): what
                      fx_eval_init checks a reference over */
} fx_inst;

/* ---------------------------------------------------------------------------------------
 * logging */

static void fx_log(fx_inst* c, fmi2Status status, const char* category, const char* fmt, ...) {
    char msg[FX_LOG_LEN], esc[2 * FX_LOG_LEN];
    va_list ap;
    size_t i, j;
    if (!c || !c->logger) return;
    if (strcmp(category, "logCalls") == 0 && !c->log_calls) return;
    if (strcmp(category, "logStatusWarning") == 0 && !c->log_warnings) return;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    /* the logger's message is a printf format: pass the text with '%' doubled */
    for (i = 0, j = 0; msg[i] && j + 2 < sizeof esc; i++) {
        if (msg[i] == '%') esc[j++] = '%';
        esc[j++] = msg[i];
    }
    esc[j] = 0;
    c->logger(c->env, c->name, status, category, esc);
}

#define FX_ERROR(c, ...) fx_log((c), fmi2Error, "logStatusError", __VA_ARGS__)
/* a refused query that leaves the FMU usable: logged with the status it returns */
#define FX_DISCARD(c, ...) fx_log((c), fmi2Discard, "logStatusDiscard", __VA_ARGS__)
#define FX_CALL(c, ...)                                                                    \
    do {                                                                                   \
        if ((c)->log_calls) fx_log((c), fmi2OK, "logCalls", __VA_ARGS__);                  \
    } while (0)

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

#define FX_ENTER(fn, allowed)                                                              \
    fx_inst* c = (fx_inst*)comp;                                                           \
    if (!c) return fmi2Error;                                                              \
    if (!fx_allowed(c, fn, allowed)) return fmi2Error

static const char* fx_num(double x, char* buf, size_t size) {
    if (isnan(x)) snprintf(buf, size, "nan");
    else if (isinf(x)) snprintf(buf, size, x > 0 ? "inf" : "-inf");
    else snprintf(buf, size, "%.17g", x);
    return buf;
}

/* ---------------------------------------------------------------------------------------
 * the law */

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
        fx_log(r->c, fmi2Error, "logStatusError", "%s: %s", r->fn, message);
    else if (level == FX_REPORT_DISCARD)
        fx_log(r->c, fmi2Discard, "logStatusDiscard", "%s: %s", r->fn, message);
    else if (!r->errors_only)
        fx_log(r->c, fmi2Warning, "logStatusWarning", "%s: %s", r->fn, message);
}

static fx_report_ctx fx_ctx(fx_inst* c, const char* fn) {
    fx_report_ctx r;
    r.c = c;
    r.fn = fn;
    r.errors_only = 0;
    return r;
}

/* The parameter rules of controllers/params.py: returns fmi2OK, fmi2Warning or fmi2Error
 * (with errors_only, fmi2OK or fmi2Error: a warning is neither logged nor returned). */
static fmi2Status fx_check_theta(fx_inst* c, const double* theta, const char* fn,
                                 int errors_only) {
    fx_report_ctx r;
    int n_warn = 0, n_err;
    r.c = c;
    r.fn = fn;
    r.errors_only = errors_only;
    n_err = fx_check_params(theta, fx_report, &r, &n_warn);
    if (n_err) return fmi2Error;
    return (n_warn && !errors_only) ? fmi2Warning : fmi2OK;
}

static fmi2Status fx_validate(fx_inst* c, const double* theta, const char* fn) {
    return fx_check_theta(c, theta, fn, 0);
}

/* Evaluate the outputs at the current (x, u, t, theta) (initialization mode: at the x0 the
 * current inputs and parameters would give); on success the outputs are updated, and
 * x_next cached if the component gives it with the outputs (for step h). On failure
 * nothing changes. */
static fmi2Status fx_evaluate(fx_inst* c, double h, const char* fn) {
    const double* u = c->d.vars + FX_VR_U;
    const double* p = c->d.vars + FX_VR_P;
    const double* x = c->d.x;
    fx_report_ctx r = fx_ctx(c, fn);
    char b[32];
    int i, rc;
    if (!fx_check_finite(c, fn, u, FX_NU, fx_var_names + FX_VR_U, "input")) return fmi2Error;
    if (fx_check_inputs(u, p, fx_report, &r)) return fmi2Error;
    /* Before fmi2ExitInitializationMode the parameters have not been checked yet (they may
     * be set in any order there): outputs from parameters that break a rule would be
     * numbers of no meaning, so they are refused as the exit would refuse them. */
    if (!c->d.x_valid && fx_check_theta(c, p, fn, 1) == fmi2Error) {
        FX_ERROR(c, "%s: invalid parameters (see above); the outputs are not evaluated", fn);
        return fmi2Error;
    }
    c->eval_valid = 0; /* x_next and y are overwritten below: a failure must not leave a
                          cached evaluation behind that fmi2DoStep would then use */
    if (!c->d.x_valid) { /* initialization mode: the state x0 the current values would give */
        if (fx_eval_init(u, p, c->d.time, c->t_stop, c->x0, fx_report, &r) != 0) {
            FX_ERROR(c, "%s: the initial state of %s could not be formed (see above)", fn,
                     FX_MODEL);
            return fmi2Error;
        }
        x = c->x0;
    }
    rc = fx_eval_outputs(x, u, c->d.time, h, p, c->y, c->x_next);
    if (rc < 0) {
        FX_ERROR(c, "%s: evaluating the outputs of %s failed", fn, FX_MODEL);
        return fmi2Error;
    }
    for (i = 0; i < FX_NY; i++) {
        if (!isfinite(c->y[i])) {
            FX_ERROR(c, "%s: the %s's output %s = %s is not finite for finite inputs at t = %g; "
                     "the call is refused and the outputs keep their last finite values", fn,
                     FX_KIND, fx_var_names[FX_VR_Y + i], fx_num(c->y[i], b, sizeof b),
                     c->d.time);
            return fmi2Error;
        }
    }
    for (i = 0; rc == 1 && i < FX_NX; i++) {
        if (!isfinite(c->x_next[i])) {
            FX_ERROR(c, "%s: the %s's next state %s = %s is not finite for finite inputs at "
                     "t = %g; the call is refused and the outputs keep their last finite values",
                     fn, FX_KIND, fx_state_names[i], fx_num(c->x_next[i], b, sizeof b),
                     c->d.time);
            return fmi2Error;
        }
    }
    memcpy(c->d.vars + FX_VR_Y, c->y, sizeof c->y);
    c->eval_valid = 1;
    c->next_valid = rc == 1;
    c->eval_h = h;
    return fmi2OK;
}

/* ---------------------------------------------------------------------------------------
 * creation and destruction */

const char* fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char* fmi2GetVersion(void) { return fmi2Version; }

static void* fx_calloc(size_t n, size_t size) { return calloc(n, size); }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions* functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    fx_inst tmp, *c;
    const char* name = instanceName ? instanceName : "";
    (void)fmuResourceLocation; /* the FMU has no resources */
    (void)visible;
    memset(&tmp, 0, sizeof tmp);
    tmp.name = (char*)name;
    tmp.logger = functions ? functions->logger : NULL;
    tmp.env = functions ? functions->componentEnvironment : NULL;
    tmp.log_warnings = 1;
    if (!instanceName || !instanceName[0]) {
        FX_ERROR(&tmp, "fmi2Instantiate: instanceName must be a non-empty string");
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        FX_ERROR(&tmp, "fmi2Instantiate: %s is a co-simulation FMU only (fmuType = %d, expected "
                 "fmi2CoSimulation)", FX_MODEL, (int)fmuType);
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, FX_GUID) != 0) {
        FX_ERROR(&tmp, "fmi2Instantiate: GUID %s does not match this binary's %s (a "
                 "modelDescription.xml from another build?)", fmuGUID ? fmuGUID : "(null)",
                 FX_GUID);
        return NULL;
    }
    /* the host's pair, or ours: memory from one allocator is never handed to the other's
       free (a host that gives only one of the two gets neither used) */
    if (functions && functions->allocateMemory && functions->freeMemory) {
        tmp.alloc = functions->allocateMemory;
        tmp.dealloc = functions->freeMemory;
    } else {
        tmp.alloc = fx_calloc;
        tmp.dealloc = free;
    }
    c = (fx_inst*)tmp.alloc(1, sizeof(fx_inst));
    if (!c) {
        FX_ERROR(&tmp, "fmi2Instantiate: out of memory");
        return NULL;
    }
    *c = tmp;
    c->name = (char*)c->alloc(strlen(name) + 1, 1);
    if (!c->name) {
        FX_ERROR(&tmp, "fmi2Instantiate: out of memory");
        c->dealloc(c);
        return NULL;
    }
    strcpy(c->name, name);
    c->log_calls = loggingOn ? 1 : 0;
    fx_defaults(c);
    FX_CALL(c, "fmi2Instantiate(instanceName = %s, loggingOn = %d): %s, %d inputs, %d outputs, "
            "%d parameters", name, (int)loggingOn, FX_MODEL, FX_NU, FX_NY, FX_NP);
    return c;
}

void fmi2FreeInstance(fmi2Component comp) {
    fx_inst* c = (fx_inst*)comp;
    fmi2CallbackFreeMemory dealloc;
    if (!c) return;
    FX_CALL(c, "fmi2FreeInstance()");
    dealloc = c->dealloc;
    dealloc(c->name);
    dealloc(c);
}

fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    size_t i;
    int calls, warnings;
    FX_ENTER("fmi2SetDebugLogging", M_ANY);
    if (nCategories == 0) { /* FMI 2.0: loggingOn applies to all categories (the refusals,
                               logStatusError and logStatusDiscard, are always sent) */
        c->log_calls = loggingOn ? 1 : 0;
        c->log_warnings = loggingOn ? 1 : 0;
        return fmi2OK;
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
            FX_ERROR(c, "fmi2SetDebugLogging: unknown log category %s (known: logStatusError, "
                     "logStatusDiscard, logStatusWarning, logCalls)", cat ? cat : "(null)");
            return fmi2Error;
        }
    }
    c->log_calls = calls;
    c->log_warnings = warnings;
    return fmi2OK;
}

/* ---------------------------------------------------------------------------------------
 * initialization, termination, reset */

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    FX_ENTER("fmi2SetupExperiment", M_INSTANTIATED);
    (void)toleranceDefined; /* fixed-step components: there is nothing to tolerate */
    (void)tolerance;
    FX_CALL(c, "fmi2SetupExperiment(startTime = %g, stopTimeDefined = %d, stopTime = %g)",
            startTime, (int)stopTimeDefined, stopTime);
    if (!isfinite(startTime)) {
        FX_ERROR(c, "fmi2SetupExperiment: startTime = %g is not finite", startTime);
        return fmi2Error;
    }
    c->d.time = startTime;
    /* the span a reference is checked over at initialization; an unusable stop time (FMI
       2.0 asks for stopTime >= startTime) means the default experiment's length */
    c->t_stop = (stopTimeDefined && isfinite(stopTime) && stopTime >= startTime)
                    ? stopTime : startTime + FX_DEFAULT_STOP;
    c->eval_valid = 0;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp) {
    FX_ENTER("fmi2EnterInitializationMode", M_INSTANTIATED);
    FX_CALL(c, "fmi2EnterInitializationMode()");
    c->d.mode = M_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp) {
    static const char* fn = "fmi2ExitInitializationMode";
    const double* u;
    const double* p;
    fx_report_ctx r;
    fmi2Status status;
    FX_ENTER(fn, M_INIT);
    FX_CALL(c, "fmi2ExitInitializationMode()");
    u = c->d.vars + FX_VR_U;
    p = c->d.vars + FX_VR_P;
    status = fx_validate(c, p, fn);
    if (status == fmi2Error) {
        FX_ERROR(c, "%s: invalid parameters (see above); the FMU stays in initialization mode",
                 fn);
        return fmi2Error;
    }
    if (!fx_check_finite(c, fn, u, FX_NU, fx_var_names + FX_VR_U, "input")) return fmi2Error;
    r = fx_ctx(c, fn);
    if (fx_eval_init(u, p, c->d.time, c->t_stop, c->x0, fx_report, &r) != 0 ||
        !fx_check_finite(c, fn, c->x0, FX_NX, fx_state_names, "initial state")) {
        FX_ERROR(c, "%s: the initial state of %s could not be evaluated; the FMU stays in "
                 "initialization mode", fn, FX_MODEL);
        return fmi2Error;
    }
    memcpy(c->d.x, c->x0, sizeof c->d.x);
    c->d.x_valid = 1;
    c->d.mode = M_STEP;
    c->eval_valid = 0;
    return status;
}

fmi2Status fmi2Terminate(fmi2Component comp) {
    FX_ENTER("fmi2Terminate", M_STEP);
    FX_CALL(c, "fmi2Terminate()");
    c->d.mode = M_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component comp) {
    FX_ENTER("fmi2Reset", M_ANY);
    FX_CALL(c, "fmi2Reset()");
    fx_defaults(c);
    return fmi2OK;
}

/* ---------------------------------------------------------------------------------------
 * variables */

static int fx_check_vrs(fx_inst* c, const char* fn, const fmi2ValueReference vr[], size_t nvr) {
    size_t i;
    if (nvr > 0 && !vr) {
        FX_ERROR(c, "%s: vr is NULL", fn);
        return 0;
    }
    for (i = 0; i < nvr; i++) {
        if (vr[i] >= (fmi2ValueReference)FX_NV) {
            FX_ERROR(c, "%s: value reference %u does not exist (this FMU has 0..%d)", fn,
                     (unsigned)vr[i], FX_NV - 1);
            return 0;
        }
    }
    return 1;
}

fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    static const char* fn = "fmi2GetReal";
    fmi2Status status = fmi2OK;
    size_t i;
    FX_ENTER(fn, M_INIT | M_STEP | M_TERMINATED);
    if (!fx_check_vrs(c, fn, vr, nvr)) return fmi2Error;
    if (nvr > 0 && !value) {
        FX_ERROR(c, "%s: value is NULL", fn);
        return fmi2Error;
    }
    for (i = 0; i < nvr; i++) {
        if (fx_var_flags[vr[i]] & FX_FLAG_INTEGER) {
            FX_ERROR(c, "%s: %s is an Integer, not a Real variable", fn, fx_var_names[vr[i]]);
            return fmi2Error;
        }
    }
    if (!c->eval_valid) {
        for (i = 0; i < nvr; i++) {
            if (FX_IS_OUTPUT(vr[i])) {
                status = fx_evaluate(c, c->d.h_last, fn);
                break;
            }
        }
    }
    for (i = 0; i < nvr; i++) value[i] = c->d.vars[vr[i]];
    FX_CALL(c, "fmi2GetReal(nvr = %u)", (unsigned)nvr);
    return status;
}

/* Set variables of one FMI type (Real or Integer, given as doubles); the checks of
 * fmi2SetReal and fmi2SetInteger. */
static fmi2Status fx_set(fx_inst* c, const char* fn, const fmi2ValueReference vr[], size_t nvr,
                         const double* value, int integer) {
    double theta[FX_NP1];
    int params_changed = 0;
    fmi2Status status = fmi2OK;
    size_t i;
    for (i = 0; i < nvr; i++) {
        int flags = fx_var_flags[vr[i]];
        if (FX_IS_OUTPUT(vr[i])) {
            FX_ERROR(c, "%s: %s is an output and cannot be set", fn, fx_var_names[vr[i]]);
            return fmi2Error;
        }
        if (((flags & FX_FLAG_INTEGER) != 0) != integer) {
            FX_ERROR(c, "%s: %s is %s variable", fn, fx_var_names[vr[i]],
                     integer ? "a Real, not an Integer" : "an Integer, not a Real");
            return fmi2Error;
        }
        if ((flags & FX_FLAG_FIXED) && c->d.mode == M_STEP) {
            FX_ERROR(c, "%s: %s is a fixed parameter: it can be set only before "
                     "fmi2ExitInitializationMode", fn, fx_var_names[vr[i]]);
            return fmi2Error;
        }
        if (vr[i] >= FX_VR_P) params_changed = 1;
    }
    if (params_changed && c->d.mode == M_STEP) {
        /* tunable parameters: the new set must pass the rules before it replaces the old */
        memcpy(theta, c->d.vars + FX_VR_P, FX_NP * sizeof(double));
        for (i = 0; i < nvr; i++)
            if (vr[i] >= FX_VR_P) theta[vr[i] - FX_VR_P] = value[i];
        status = fx_validate(c, theta, fn);
        if (status == fmi2Error) {
            FX_ERROR(c, "%s: the new parameter values are refused; the previous ones stay in "
                     "effect", fn);
            return fmi2Error;
        }
    }
    for (i = 0; i < nvr; i++) c->d.vars[vr[i]] = value[i];
    c->eval_valid = 0;
    return status;
}

fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    static const char* fn = "fmi2SetReal";
    FX_ENTER(fn, M_INSTANTIATED | M_INIT | M_STEP);
    if (!fx_check_vrs(c, fn, vr, nvr)) return fmi2Error;
    if (nvr > 0 && !value) {
        FX_ERROR(c, "%s: value is NULL", fn);
        return fmi2Error;
    }
    FX_CALL(c, "fmi2SetReal(nvr = %u)", (unsigned)nvr);
    return fx_set(c, fn, vr, nvr, value, 0);
}

static int fx_n_integer(void) {
    int k, n = 0;
    for (k = 0; k < FX_NV; k++) n += (fx_var_flags[k] & FX_FLAG_INTEGER) != 0;
    return n;
}

static fmi2Status fx_no_variables(fx_inst* c, const char* fn, const char* type, size_t nvr) {
    if (nvr == 0) return fmi2OK;
    FX_ERROR(c, "%s: this FMU has no %s variables", fn, type);
    return fmi2Error;
}

fmi2Status fmi2GetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    static const char* fn = "fmi2GetInteger";
    size_t i;
    FX_ENTER(fn, M_INIT | M_STEP | M_TERMINATED);
    if (!fx_n_integer()) return fx_no_variables(c, fn, "Integer", nvr);
    if (!fx_check_vrs(c, fn, vr, nvr)) return fmi2Error;
    if (nvr > 0 && !value) {
        FX_ERROR(c, "%s: value is NULL", fn);
        return fmi2Error;
    }
    for (i = 0; i < nvr; i++) {
        if (!(fx_var_flags[vr[i]] & FX_FLAG_INTEGER)) {
            FX_ERROR(c, "%s: %s is not an Integer variable", fn, fx_var_names[vr[i]]);
            return fmi2Error;
        }
    }
    for (i = 0; i < nvr; i++) value[i] = (fmi2Integer)c->d.vars[vr[i]];
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    static const char* fn = "fmi2SetInteger";
    double v[FX_NV];
    size_t i;
    FX_ENTER(fn, M_INSTANTIATED | M_INIT | M_STEP);
    if (!fx_n_integer()) return fx_no_variables(c, fn, "Integer", nvr);
    if (!fx_check_vrs(c, fn, vr, nvr)) return fmi2Error;
    if (nvr > 0 && !value) {
        FX_ERROR(c, "%s: value is NULL", fn);
        return fmi2Error;
    }
    if (nvr > FX_NV) {
        FX_ERROR(c, "%s: %u values for %d variables", fn, (unsigned)nvr, FX_NV);
        return fmi2Error;
    }
    FX_CALL(c, "fmi2SetInteger(nvr = %u)", (unsigned)nvr);
    for (i = 0; i < nvr; i++) v[i] = (double)value[i];
    return fx_set(c, fn, vr, nvr, v, 1);
}

fmi2Status fmi2GetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    FX_ENTER("fmi2GetBoolean", M_INIT | M_STEP | M_TERMINATED);
    (void)vr; (void)value;
    return fx_no_variables(c, "fmi2GetBoolean", "Boolean", nvr);
}

fmi2Status fmi2GetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    FX_ENTER("fmi2GetString", M_INIT | M_STEP | M_TERMINATED);
    (void)vr; (void)value;
    return fx_no_variables(c, "fmi2GetString", "String", nvr);
}

fmi2Status fmi2SetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    FX_ENTER("fmi2SetBoolean", M_INSTANTIATED | M_INIT | M_STEP);
    (void)vr; (void)value;
    return fx_no_variables(c, "fmi2SetBoolean", "Boolean", nvr);
}

fmi2Status fmi2SetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    FX_ENTER("fmi2SetString", M_INSTANTIATED | M_INIT | M_STEP);
    (void)vr; (void)value;
    return fx_no_variables(c, "fmi2SetString", "String", nvr);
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
    if (fx_check_theta(c, d->vars + FX_VR_P, fn, 1) == fmi2Error) {
        FX_ERROR(c, "%s: the state's parameters break the rules (see above); the state is "
                 "refused", fn);
        return 0;
    }
    return 1;
}

fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate* FMUstate) {
    fx_snapshot* s;
    FX_ENTER("fmi2GetFMUstate", M_ANY);
    FX_CALL(c, "fmi2GetFMUstate()");
    if (!FMUstate) {
        FX_ERROR(c, "fmi2GetFMUstate: FMUstate is NULL");
        return fmi2Error;
    }
    s = (fx_snapshot*)*FMUstate;
    if (s && !fx_own_state(s)) {
        FX_ERROR(c, "fmi2GetFMUstate: *FMUstate is not NULL and not a state of this FMU");
        return fmi2Error;
    }
    if (!s) {
        s = (fx_snapshot*)c->alloc(1, sizeof(fx_snapshot));
        if (!s) {
            FX_ERROR(c, "fmi2GetFMUstate: out of memory");
            return fmi2Error;
        }
        s->magic = FX_STATE_MAGIC;
        memcpy(s->guid, FX_GUID, sizeof s->guid);
    }
    s->d = c->d;
    *FMUstate = s;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component comp, fmi2FMUstate FMUstate) {
    fx_snapshot* s = (fx_snapshot*)FMUstate;
    FX_ENTER("fmi2SetFMUstate", M_ANY);
    FX_CALL(c, "fmi2SetFMUstate()");
    if (!fx_own_state(s)) {
        FX_ERROR(c, "fmi2SetFMUstate: not a state of this FMU");
        return fmi2Error;
    }
    if (!fx_state_ok(c, "fmi2SetFMUstate", &s->d)) return fmi2Error;
    c->d = s->d;
    c->eval_valid = 0;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate* FMUstate) {
    fx_snapshot* s;
    FX_ENTER("fmi2FreeFMUstate", M_ANY);
    FX_CALL(c, "fmi2FreeFMUstate()");
    if (!FMUstate || !*FMUstate) return fmi2OK;
    s = (fx_snapshot*)*FMUstate;
    if (!fx_own_state(s)) {
        FX_ERROR(c, "fmi2FreeFMUstate: not a state of this FMU");
        return fmi2Error;
    }
    s->magic = 0;
    c->dealloc(s);
    *FMUstate = NULL;
    return fmi2OK;
}

/* Serialized layout (native byte order and double format, i.e. for this platform):
 *   "FXSMCST1" | uint32 len(GUID) | GUID | uint32 NV | uint32 NX | int32 mode |
 *   int32 x_valid | double time | double h_last | double vars[NV] | double x[NX]        */
static size_t fx_serial_size(void) {
    return 8 + 4 + strlen(FX_GUID) + 4 * 4 + 2 * sizeof(double) +
           (FX_NV + FX_NX) * sizeof(double);
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component comp, fmi2FMUstate FMUstate, size_t* size) {
    FX_ENTER("fmi2SerializedFMUstateSize", M_ANY);
    (void)FMUstate;
    if (!size) {
        FX_ERROR(c, "fmi2SerializedFMUstateSize: size is NULL");
        return fmi2Error;
    }
    *size = fx_serial_size();
    return fmi2OK;
}

#define FX_PUT(p, v) (memcpy((p), &(v), sizeof(v)), (p) += sizeof(v))
#define FX_GET(p, v) (memcpy(&(v), (p), sizeof(v)), (p) += sizeof(v))

fmi2Status fmi2SerializeFMUstate(fmi2Component comp, fmi2FMUstate FMUstate,
                                 fmi2Byte serializedState[], size_t size) {
    fx_snapshot* s = (fx_snapshot*)FMUstate;
    char* p = serializedState;
    unsigned int len = (unsigned int)strlen(FX_GUID), nv = FX_NV, nx = FX_NX;
    int mode, x_valid;
    FX_ENTER("fmi2SerializeFMUstate", M_ANY);
    FX_CALL(c, "fmi2SerializeFMUstate(size = %u)", (unsigned)size);
    if (!fx_own_state(s)) {
        FX_ERROR(c, "fmi2SerializeFMUstate: not a state of this FMU");
        return fmi2Error;
    }
    if (!serializedState || size < fx_serial_size()) {
        FX_ERROR(c, "fmi2SerializeFMUstate: buffer of %u bytes given, %u needed",
                 (unsigned)size, (unsigned)fx_serial_size());
        return fmi2Error;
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
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component comp, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate* FMUstate) {
    static const char* fn = "fmi2DeSerializeFMUstate";
    const char* p = serializedState;
    unsigned int len, nv, nx;
    int mode, x_valid;
    fx_data d;
    fx_snapshot* s;
    FX_ENTER(fn, M_ANY);
    FX_CALL(c, "fmi2DeSerializeFMUstate(size = %u)", (unsigned)size);
    if (!FMUstate || !serializedState) {
        FX_ERROR(c, "%s: NULL argument", fn);
        return fmi2Error;
    }
    if (size != fx_serial_size() || memcmp(p, FX_SERIAL_MAGIC, 8) != 0) {
        FX_ERROR(c, "%s: not a serialized state of this FMU (%u bytes, %u expected)", fn,
                 (unsigned)size, (unsigned)fx_serial_size());
        return fmi2Error;
    }
    p += 8;
    FX_GET(p, len);
    if (len != strlen(FX_GUID) || memcmp(p, FX_GUID, len) != 0) {
        FX_ERROR(c, "%s: the state was serialized by another FMU (GUID differs)", fn);
        return fmi2Error;
    }
    p += len;
    FX_GET(p, nv);
    FX_GET(p, nx);
    FX_GET(p, mode);
    FX_GET(p, x_valid);
    if (nv != FX_NV || nx != FX_NX ||
        !(mode == M_INSTANTIATED || mode == M_INIT || mode == M_STEP || mode == M_TERMINATED)) {
        FX_ERROR(c, "%s: corrupt state (sizes %u, %u or mode %d)", fn, nv, nx, mode);
        return fmi2Error;
    }
    memset(&d, 0, sizeof d);
    d.mode = mode;
    d.x_valid = x_valid ? 1 : 0;
    FX_GET(p, d.time);
    FX_GET(p, d.h_last);
    memcpy(d.vars, p, FX_NV * sizeof(double));
    p += FX_NV * sizeof(double);
    memcpy(d.x, p, FX_NX * sizeof(double));
    if (!fx_state_ok(c, fn, &d)) return fmi2Error;
    s = (fx_snapshot*)*FMUstate;
    if (s && !fx_own_state(s)) {
        FX_ERROR(c, "%s: *FMUstate is not NULL and not a state of this FMU", fn);
        return fmi2Error;
    }
    if (!s) {
        s = (fx_snapshot*)c->alloc(1, sizeof(fx_snapshot));
        if (!s) {
            FX_ERROR(c, "%s: out of memory", fn);
            return fmi2Error;
        }
        s->magic = FX_STATE_MAGIC;
        memcpy(s->guid, FX_GUID, sizeof s->guid);
    }
    s->d = d;
    *FMUstate = s;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component comp,
                                        const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    FX_ENTER("fmi2GetDirectionalDerivative", M_ANY);
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown;
    (void)dvUnknown;
    FX_ERROR(c, "fmi2GetDirectionalDerivative: not provided (providesDirectionalDerivative = "
             "false)");
    return fmi2Error;
}

/* ---------------------------------------------------------------------------------------
 * co-simulation */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component comp, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    FX_ENTER("fmi2SetRealInputDerivatives", M_INSTANTIATED | M_INIT | M_STEP);
    (void)vr; (void)order; (void)value;
    if (nvr == 0) return fmi2OK;
    FX_ERROR(c, "fmi2SetRealInputDerivatives: not supported (canInterpolateInputs = false: "
             "inputs are sampled and held over the step)");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component comp, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[]) {
    FX_ENTER("fmi2GetRealOutputDerivatives", M_STEP | M_TERMINATED);
    (void)vr; (void)order; (void)value;
    if (nvr == 0) return fmi2OK;
    FX_ERROR(c, "fmi2GetRealOutputDerivatives: not supported (maxOutputDerivativeOrder = 0)");
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    static const char* fn = "fmi2DoStep";
    double t = currentCommunicationPoint, h = communicationStepSize, tol;
    fmi2Status status;
    FX_ENTER(fn, M_STEP);
    (void)noSetFMUStatePriorToCurrentPoint;
    FX_CALL(c, "fmi2DoStep(currentCommunicationPoint = %.17g, communicationStepSize = %.17g)",
            t, h);
    if (!(h > 0.0) || !isfinite(h)) {
        FX_ERROR(c, "%s: communicationStepSize = %g must be a finite number > 0", fn, h);
        return fmi2Error;
    }
    tol = 1e-9 * (fabs(c->d.time) > 1.0 ? fabs(c->d.time) : 1.0);
    if (!isfinite(t) || fabs(t - c->d.time) > tol) {
        FX_ERROR(c, "%s: currentCommunicationPoint = %.17g, but the FMU is at t = %.17g (the "
                 "previous point plus its step)", fn, t, c->d.time);
        return fmi2Error;
    }
    if (!isfinite(t + h)) {
        FX_ERROR(c, "%s: currentCommunicationPoint + communicationStepSize = %.17g + %.17g "
                 "overflows", fn, t, h);
        return fmi2Error;
    }
    if (!(c->eval_valid && c->eval_h == h)) {
        status = fx_evaluate(c, h, fn);
        if (status != fmi2OK) return status;
    }
    if (!c->next_valid) { /* the state update is a computation of its own (the plant's RK4) */
        fx_report_ctx r = fx_ctx(c, fn);
        char b[32];
        int i;
        status = (fmi2Status)fx_eval_advance(c->d.x, c->d.vars + FX_VR_U, t, h,
                                             c->d.vars + FX_VR_P, c->x_next, fx_report, &r);
        if (status != fmi2OK) return status; /* logged; the state stays at t */
        for (i = 0; i < FX_NX; i++) {
            if (!isfinite(c->x_next[i])) {
                FX_ERROR(c, "%s: the %s's state %s = %s at t = %.17g is not finite (it blew "
                         "up over the step); the step is refused and the state stays at t = "
                         "%.17g", fn, FX_KIND, fx_state_names[i],
                         fx_num(c->x_next[i], b, sizeof b), t + h, t);
                return fmi2Error;
            }
        }
    }
    memcpy(c->d.x, c->x_next, sizeof c->d.x);
    c->d.time = t + h;
    c->d.h_last = h;
    c->eval_valid = 0;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component comp) {
    FX_ENTER("fmi2CancelStep", M_STEP);
    FX_ERROR(c, "fmi2CancelStep: fmi2DoStep never returns fmi2Pending, there is no step to "
             "cancel");
    return fmi2Error;
}

/* The status queries: a kind this FMU does not provide is fmi2Discard (FMI 2.0), logged
 * with that status; a NULL value pointer is the caller's error. */
static fmi2Status fx_no_status(fx_inst* c, const char* fn, const char* what) {
    FX_DISCARD(c, "%s: %s", fn, what);
    return fmi2Discard;
}

static int fx_status_ptr(fx_inst* c, const char* fn, const void* value) {
    if (value) return 1;
    FX_ERROR(c, "%s: value is NULL", fn);
    return 0;
}

fmi2Status fmi2GetStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Status* value) {
    FX_ENTER("fmi2GetStatus", M_STEP | M_TERMINATED);
    (void)s;
    if (!fx_status_ptr(c, "fmi2GetStatus", value)) return fmi2Error;
    return fx_no_status(c, "fmi2GetStatus", "no asynchronous step, no status to report");
}

fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Real* value) {
    FX_ENTER("fmi2GetRealStatus", M_STEP | M_TERMINATED);
    if (!fx_status_ptr(c, "fmi2GetRealStatus", value)) return fmi2Error;
    if (s == fmi2LastSuccessfulTime) {
        *value = c->d.time;
        return fmi2OK;
    }
    return fx_no_status(c, "fmi2GetRealStatus", "only fmi2LastSuccessfulTime is available");
}

fmi2Status fmi2GetIntegerStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Integer* value) {
    FX_ENTER("fmi2GetIntegerStatus", M_STEP | M_TERMINATED);
    (void)s;
    if (!fx_status_ptr(c, "fmi2GetIntegerStatus", value)) return fmi2Error;
    return fx_no_status(c, "fmi2GetIntegerStatus", "no integer status is defined");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Boolean* value) {
    FX_ENTER("fmi2GetBooleanStatus", M_STEP | M_TERMINATED);
    if (!fx_status_ptr(c, "fmi2GetBooleanStatus", value)) return fmi2Error;
    if (s == fmi2Terminated) {
        *value = fmi2False; /* the FMU never asks to stop the simulation */
        return fmi2OK;
    }
    return fx_no_status(c, "fmi2GetBooleanStatus", "only fmi2Terminated is available");
}

fmi2Status fmi2GetStringStatus(fmi2Component comp, const fmi2StatusKind s, fmi2String* value) {
    FX_ENTER("fmi2GetStringStatus", M_STEP | M_TERMINATED);
    (void)s;
    if (!fx_status_ptr(c, "fmi2GetStringStatus", value)) return fmi2Error;
    return fx_no_status(c, "fmi2GetStringStatus", "no asynchronous step, no status to report");
}
