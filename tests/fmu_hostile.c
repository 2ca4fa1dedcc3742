/*
 * fmu_hostile.c -- hostile call sequences against a forcestate boom FMU (test program).
 *
 * Compiled by tests/test_fmu_hardening.py with -DFMI=2 or -DFMI=3 and run directly and under
 * valgrind.  Arguments: libA tokenA libB tokenB vr_x1 vr_force1 vr_mass1 vr_fc n_state.
 * FMU B has the same sizes as A but other numbers (so another token).  Each check prints
 * "ok NAME" or "FAIL NAME ..."; the exit code is the number of failures.
 *
 * The state layout the crafted bytes rely on (fs_instance.c's fsi_snap): magic, size,
 * token[48], phase, checked, then the doubles buf[] at byte 64: time, terminated, base
 * mass, g, offload, v_reg, the state (n_state values), the node masses.
 */
#include <dlfcn.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#if FMI == 2
#include "fmi2Functions.h"
typedef fmi2Component inst_t;
typedef fmi2FMUstate state_t;
typedef fmi2ValueReference vr_t;
#define S_OK fmi2OK
#define S_ERROR fmi2Error
#else
#include "fmi3Functions.h"
typedef fmi3Instance inst_t;
typedef fmi3FMUState state_t;
typedef fmi3ValueReference vr_t;
#define S_OK fmi3OK
#define S_ERROR fmi3Error
#endif

static int failures = 0, errors_logged = 0;

static void check(int cond, const char *name, int status)
{
    if (cond) {
        printf("ok %s\n", name);
    } else {
        printf("FAIL %s (status %d)\n", name, status);
        ++failures;
    }
}

#if FMI == 2
static void logger(fmi2ComponentEnvironment e, fmi2String n, fmi2Status s, fmi2String c,
                   fmi2String m, ...)
{
    (void)e; (void)n; (void)c; (void)m;
    if (s == fmi2Error) ++errors_logged;
}
#else
static void logger(fmi3InstanceEnvironment e, fmi3Status s, fmi3String c, fmi3String m)
{
    (void)e; (void)c; (void)m;
    if (s == fmi3Error) ++errors_logged;
}
#endif

/* the FMI functions of one library */
typedef struct {
    void *lib;
    const char *token;
#if FMI == 2
    fmi2InstantiateTYPE *instantiate;
    fmi2FreeInstanceTYPE *free_instance;
    fmi2SetupExperimentTYPE *setup;
    fmi2EnterInitializationModeTYPE *enter_init;
    fmi2ExitInitializationModeTYPE *exit_init;
    fmi2SetRealTYPE *set_real;
    fmi2GetRealTYPE *get_real;
    fmi2DoStepTYPE *do_step;
    fmi2GetFMUstateTYPE *get_state;
    fmi2SetFMUstateTYPE *set_state;
    fmi2FreeFMUstateTYPE *free_state;
    fmi2SerializedFMUstateSizeTYPE *state_size;
    fmi2SerializeFMUstateTYPE *serialize;
    fmi2DeSerializeFMUstateTYPE *deserialize;
    fmi2TerminateTYPE *terminate;
#else
    fmi3InstantiateCoSimulationTYPE *instantiate;
    fmi3FreeInstanceTYPE *free_instance;
    fmi3EnterInitializationModeTYPE *enter_init;
    fmi3ExitInitializationModeTYPE *exit_init;
    fmi3SetFloat64TYPE *set_real;
    fmi3GetFloat64TYPE *get_real;
    fmi3DoStepTYPE *do_step;
    fmi3GetFMUStateTYPE *get_state;
    fmi3SetFMUStateTYPE *set_state;
    fmi3FreeFMUStateTYPE *free_state;
    fmi3SerializedFMUStateSizeTYPE *state_size;
    fmi3SerializeFMUStateTYPE *serialize;
    fmi3DeserializeFMUStateTYPE *deserialize;
    fmi3TerminateTYPE *terminate;
#endif
} api;

static int load(api *a, const char *path, const char *token)
{
    a->lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    a->token = token;
    if (!a->lib) return 0;
#if FMI == 2
#define SYM(field, name) a->field = (name##TYPE *)dlsym(a->lib, #name)
    SYM(instantiate, fmi2Instantiate); SYM(free_instance, fmi2FreeInstance);
    SYM(setup, fmi2SetupExperiment); SYM(enter_init, fmi2EnterInitializationMode);
    SYM(exit_init, fmi2ExitInitializationMode); SYM(set_real, fmi2SetReal);
    SYM(get_real, fmi2GetReal); SYM(do_step, fmi2DoStep); SYM(get_state, fmi2GetFMUstate);
    SYM(set_state, fmi2SetFMUstate); SYM(free_state, fmi2FreeFMUstate);
    SYM(state_size, fmi2SerializedFMUstateSize); SYM(serialize, fmi2SerializeFMUstate);
    SYM(deserialize, fmi2DeSerializeFMUstate); SYM(terminate, fmi2Terminate);
#else
#define SYM(field, name) a->field = (name##TYPE *)dlsym(a->lib, #name)
    SYM(instantiate, fmi3InstantiateCoSimulation); SYM(free_instance, fmi3FreeInstance);
    SYM(enter_init, fmi3EnterInitializationMode); SYM(exit_init, fmi3ExitInitializationMode);
    SYM(set_real, fmi3SetFloat64); SYM(get_real, fmi3GetFloat64); SYM(do_step, fmi3DoStep);
    SYM(get_state, fmi3GetFMUState); SYM(set_state, fmi3SetFMUState);
    SYM(free_state, fmi3FreeFMUState); SYM(state_size, fmi3SerializedFMUStateSize);
    SYM(serialize, fmi3SerializeFMUState); SYM(deserialize, fmi3DeserializeFMUState);
    SYM(terminate, fmi3Terminate);
#endif
    return a->instantiate && a->free_instance && a->deserialize && a->terminate;
}

#if FMI == 2
static fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
#endif

static inst_t start(const api *a)
{
#if FMI == 2
    inst_t c = a->instantiate("h", fmi2CoSimulation, a->token, "", &callbacks, fmi2False,
                              fmi2False);
    if (!c) return NULL;
    a->setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
    a->enter_init(c);
#else
    inst_t c = a->instantiate("h", a->token, "", fmi3False, fmi3False, fmi3False, fmi3False,
                              NULL, 0, NULL, logger, NULL);
    if (!c) return NULL;
    a->enter_init(c, fmi3False, 0.0, 0.0, fmi3False, 0.0);
#endif
    a->exit_init(c);
    return c;
}

static int set1(const api *a, inst_t c, vr_t vr, double v)
{
#if FMI == 2
    return a->set_real(c, &vr, 1, &v);
#else
    return a->set_real(c, &vr, 1, &v, 1);
#endif
}

static int get1(const api *a, inst_t c, vr_t vr, double *v)
{
#if FMI == 2
    return a->get_real(c, &vr, 1, v);
#else
    return a->get_real(c, &vr, 1, v, 1);
#endif
}

static int step(const api *a, inst_t c, double t, double h)
{
#if FMI == 2
    return a->do_step(c, t, h, fmi2True);
#else
    fmi3Boolean ev, term, early;
    fmi3Float64 last;
    return a->do_step(c, t, h, fmi3True, &ev, &term, &early, &last);
#endif
}

#if FMI == 3
/* the importer's side of an early return: ask for it on the third call */
static int updates = 0;
static void update(fmi3InstanceEnvironment env, fmi3Float64 t, fmi3Boolean set_requested,
                   fmi3Boolean get_allowed, fmi3Boolean step_finished, fmi3Boolean can_return,
                   fmi3Boolean *early_requested, fmi3Float64 *early_time)
{
    (void)env; (void)set_requested; (void)get_allowed; (void)step_finished;
    ++updates;
    *early_requested = (updates == 3 && can_return) ? fmi3True : fmi3False;
    *early_time = t;
}

static void early_return(const api *a, const char *lib_path)
{
    fmi3InstantiateCoSimulationTYPE *inst_cs = a->instantiate;
    fmi3Boolean ev, term, early = fmi3False;
    fmi3Float64 last = -1.0;
    int st;
    fmi3Instance c = inst_cs("e", a->token, "", fmi3False, fmi3False, fmi3False, fmi3True, NULL,
                             0, NULL, logger, update);
    (void)lib_path;
    a->enter_init(c, fmi3False, 0.0, 0.0, fmi3False, 0.0);
    a->exit_init(c);
    st = a->do_step(c, 0.0, 10.0, fmi3True, &ev, &term, &early, &last);
    check(st == fmi3OK && early == fmi3True && updates == 3, "doStep returns early on request",
          st);
    /* 1e-4 s sub-steps: the third poll is after 3 * 4096 of them */
    check(fabs(last - 3 * 4096 * 1e-4) < 1e-9, "early return at the time reached", 0);
    st = a->do_step(c, last, 1e-3, fmi3True, &ev, &term, &early, &last);
    check(st == fmi3OK && early == fmi3False, "doStep from the early-return time", st);
    a->terminate(c);
    a->free_instance(c);
    /* without earlyReturnAllowed the callback is never called */
    updates = 0;
    c = inst_cs("e", a->token, "", fmi3False, fmi3False, fmi3False, fmi3False, NULL, 0, NULL,
                logger, update);
    a->enter_init(c, fmi3False, 0.0, 0.0, fmi3False, 0.0);
    a->exit_init(c);
    st = a->do_step(c, 0.0, 2.0, fmi3True, &ev, &term, &early, &last);
    check(st == fmi3OK && early == fmi3False && updates == 0 && fabs(last - 2.0) < 1e-12,
          "no early return unless allowed", st);
    a->terminate(c);
    a->free_instance(c);
}
#endif

/* a call that must be refused with Error and an error message */
#define REFUSED(expr, name)                                         \
    do {                                                            \
        int before_ = errors_logged, st_ = (expr);                  \
        check(st_ == S_ERROR && errors_logged > before_, name, st_); \
    } while (0)

int main(int argc, char **argv)
{
    api A, B;
    inst_t a, b, gone;
    state_t sa = NULL, sb = NULL, s2 = NULL;
    size_t n = 0;
    char *bytes, *bad;
    double x0, x1, t, v;
    const double nan = NAN;
    int st, ns;
    vr_t vr_x, vr_f, vr_m, vr_fc;
    if (argc != 10) return 100;
    if (!load(&A, argv[1], argv[2]) || !load(&B, argv[3], argv[4])) return 101;
    vr_x = (vr_t)atoi(argv[5]);
    vr_f = (vr_t)atoi(argv[6]);
    vr_m = (vr_t)atoi(argv[7]);
    vr_fc = (vr_t)atoi(argv[8]);
    ns = atoi(argv[9]);

    /* double free, free of NULL, calls after free (detected: the handle is not live) */
    gone = start(&A);
    check(gone != NULL, "instantiate", 0);
    A.terminate(gone);
    A.free_instance(gone);
    A.free_instance(gone);
    A.free_instance(NULL);
    check(step(&A, gone, 0.0, 1e-3) == S_ERROR, "doStep after free", 0);
    check(get1(&A, gone, vr_x, &v) == S_ERROR, "getReal after free", 0);
    check(set1(&A, gone, vr_f, 1.0) == S_ERROR, "setReal after free", 0);
    check(A.terminate(gone) == S_ERROR, "terminate after free", 0);
    check(step(&A, NULL, 0.0, 1e-3) == S_ERROR, "doStep on NULL", 0);

    a = start(&A);
    b = start(&B);
    check(a && b, "instantiate two FMUs", 0);
    /* a handle of B is not an instance of A */
    check(step(&A, b, 0.0, 1e-3) == S_ERROR, "doStep of A on B's instance", 0);

    /* setReal with NaN and values outside the sign limits */
    REFUSED(set1(&A, a, vr_f, nan), "setReal force NaN");
    REFUSED(set1(&A, a, vr_m, nan), "setReal mass NaN");
    REFUSED(set1(&A, a, vr_m, -1.0), "setReal mass -1");
    REFUSED(set1(&A, a, vr_fc, -1.0), "setReal coulomb fc -1");
    REFUSED(set1(&A, a, vr_fc, nan), "setReal coulomb fc NaN");
    REFUSED(set1(&A, a, vr_f, INFINITY), "setReal force inf");

    /* steps that cannot be sub-stepped, and non-finite ones */
    check(set1(&A, a, vr_f, 1.0) == S_OK, "setReal force 1", 0);
    check(step(&A, a, 0.0, 1e-3) == S_OK, "doStep", 0);
    get1(&A, a, vr_x, &x0);
    REFUSED(step(&A, a, 1e-3, 1e20), "doStep 1e20 s");
    REFUSED(step(&A, a, 1e-3, 1e300), "doStep 1e300 s");
    REFUSED(step(&A, a, 1e-3, INFINITY), "doStep inf");
    REFUSED(step(&A, a, 1e-3, nan), "doStep NaN");
    REFUSED(step(&A, a, 1e-3, -1.0), "doStep -1 s");
    REFUSED(step(&A, a, nan, 1e-3), "doStep at t NaN");
    get1(&A, a, vr_x, &x1);
    check(x1 == x0, "refused steps leave the state", 0);
    check(step(&A, a, 1e-3, 1e-3) == S_OK, "doStep after refused steps", 0);

    /* FMU states: another FMU's, crafted bytes */
    check(A.get_state(a, &sa) == S_OK, "getFMUstate", 0);
    check(B.get_state(b, &sb) == S_OK, "getFMUstate of B", 0);
    REFUSED(A.set_state(a, sb), "setFMUstate from another FMU");
    REFUSED(A.free_state(a, &sb), "freeFMUstate of another FMU's state");
    check(sb != NULL && B.free_state(b, &sb) == S_OK && sb == NULL, "B frees its state", 0);
    REFUSED(A.set_state(a, NULL), "setFMUstate NULL");
    check(A.state_size(a, sa, &n) == S_OK && n > 64, "serializedFMUstateSize", 0);
    bytes = (char *)malloc(n);
    bad = (char *)malloc(n);
    check(A.serialize(a, sa, bytes, n) == S_OK, "serializeFMUstate", 0);
    REFUSED(A.serialize(a, sa, bytes, n - 1), "serializeFMUstate into a short buffer");
    check(A.deserialize(a, bytes, n, &s2) == S_OK, "deserialize own bytes", 0);
    check(A.set_state(a, s2) == S_OK, "setFMUstate of own bytes", 0);
    check(A.free_state(a, &s2) == S_OK && s2 == NULL, "freeFMUstate", 0);
    REFUSED(A.deserialize(a, bytes, n - 1, &s2), "deserialize short bytes");
#define CRAFT(code, name)                                                   \
    do {                                                                    \
        memcpy(bad, bytes, n);                                              \
        code;                                                               \
        REFUSED(A.deserialize(a, bad, n, &s2), name);                       \
        check(s2 == NULL, name " (no state made)", 0);                      \
    } while (0)
#define DBL(k) (*(double *)(bad + 64 + 8 * (k)))
    CRAFT(*(int *)(bad + 56) = 99, "state with phase 99");
    CRAFT(*(int *)(bad + 56) = -1, "state with phase -1");
    CRAFT(DBL(6 + ns) = -1.0, "state with mass -1");
    CRAFT(DBL(6 + ns) = 0.0, "state with mass 0");
    CRAFT(DBL(6 + ns) = nan, "state with mass NaN");
    CRAFT(DBL(6) = nan, "state with x NaN");
    CRAFT(DBL(6 + ns - 1) = INFINITY, "state with v inf");
    CRAFT(DBL(0) = INFINITY, "state with time inf");
    CRAFT(DBL(1) = 7.0, "state with terminated 7");
    CRAFT(DBL(4) = 2.0, "state with offload 2");
    CRAFT(DBL(3) = nan, "state with g NaN");
    CRAFT(bad[9] ^= 1, "state with another token");
    CRAFT(*(unsigned *)bad ^= 1u, "state with another magic");
    CRAFT(*(unsigned *)(bad + 4) += 1u, "state with another size");
    /* a crafted state made into a snapshot must be refused by setFMUstate as well */
    check(A.deserialize(a, bytes, n, &s2) == S_OK, "deserialize again", 0);
    memcpy(bad, bytes, n);
    *(int *)(bad + 56) = 99;
    memcpy(s2, bad, n); /* overwrite the snapshot's memory the way a host bug would */
    REFUSED(A.set_state(a, s2), "setFMUstate of a tampered snapshot");
    memcpy(s2, bytes, n);
    check(A.free_state(a, &s2) == S_OK, "free the snapshot", 0);

    /* the instance still works after everything refused */
    get1(&A, a, vr_x, &x0);
    t = 2e-3;
    st = step(&A, a, t, 1e-3);
    check(st == S_OK, "doStep after refused states", st);
    get1(&A, a, vr_x, &x1);
    check(isfinite(x1), "finite x after refused states", 0);

#if FMI == 3
    early_return(&A, argv[1]);
#endif
    free(bytes);
    free(bad);
    A.free_state(a, &sa);
    A.terminate(a);
    B.terminate(b);
    A.free_instance(a);
    B.free_instance(b);
    A.free_instance(a);
    dlclose(A.lib);
    dlclose(B.lib);
    printf("failures %d\n", failures);
    return failures;
}
