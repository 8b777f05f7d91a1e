/*
 * linexport's FMI 2.0 layer: model exchange and co-simulation in one binary (ISO C99).
 * The entry points are the standard's; everything else is static (lx_core.h) or prefixed by the model
 * identifier (the CasADi-generated equations).  Unsupported types (Integer, Boolean, String) have no
 * variables, so their accessors accept empty requests and refuse anything else.
 */
#include "fmi2Functions.h"
#include "lx_core.h"

typedef struct {
    lx_instance *core;
    fmi2CallbackFunctions cb;
    fmi2Type type;
} lx_fmi2;

#define CORE(c) (((lx_fmi2 *)(c))->core)

static void lx_fmi2_logger(void *env, const char *instance, lx_status status, const char *category,
                           const char *message) {
    lx_fmi2 *f = (lx_fmi2 *)env;
    char escaped[1024];
    size_t i, j = 0;
    for (i = 0; message[i] && j + 2 < sizeof escaped; i++) { /* the logger takes a format string */
        if (message[i] == '%') escaped[j++] = '%';
        escaped[j++] = message[i];
    }
    escaped[j] = '\0';
    if (f->cb.logger) f->cb.logger(f->cb.componentEnvironment, instance, (fmi2Status)status, category, escaped);
}

static fmi2Status lx_fmi2_status(lx_status s) { return (fmi2Status)s; }

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    (void)nCategories; (void)categories;
    if (!c) return fmi2Error;
    CORE(c)->logging = loggingOn;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    lx_fmi2 *f;
    (void)fmuResourceLocation; (void)visible;
    if (!functions || !instanceName) return NULL;
    if (!fmuGUID || strcmp(fmuGUID, LX_TOKEN) != 0) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                              "wrong GUID: this FMU is %s", LX_TOKEN);
        return NULL;
    }
    f = (lx_fmi2 *)calloc(1, sizeof(lx_fmi2));
    if (!f) return NULL;
    f->cb = *functions;
    f->type = fmuType;
    f->core = lx_new(instanceName, fmuType == fmi2CoSimulation, loggingOn, f, lx_fmi2_logger);
    if (!f->core) { free(f); return NULL; }
    return f;
}

void fmi2FreeInstance(fmi2Component c) {
    if (!c) return;
    lx_free(CORE(c));
    free(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    if (!c) return fmi2Error;
    if (CORE(c)->s.mode != LX_INSTANTIATED) {
        lx_log(CORE(c), LX_ERROR, "logStatusError", "fmi2SetupExperiment: only after fmi2Instantiate");
        return fmi2Error;
    }
    CORE(c)->s.time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    if (!c) return fmi2Error;
    CORE(c)->s.mode = LX_INITIALIZATION;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    if (!c) return fmi2Error;
    CORE(c)->s.mode = CORE(c)->is_cs ? LX_STEP : LX_EVENT;
    return lx_fmi2_status(lx_evaluate(CORE(c)));
}

fmi2Status fmi2Terminate(fmi2Component c) {
    if (!c) return fmi2Error;
    CORE(c)->s.mode = LX_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    if (!c) return fmi2Error;
    lx_reset(CORE(c));
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    size_t i;
    lx_status st;
    if (!c || (nvr && (!vr || !value))) return fmi2Error;
    for (i = 0; i < nvr; i++)
        if ((st = lx_get(CORE(c), vr[i], 0, &value[i])) != LX_OK) return lx_fmi2_status(st);
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    size_t i;
    lx_status st;
    if (!c || (nvr && (!vr || !value))) return fmi2Error;
    for (i = 0; i < nvr; i++)
        if ((st = lx_set(CORE(c), vr[i], value[i])) != LX_OK) return lx_fmi2_status(st);
    return fmi2OK;
}

static fmi2Status lx_fmi2_none(fmi2Component c, size_t nvr, const char *type) {
    if (!c) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    lx_log(CORE(c), LX_ERROR, "logStatusError", "this FMU has no %s variables", type);
    return fmi2Error;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    (void)vr; (void)value; return lx_fmi2_none(c, nvr, "Integer");
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    (void)vr; (void)value; return lx_fmi2_none(c, nvr, "Boolean");
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    (void)vr; (void)value; return lx_fmi2_none(c, nvr, "String");
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    (void)vr; (void)value; return lx_fmi2_none(c, nvr, "Integer");
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    (void)vr; (void)value; return lx_fmi2_none(c, nvr, "Boolean");
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    (void)vr; (void)value; return lx_fmi2_none(c, nvr, "String");
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) {
    if (!c || !state) return fmi2Error;
    *state = lx_snapshot_get(CORE(c), (lx_snapshot *)*state);
    return *state ? fmi2OK : fmi2Error;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    if (!c) return fmi2Error;
    return lx_fmi2_status(lx_snapshot_set(CORE(c), (const lx_snapshot *)state));
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) {
    if (!c || !state) return fmi2Error;
    free(*state);
    *state = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size) {
    (void)state;
    if (!c || !size) return fmi2Error;
    *size = lx_serialized_size();
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte serializedState[], size_t size) {
    if (!c || !state || size != lx_serialized_size()) return fmi2Error;
    memcpy(serializedState, state, size);
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *state) {
    lx_snapshot s;
    lx_status st;
    if (!c || !state) return fmi2Error;
    if ((st = lx_deserialize(CORE(c), (const unsigned char *)serializedState, size, &s)) != LX_OK)
        return lx_fmi2_status(st);
    *state = lx_snapshot_get(CORE(c), (lx_snapshot *)*state);
    if (!*state) return fmi2Error;
    *(lx_snapshot *)*state = s;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    if (!c) return fmi2Error;
    return lx_fmi2_status(lx_directional(CORE(c), vUnknown_ref, nUnknown, vKnown_ref, nKnown, dvKnown, dvUnknown));
}

/* ---------------------------------------------------------------- model exchange */

fmi2Status fmi2EnterEventMode(fmi2Component c) {
    if (!c) return fmi2Error;
    CORE(c)->s.mode = LX_EVENT;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info) {
    if (!c || !info) return fmi2Error;
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = fmi2False;
    info->nextEventTimeDefined = fmi2False;
    info->nextEventTime = 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    if (!c) return fmi2Error;
    CORE(c)->s.mode = LX_CONTINUOUS;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!c || !enterEventMode || !terminateSimulation) return fmi2Error;
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    if (!c) return fmi2Error;
    CORE(c)->s.time = time;
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    if (!c || nx != LX_NX || (nx && !x)) return fmi2Error;
    if (nx) memcpy(CORE(c)->s.x, x, nx * sizeof(double));
    CORE(c)->valid = 0;
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    lx_status st;
    if (!c || nx != LX_NX || (nx && !derivatives)) return fmi2Error;
    if ((st = lx_evaluate(CORE(c))) != LX_OK) return lx_fmi2_status(st);
    if (nx) memcpy(derivatives, CORE(c)->xdot, nx * sizeof(double));
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    (void)eventIndicators;
    return c && ni == 0 ? fmi2OK : fmi2Error;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    if (!c || nx != LX_NX || (nx && !x)) return fmi2Error;
    if (nx) memcpy(x, CORE(c)->s.x, nx * sizeof(double));
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    size_t i;
    if (!c || nx != LX_NX || (nx && !x_nominal)) return fmi2Error;
    for (i = 0; i < nx; i++) x_nominal[i] = 1.0;
    return fmi2OK;
}

/* ---------------------------------------------------------------- co-simulation */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr; (void)order; (void)value;
    if (!c) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    lx_log(CORE(c), LX_ERROR, "logStatusError", "input derivatives are not supported (inputs are held)");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr; (void)order; (void)value;
    if (!c) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    lx_log(CORE(c), LX_ERROR, "logStatusError", "output derivatives are not provided");
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentCommunicationPoint) {
    lx_instance *core;
    (void)noSetFMUStatePriorToCurrentCommunicationPoint;
    if (!c) return fmi2Error;
    core = CORE(c);
    if (!core->is_cs || core->s.mode != LX_STEP) {
        lx_log(core, LX_ERROR, "logStatusError", "fmi2DoStep: a co-simulation instance after initialization");
        return fmi2Error;
    }
    if (!(communicationStepSize > 0.0)) {
        lx_log(core, LX_ERROR, "logStatusError", "fmi2DoStep: the step size must be positive, not %g",
               communicationStepSize);
        return fmi2Error;
    }
    if (fabs(currentCommunicationPoint - core->s.time) > 1e-9 * (1.0 + fabs(core->s.time))) {
        lx_log(core, LX_ERROR, "logStatusError", "fmi2DoStep: the communication point %.17g is not the FMU's "
               "time %.17g", currentCommunicationPoint, core->s.time);
        return fmi2Error;
    }
    core->s.time = currentCommunicationPoint;
    return lx_fmi2_status(lx_advance(core, communicationStepSize));
}

fmi2Status fmi2CancelStep(fmi2Component c) { (void)c; return fmi2Error; }

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)c; (void)s; (void)value; return fmi2Discard;
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    if (!c || !value) return fmi2Error;
    if (s == fmi2LastSuccessfulTime) { *value = CORE(c)->s.time; return fmi2OK; }
    return fmi2Discard;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)c; (void)s; (void)value; return fmi2Discard;
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    if (!c || !value) return fmi2Error;
    if (s == fmi2Terminated) { *value = fmi2False; return fmi2OK; }
    return fmi2Discard;
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)c; (void)s; (void)value; return fmi2Discard;
}
