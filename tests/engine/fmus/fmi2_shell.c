/* FMI 2.0 model exchange on top of model.h (robocosim's C test FMUs), and co-simulation for
 * the stateless models (no continuous states, no event indicators: fmi2DoStep only moves the
 * time; outputs are computed from inputs, parameters and time when read). */
#include <stdlib.h>
#include <string.h>
#include "fmi2Functions.h"
#include "model.h"

typedef struct {
    Model m;
    fmi2CallbackFunctions callbacks;
    fmi2String name;
    int mode; /* 0 instantiated, 1 initialization, 2 event, 3 continuous time, 4 terminated */
} Instance;

#define INSTANCE ((Instance *)c)

static void log_error(Instance *instance, const char *message) {
    if (instance->callbacks.logger)
        instance->callbacks.logger(instance->callbacks.componentEnvironment, instance->name, fmi2Error,
                                   "error", message);
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String categories[]) {
    (void)c; (void)on; (void)n; (void)categories; return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions *callbacks, fmi2Boolean visible, fmi2Boolean logging) {
    (void)guid; (void)resources; (void)visible; (void)logging;
    if (type == fmi2CoSimulation && (MODEL_NX != 0 || MODEL_NZ != 0)) return NULL;
    Instance *instance = calloc(1, sizeof(Instance));
    instance->callbacks = *callbacks;
    instance->name = name;
    model_start(&instance->m);
    return instance;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    INSTANCE->m.time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) { INSTANCE->mode = 1; return fmi2OK; }

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    model_initialize(&INSTANCE->m);
    INSTANCE->m.initialized = 1;
    INSTANCE->mode = 2;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) { INSTANCE->mode = 4; return fmi2OK; }

fmi2Status fmi2Reset(fmi2Component c) {
    memset(&INSTANCE->m, 0, sizeof(Model));
    model_start(&INSTANCE->m);
    INSTANCE->mode = 0;
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real value[]) {
    model_calculate(&INSTANCE->m);
    for (size_t k = 0; k < n; k++) {
        if (vr[k] >= MAX_SLOTS) return fmi2Error;
        value[k] = INSTANCE->m.r[vr[k]];
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer value[]) {
    model_calculate(&INSTANCE->m);
    for (size_t k = 0; k < n; k++) {
        if (vr[k] >= MAX_SLOTS) return fmi2Error;
        value[k] = (fmi2Integer)INSTANCE->m.i[vr[k]];
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean value[]) {
    model_calculate(&INSTANCE->m);
    for (size_t k = 0; k < n; k++) {
        if (vr[k] >= MAX_SLOTS) return fmi2Error;
        value[k] = INSTANCE->m.b[vr[k]] ? fmi2True : fmi2False;
    }
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String value[]) {
    model_calculate(&INSTANCE->m);
    for (size_t k = 0; k < n; k++) {
        if (vr[k] >= MAX_SLOTS) return fmi2Error;
        value[k] = INSTANCE->m.s[vr[k]];
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real value[]) {
    for (size_t k = 0; k < n; k++) {
        if (vr[k] >= MAX_SLOTS) { log_error(INSTANCE, "unknown value reference"); return fmi2Error; }
        INSTANCE->m.r[vr[k]] = value[k];
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer value[]) {
    for (size_t k = 0; k < n; k++) {
        if (vr[k] >= MAX_SLOTS) return fmi2Error;
        INSTANCE->m.i[vr[k]] = value[k];
    }
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean value[]) {
    for (size_t k = 0; k < n; k++) {
        if (vr[k] >= MAX_SLOTS) return fmi2Error;
        INSTANCE->m.b[vr[k]] = value[k] != fmi2False;
    }
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String value[]) {
    for (size_t k = 0; k < n; k++) {
        if (vr[k] >= MAX_SLOTS) return fmi2Error;
        strncpy(INSTANCE->m.s[vr[k]], value[k] ? value[k] : "", MAX_STRING - 1);
    }
    return fmi2OK;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)c; (void)s; return fmi2Error; }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { (void)c; (void)s; return fmi2Error; }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)c; (void)s; return fmi2Error; }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) {
    (void)c; (void)s; (void)n; return fmi2Error;
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) {
    (void)c; (void)s; (void)b; (void)n; return fmi2Error;
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s) {
    (void)c; (void)s; (void)b; (void)n; return fmi2Error;
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real dv[],
                                        fmi2Real dz[]) {
    (void)c; (void)u; (void)nu; (void)z; (void)nz; (void)dv; (void)dz; return fmi2Error;
}

/* the Model Exchange state machine's transitions the master must respect (FMI 2.0, 3.2.3):
 * a call out of turn is an error, so a wrong sequence fails the tests that run it */
static int in_mode(Instance *instance, int mode, const char *call) {
    if (instance->mode == mode) return 1;
    log_error(instance, call);
    return 0;
}

fmi2Status fmi2EnterEventMode(fmi2Component c) {
    if (!in_mode(INSTANCE, 3, "fmi2EnterEventMode outside Continuous-Time Mode")) return fmi2Error;
    INSTANCE->mode = 2;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info) {
    if (!in_mode(INSTANCE, 2, "fmi2NewDiscreteStates outside Event Mode")) return fmi2Error;
    Model *m = &INSTANCE->m;
    m->values_changed = 0;
    m->next_time_defined = 0;
    m->terminate = 0;
    model_event(m);
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = m->terminate ? fmi2True : fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = m->values_changed ? fmi2True : fmi2False;
    info->nextEventTimeDefined = m->next_time_defined ? fmi2True : fmi2False;
    info->nextEventTime = m->next_time;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    if (!in_mode(INSTANCE, 2, "fmi2EnterContinuousTimeMode outside Event Mode")) return fmi2Error;
    INSTANCE->mode = 3;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetPrior, fmi2Boolean *enterEventMode,
                                       fmi2Boolean *terminateSimulation) {
    (void)noSetPrior;
    if (!in_mode(INSTANCE, 3, "fmi2CompletedIntegratorStep outside Continuous-Time Mode")) return fmi2Error;
    INSTANCE->m.i[COMPLETED_STEPS] += 1;
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) { INSTANCE->m.time = time; return fmi2OK; }

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    if ((int)nx != MODEL_NX) { log_error(INSTANCE, "wrong number of states"); return fmi2Error; }
    for (size_t k = 0; k < nx; k++) INSTANCE->m.r[MODEL_STATES[k]] = x[k];
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t nx) {
    if ((int)nx != MODEL_NX) return fmi2Error;
    model_calculate(&INSTANCE->m);
    for (size_t k = 0; k < nx; k++) dx[k] = INSTANCE->m.r[MODEL_DERIVATIVES[k]];
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t nz) {
    if ((int)nz != MODEL_NZ) return fmi2Error;
    model_indicators(&INSTANCE->m, z);
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    if ((int)nx != MODEL_NX) return fmi2Error;
    for (size_t k = 0; k < nx; k++) x[k] = INSTANCE->m.r[MODEL_STATES[k]];
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real nominals[], size_t nx) {
    (void)c;
    for (size_t k = 0; k < nx; k++) nominals[k] = 1.0;
    return fmi2OK;
}

/* -- co-simulation (stateless models) ------------------------------------------------------- */

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior) {
    (void)noSetPrior;
    INSTANCE->m.time = t + h;
    model_calculate(&INSTANCE->m);
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) { (void)c; return fmi2Error; }
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)c; (void)vr; (void)n; (void)order; (void)value; return fmi2Error;
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)c; (void)vr; (void)n; (void)order; (void)value; return fmi2Error;
}
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)c; (void)s; (void)value; return fmi2Discard;
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    (void)c; (void)s; (void)value; return fmi2Discard;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)c; (void)s; (void)value; return fmi2Discard;
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    (void)c; (void)s; (void)value; return fmi2Discard;
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)c; (void)s; (void)value; return fmi2Discard;
}
