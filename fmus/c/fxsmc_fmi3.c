/* fxsmc_fmi3.c - FMI 3.0 co-simulation interface of the fxsmc FMUs (laws, plant, reference).
 *
 * Written for this project (fmus/ of the fxsmc reproduction). Not compiled on its own: the
 * generated <modelIdentifier>.c defines the component and its tables (as for the FMI 2.0
 * glue, see fxsmc_fmi2.c) plus the FMI 3.0 variable table
 *
 *   FX3_NV          number of FMI 3.0 variables (value references 0 .. FX3_NV - 1)
 *   FX3_N           n, the number of joints (a UInt64 constant of the FMU)
 *   fx3_off[]       first index of the variable's elements in fx_data.vars (-1: n itself,
 *                   -2: time, the independent variable)
 *   fx3_len[]       its number of elements (1 for a scalar)
 *   fx3_type[]      FX3_FLOAT64, FX3_INT32, FX3_ENUM (set and read as Int64), FX3_UINT64
 *
 * and then includes this file. The state machine, the evaluation, the checks and the FMU
 * state are those of the FMI 2.0 FMU (fxsmc_core.c); this file maps FMI 3.0's array
 * variables onto the flat value array (an array is its elements in row-major order, as
 * fmi3GetFloat64 passes them) and gives FMI 3.0's calling forms. Co-simulation only, no
 * event mode, no intermediate update, no clocks; the instance allocates with calloc/free
 * (FMI 3.0 hosts give no allocator).
 */

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"

#define FX_API "fmi3"
#define FX_TOKEN_NAME "instantiationToken"
typedef fmi3ValueReference fx_vr;
#define FX_GLUE_FIELDS                                                                     \
    fmi3LogMessageCallback logger;                                                         \
    fmi3InstanceEnvironment env;

#include "fxsmc_core.c"

#define FX3_FLOAT64 0
#define FX3_INT32 1
#define FX3_ENUM 2
#define FX3_UINT64 3

static const char* const fx3_type_names[4] = {"Float64", "Int32", "Enumeration (Int64)",
                                              "UInt64"};

/* FMI 3.0's logger takes the message as it is (no format) */
static void fx_emit(fx_inst* c, int status, const char* category, const char* message) {
    if (c->logger) c->logger(c->env, (fmi3Status)status, category, message);
}

/* ---------------------------------------------------------------------------------------
 * the array variables onto the flat value array */

/* Check the value references of one typed call and that nValues is their element count. */
static int fx3_check(fx_inst* c, const char* fn, const fmi3ValueReference vr[], size_t nvr,
                     size_t nValues, int type) {
    size_t i, total = 0;
    if (nvr > 0 && !vr) {
        FX_ERROR(c, "%s: valueReferences is NULL", fn);
        return 0;
    }
    for (i = 0; i < nvr; i++) {
        if (vr[i] >= (fmi3ValueReference)FX3_NV) {
            FX_ERROR(c, "%s: value reference %u does not exist (this FMU has 0..%d)", fn,
                     (unsigned)vr[i], FX3_NV - 1);
            return 0;
        }
        if (fx3_type[vr[i]] != type) {
            FX_ERROR(c, "%s: value reference %u is of type %s, not %s", fn, (unsigned)vr[i],
                     fx3_type_names[fx3_type[vr[i]]], fx3_type_names[type]);
            return 0;
        }
        total += (size_t)fx3_len[vr[i]];
    }
    if (total != nValues) {
        FX_ERROR(c, "%s: nValues = %u, but the %u value references have %u elements", fn,
                 (unsigned)nValues, (unsigned)nvr, (unsigned)total);
        return 0;
    }
    return 1;
}

/* Read variables of one type as doubles (the evaluation runs first if an output is read). */
static fmi3Status fx3_get(fx_inst* c, const char* fn, const fmi3ValueReference vr[], size_t nvr,
                          double* out, size_t nValues, int type) {
    int status = FX_ST_OK;
    size_t i, k = 0;
    int j;
    if (!fx3_check(c, fn, vr, nvr, nValues, type)) return fmi3Error;
    if (nValues > 0 && !out) {
        FX_ERROR(c, "%s: values is NULL", fn);
        return fmi3Error;
    }
    if (!c->eval_valid) {
        for (i = 0; i < nvr; i++) {
            if (fx3_off[vr[i]] >= 0 && FX_IS_OUTPUT(fx3_off[vr[i]])) {
                status = fx_evaluate(c, c->d.h_last, fn);
                break;
            }
        }
    }
    for (i = 0; i < nvr; i++) {
        for (j = 0; j < fx3_len[vr[i]]; j++)
            out[k++] = fx3_off[vr[i]] == -1 ? (double)FX3_N
                     : fx3_off[vr[i]] == -2 ? c->d.time : c->d.vars[fx3_off[vr[i]] + j];
    }
    return (fmi3Status)status;
}

/* Set variables of one type (given as doubles) through the core's fx_set. */
static fmi3Status fx3_set(fx_inst* c, const char* fn, const fmi3ValueReference vr[], size_t nvr,
                          const double* value, size_t nValues, int type) {
    fx_vr flat[FX_NV];
    double vals[FX_NV];
    size_t i, k = 0, m = 0;
    int j;
    if (!fx3_check(c, fn, vr, nvr, nValues, type)) return fmi3Error;
    if (nValues > 0 && !value) {
        FX_ERROR(c, "%s: values is NULL", fn);
        return fmi3Error;
    }
    for (i = 0; i < nvr; i++) {
        if (fx3_off[vr[i]] == -2) {
            FX_ERROR(c, "%s: time is the independent variable and cannot be set", fn);
            return fmi3Error;
        }
        if (fx3_off[vr[i]] == -1) { /* n: a constant, which FMI 3.0 never lets be set */
            FX_ERROR(c, "%s: n is a constant (the number of joints, %d, fixed by the build) "
                     "and cannot be set (%.17g given)", fn, FX3_N, value[m]);
            return fmi3Error;
        }
        for (j = 0; j < fx3_len[vr[i]]; j++) {
            if (k == (size_t)FX_NV) {
                FX_ERROR(c, "%s: %u values for %d elements (a value reference given twice?)",
                         fn, (unsigned)nValues, FX_NV);
                return fmi3Error;
            }
            flat[k] = (fx_vr)(fx3_off[vr[i]] + j);
            vals[k++] = value[m++];
        }
    }
    if (k == 0) return fmi3OK;
    return (fmi3Status)fx_set(c, fn, flat, k, vals, type != FX3_FLOAT64);
}

/* ---------------------------------------------------------------------------------------
 * creation and destruction */

const char* fmi3GetVersion(void) { return fmi3Version; }

static fx_inst* fx3_new(const char* fn, fmi3String instanceName, fmi3String token,
                        fmi3Boolean loggingOn, fmi3InstanceEnvironment env,
                        fmi3LogMessageCallback logger) {
    fx_inst tmp, *c;
    const char* name = instanceName ? instanceName : "";
    memset(&tmp, 0, sizeof tmp);
    tmp.name = (char*)name;
    tmp.logger = logger;
    tmp.env = env;
    tmp.log_warnings = 1;
    tmp.alloc = fx_calloc;
    tmp.dealloc = free;
    if (!instanceName || !instanceName[0]) {
        FX_ERROR(&tmp, "%s: instanceName must be a non-empty string", fn);
        return NULL;
    }
    if (!token || strcmp(token, FX_GUID) != 0) {
        FX_ERROR(&tmp, "%s: instantiationToken %s does not match this binary's %s (a "
                 "modelDescription.xml from another build?)", fn, token ? token : "(null)",
                 FX_GUID);
        return NULL;
    }
    c = (fx_inst*)tmp.alloc(1, sizeof(fx_inst));
    if (!c) {
        FX_ERROR(&tmp, "%s: out of memory", fn);
        return NULL;
    }
    *c = tmp;
    c->name = (char*)c->alloc(strlen(name) + 1, 1);
    if (!c->name) {
        FX_ERROR(&tmp, "%s: out of memory", fn);
        c->dealloc(c);
        return NULL;
    }
    strcpy(c->name, name);
    c->log_calls = loggingOn ? 1 : 0;
    fx_defaults(c);
    FX_CALL(c, "%s(instanceName = %s, loggingOn = %d): %s, %d inputs, %d outputs, %d "
            "parameters", fn, name, (int)loggingOn, FX_MODEL, FX_NU, FX_NY, FX_NP);
    return c;
}

fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate) {
    static const char* fn = "fmi3InstantiateCoSimulation";
    fx_inst* c;
    (void)resourcePath; /* the FMU has no resources */
    (void)visible;
    (void)earlyReturnAllowed; /* fmi3DoStep never returns early */
    (void)requiredIntermediateVariables;
    (void)intermediateUpdate;
    if (eventModeUsed) {
        fx_inst tmp;
        memset(&tmp, 0, sizeof tmp);
        tmp.name = (char*)(instanceName ? instanceName : "");
        tmp.logger = logMessage;
        tmp.env = instanceEnvironment;
        FX_ERROR(&tmp, "%s: eventModeUsed = true, but %s has no event mode (hasEventMode = "
                 "false)", fn, FX_MODEL);
        return NULL;
    }
    if (nRequiredIntermediateVariables > 0) {
        fx_inst tmp;
        memset(&tmp, 0, sizeof tmp);
        tmp.name = (char*)(instanceName ? instanceName : "");
        tmp.logger = logMessage;
        tmp.env = instanceEnvironment;
        FX_ERROR(&tmp, "%s: %s provides no intermediate update (providesIntermediateUpdate = "
                 "false)", fn, FX_MODEL);
        return NULL;
    }
    c = fx3_new(fn, instanceName, instantiationToken, loggingOn, instanceEnvironment,
                logMessage);
    return (fmi3Instance)c;
}

static fmi3Instance fx3_not_cs(const char* fn, fmi3String instanceName,
                               fmi3InstanceEnvironment env, fmi3LogMessageCallback logger) {
    fx_inst tmp;
    memset(&tmp, 0, sizeof tmp);
    tmp.name = (char*)(instanceName ? instanceName : "");
    tmp.logger = logger;
    tmp.env = env;
    FX_ERROR(&tmp, "%s: %s is a co-simulation FMU only", fn, FX_MODEL);
    return NULL;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName,
                                          fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    return fx3_not_cs("fmi3InstantiateModelExchange", instanceName, instanceEnvironment,
                      logMessage);
}

fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption) {
    return fx3_not_cs("fmi3InstantiateScheduledExecution", instanceName, instanceEnvironment,
                      logMessage);
}

void fmi3FreeInstance(fmi3Instance instance) {
    fx_inst* c = (fx_inst*)instance;
    if (!c) return;
    FX_CALL(c, "fmi3FreeInstance()");
    fx_free_all_states(c);
    c->dealloc(c->name);
    c->dealloc(c);
}

#define comp instance /* FX_ENTER's argument name */

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    FX_ENTER("fmi3SetDebugLogging", M_ANY);
    return (fmi3Status)fx_set_debug_logging(c, "fmi3SetDebugLogging", loggingOn != 0,
                                            nCategories, categories);
}

/* ---------------------------------------------------------------------------------------
 * initialization, termination, reset */

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    static const char* fn = "fmi3EnterInitializationMode";
    int status;
    FX_ENTER(fn, M_INSTANTIATED);
    (void)toleranceDefined; /* fixed-step components: there is nothing to tolerate */
    (void)tolerance;
    FX_CALL(c, "%s(startTime = %g, stopTimeDefined = %d, stopTime = %g)", fn, startTime,
            (int)stopTimeDefined, stopTime);
    status = fx_setup(c, fn, startTime, stopTimeDefined != 0, stopTime);
    if (status != FX_ST_OK) return (fmi3Status)status;
    c->d.mode = M_INIT;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    FX_ENTER("fmi3ExitInitializationMode", M_INIT);
    FX_CALL(c, "fmi3ExitInitializationMode()");
    return (fmi3Status)fx_exit_init(c, "fmi3ExitInitializationMode");
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    FX_ENTER("fmi3Terminate", M_STEP);
    FX_CALL(c, "fmi3Terminate()");
    c->d.mode = M_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    FX_ENTER("fmi3Reset", M_ANY);
    FX_CALL(c, "fmi3Reset()");
    fx_defaults(c);
    return fmi3OK;
}

/* ---------------------------------------------------------------------------------------
 * variables: Float64 (arrays), Int32 and Enumeration (parameters), UInt64 (n) */

#define FX3_GET_AS(TYPE, KIND, CTYPE, ALLOWED)                                             \
    fmi3Status fmi3Get##TYPE(fmi3Instance instance, const fmi3ValueReference vr[],          \
                             size_t nvr, CTYPE values[], size_t nValues) {                  \
        double buf[FX_NV + 1];                                                              \
        fmi3Status st;                                                                      \
        size_t i;                                                                           \
        FX_ENTER("fmi3Get" #TYPE, ALLOWED);                                                 \
        if (nValues > (size_t)FX_NV + 1) {                                                  \
            FX_ERROR(c, "fmi3Get" #TYPE ": %u values for %d elements", (unsigned)nValues,   \
                     FX_NV + 1);                                                            \
            return fmi3Error;                                                               \
        }                                                                                   \
        st = fx3_get(c, "fmi3Get" #TYPE, vr, nvr, buf, nValues, KIND);                      \
        if (st == fmi3Error) return st;                                                     \
        for (i = 0; i < nValues; i++) values[i] = (CTYPE)buf[i];                            \
        return st;                                                                          \
    }

#define FX3_SET_AS(TYPE, KIND, CTYPE, ALLOWED)                                             \
    fmi3Status fmi3Set##TYPE(fmi3Instance instance, const fmi3ValueReference vr[],          \
                             size_t nvr, const CTYPE values[], size_t nValues) {            \
        double buf[FX_NV + 1];                                                              \
        size_t i;                                                                           \
        FX_ENTER("fmi3Set" #TYPE, ALLOWED);                                                 \
        if (nValues > (size_t)FX_NV + 1) {                                                  \
            FX_ERROR(c, "fmi3Set" #TYPE ": %u values for %d elements", (unsigned)nValues,   \
                     FX_NV + 1);                                                            \
            return fmi3Error;                                                               \
        }                                                                                   \
        if (nValues > 0 && !values) {                                                       \
            FX_ERROR(c, "fmi3Set" #TYPE ": values is NULL");                                \
            return fmi3Error;                                                               \
        }                                                                                   \
        FX_CALL(c, "fmi3Set" #TYPE "(nValueReferences = %u)", (unsigned)nvr);              \
        for (i = 0; i < nValues; i++) buf[i] = (double)values[i];                           \
        return fx3_set(c, "fmi3Set" #TYPE, vr, nvr, buf, nValues, KIND);                    \
    }

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Float64 values[], size_t nValues) {
    static const char* fn = "fmi3GetFloat64";
    fmi3Status st;
    FX_ENTER(fn, M_INIT | M_STEP | M_TERMINATED);
    st = fx3_get(c, fn, vr, nvr, values, nValues, FX3_FLOAT64);
    FX_CALL(c, "fmi3GetFloat64(nValueReferences = %u)", (unsigned)nvr);
    return st;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float64 values[], size_t nValues) {
    static const char* fn = "fmi3SetFloat64";
    FX_ENTER(fn, M_INSTANTIATED | M_INIT | M_STEP);
    FX_CALL(c, "fmi3SetFloat64(nValueReferences = %u)", (unsigned)nvr);
    return fx3_set(c, fn, vr, nvr, values, nValues, FX3_FLOAT64);
}

FX3_GET_AS(Int32, FX3_INT32, fmi3Int32, M_INIT | M_STEP | M_TERMINATED)
FX3_SET_AS(Int32, FX3_INT32, fmi3Int32, M_INSTANTIATED | M_INIT | M_STEP)
FX3_GET_AS(Int64, FX3_ENUM, fmi3Int64, M_INIT | M_STEP | M_TERMINATED)
FX3_SET_AS(Int64, FX3_ENUM, fmi3Int64, M_INSTANTIATED | M_INIT | M_STEP)
/* UInt64: n only, a constant: readable in every state (FMI 3.0 allows fmi3Get in the
   instantiated state; the other types are read from initialization mode on, as in FMI 2.0) */
FX3_GET_AS(UInt64, FX3_UINT64, fmi3UInt64, M_ANY)
FX3_SET_AS(UInt64, FX3_UINT64, fmi3UInt64, M_INSTANTIATED | M_INIT | M_STEP)

/* the types this FMU has no variables of: nothing to get or set */
static fmi3Status fx3_none(fmi3Instance instance, const char* fn, const char* type, size_t nvr) {
    fx_inst* c = (fx_inst*)instance;
    if (!c) return fmi3Error;
    if (nvr == 0) return fmi3OK;
    FX_ERROR(c, "%s: this FMU has no %s variables", fn, type);
    return fmi3Error;
}

#define FX3_NONE(TYPE, CTYPE)                                                               \
    fmi3Status fmi3Get##TYPE(fmi3Instance instance, const fmi3ValueReference vr[],           \
                             size_t nvr, CTYPE values[], size_t nValues) {                   \
        return fx3_none(instance, "fmi3Get" #TYPE, #TYPE, nvr);                              \
    }                                                                                        \
    fmi3Status fmi3Set##TYPE(fmi3Instance instance, const fmi3ValueReference vr[],           \
                             size_t nvr, const CTYPE values[], size_t nValues) {             \
        return fx3_none(instance, "fmi3Set" #TYPE, #TYPE, nvr);                              \
    }

FX3_NONE(Float32, fmi3Float32)
FX3_NONE(Int8, fmi3Int8)
FX3_NONE(UInt8, fmi3UInt8)
FX3_NONE(Int16, fmi3Int16)
FX3_NONE(UInt16, fmi3UInt16)
FX3_NONE(UInt32, fmi3UInt32)
FX3_NONE(Boolean, fmi3Boolean)
FX3_NONE(String, fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues) {
    return fx3_none(instance, "fmi3GetBinary", "Binary", nvr);
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues) {
    return fx3_none(instance, "fmi3SetBinary", "Binary", nvr);
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Clock values[]) {
    return fx3_none(instance, "fmi3GetClock", "Clock", nvr);
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Clock values[]) {
    return fx3_none(instance, "fmi3SetClock", "Clock", nvr);
}

/* ---------------------------------------------------------------------------------------
 * FMU state: the core's snapshot, the same serialized form as the FMI 2.0 FMU's */

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState* FMUState) {
    FX_ENTER("fmi3GetFMUState", M_ANY);
    FX_CALL(c, "fmi3GetFMUState()");
    return (fmi3Status)fx_get_state(c, "fmi3GetFMUState", FMUState);
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    FX_ENTER("fmi3SetFMUState", M_ANY);
    FX_CALL(c, "fmi3SetFMUState()");
    return (fmi3Status)fx_set_state(c, "fmi3SetFMUState", FMUState);
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState* FMUState) {
    FX_ENTER("fmi3FreeFMUState", M_ANY);
    FX_CALL(c, "fmi3FreeFMUState()");
    return (fmi3Status)fx_free_state(c, "fmi3FreeFMUState", FMUState);
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState,
                                      size_t* size) {
    FX_ENTER("fmi3SerializedFMUStateSize", M_ANY);
    return (fmi3Status)fx_serial_size_of(c, "fmi3SerializedFMUStateSize", FMUState, size);
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState,
                                 fmi3Byte serializedState[], size_t size) {
    FX_ENTER("fmi3SerializeFMUState", M_ANY);
    FX_CALL(c, "fmi3SerializeFMUState(size = %u)", (unsigned)size);
    return (fmi3Status)fx_serialize(c, "fmi3SerializeFMUState", FMUState,
                                    (unsigned char*)serializedState, size);
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[],
                                   size_t size, fmi3FMUState* FMUState) {
    FX_ENTER("fmi3DeserializeFMUState", M_ANY);
    FX_CALL(c, "fmi3DeserializeFMUState(size = %u)", (unsigned)size);
    return (fmi3Status)fx_deserialize(c, "fmi3DeserializeFMUState",
                                      (const unsigned char*)serializedState, size, FMUState);
}

/* ---------------------------------------------------------------------------------------
 * co-simulation */

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean* eventHandlingNeeded, fmi3Boolean* terminateSimulation,
                      fmi3Boolean* earlyReturn, fmi3Float64* lastSuccessfulTime) {
    static const char* fn = "fmi3DoStep";
    int status;
    FX_ENTER(fn, M_STEP);
    (void)noSetFMUStatePriorToCurrentPoint;
    FX_CALL(c, "fmi3DoStep(currentCommunicationPoint = %.17g, communicationStepSize = %.17g)",
            currentCommunicationPoint, communicationStepSize);
    status = fx_do_step(c, fn, currentCommunicationPoint, communicationStepSize);
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (earlyReturn) *earlyReturn = fmi3False;
    if (lastSuccessfulTime) *lastSuccessfulTime = c->d.time; /* t + h, or t if refused */
    return (fmi3Status)status;
}

/* ---------------------------------------------------------------------------------------
 * what this FMU does not provide: refused with the reason (any state, NULL-safe) */

#define FX3_REFUSE(why)                                                                     \
    do {                                                                                    \
        fx_inst* c = (fx_inst*)instance;                                                    \
        if (c) FX_ERROR(c, "%s: %s", __func__, why);                                        \
        return fmi3Error;                                                                   \
    } while (0)

#define FX3_NO_EVENTS "not provided (hasEventMode = false: no event mode, no clocks)"
#define FX3_NO_ME "not provided (co-simulation only)"

fmi3Status fmi3EnterEventMode(fmi3Instance instance) { FX3_REFUSE(FX3_NO_EVENTS); }

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    FX3_REFUSE("not needed: without event mode the FMU is in step mode after "
               "fmi3ExitInitializationMode");
}

/* FMI 3.0: "fmi3EnterConfigurationMode must not be called if the FMU contains no structural
   parameter"; this one has none (n is a constant), so the call is refused and changes
   nothing. */
fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    FX3_REFUSE("not allowed: the FMU has no structural parameters (n, the number of joints, "
               "is a constant of the build), and FMI 3.0 has no Configuration Mode then");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    FX3_REFUSE("the FMU is never in configuration mode");
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance,
                                               fmi3ValueReference valueReference,
                                               size_t* nDependencies) {
    FX3_REFUSE("not provided: the dependencies are in modelDescription.xml (ModelStructure)");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[],
                                       fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[],
                                       fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
    FX3_REFUSE("not provided: the dependencies are in modelDescription.xml (ModelStructure)");
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                        size_t nUnknowns, const fmi3ValueReference knowns[],
                                        size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                        fmi3Float64 sensitivity[], size_t nSensitivity) {
    FX3_REFUSE("not provided (providesDirectionalDerivatives = false)");
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                    size_t nUnknowns, const fmi3ValueReference knowns[],
                                    size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                    fmi3Float64 sensitivity[], size_t nSensitivity) {
    FX3_REFUSE("not provided (providesAdjointDerivatives = false)");
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[],
                                  size_t nvr, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[]) {
    FX3_REFUSE(FX3_NO_EVENTS);
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[],
                                   size_t nvr, fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[]) {
    FX3_REFUSE(FX3_NO_EVENTS);
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                               fmi3Float64 shifts[]) {
    FX3_REFUSE(FX3_NO_EVENTS);
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
    FX3_REFUSE(FX3_NO_EVENTS);
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[],
                                  size_t nvr, const fmi3Float64 intervals[]) {
    FX3_REFUSE(FX3_NO_EVENTS);
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[],
                                   size_t nvr, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[]) {
    FX3_REFUSE(FX3_NO_EVENTS);
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                               const fmi3Float64 shifts[]) {
    FX3_REFUSE(FX3_NO_EVENTS);
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    FX3_REFUSE(FX3_NO_EVENTS);
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) { FX3_REFUSE(FX3_NO_EVENTS); }

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean* discreteStatesNeedUpdate,
                                    fmi3Boolean* terminateSimulation,
                                    fmi3Boolean* nominalsOfContinuousStatesChanged,
                                    fmi3Boolean* valuesOfContinuousStatesChanged,
                                    fmi3Boolean* nextEventTimeDefined,
                                    fmi3Float64* nextEventTime) {
    FX3_REFUSE(FX3_NO_EVENTS);
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) { FX3_REFUSE(FX3_NO_ME); }

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance,
                                       fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean* enterEventMode,
                                       fmi3Boolean* terminateSimulation) {
    FX3_REFUSE(FX3_NO_ME);
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) { FX3_REFUSE(FX3_NO_ME); }

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    FX3_REFUSE(FX3_NO_ME);
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates) {
    FX3_REFUSE(FX3_NO_ME);
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[],
                                  size_t nEventIndicators) {
    FX3_REFUSE(FX3_NO_ME);
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    FX3_REFUSE(FX3_NO_ME);
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[],
                                             size_t nContinuousStates) {
    FX3_REFUSE(FX3_NO_ME);
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t* nEventIndicators) {
    FX3_REFUSE(FX3_NO_ME);
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t* nContinuousStates) {
    FX3_REFUSE(FX3_NO_ME);
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference vr[],
                                    size_t nvr, const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues) {
    fx_inst* c = (fx_inst*)instance;
    if (!c) return fmi3Error;
    if (nvr == 0) return fmi3OK;
    FX_ERROR(c, "fmi3GetOutputDerivatives: not supported (maxOutputDerivativeOrder = 0)");
    return fmi3Error;
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    FX3_REFUSE("not provided (co-simulation only)");
}

#undef comp
