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
 * and then includes this file, which includes the version-independent core (fxsmc_core.c:
 * state, checks, evaluation, step, FMU state; shared with the FMI 3.0 glue fxsmc_fmi3.c)
 * and wraps it in the fmi2* functions. The FMU is a single translation unit in which only the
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

#define FX_API "fmi2"
#define FX_TOKEN_NAME "GUID"
typedef fmi2ValueReference fx_vr;
#define FX_GLUE_FIELDS                                                                     \
    fmi2CallbackLogger logger;                                                             \
    fmi2ComponentEnvironment env;

#include "fxsmc_core.c"

/* FMI 2.0's logger takes a printf format: the text is passed with '%' doubled */
static void fx_emit(fx_inst* c, int status, const char* category, const char* message) {
    char esc[2 * FX_LOG_LEN];
    size_t i, j;
    if (!c->logger) return;
    for (i = 0, j = 0; message[i] && j + 2 < sizeof esc; i++) {
        if (message[i] == '%') esc[j++] = '%';
        esc[j++] = message[i];
    }
    esc[j] = 0;
    c->logger(c->env, c->name, (fmi2Status)status, category, esc);
}

/* ---------------------------------------------------------------------------------------
 * creation and destruction */

const char* fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char* fmi2GetVersion(void) { return fmi2Version; }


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
    fx_free_all_states(c);
    dealloc = c->dealloc;
    dealloc(c->name);
    dealloc(c);
}

fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    FX_ENTER("fmi2SetDebugLogging", M_ANY);
    return (fmi2Status)fx_set_debug_logging(c, "fmi2SetDebugLogging", loggingOn != 0,
                                            nCategories, categories);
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
    return (fmi2Status)fx_setup(c, "fmi2SetupExperiment", startTime, stopTimeDefined != 0,
                                stopTime);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp) {
    FX_ENTER("fmi2EnterInitializationMode", M_INSTANTIATED);
    FX_CALL(c, "fmi2EnterInitializationMode()");
    c->d.mode = M_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp) {
    FX_ENTER("fmi2ExitInitializationMode", M_INIT);
    FX_CALL(c, "fmi2ExitInitializationMode()");
    return (fmi2Status)fx_exit_init(c, "fmi2ExitInitializationMode");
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


fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate* FMUstate) {
    FX_ENTER("fmi2GetFMUstate", M_ANY);
    FX_CALL(c, "fmi2GetFMUstate()");
    return (fmi2Status)fx_get_state(c, "fmi2GetFMUstate", FMUstate);
}

fmi2Status fmi2SetFMUstate(fmi2Component comp, fmi2FMUstate FMUstate) {
    FX_ENTER("fmi2SetFMUstate", M_ANY);
    FX_CALL(c, "fmi2SetFMUstate()");
    return (fmi2Status)fx_set_state(c, "fmi2SetFMUstate", FMUstate);
}

fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate* FMUstate) {
    FX_ENTER("fmi2FreeFMUstate", M_ANY);
    FX_CALL(c, "fmi2FreeFMUstate()");
    return (fmi2Status)fx_free_state(c, "fmi2FreeFMUstate", FMUstate);
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component comp, fmi2FMUstate FMUstate, size_t* size) {
    FX_ENTER("fmi2SerializedFMUstateSize", M_ANY);
    return (fmi2Status)fx_serial_size_of(c, "fmi2SerializedFMUstateSize", FMUstate, size);
}

fmi2Status fmi2SerializeFMUstate(fmi2Component comp, fmi2FMUstate FMUstate,
                                 fmi2Byte serializedState[], size_t size) {
    FX_ENTER("fmi2SerializeFMUstate", M_ANY);
    FX_CALL(c, "fmi2SerializeFMUstate(size = %u)", (unsigned)size);
    return (fmi2Status)fx_serialize(c, "fmi2SerializeFMUstate", FMUstate,
                                    (unsigned char*)serializedState, size);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component comp, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate* FMUstate) {
    FX_ENTER("fmi2DeSerializeFMUstate", M_ANY);
    FX_CALL(c, "fmi2DeSerializeFMUstate(size = %u)", (unsigned)size);
    return (fmi2Status)fx_deserialize(c, "fmi2DeSerializeFMUstate",
                                      (const unsigned char*)serializedState, size, FMUstate);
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
    FX_ENTER("fmi2DoStep", M_STEP);
    (void)noSetFMUStatePriorToCurrentPoint;
    FX_CALL(c, "fmi2DoStep(currentCommunicationPoint = %.17g, communicationStepSize = %.17g)",
            currentCommunicationPoint, communicationStepSize);
    return (fmi2Status)fx_do_step(c, "fmi2DoStep", currentCommunicationPoint,
                                  communicationStepSize);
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
