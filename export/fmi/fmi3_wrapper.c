/*
 * fmi3_wrapper.c -- the FMI 3.0 functions (Co-Simulation and Model Exchange) of a boom FMU.
 *
 * Plumbing only, as fmi2_wrapper.c: every call goes to fs_instance.c.  Every function of
 * the standard is defined (the binary must provide them all); what a boom has no use for
 * (clocks, integer / string / binary variables, configuration mode, scheduled execution,
 * directional derivatives) answers fmi3Error with a message, or fmi3OK for an empty request.
 */
#include <string.h>

#include "fmi3Functions.h"
#include "fs_instance.h"

typedef struct {
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
    fmi3IntermediateUpdateCallback update; /* set when early return is allowed */
    fsi_instance *inst;
} fmi3_env;

/* Between sub-steps of a long doStep: tell the importer the time reached; it may ask for an
 * early return (Ctrl-C, or an event elsewhere). */
static int fmi3_poll(void *env, double t, double *stop_at)
{
    const fmi3_env *e = (const fmi3_env *)env;
    fmi3Boolean requested = fmi3False;
    fmi3Float64 when = t;
    e->update(e->env, t, fmi3False, fmi3False, fmi3True, fmi3True, &requested, &when);
    *stop_at = when;
    return requested == fmi3True;
}

static void fmi3_log(void *env, const char *name, int status, const char *category,
                     const char *message)
{
    const fmi3_env *e = (const fmi3_env *)env;
    (void)name;
    if (e && e->log) e->log(e->env, (fmi3Status)status, category, message);
}

#define INST(c) (((fmi3_env *)(c))->inst)
/* a live instance of this FMU: not NULL, not freed, not another library's (the registry
 * compares pointer values only, so a freed handle is never read) */
#define LIVE(c) ((c) != NULL && fsi_handle_live(c))
#define CHECK(c)                   \
    do {                           \
        if (!(c)) return fmi3Error; \
    } while (0)

static fmi3Instance instantiate(fmi3String name, fmi3String token, int kind,
                                fmi3Boolean loggingOn, fmi3InstanceEnvironment env,
                                fmi3LogMessageCallback log)
{
    fmi3_env *e = (fmi3_env *)calloc(1, sizeof(fmi3_env));
    if (!e) {
        if (log) log(env, fmi3Fatal, "logStatusFatal", "instantiate: out of memory");
        return NULL;
    }
    e->env = env;
    e->log = log;
    e->inst = fsi_new(name, kind, token, fmi3_log, e, loggingOn, NULL, NULL);
    if (!e->inst) {
        free(e);
        return NULL;
    }
    if (!fsi_handle_add(e)) {
        if (log) log(env, fmi3Error, "logStatusError", "instantiate: too many live instances");
        fsi_free(e->inst);
        free(e);
        return NULL;
    }
    return e;
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[])
{
    (void)nCategories;
    (void)categories;
    CHECK(LIVE(instance));
    fsi_set_logging(INST(instance), loggingOn);
    return fmi3OK;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage)
{
    (void)resourcePath;
    (void)visible;
    return instantiate(instanceName, instantiationToken, FSI_ME, loggingOn, instanceEnvironment,
                       logMessage);
}

fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate)
{
    fmi3_env *e;
    (void)resourcePath;
    (void)visible;
    (void)eventModeUsed;
    (void)requiredIntermediateVariables;
    (void)nRequiredIntermediateVariables;
    e = (fmi3_env *)instantiate(instanceName, instantiationToken, FSI_CS, loggingOn,
                                instanceEnvironment, logMessage);
    if (e && earlyReturnAllowed && intermediateUpdate) {
        e->update = intermediateUpdate;
        fsi_set_poll(e->inst, fmi3_poll, e);
    }
    return e;
}

fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption)
{
    (void)instanceName;
    (void)instantiationToken;
    (void)resourcePath;
    (void)visible;
    (void)loggingOn;
    (void)clockUpdate;
    (void)lockPreemption;
    (void)unlockPreemption;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "instantiate: this FMU does not provide Scheduled Execution");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance)
{
    fmi3_env *e = (fmi3_env *)instance;
    /* a second free, or a pointer that is not a live instance, is ignored: freeing it
     * would abort the host */
    if (!e || !fsi_handle_remove(e)) return;
    fsi_free(e->inst);
    free(e);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    int st;
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    CHECK(LIVE(instance));
    st = fsi_setup(INST(instance), startTime);
    if (st != FSI_OK) return (fmi3Status)st;
    return (fmi3Status)fsi_enter_initialization(INST(instance));
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    CHECK(LIVE(instance));
    return (fmi3Status)fsi_exit_initialization(INST(instance));
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance)
{
    CHECK(LIVE(instance));
    return (fmi3Status)fsi_enter_event_mode(INST(instance));
}

fmi3Status fmi3Terminate(fmi3Instance instance)
{
    CHECK(LIVE(instance));
    return (fmi3Status)fsi_terminate(INST(instance));
}

fmi3Status fmi3Reset(fmi3Instance instance)
{
    CHECK(LIVE(instance));
    return (fmi3Status)fsi_reset(INST(instance));
}

/* ------------------------------------------------------------------ get and set */

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Float64 values[], size_t nValues)
{
    size_t i;
    int st, worst = fmi3OK;
    CHECK(LIVE(instance));
    if (nValues != nValueReferences)
        return (fmi3Status)fsi_error(INST(instance), "getFloat64",
                                     "every variable is a scalar: nValues must equal "
                                     "nValueReferences");
    for (i = 0; i < nValueReferences; ++i) {
        st = fsi_get_real(INST(instance), valueReferences[i], &values[i]);
        if (st > worst) worst = st;
        if (st > fmi3Warning) return (fmi3Status)st;
    }
    return (fmi3Status)worst;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Float64 values[], size_t nValues)
{
    size_t i;
    int st, worst = fmi3OK;
    CHECK(LIVE(instance));
    if (nValues != nValueReferences)
        return (fmi3Status)fsi_error(INST(instance), "setFloat64",
                                     "every variable is a scalar: nValues must equal "
                                     "nValueReferences");
    for (i = 0; i < nValueReferences; ++i) {
        st = fsi_set_real(INST(instance), valueReferences[i], values[i]);
        if (st > worst) worst = st;
    }
    return (fmi3Status)worst;
}

static fmi3Status no_vars(fmi3Instance instance, const char *fn, size_t nvr)
{
    CHECK(LIVE(instance));
    if (nvr == 0) return fmi3OK;
    return (fmi3Status)fsi_error(INST(instance), fn, "the boom has no variables of this type");
}

#define NO_GET(NAME, TYPE)                                                                  \
    fmi3Status fmi3Get##NAME(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, \
                             TYPE values[], size_t nValues)                                 \
    {                                                                                       \
        (void)vr;                                                                           \
        (void)values;                                                                       \
        (void)nValues;                                                                      \
        return no_vars(instance, "get" #NAME, nvr);                                         \
    }
#define NO_SET(NAME, TYPE)                                                                  \
    fmi3Status fmi3Set##NAME(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, \
                             const TYPE values[], size_t nValues)                           \
    {                                                                                       \
        (void)vr;                                                                           \
        (void)values;                                                                       \
        (void)nValues;                                                                      \
        return no_vars(instance, "set" #NAME, nvr);                                         \
    }

NO_GET(Float32, fmi3Float32)
NO_GET(Int8, fmi3Int8)
NO_GET(UInt8, fmi3UInt8)
NO_GET(Int16, fmi3Int16)
NO_GET(UInt16, fmi3UInt16)
NO_GET(Int32, fmi3Int32)
NO_GET(UInt32, fmi3UInt32)
NO_GET(Int64, fmi3Int64)
NO_GET(UInt64, fmi3UInt64)
NO_GET(Boolean, fmi3Boolean)
NO_GET(String, fmi3String)
NO_SET(Float32, fmi3Float32)
NO_SET(Int8, fmi3Int8)
NO_SET(UInt8, fmi3UInt8)
NO_SET(Int16, fmi3Int16)
NO_SET(UInt16, fmi3UInt16)
NO_SET(Int32, fmi3Int32)
NO_SET(UInt32, fmi3UInt32)
NO_SET(Int64, fmi3Int64)
NO_SET(UInt64, fmi3UInt64)
NO_SET(Boolean, fmi3Boolean)
NO_SET(String, fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, size_t valueSizes[], fmi3Binary values[],
                         size_t nValues)
{
    (void)valueReferences;
    (void)valueSizes;
    (void)values;
    (void)nValues;
    return no_vars(instance, "getBinary", nValueReferences);
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, const size_t valueSizes[],
                         const fmi3Binary values[], size_t nValues)
{
    (void)valueReferences;
    (void)valueSizes;
    (void)values;
    (void)nValues;
    return no_vars(instance, "setBinary", nValueReferences);
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, fmi3Clock values[])
{
    (void)valueReferences;
    (void)values;
    return no_vars(instance, "getClock", nValueReferences);
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, const fmi3Clock values[])
{
    (void)valueReferences;
    (void)values;
    return no_vars(instance, "setClock", nValueReferences);
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance,
                                               fmi3ValueReference valueReference,
                                               size_t *nDependencies)
{
    (void)valueReference;
    (void)nDependencies;
    CHECK(LIVE(instance));
    return (fmi3Status)fsi_error(INST(instance), "getNumberOfVariableDependencies",
                                 "not provided (providesPerElementDependencies=\"false\")");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[],
                                       fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[],
                                       fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies)
{
    (void)dependent;
    (void)elementIndicesOfDependent;
    (void)independents;
    (void)elementIndicesOfIndependents;
    (void)dependencyKinds;
    (void)nDependencies;
    CHECK(LIVE(instance));
    return (fmi3Status)fsi_error(INST(instance), "getVariableDependencies",
                                 "not provided (providesPerElementDependencies=\"false\")");
}

/* ------------------------------------------------------------------- FMU state */

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    CHECK(LIVE(instance) && FMUState);
    return (fmi3Status)fsi_get_snapshot(INST(instance), FMUState);
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState)
{
    CHECK(LIVE(instance));
    return (fmi3Status)fsi_set_snapshot(INST(instance), FMUState);
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    CHECK(LIVE(instance));
    return (fmi3Status)fsi_free_snapshot(INST(instance), FMUState);
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size)
{
    (void)FMUState;
    CHECK(LIVE(instance) && size);
    *size = fsi_snapshot_size(INST(instance));
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState,
                                 fmi3Byte serializedState[], size_t size)
{
    CHECK(LIVE(instance));
    return (fmi3Status)fsi_serialize(INST(instance), FMUState, (char *)serializedState, size);
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[],
                                   size_t size, fmi3FMUState *FMUState)
{
    CHECK(LIVE(instance) && FMUState);
    return (fmi3Status)fsi_deserialize(INST(instance), (const char *)serializedState, size,
                                       FMUState);
}

static fmi3Status not_provided(fmi3Instance instance, const char *fn)
{
    CHECK(LIVE(instance));
    return (fmi3Status)fsi_error(INST(instance), fn, "not provided by this FMU");
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                        size_t nUnknowns, const fmi3ValueReference knowns[],
                                        size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                        fmi3Float64 sensitivity[], size_t nSensitivity)
{
    (void)unknowns;
    (void)nUnknowns;
    (void)knowns;
    (void)nKnowns;
    (void)seed;
    (void)nSeed;
    (void)sensitivity;
    (void)nSensitivity;
    return not_provided(instance, "getDirectionalDerivative");
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                    size_t nUnknowns, const fmi3ValueReference knowns[],
                                    size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                    fmi3Float64 sensitivity[], size_t nSensitivity)
{
    (void)unknowns;
    (void)nUnknowns;
    (void)knowns;
    (void)nKnowns;
    (void)seed;
    (void)nSeed;
    (void)sensitivity;
    (void)nSensitivity;
    return not_provided(instance, "getAdjointDerivative");
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance)
{
    return not_provided(instance, "enterConfigurationMode (no structural parameters)");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance)
{
    return not_provided(instance, "exitConfigurationMode (no structural parameters)");
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[])
{
    (void)valueReferences;
    (void)intervals;
    (void)qualifiers;
    return no_vars(instance, "getIntervalDecimal", nValueReferences);
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance,
                                   const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, fmi3UInt64 counters[],
                                   fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[])
{
    (void)valueReferences;
    (void)counters;
    (void)resolutions;
    (void)qualifiers;
    return no_vars(instance, "getIntervalFraction", nValueReferences);
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, fmi3Float64 shifts[])
{
    (void)valueReferences;
    (void)shifts;
    return no_vars(instance, "getShiftDecimal", nValueReferences);
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, fmi3UInt64 counters[],
                                fmi3UInt64 resolutions[])
{
    (void)valueReferences;
    (void)counters;
    (void)resolutions;
    return no_vars(instance, "getShiftFraction", nValueReferences);
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, const fmi3Float64 intervals[])
{
    (void)valueReferences;
    (void)intervals;
    return no_vars(instance, "setIntervalDecimal", nValueReferences);
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance,
                                   const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[])
{
    (void)valueReferences;
    (void)counters;
    (void)resolutions;
    return no_vars(instance, "setIntervalFraction", nValueReferences);
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, const fmi3Float64 shifts[])
{
    (void)valueReferences;
    (void)shifts;
    return no_vars(instance, "setShiftDecimal", nValueReferences);
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, const fmi3UInt64 counters[],
                                const fmi3UInt64 resolutions[])
{
    (void)valueReferences;
    (void)counters;
    (void)resolutions;
    return no_vars(instance, "setShiftFraction", nValueReferences);
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance)
{
    CHECK(LIVE(instance));
    return fmi3OK;
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged,
                                    fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime)
{
    int changed = 0, st = FSI_OK;
    CHECK(LIVE(instance));
    st = fsi_check_phase(INST(instance), "updateDiscreteStates",
                         FSI_IN(FSI_EVENT) | FSI_IN(FSI_STEP));
    if (st != FSI_OK) return (fmi3Status)st;
    if (fsi_kind(INST(instance)) == FSI_ME) st = fsi_update_modes(INST(instance), &changed);
    if (discreteStatesNeedUpdate) *discreteStatesNeedUpdate = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (nominalsOfContinuousStatesChanged) *nominalsOfContinuousStatesChanged = fmi3False;
    if (valuesOfContinuousStatesChanged) *valuesOfContinuousStatesChanged = fmi3False;
    if (nextEventTimeDefined) *nextEventTimeDefined = fmi3False;
    if (nextEventTime) *nextEventTime = 0.0;
    return (fmi3Status)st;
}

/* -------------------------------------------------------------- Model Exchange */

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance)
{
    CHECK(LIVE(instance));
    return (fmi3Status)fsi_enter_continuous_mode(INST(instance));
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance,
                                       fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode,
                                       fmi3Boolean *terminateSimulation)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    CHECK(LIVE(instance) && enterEventMode && terminateSimulation);
    *enterEventMode = fmi3False;
    *terminateSimulation = fmi3False;
    return fmi3OK;
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time)
{
    CHECK(LIVE(instance));
    return (fmi3Status)fsi_set_time(INST(instance), time);
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates)
{
    CHECK(LIVE(instance) && continuousStates);
    return (fmi3Status)fsi_set_states(INST(instance), continuousStates, nContinuousStates);
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates)
{
    CHECK(LIVE(instance) && derivatives);
    return (fmi3Status)fsi_get_derivatives(INST(instance), derivatives, nContinuousStates);
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[],
                                  size_t nEventIndicators)
{
    CHECK(LIVE(instance));
    return (fmi3Status)fsi_get_event_indicators(INST(instance), eventIndicators,
                                                nEventIndicators);
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[],
                                   size_t nContinuousStates)
{
    CHECK(LIVE(instance) && continuousStates);
    return (fmi3Status)fsi_get_states(INST(instance), continuousStates, nContinuousStates);
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[],
                                             size_t nContinuousStates)
{
    CHECK(LIVE(instance) && nominals);
    return (fmi3Status)fsi_get_nominals(INST(instance), nominals, nContinuousStates);
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators)
{
    CHECK(LIVE(instance) && nEventIndicators);
    *nEventIndicators = (size_t)fsi_n_event();
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates)
{
    CHECK(LIVE(instance) && nContinuousStates);
    *nContinuousStates = (size_t)fsi_n_state();
    return fmi3OK;
}

/* ---------------------------------------------------------------- Co-Simulation */

fmi3Status fmi3EnterStepMode(fmi3Instance instance)
{
    CHECK(LIVE(instance));
    return (fmi3Status)fsi_enter_step_mode(INST(instance));
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 orders[],
                                    fmi3Float64 values[], size_t nValues)
{
    (void)valueReferences;
    (void)orders;
    (void)values;
    (void)nValues;
    CHECK(LIVE(instance));
    if (nValueReferences == 0) return fmi3OK;
    return (fmi3Status)fsi_error(INST(instance), "getOutputDerivatives",
                                 "not provided (maxOutputDerivativeOrder=\"0\")");
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime)
{
    int terminated = 0, st;
    double last = 0.0;
    (void)noSetFMUStatePriorToCurrentPoint;
    CHECK(LIVE(instance));
    st = fsi_do_step(INST(instance), currentCommunicationPoint, communicationStepSize,
                     &terminated, &last);
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (earlyReturn) *earlyReturn = fsi_returned_early(INST(instance)) ? fmi3True : fmi3False;
    if (terminateSimulation) *terminateSimulation = terminated ? fmi3True : fmi3False;
    if (lastSuccessfulTime) *lastSuccessfulTime = last;
    return (fmi3Status)st;
}

/* ------------------------------------------------------------ Scheduled Execution */

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime)
{
    (void)clockReference;
    (void)activationTime;
    return not_provided(instance, "activateModelPartition");
}
