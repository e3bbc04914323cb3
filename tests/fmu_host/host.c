/* host.c - a minimal FMI 2.0 co-simulation master in C, for the tests.
 *
 * It proves that an fxsmc FMU runs where there is no Python: it dlopen()s the FMU's
 * binary, resolves the fmi2 functions, and drives one instance through
 *   fmi2Instantiate, fmi2SetupExperiment, fmi2EnterInitializationMode, fmi2SetReal,
 *   fmi2ExitInitializationMode, (fmi2SetReal, fmi2GetReal, fmi2DoStep)*, fmi2GetFMUstate,
 *   fmi2SetFMUstate, fmi2Terminate, fmi2FreeInstance
 * following the FMU's step convention (set the inputs at t_k, read the outputs, step).
 *
 * usage: host LIB GUID NIN VR_IN0 NOUT VR_OUT0 STEPS H  < inputs  > outputs
 *   stdin:  NIN numbers for initialization, then NIN numbers per step
 *   stdout: NOUT numbers per step (%.17g), the outputs read at t_k
 *   The last step is repeated after restoring the FMU state saved before it, and must
 *   give the same outputs (checked here; exit 4 if not).
 * exit: 0 ok, 1 usage, 2 cannot load, 3 an FMI call failed, 4 state round trip differs
 */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    va_list ap;
    (void)env;
    fprintf(stderr, "[%s] %s (%d): ", category, name, (int)status);
    va_start(ap, message);
    vfprintf(stderr, message, ap);
    va_end(ap);
    fputc('\n', stderr);
}

static void* get(void* lib, const char* name) {
    void* f = dlsym(lib, name);
    if (!f) {
        fprintf(stderr, "host: %s not exported\n", name);
        exit(2);
    }
    return f;
}

#define CHECK(call)                                                                        \
    do {                                                                                   \
        fmi2Status st_ = (call);                                                           \
        if (st_ > fmi2Warning) {                                                           \
            fprintf(stderr, "host: %s returned %d\n", #call, (int)st_);                    \
            return 3;                                                                      \
        }                                                                                  \
    } while (0)

static int read_values(double* v, int n) {
    int i;
    for (i = 0; i < n; i++)
        if (scanf("%lf", &v[i]) != 1) return 0;
    return 1;
}

int main(int argc, char** argv) {
    void* lib;
    fmi2CallbackFunctions cb;
    fmi2Component c;
    fmi2FMUstate state = NULL;
    fmi2ValueReference *vr_in, *vr_out;
    double *u, *y, *y_again, h, t = 0.0;
    int nin, nout, steps, k, i;
    fmi2InstantiateTYPE* instantiate;
    fmi2SetupExperimentTYPE* setup;
    fmi2EnterInitializationModeTYPE* enter;
    fmi2ExitInitializationModeTYPE* exit_init;
    fmi2SetRealTYPE* set_real;
    fmi2GetRealTYPE* get_real;
    fmi2DoStepTYPE* do_step;
    fmi2GetFMUstateTYPE* get_state;
    fmi2SetFMUstateTYPE* set_state;
    fmi2FreeFMUstateTYPE* free_state;
    fmi2TerminateTYPE* terminate;
    fmi2FreeInstanceTYPE* free_instance;

    if (argc != 9) {
        fprintf(stderr, "usage: host LIB GUID NIN VR_IN0 NOUT VR_OUT0 STEPS H\n");
        return 1;
    }
    nin = atoi(argv[3]);
    nout = atoi(argv[5]);
    steps = atoi(argv[7]);
    h = atof(argv[8]);
    lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "host: %s\n", dlerror());
        return 2;
    }
    instantiate = (fmi2InstantiateTYPE*)get(lib, "fmi2Instantiate");
    setup = (fmi2SetupExperimentTYPE*)get(lib, "fmi2SetupExperiment");
    enter = (fmi2EnterInitializationModeTYPE*)get(lib, "fmi2EnterInitializationMode");
    exit_init = (fmi2ExitInitializationModeTYPE*)get(lib, "fmi2ExitInitializationMode");
    set_real = (fmi2SetRealTYPE*)get(lib, "fmi2SetReal");
    get_real = (fmi2GetRealTYPE*)get(lib, "fmi2GetReal");
    do_step = (fmi2DoStepTYPE*)get(lib, "fmi2DoStep");
    get_state = (fmi2GetFMUstateTYPE*)get(lib, "fmi2GetFMUstate");
    set_state = (fmi2SetFMUstateTYPE*)get(lib, "fmi2SetFMUstate");
    free_state = (fmi2FreeFMUstateTYPE*)get(lib, "fmi2FreeFMUstate");
    terminate = (fmi2TerminateTYPE*)get(lib, "fmi2Terminate");
    free_instance = (fmi2FreeInstanceTYPE*)get(lib, "fmi2FreeInstance");

    vr_in = calloc((size_t)nin, sizeof *vr_in);
    vr_out = calloc((size_t)nout, sizeof *vr_out);
    u = calloc((size_t)nin, sizeof *u);
    y = calloc((size_t)nout, sizeof *y);
    y_again = calloc((size_t)nout, sizeof *y_again);
    for (i = 0; i < nin; i++) vr_in[i] = (fmi2ValueReference)(atoi(argv[4]) + i);
    for (i = 0; i < nout; i++) vr_out[i] = (fmi2ValueReference)(atoi(argv[6]) + i);

    cb.logger = logger;
    cb.allocateMemory = calloc;
    cb.freeMemory = free;
    cb.stepFinished = NULL;
    cb.componentEnvironment = NULL;
    c = instantiate("host", fmi2CoSimulation, argv[2], "", &cb, fmi2False, fmi2False);
    if (!c) {
        fprintf(stderr, "host: fmi2Instantiate returned NULL\n");
        return 3;
    }
    CHECK(setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    CHECK(enter(c));
    if (!read_values(u, nin)) return 1;
    CHECK(set_real(c, vr_in, (size_t)nin, u));
    CHECK(exit_init(c));
    for (k = 0; k < steps; k++) {
        if (!read_values(u, nin)) return 1;
        if (k == steps - 1) CHECK(get_state(c, &state));
        CHECK(set_real(c, vr_in, (size_t)nin, u));
        CHECK(get_real(c, vr_out, (size_t)nout, y));
        CHECK(do_step(c, t, h, fmi2True));
        for (i = 0; i < nout; i++) printf(i ? " %.17g" : "%.17g", y[i]);
        printf("\n");
        t = (k + 1) * h;
    }
    if (state) { /* repeat the last step from the saved state */
        CHECK(set_state(c, state));
        CHECK(set_real(c, vr_in, (size_t)nin, u));
        CHECK(get_real(c, vr_out, (size_t)nout, y_again));
        if (memcmp(y, y_again, (size_t)nout * sizeof *y) != 0) {
            fprintf(stderr, "host: the restored FMU state gives other outputs\n");
            return 4;
        }
        CHECK(free_state(c, &state));
    }
    CHECK(terminate(c));
    free_instance(c);
    dlclose(lib);
    free(vr_in);
    free(vr_out);
    free(u);
    free(y);
    free(y_again);
    return 0;
}
