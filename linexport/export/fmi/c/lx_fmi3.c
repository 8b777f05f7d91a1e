/*
 * linexport's FMI 3.0 layer: model exchange and co-simulation in one binary (ISO C99).
 * The entry points are the standard's; everything else is static (lx_core.h) or prefixed by the model
 * identifier (the CasADi-generated equations).  Every variable is Float64; the accessors of the other types
 * accept empty requests and refuse anything else.  No clocks, no scheduled execution.
 */
#include "fmi3Functions.h"
#include "lx_core.h"

typedef struct {
    void *env;
    fmi3LogMessageCallback log;
} lx_fmi3_env;

typedef struct {
    lx_instance *core;
    lx_fmi3_env env;
} lx_fmi3;

#define CORE(c) (((lx_fmi3 *)(c))->core)

static void lx_fmi3_logger(void *env, const char *instance, lx_status status, const char *category,
                           const char *message) {
    lx_fmi3_env *e = (lx_fmi3_env *)env;
    (void)instance;
    if (e->log) e->log(e->env, (fmi3Status)status, category, message);
}

static fmi3Status lx_fmi3_status(lx_status s) { return (fmi3Status)s; }

static fmi3Instance lx_fmi3_new(fmi3String instanceName, fmi3String instantiationToken, int is_cs,
                                fmi3Boolean loggingOn, fmi3InstanceEnvironment environment,
                                fmi3LogMessageCallback logMessage) {
    lx_fmi3 *f;
    if (!instanceName) return NULL;
    if (!instantiationToken || strcmp(instantiationToken, LX_TOKEN) != 0) {
        if (logMessage) logMessage(environment, fmi3Error, "logStatusError", "wrong instantiationToken");
        return NULL;
    }
    f = (lx_fmi3 *)calloc(1, sizeof(lx_fmi3));
    if (!f) return NULL;
    f->env.env = environment;
    f->env.log = logMessage;
    f->core = lx_new(instanceName, is_cs, loggingOn, &f->env, lx_fmi3_logger);
    if (!f->core) { free(f); return NULL; }
    return f;
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    (void)nCategories; (void)categories;
    if (!c) return fmi3Error;
    CORE(c)->logging = loggingOn;
    return fmi3OK;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)resourcePath; (void)visible;
    return lx_fmi3_new(instanceName, instantiationToken, 0, loggingOn, instanceEnvironment, logMessage);
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)resourcePath; (void)visible; (void)eventModeUsed; (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables; (void)nRequiredIntermediateVariables; (void)intermediateUpdate;
    return lx_fmi3_new(instanceName, instantiationToken, 1, loggingOn, instanceEnvironment, logMessage);
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible,
                                               fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage,
                                               fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    if (logMessage) logMessage(instanceEnvironment, fmi3Error, "logStatusError", "no scheduled execution");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance c) {
    if (!c) return;
    lx_free(CORE(c));
    free(c);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    if (!c) return fmi3Error;
    CORE(c)->s.time = startTime;
    CORE(c)->s.mode = LX_INITIALIZATION;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance c) {
    if (!c) return fmi3Error;
    CORE(c)->s.mode = CORE(c)->is_cs ? LX_STEP : LX_EVENT;
    return lx_fmi3_status(lx_evaluate(CORE(c)));
}

fmi3Status fmi3EnterEventMode(fmi3Instance c) {
    if (!c) return fmi3Error;
    CORE(c)->s.mode = LX_EVENT;
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance c) {
    if (!c) return fmi3Error;
    CORE(c)->s.mode = LX_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance c) {
    if (!c) return fmi3Error;
    lx_reset(CORE(c));
    return fmi3OK;
}

fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 values[],
                          size_t nValues) {
    size_t i;
    lx_status st;
    if (!c || nValues != nvr || (nvr && (!vr || !values))) return fmi3Error;
    for (i = 0; i < nvr; i++)
        if ((st = lx_get(CORE(c), vr[i], 1, &values[i])) != LX_OK) return lx_fmi3_status(st);
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 values[],
                          size_t nValues) {
    size_t i;
    lx_status st;
    if (!c || nValues != nvr || (nvr && (!vr || !values))) return fmi3Error;
    for (i = 0; i < nvr; i++)
        if ((st = lx_set(CORE(c), vr[i], values[i])) != LX_OK) return lx_fmi3_status(st);
    return fmi3OK;
}

static fmi3Status lx_fmi3_none(fmi3Instance c, size_t nvr, const char *type) {
    if (!c) return fmi3Error;
    if (nvr == 0) return fmi3OK;
    lx_log(CORE(c), LX_ERROR, "logStatusError", "this FMU has no %s variables", type);
    return fmi3Error;
}

#define LX_NO_GET(T, TYPE) \
    fmi3Status fmi3Get##T(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, TYPE values[], \
                          size_t nValues) { \
        (void)vr; (void)values; (void)nValues; return lx_fmi3_none(c, nvr, #T); \
    }
#define LX_NO_SET(T, TYPE) \
    fmi3Status fmi3Set##T(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const TYPE values[], \
                          size_t nValues) { \
        (void)vr; (void)values; (void)nValues; return lx_fmi3_none(c, nvr, #T); \
    }
LX_NO_GET(Float32, fmi3Float32)
LX_NO_GET(Int8, fmi3Int8)
LX_NO_GET(UInt8, fmi3UInt8)
LX_NO_GET(Int16, fmi3Int16)
LX_NO_GET(UInt16, fmi3UInt16)
LX_NO_GET(Int32, fmi3Int32)
LX_NO_GET(UInt32, fmi3UInt32)
LX_NO_GET(Int64, fmi3Int64)
LX_NO_GET(UInt64, fmi3UInt64)
LX_NO_GET(Boolean, fmi3Boolean)
LX_NO_GET(String, fmi3String)
LX_NO_SET(Float32, fmi3Float32)
LX_NO_SET(Int8, fmi3Int8)
LX_NO_SET(UInt8, fmi3UInt8)
LX_NO_SET(Int16, fmi3Int16)
LX_NO_SET(UInt16, fmi3UInt16)
LX_NO_SET(Int32, fmi3Int32)
LX_NO_SET(UInt32, fmi3UInt32)
LX_NO_SET(Int64, fmi3Int64)
LX_NO_SET(UInt64, fmi3UInt64)
LX_NO_SET(Boolean, fmi3Boolean)
LX_NO_SET(String, fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, size_t valueSizes[],
                         fmi3Binary values[], size_t nValues) {
    (void)vr; (void)valueSizes; (void)values; (void)nValues; return lx_fmi3_none(c, nvr, "Binary");
}
fmi3Status fmi3SetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const size_t valueSizes[],
                         const fmi3Binary values[], size_t nValues) {
    (void)vr; (void)valueSizes; (void)values; (void)nValues; return lx_fmi3_none(c, nvr, "Binary");
}
fmi3Status fmi3GetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Clock values[]) {
    (void)vr; (void)values; return lx_fmi3_none(c, nvr, "Clock");
}
fmi3Status fmi3SetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Clock values[]) {
    (void)vr; (void)values; return lx_fmi3_none(c, nvr, "Clock");
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance c, fmi3ValueReference vr, size_t *n) {
    (void)vr; (void)n;
    if (c) lx_log(CORE(c), LX_ERROR, "logStatusError", "variable dependencies are in the model description");
    return fmi3Error;
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance c, fmi3ValueReference dependent, size_t elementIndices[],
                                       fmi3ValueReference independents[], size_t elementIndicesIndependents[],
                                       fmi3DependencyKind dependencyKinds[], size_t nDependencies) {
    (void)dependent; (void)elementIndices; (void)independents; (void)elementIndicesIndependents;
    (void)dependencyKinds; (void)nDependencies;
    if (c) lx_log(CORE(c), LX_ERROR, "logStatusError", "variable dependencies are in the model description");
    return fmi3Error;
}

fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState *state) {
    if (!c || !state) return fmi3Error;
    *state = lx_snapshot_get(CORE(c), (lx_snapshot *)*state);
    return *state ? fmi3OK : fmi3Error;
}

fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState state) {
    if (!c) return fmi3Error;
    return lx_fmi3_status(lx_snapshot_set(CORE(c), (const lx_snapshot *)state));
}

fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState *state) {
    if (!c || !state) return fmi3Error;
    free(*state);
    *state = NULL;
    return fmi3OK;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance c, fmi3FMUState state, size_t *size) {
    (void)state;
    if (!c || !size) return fmi3Error;
    *size = lx_serialized_size();
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance c, fmi3FMUState state, fmi3Byte serializedState[], size_t size) {
    if (!c || !state || size != lx_serialized_size()) return fmi3Error;
    memcpy(serializedState, state, size);
    return fmi3OK;
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance c, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *state) {
    lx_snapshot s;
    lx_status st;
    if (!c || !state) return fmi3Error;
    if ((st = lx_deserialize(CORE(c), (const unsigned char *)serializedState, size, &s)) != LX_OK)
        return lx_fmi3_status(st);
    *state = lx_snapshot_get(CORE(c), NULL);
    if (!*state) return fmi3Error;
    *(lx_snapshot *)*state = s;
    return fmi3OK;
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance c, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                        size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    if (!c || nSeed != nKnowns || nSensitivity != nUnknowns) return fmi3Error;
    return lx_fmi3_status(lx_directional(CORE(c), unknowns, nUnknowns, knowns, nKnowns, seed, sensitivity));
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance c, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                    size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity;
    (void)nSensitivity;
    if (c) lx_log(CORE(c), LX_ERROR, "logStatusError", "adjoint derivatives are not provided");
    return fmi3Error;
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance c) { (void)c; return fmi3Error; }
fmi3Status fmi3ExitConfigurationMode(fmi3Instance c) { (void)c; return fmi3Error; }

fmi3Status fmi3GetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                  fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[]) {
    (void)vr; (void)intervals; (void)qualifiers; return lx_fmi3_none(c, nvr, "Clock");
}
fmi3Status fmi3GetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                   fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[]) {
    (void)vr; (void)counters; (void)resolutions; (void)qualifiers; return lx_fmi3_none(c, nvr, "Clock");
}
fmi3Status fmi3GetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 shifts[]) {
    (void)vr; (void)shifts; return lx_fmi3_none(c, nvr, "Clock");
}
fmi3Status fmi3GetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3UInt64 counters[],
                                fmi3UInt64 resolutions[]) {
    (void)vr; (void)counters; (void)resolutions; return lx_fmi3_none(c, nvr, "Clock");
}
fmi3Status fmi3SetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                  const fmi3Float64 intervals[]) {
    (void)vr; (void)intervals; return lx_fmi3_none(c, nvr, "Clock");
}
fmi3Status fmi3SetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                   const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)vr; (void)counters; (void)resolutions; return lx_fmi3_none(c, nvr, "Clock");
}
fmi3Status fmi3SetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                               const fmi3Float64 shifts[]) {
    (void)vr; (void)shifts; return lx_fmi3_none(c, nvr, "Clock");
}
fmi3Status fmi3SetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)vr; (void)counters; (void)resolutions; return lx_fmi3_none(c, nvr, "Clock");
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance c) { return c ? fmi3OK : fmi3Error; }

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    if (!c) return fmi3Error;
    if (discreteStatesNeedUpdate) *discreteStatesNeedUpdate = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (nominalsOfContinuousStatesChanged) *nominalsOfContinuousStatesChanged = fmi3False;
    if (valuesOfContinuousStatesChanged) *valuesOfContinuousStatesChanged = fmi3False;
    if (nextEventTimeDefined) *nextEventTimeDefined = fmi3False;
    if (nextEventTime) *nextEventTime = 0.0;
    return fmi3OK;
}

/* ---------------------------------------------------------------- model exchange */

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance c) {
    if (!c) return fmi3Error;
    CORE(c)->s.mode = LX_CONTINUOUS;
    return fmi3OK;
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance c, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!c || !enterEventMode || !terminateSimulation) return fmi3Error;
    *enterEventMode = fmi3False;
    *terminateSimulation = fmi3False;
    return fmi3OK;
}

fmi3Status fmi3SetTime(fmi3Instance c, fmi3Float64 time) {
    if (!c) return fmi3Error;
    CORE(c)->s.time = time;
    return fmi3OK;
}

fmi3Status fmi3SetContinuousStates(fmi3Instance c, const fmi3Float64 x[], size_t nx) {
    if (!c || nx != LX_NX || (nx && !x)) return fmi3Error;
    if (nx) memcpy(CORE(c)->s.x, x, nx * sizeof(double));
    CORE(c)->valid = 0;
    return fmi3OK;
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance c, fmi3Float64 derivatives[], size_t nx) {
    lx_status st;
    if (!c || nx != LX_NX || (nx && !derivatives)) return fmi3Error;
    if ((st = lx_evaluate(CORE(c))) != LX_OK) return lx_fmi3_status(st);
    if (nx) memcpy(derivatives, CORE(c)->xdot, nx * sizeof(double));
    return fmi3OK;
}

fmi3Status fmi3GetEventIndicators(fmi3Instance c, fmi3Float64 eventIndicators[], size_t ni) {
    (void)eventIndicators;
    return c && ni == 0 ? fmi3OK : fmi3Error;
}

fmi3Status fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t nx) {
    if (!c || nx != LX_NX || (nx && !x)) return fmi3Error;
    if (nx) memcpy(x, CORE(c)->s.x, nx * sizeof(double));
    return fmi3OK;
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance c, fmi3Float64 nominals[], size_t nx) {
    size_t i;
    if (!c || nx != LX_NX || (nx && !nominals)) return fmi3Error;
    for (i = 0; i < nx; i++) nominals[i] = 1.0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t *n) {
    if (!c || !n) return fmi3Error;
    *n = 0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t *n) {
    if (!c || !n) return fmi3Error;
    *n = LX_NX;
    return fmi3OK;
}

/* ---------------------------------------------------------------- co-simulation */

fmi3Status fmi3EnterStepMode(fmi3Instance c) {
    if (!c) return fmi3Error;
    CORE(c)->s.mode = LX_STEP;
    return fmi3OK;
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                    const fmi3Int32 orders[], fmi3Float64 values[], size_t nValues) {
    (void)vr; (void)orders; (void)values; (void)nValues;
    if (!c) return fmi3Error;
    if (nvr == 0) return fmi3OK;
    lx_log(CORE(c), LX_ERROR, "logStatusError", "output derivatives are not provided");
    return fmi3Error;
}

fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 currentCommunicationPoint, fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *eventHandlingNeeded,
                      fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    lx_instance *core;
    lx_status st;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!c) return fmi3Error;
    core = CORE(c);
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (earlyReturn) *earlyReturn = fmi3False;
    if (!core->is_cs || core->s.mode != LX_STEP) {
        lx_log(core, LX_ERROR, "logStatusError", "fmi3DoStep: a co-simulation instance in step mode");
        return fmi3Error;
    }
    if (!(communicationStepSize > 0.0)) {
        lx_log(core, LX_ERROR, "logStatusError", "fmi3DoStep: the step size must be positive, not %g",
               communicationStepSize);
        return fmi3Error;
    }
    if (fabs(currentCommunicationPoint - core->s.time) > 1e-9 * (1.0 + fabs(core->s.time))) {
        lx_log(core, LX_ERROR, "logStatusError", "fmi3DoStep: the communication point %.17g is not the FMU's "
               "time %.17g", currentCommunicationPoint, core->s.time);
        return fmi3Error;
    }
    core->s.time = currentCommunicationPoint;
    st = lx_advance(core, communicationStepSize);
    if (lastSuccessfulTime) *lastSuccessfulTime = core->s.time;
    return lx_fmi3_status(st);
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance c, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    (void)clockReference; (void)activationTime;
    if (c) lx_log(CORE(c), LX_ERROR, "logStatusError", "no scheduled execution");
    return fmi3Error;
}
