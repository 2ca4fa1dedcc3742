/*
 * fmi2_wrapper.c -- the FMI 2.0 functions (Co-Simulation and Model Exchange) of a boom FMU.
 *
 * Plumbing only: every call is translated to fs_instance.c, which holds the instance and
 * calls the physics core (boom_core.c).  The FMI headers are the standard's, taken from the
 * importing tool (FMPy ships them); only the fmi2* functions are exported from the shared
 * library (the build uses -fvisibility=hidden and FMI2_Export marks these).
 */
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fs_instance.h"

/* the environment's callbacks, kept with the instance for the logger */
typedef struct {
    fmi2CallbackFunctions cb;
    fsi_instance *inst;
} fmi2_env;

static void fmi2_log(void *env, const char *name, int status, const char *category,
                     const char *message)
{
    const fmi2CallbackFunctions *cb = (const fmi2CallbackFunctions *)env;
    char fmt[1300];
    size_t i, k = 0;
    if (!cb || !cb->logger) return;
    /* The message is passed as the format string with '%' doubled, and no variadic
     * arguments: a printf-style logger prints it unchanged, and a logger that cannot read
     * variadic arguments (a ctypes callback without a formatting proxy) still gets the text. */
    for (i = 0; message[i] && k + 2 < sizeof fmt; ++i) {
        if (message[i] == '%') fmt[k++] = '%';
        fmt[k++] = message[i];
    }
    fmt[k] = '\0';
    cb->logger(cb->componentEnvironment, name, (fmi2Status)status, category, fmt);
}

#define INST(c) (((fmi2_env *)(c))->inst)
/* a live instance of this FMU: not NULL, not freed, not another library's (the registry
 * compares pointer values only, so a freed handle is never read) */
#define LIVE(c) ((c) != NULL && fsi_handle_live(c))
#define CHECK(c)                   \
    do {                           \
        if (!(c)) return fmi2Error; \
    } while (0)

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    (void)nCategories;
    (void)categories;
    CHECK(LIVE(c));
    fsi_set_logging(INST(c), loggingOn);
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn)
{
    fmi2_env *env;
    fsi_calloc_fn alloc;
    fsi_free_fn release;
    (void)fmuResourceLocation;
    (void)visible;
    if (!functions || !functions->allocateMemory || !functions->freeMemory) return NULL;
    alloc = functions->allocateMemory;
    release = functions->freeMemory;
    env = (fmi2_env *)alloc(1, sizeof(fmi2_env));
    if (!env) return NULL;
    env->cb = *functions;
    env->inst = fsi_new(instanceName, fmuType == fmi2ModelExchange ? FSI_ME : FSI_CS, fmuGUID,
                        fmi2_log, &env->cb, loggingOn, alloc, release);
    if (!env->inst) {
        release(env);
        return NULL;
    }
    if (!fsi_handle_add(env)) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Error,
                              "logStatusError", "instantiate: too many live instances");
        fsi_free(env->inst);
        release(env);
        return NULL;
    }
    return env;
}

void fmi2FreeInstance(fmi2Component c)
{
    fmi2_env *env = (fmi2_env *)c;
    /* a second free, or a pointer that is not a live instance, is ignored: freeing it
     * would abort the host */
    if (!env || !fsi_handle_remove(env)) return;
    fsi_free(env->inst);
    env->cb.freeMemory(env);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    CHECK(LIVE(c));
    return (fmi2Status)fsi_setup(INST(c), startTime);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    CHECK(LIVE(c));
    return (fmi2Status)fsi_enter_initialization(INST(c));
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    CHECK(LIVE(c));
    return (fmi2Status)fsi_exit_initialization(INST(c));
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    CHECK(LIVE(c));
    return (fmi2Status)fsi_terminate(INST(c));
}

fmi2Status fmi2Reset(fmi2Component c)
{
    CHECK(LIVE(c));
    return (fmi2Status)fsi_reset(INST(c));
}

/* ------------------------------------------------------------------ get and set */

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[])
{
    size_t i;
    int st, worst = fmi2OK;
    CHECK(LIVE(c));
    for (i = 0; i < nvr; ++i) {
        st = fsi_get_real(INST(c), vr[i], &value[i]);
        if (st > worst) worst = st;
        if (st > fmi2Warning) return (fmi2Status)st;
    }
    return (fmi2Status)worst;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[])
{
    size_t i;
    int st, worst = fmi2OK;
    CHECK(LIVE(c));
    for (i = 0; i < nvr; ++i) {
        st = fsi_set_real(INST(c), vr[i], value[i]);
        if (st > worst) worst = st;
    }
    return (fmi2Status)worst;
}

static fmi2Status no_vars(fmi2Component c, const char *fn, size_t nvr)
{
    CHECK(LIVE(c));
    if (nvr == 0) return fmi2OK;
    return (fmi2Status)fsi_error(INST(c), fn, "the boom has no variables of this type");
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[])
{
    (void)vr;
    (void)value;
    return no_vars(c, "getInteger", nvr);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[])
{
    (void)vr;
    (void)value;
    return no_vars(c, "getBoolean", nvr);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[])
{
    (void)vr;
    (void)value;
    return no_vars(c, "getString", nvr);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[])
{
    (void)vr;
    (void)value;
    return no_vars(c, "setInteger", nvr);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[])
{
    (void)vr;
    (void)value;
    return no_vars(c, "setBoolean", nvr);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[])
{
    (void)vr;
    (void)value;
    return no_vars(c, "setString", nvr);
}

/* ------------------------------------------------------------------- FMU state */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    CHECK(LIVE(c) && FMUstate);
    return (fmi2Status)fsi_get_snapshot(INST(c), FMUstate);
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    CHECK(LIVE(c));
    return (fmi2Status)fsi_set_snapshot(INST(c), FMUstate);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    CHECK(LIVE(c));
    return (fmi2Status)fsi_free_snapshot(INST(c), FMUstate);
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    (void)FMUstate;
    CHECK(LIVE(c) && size);
    *size = fsi_snapshot_size(INST(c));
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte bytes[],
                                 size_t size)
{
    CHECK(LIVE(c));
    return (fmi2Status)fsi_serialize(INST(c), FMUstate, bytes, size);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate *FMUstate)
{
    CHECK(LIVE(c) && FMUstate);
    return (fmi2Status)fsi_deserialize(INST(c), serializedState, size, FMUstate);
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[])
{
    (void)vUnknown_ref;
    (void)nUnknown;
    (void)vKnown_ref;
    (void)nKnown;
    (void)dvKnown;
    (void)dvUnknown;
    CHECK(LIVE(c));
    return (fmi2Status)fsi_error(INST(c), "getDirectionalDerivative",
                                 "not provided (providesDirectionalDerivative=\"false\")");
}

/* -------------------------------------------------------------- Model Exchange */

fmi2Status fmi2EnterEventMode(fmi2Component c)
{
    CHECK(LIVE(c));
    return (fmi2Status)fsi_enter_event_mode(INST(c));
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info)
{
    int changed = 0, st;
    CHECK(LIVE(c) && info);
    st = fsi_check_phase(INST(c), "newDiscreteStates", FSI_IN(FSI_EVENT));
    if (st != FSI_OK) return (fmi2Status)st;
    st = fsi_update_modes(INST(c), &changed);
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = fmi2False;
    info->nextEventTimeDefined = fmi2False;
    info->nextEventTime = 0.0;
    return (fmi2Status)st;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c)
{
    CHECK(LIVE(c));
    return (fmi2Status)fsi_enter_continuous_mode(INST(c));
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    CHECK(LIVE(c) && enterEventMode && terminateSimulation);
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time)
{
    CHECK(LIVE(c));
    return (fmi2Status)fsi_set_time(INST(c), time);
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx)
{
    CHECK(LIVE(c) && x);
    return (fmi2Status)fsi_set_states(INST(c), x, nx);
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx)
{
    CHECK(LIVE(c) && derivatives);
    return (fmi2Status)fsi_get_derivatives(INST(c), derivatives, nx);
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni)
{
    CHECK(LIVE(c));
    return (fmi2Status)fsi_get_event_indicators(INST(c), eventIndicators, ni);
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx)
{
    CHECK(LIVE(c) && x);
    return (fmi2Status)fsi_get_states(INST(c), x, nx);
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx)
{
    CHECK(LIVE(c) && x_nominal);
    return (fmi2Status)fsi_get_nominals(INST(c), x_nominal, nx);
}

/* ---------------------------------------------------------------- Co-Simulation */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    size_t i;
    int st, worst = fmi2OK;
    CHECK(LIVE(c));
    for (i = 0; i < nvr; ++i) {
        st = fsi_set_input_derivative(INST(c), vr[i], order[i], value[i]);
        if (st > worst) worst = st;
    }
    return (fmi2Status)worst;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[], fmi2Real value[])
{
    (void)vr;
    (void)order;
    (void)value;
    CHECK(LIVE(c));
    if (nvr == 0) return fmi2OK;
    return (fmi2Status)fsi_error(INST(c), "getRealOutputDerivatives",
                                 "not provided (maxOutputDerivativeOrder=\"0\")");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    int terminated;
    double last;
    (void)noSetFMUStatePriorToCurrentPoint;
    CHECK(LIVE(c));
    return (fmi2Status)fsi_do_step(INST(c), currentCommunicationPoint, communicationStepSize,
                                   &terminated, &last);
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    CHECK(LIVE(c));
    return (fmi2Status)fsi_error(INST(c), "cancelStep", "doStep never runs asynchronously");
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    CHECK(LIVE(c) && value);
    if (s == fmi2DoStepStatus) {
        *value = fsi_terminated(INST(c)) ? fmi2Discard : fmi2OK;
        return fmi2OK;
    }
    return (fmi2Status)fsi_error(INST(c), "getStatus", "only fmi2DoStepStatus is provided");
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    CHECK(LIVE(c) && value);
    if (s == fmi2LastSuccessfulTime) {
        *value = fsi_time(INST(c));
        return fmi2OK;
    }
    return (fmi2Status)fsi_error(INST(c), "getRealStatus",
                                 "only fmi2LastSuccessfulTime is provided");
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    (void)s;
    (void)value;
    CHECK(LIVE(c));
    return (fmi2Status)fsi_error(INST(c), "getIntegerStatus", "no integer status is provided");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    CHECK(LIVE(c) && value);
    if (s == fmi2Terminated) {
        *value = fsi_terminated(INST(c)) ? fmi2True : fmi2False;
        return fmi2OK;
    }
    return (fmi2Status)fsi_error(INST(c), "getBooleanStatus", "only fmi2Terminated is provided");
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    (void)s;
    (void)value;
    CHECK(LIVE(c));
    return (fmi2Status)fsi_error(INST(c), "getStringStatus", "no string status is provided");
}
