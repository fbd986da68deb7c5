/* FMI 3.0 model exchange on top of model.h (robocosim's C test FMUs), and co-simulation for
 * the stateless models (fmi3DoStep only moves the time; outputs are computed when read). An array variable's
 * elements sit in consecutive slots from its value reference (row-major, as FMI 3.0 serializes). */
#include <stdlib.h>
#include <string.h>
#include "fmi3Functions.h"
#include "model.h"

typedef struct {
    Model m;
    fmi3InstanceEnvironment environment;
    fmi3LogMessageCallback logger;
    int mode; /* 0 instantiated, 1 initialization, 2 event, 3 continuous time */
} Instance;

#define INSTANCE ((Instance *)instance)

static void log_error(Instance *self, const char *message) {
    if (self->logger) self->logger(self->environment, fmi3Error, "error", message);
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean on, size_t n, const fmi3String categories[]) {
    (void)instance; (void)on; (void)n; (void)categories; return fmi3OK;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String name, fmi3String token, fmi3String resources,
                                          fmi3Boolean visible, fmi3Boolean logging,
                                          fmi3InstanceEnvironment environment, fmi3LogMessageCallback logger) {
    (void)name; (void)token; (void)resources; (void)visible; (void)logging;
    Instance *self = calloc(1, sizeof(Instance));
    self->environment = environment;
    self->logger = logger;
    model_start(&self->m);
    return self;
}

void fmi3FreeInstance(fmi3Instance instance) { free(instance); }

/* the Model Exchange state machine's transitions the master must respect (FMI 3.0, 3.2):
 * a call out of turn is an error, so a wrong sequence fails the tests that run it */
static int in_mode(Instance *self, int mode, const char *call) {
    if (self->mode == mode) return 1;
    log_error(self, call);
    return 0;
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    INSTANCE->m.time = startTime;
    INSTANCE->mode = 1;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    model_initialize(&INSTANCE->m);
    INSTANCE->m.initialized = 1;
    INSTANCE->mode = 2;
    return fmi3OK;
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    if (!in_mode(INSTANCE, 3, "fmi3EnterEventMode outside Continuous-Time Mode")) return fmi3Error;
    INSTANCE->mode = 2;
    return fmi3OK;
}
fmi3Status fmi3Terminate(fmi3Instance instance) { (void)instance; return fmi3OK; }

fmi3Status fmi3Reset(fmi3Instance instance) {
    memset(&INSTANCE->m, 0, sizeof(Model));
    model_start(&INSTANCE->m);
    return fmi3OK;
}

/* getters and setters: one macro per slot kind */
#define GETTER(NAME, TYPE, SLOT, CALC)                                                              \
    fmi3Status NAME(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, TYPE values[], \
                    size_t nvalues) {                                                               \
        size_t j = 0;                                                                               \
        if (CALC) model_calculate(&INSTANCE->m);                                                    \
        for (size_t k = 0; k < nvr; k++) {                                                          \
            size_t size = model_size(vr[k]);                                                        \
            if (vr[k] + size > MAX_SLOTS || j + size > nvalues) return fmi3Error;                   \
            for (size_t e = 0; e < size; e++) values[j++] = (TYPE)INSTANCE->m.SLOT[vr[k] + e];      \
        }                                                                                           \
        return fmi3OK;                                                                              \
    }
#define SETTER(NAME, TYPE, SLOT, CAST)                                                                    \
    fmi3Status NAME(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const TYPE values[], \
                    size_t nvalues) {                                                                     \
        size_t j = 0;                                                                                     \
        for (size_t k = 0; k < nvr; k++) {                                                                \
            size_t size = model_size(vr[k]);                                                              \
            if (vr[k] + size > MAX_SLOTS || j + size > nvalues) {                                         \
                log_error(INSTANCE, "unknown value reference or wrong number of values");                \
                return fmi3Error;                                                                         \
            }                                                                                             \
            for (size_t e = 0; e < size; e++) INSTANCE->m.SLOT[vr[k] + e] = (CAST)values[j++];            \
        }                                                                                                 \
        return fmi3OK;                                                                                    \
    }

GETTER(fmi3GetFloat64, fmi3Float64, r, 1)
GETTER(fmi3GetFloat32, fmi3Float32, r, 1)
GETTER(fmi3GetInt8, fmi3Int8, i, 1)
GETTER(fmi3GetUInt8, fmi3UInt8, i, 1)
GETTER(fmi3GetInt16, fmi3Int16, i, 1)
GETTER(fmi3GetUInt16, fmi3UInt16, i, 1)
GETTER(fmi3GetInt32, fmi3Int32, i, 1)
GETTER(fmi3GetUInt32, fmi3UInt32, i, 1)
GETTER(fmi3GetInt64, fmi3Int64, i, 1)
GETTER(fmi3GetUInt64, fmi3UInt64, i, 1)
SETTER(fmi3SetFloat64, fmi3Float64, r, double)
SETTER(fmi3SetFloat32, fmi3Float32, r, double)
SETTER(fmi3SetInt8, fmi3Int8, i, long long)
SETTER(fmi3SetUInt8, fmi3UInt8, i, long long)
SETTER(fmi3SetInt16, fmi3Int16, i, long long)
SETTER(fmi3SetUInt16, fmi3UInt16, i, long long)
SETTER(fmi3SetInt32, fmi3Int32, i, long long)
SETTER(fmi3SetUInt32, fmi3UInt32, i, long long)
SETTER(fmi3SetInt64, fmi3Int64, i, long long)
SETTER(fmi3SetUInt64, fmi3UInt64, i, long long)

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Boolean values[],
                          size_t nvalues) {
    size_t j = 0;
    model_calculate(&INSTANCE->m);
    for (size_t k = 0; k < nvr; k++) {
        size_t size = model_size(vr[k]);
        if (vr[k] + size > MAX_SLOTS || j + size > nvalues) return fmi3Error;
        for (size_t e = 0; e < size; e++) values[j++] = INSTANCE->m.b[vr[k] + e] != 0;
    }
    return fmi3OK;
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Boolean values[], size_t nvalues) {
    size_t j = 0;
    for (size_t k = 0; k < nvr; k++) {
        size_t size = model_size(vr[k]);
        if (vr[k] + size > MAX_SLOTS || j + size > nvalues) return fmi3Error;
        for (size_t e = 0; e < size; e++) INSTANCE->m.b[vr[k] + e] = values[j++] ? 1 : 0;
    }
    return fmi3OK;
}

fmi3Status fmi3GetString(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3String values[],
                         size_t nvalues) {
    model_calculate(&INSTANCE->m);
    (void)nvalues;
    for (size_t k = 0; k < nvr; k++) values[k] = INSTANCE->m.s[vr[k]];
    return fmi3OK;
}

fmi3Status fmi3SetString(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3String values[],
                         size_t nvalues) {
    (void)nvalues;
    for (size_t k = 0; k < nvr; k++) strncpy(INSTANCE->m.s[vr[k]], values[k] ? values[k] : "", MAX_STRING - 1);
    return fmi3OK;
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *needUpdate, fmi3Boolean *terminate,
                                    fmi3Boolean *nominalsChanged, fmi3Boolean *valuesChanged,
                                    fmi3Boolean *nextTimeDefined, fmi3Float64 *nextTime) {
    if (!in_mode(INSTANCE, 2, "fmi3UpdateDiscreteStates outside Event Mode")) return fmi3Error;
    Model *m = &INSTANCE->m;
    m->values_changed = 0;
    m->next_time_defined = 0;
    m->terminate = 0;
    model_event(m);
    *needUpdate = fmi3False;
    *terminate = m->terminate != 0;
    *nominalsChanged = fmi3False;
    *valuesChanged = m->values_changed != 0;
    *nextTimeDefined = m->next_time_defined != 0;
    *nextTime = m->next_time;
    return fmi3OK;
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    if (!in_mode(INSTANCE, 2, "fmi3EnterContinuousTimeMode outside Event Mode")) return fmi3Error;
    INSTANCE->mode = 3;
    return fmi3OK;
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetPrior, fmi3Boolean *enterEventMode,
                                       fmi3Boolean *terminate) {
    (void)noSetPrior;
    if (!in_mode(INSTANCE, 3, "fmi3CompletedIntegratorStep outside Continuous-Time Mode")) return fmi3Error;
    INSTANCE->m.i[COMPLETED_STEPS] += 1;
    *enterEventMode = fmi3False;
    *terminate = fmi3False;
    return fmi3OK;
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) { INSTANCE->m.time = time; return fmi3OK; }

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 x[], size_t nx) {
    if ((int)nx != MODEL_NX) { log_error(INSTANCE, "wrong number of states"); return fmi3Error; }
    for (size_t k = 0; k < nx; k++) INSTANCE->m.r[MODEL_STATES[k]] = x[k];
    return fmi3OK;
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 dx[], size_t nx) {
    if ((int)nx != MODEL_NX) return fmi3Error;
    model_calculate(&INSTANCE->m);
    for (size_t k = 0; k < nx; k++) dx[k] = INSTANCE->m.r[MODEL_DERIVATIVES[k]];
    return fmi3OK;
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 z[], size_t nz) {
    if ((int)nz != MODEL_NZ) return fmi3Error;
    model_indicators(&INSTANCE->m, z);
    return fmi3OK;
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 x[], size_t nx) {
    if ((int)nx != MODEL_NX) return fmi3Error;
    for (size_t k = 0; k < nx; k++) x[k] = INSTANCE->m.r[MODEL_STATES[k]];
    return fmi3OK;
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[], size_t nx) {
    (void)instance;
    for (size_t k = 0; k < nx; k++) nominals[k] = 1.0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *n) {
    (void)instance; *n = (size_t)MODEL_NZ; return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *n) {
    (void)instance; *n = (size_t)MODEL_NX; return fmi3OK;
}

/* -- co-simulation (stateless models) ------------------------------------------------------- */

fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String resources,
                                         fmi3Boolean visible, fmi3Boolean logging, fmi3Boolean eventModeUsed,
                                         fmi3Boolean earlyReturnAllowed, const fmi3ValueReference required[],
                                         size_t nRequired, fmi3InstanceEnvironment environment,
                                         fmi3LogMessageCallback logger, fmi3IntermediateUpdateCallback update) {
    (void)eventModeUsed; (void)earlyReturnAllowed; (void)required; (void)nRequired; (void)update;
    if (MODEL_NX != 0 || MODEL_NZ != 0) return NULL;
    return fmi3InstantiateModelExchange(name, token, resources, visible, logging, environment, logger);
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noSetPrior,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminate, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime) {
    (void)noSetPrior;
    INSTANCE->m.time = t + h;
    model_calculate(&INSTANCE->m);
    *eventHandlingNeeded = fmi3False;
    *terminate = fmi3False;
    *earlyReturn = fmi3False;
    *lastSuccessfulTime = t + h;
    return fmi3OK;
}
