/* robocosim standalone FMU runtime: the FMI 2.0 co-simulation shell, written once for all models.
 *
 * The C twin of cosim/fmu_slave.py's ModelSlave and LazyEvaluation, over a model described by
 * `RC_MODEL` (robocosim_model.h), which the including translation unit defines:
 *
 * - value references: Real inputs, Real outputs, Real parameters (value reference = index in
 *   `real`), then Integer, Boolean and String parameters -- cosim.adapter.layout.variable_layout;
 * - outputs are evaluated when read while stale; they go stale when time advances and, with
 *   direct feedthrough, when an input is set (LazyEvaluation);
 * - a plant integrates its states over each communication step with RK4 or the trapezoidal
 *   rule, `substeps` steps of h / substeps (plant_models.base.Plant.advance), and a state
 *   that leaves the range of floats becomes NaN, as in Python;
 * - a parameter out of its bounds, a call in the wrong state, a structural parameter given
 *   another value than the one the FMU was generated for: fmi2Error and a message through the
 *   logger; the instance goes on only where FMI allows.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "robocosim_model.h"
#include "robocosim_integrators.c"

enum {
    RC_INSTANTIATED = 1 << 0,
    RC_INITIALIZATION = 1 << 1,
    RC_STEP_COMPLETE = 1 << 2,
    RC_TERMINATED = 1 << 3,
    RC_ERROR = 1 << 4
};

enum { RC_RK4 = 0, RC_TRAPEZOIDAL = 1 };

#define RC_MESSAGE_SIZE 512

typedef struct {
    const rc_model* model;
    char* instance_name;
    fmi2CallbackFunctions callbacks;
    int logging_on;
    /* what an FMU state holds: */
    int state;
    int prepared;              /* P and the initial state computed from the parameters */
    double time;
    int stale;
    double* real;              /* by value reference */
    int* integers;             /* by position among the Integer parameters */
    int* booleans;
    char** strings;
    double* x;
    double* P;
    int integrator, substeps;
    char failure[RC_MESSAGE_SIZE];
    /* work */
    const double** arg;
    double** res;
    rc_casadi_int* iw;
    double* w;
    double* integrator_work;
    double* check_flags;
    char message[RC_MESSAGE_SIZE];
} rc_instance;

typedef struct {
    int state, prepared, stale, integrator, substeps;
    double time;
    double* real;
    int* integers;
    int* booleans;
    char** strings;
    double* x;
    double* P;
    char failure[RC_MESSAGE_SIZE];
} rc_snapshot;

static const char* rc_state_name(int state) {
    switch (state) {
        case RC_INSTANTIATED: return "instantiated";
        case RC_INITIALIZATION: return "initialization mode";
        case RC_STEP_COMPLETE: return "step complete";
        case RC_TERMINATED: return "terminated";
        default: return "error";
    }
}

static void rc_log(rc_instance* c, fmi2Status status, const char* format, ...) {
    va_list args;
    const char* category;
    char escaped[2 * RC_MESSAGE_SIZE];
    size_t i, j = 0;
    if (c->callbacks.logger == NULL) return;
    if (status == fmi2OK && !c->logging_on) return;
    va_start(args, format);
    vsnprintf(c->message, sizeof c->message, format, args);
    va_end(args);
    /* the message is the logger's format string (hosts that cannot read C varargs, ctypes
     * ones such as fmpy's, see it as it is), with '%' doubled for those that format it */
    for (i = 0; c->message[i] != '\0' && j + 2 < sizeof escaped; i++) {
        if (c->message[i] == '%') escaped[j++] = '%';
        escaped[j++] = c->message[i];
    }
    escaped[j] = '\0';
    category = status == fmi2Error ? "logStatusError"
             : status == fmi2Fatal ? "logStatusFatal"
             : status == fmi2Warning ? "logStatusWarning"
             : status == fmi2Discard ? "logStatusDiscard" : "logAll";
    c->callbacks.logger(c->callbacks.componentEnvironment, c->instance_name, status, category, escaped);
}

static int rc_allowed(rc_instance* c, const char* call, int states) {
    if (c == NULL) return 0;
    if (c->state & states) return 1;
    rc_log(c, fmi2Error, "%s is not allowed in state %s", call, rc_state_name(c->state));
    return 0;
}

static char* rc_strdup(const char* text) {
    size_t n = strlen(text ? text : "") + 1;
    char* copy = (char*)malloc(n);
    if (copy) memcpy(copy, text ? text : "", n);
    return copy;
}

static int rc_max(int a, int b) { return a > b ? a : b; }

/* -- calling the generated functions ------------------------------------------------------ */

static int rc_call_step(rc_instance* c, const rc_function* f, double t, const double* x, double h, double* out) {
    c->arg[0] = &t;
    c->arg[1] = x;
    c->arg[2] = c->real;  /* the inputs are the first Real variables */
    c->arg[3] = c->P;
    c->arg[4] = &h;
    c->res[0] = out;
    return f->eval(c->arg, c->res, c->iw, c->w, 0);
}

static int rc_call(rc_instance* c, const rc_function* f, double t, const double* x, double* out) {
    return rc_call_step(c, f, t, x, 0.0, out);
}

static void rc_derivative(void* context, double t, const double* x, double* dx) {
    rc_instance* c = (rc_instance*)context;
    rc_call(c, &c->model->derivative, t, x, dx);
}

static void rc_evaluate(rc_instance* c) {
    const rc_model* m = c->model;
    rc_call(c, &m->output, c->time, c->x, c->real + m->n_inputs);
    c->stale = 0;
}

/* -- parameters ---------------------------------------------------------------------------- */

static int rc_string_index(const rc_model* m, fmi2ValueReference vr) {
    int k = (int)vr - m->first_string_vr;
    return (k >= 0 && k < m->n_strings) ? k : -1;
}

static int rc_check_real_parameter(rc_instance* c, int vr, double value) {
    const rc_model* m = c->model;
    const char* name = m->real_names[vr];
    if (!isfinite(value)) {
        rc_log(c, fmi2Error, "%s.%s must be finite, got %g", m->model_name, name, value);
        return 0;
    }
    if (m->real_has_min[vr] && value < m->real_min[vr]) {
        rc_log(c, fmi2Error, "%s.%s = %g is below its minimum %g", m->model_name, name, value, m->real_min[vr]);
        return 0;
    }
    if (m->real_has_max[vr] && value > m->real_max[vr]) {
        rc_log(c, fmi2Error, "%s.%s = %g is above its maximum %g", m->model_name, name, value, m->real_max[vr]);
        return 0;
    }
    return 1;
}

/* Compute P from the parameters, check them, set the initial state. 0 on a bad parameter. */
static int rc_prepare(rc_instance* c) {
    const rc_model* m = c->model;
    int first_parameter = m->n_inputs + m->n_outputs;
    int k, j;
    for (k = 0; k < m->n_real_parameters; k++) c->P[k] = c->real[first_parameter + k];
    c->integrator = RC_RK4;
    c->substeps = 1;
    for (k = 0; k < m->n_integers; k++) {
        const rc_integer_parameter* p = &m->integers[k];
        if (p->role == RC_SUBSTEPS) {
            c->substeps = c->integers[k];
        } else if (c->integers[k] != p->start) {
            rc_log(c, fmi2Error, "%s.%s = %d: this standalone FMU was generated for %d (a structural parameter)",
                   m->model_name, p->name, c->integers[k], p->start);
            return 0;
        }
    }
    for (k = 0; k < m->n_booleans; k++) {
        const rc_boolean_parameter* p = &m->booleans[k];
        if (c->booleans[k] != p->start) {
            rc_log(c, fmi2Error, "%s.%s: this standalone FMU was generated for %s (a structural parameter)",
                   m->model_name, p->name, p->start ? "true" : "false");
            return 0;
        }
    }
    for (k = 0; k < m->n_strings; k++) {
        const rc_string_parameter* p = &m->strings[k];
        const char* value = c->strings[k];
        if (p->role == RC_CHOICE || p->role == RC_INTEGRATOR) {
            int found = -1;
            for (j = 0; j < p->n_choices; j++) {
                if (strcmp(value, p->choices[j]) == 0) found = j;
            }
            if (found < 0) {
                char valid[RC_MESSAGE_SIZE / 2];
                valid[0] = '\0';
                for (j = 0; j < p->n_choices; j++) {
                    if (j) strncat(valid, ", ", sizeof valid - strlen(valid) - 1);
                    strncat(valid, p->choices[j], sizeof valid - strlen(valid) - 1);
                }
                rc_log(c, fmi2Error, "%s.%s = '%s' is not one of: %s", m->model_name, p->name, value, valid);
                return 0;
            }
            if (p->role == RC_CHOICE) c->P[p->slot] = (double)found;
            else c->integrator = found == 0 ? RC_RK4 : RC_TRAPEZOIDAL;
        } else if (strcmp(value, p->start) != 0) {
            rc_log(c, fmi2Error, "%s.%s = '%s': this standalone FMU was generated for '%s' (a structural parameter)",
                   m->model_name, p->name, value, p->start);
            return 0;
        }
    }
    if (m->n_checks > 0) {
        rc_call(c, &m->checks, c->time, c->x, c->check_flags);
        for (k = 0; k < m->n_checks; k++) {
            if (c->check_flags[k] == 0.0) {
                double shown[4];
                for (j = 0; j < 4; j++) {
                    int index = m->check_values[4 * k + j];
                    shown[j] = index >= 0 ? c->P[index] : 0.0;
                }
                rc_log(c, fmi2Error, m->check_messages[k], shown[0], shown[1], shown[2], shown[3]);
                return 0;
            }
        }
    }
    if (m->n_states > 0) rc_call(c, &m->initial_state, c->time, c->x, c->x);
    c->prepared = 1;
    c->stale = 1;
    return 1;
}

/* -- the step ------------------------------------------------------------------------------ */

static int rc_advance(rc_instance* c, double t, double dt) {
    const rc_model* m = c->model;
    int n = m->n_states, k, i;
    double h = dt / c->substeps, sum = 0.0;
    if (n == 0) return 1;
    if (m->kind != RC_PLANT) {  /* a controller's discrete state: the traced evaluate + advance */
        rc_call_step(c, &m->advance, t, c->x, dt, c->integrator_work);
        for (i = 0; i < n; i++) c->x[i] = c->integrator_work[i];
        return 1;
    }
    if (m->advance.eval != NULL) {  /* what the plant's advance sets before it integrates */
        rc_call_step(c, &m->advance, t, c->x, dt, c->integrator_work);
        for (i = 0; i < n; i++) c->x[i] = c->integrator_work[i];
    }
    for (k = 0; k < c->substeps; k++) {
        double tk = t + k * h;
        if (c->integrator == RC_RK4) {
            rc_rk4_step(rc_derivative, c, tk, c->x, h, n, c->integrator_work);
        } else if (rc_trapezoidal_step(rc_derivative, c, tk, c->x, h, n, c->integrator_work)) {
            snprintf(c->failure, sizeof c->failure,
                     "trapezoidal step of %g s did not converge at t = %g s; the step is too large for "
                     "this plant: increase 'substeps'", h, tk);
            return 0;
        }
    }
    for (i = 0; i < n - m->n_discrete; i++) sum += c->x[i];  /* Plant.advance: x only */
    if (!isfinite(sum)) {
        for (i = 0; i < n - m->n_discrete; i++) c->x[i] = NAN;
    }
    return 1;
}

/* -- FMI 2.0: inquiry, instantiation ---------------------------------------------------------- */

const char* fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char* fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component component, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    rc_instance* c = (rc_instance*)component;
    (void)nCategories;
    (void)categories;
    if (c == NULL) return fmi2Error;
    c->logging_on = loggingOn ? 1 : 0;
    return fmi2OK;
}

static void rc_reset_values(rc_instance* c) {
    const rc_model* m = c->model;
    int k;
    int n_real = m->n_inputs + m->n_outputs + m->n_real_parameters;
    for (k = 0; k < n_real; k++) c->real[k] = m->real_start[k];
    for (k = 0; k < m->n_integers; k++) c->integers[k] = m->integers[k].start;
    for (k = 0; k < m->n_booleans; k++) c->booleans[k] = m->booleans[k].start;
    for (k = 0; k < m->n_strings; k++) {
        free(c->strings[k]);
        c->strings[k] = rc_strdup(m->strings[k].start);
    }
    for (k = 0; k < m->n_states; k++) c->x[k] = 0.0;
    for (k = 0; k < m->n_symbolic; k++) c->P[k] = 0.0;
    c->state = RC_INSTANTIATED;
    c->prepared = 0;
    c->time = 0.0;
    c->stale = 1;
    c->integrator = RC_RK4;
    c->substeps = 1;
    c->failure[0] = '\0';
}

static void rc_free(rc_instance* c) {
    int k;
    if (c == NULL) return;
    if (c->strings) {
        for (k = 0; k < c->model->n_strings; k++) free(c->strings[k]);
    }
    free(c->strings);
    free(c->instance_name);
    free(c->real);
    free(c->integers);
    free(c->booleans);
    free(c->x);
    free(c->P);
    free((void*)c->arg);
    free(c->res);
    free(c->iw);
    free(c->w);
    free(c->integrator_work);
    free(c->check_flags);
    free(c);
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions* functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    const rc_model* m = &RC_MODEL;
    rc_instance* c;
    int sz_arg = 5, sz_res = 1, sz_iw = 0, sz_w = 0, n_real;
    const rc_function* all[5];
    int k;
    (void)fmuResourceLocation;
    (void)visible;
    c = (rc_instance*)calloc(1, sizeof(rc_instance));
    if (c == NULL) return NULL;
    c->model = m;
    c->instance_name = rc_strdup(instanceName ? instanceName : "");
    if (functions) c->callbacks = *functions;
    c->logging_on = loggingOn ? 1 : 0;
    if (fmuType != fmi2CoSimulation) {
        rc_log(c, fmi2Error, "%s supports co-simulation only", m->identifier);
        rc_free(c);
        return NULL;
    }
    if (fmuGUID == NULL || strcmp(fmuGUID, m->guid) != 0) {
        rc_log(c, fmi2Error, "GUID %s does not match this FMU's %s", fmuGUID ? fmuGUID : "(null)", m->guid);
        rc_free(c);
        return NULL;
    }
    all[0] = &m->output;
    all[1] = &m->derivative;
    all[2] = &m->initial_state;
    all[3] = &m->checks;
    all[4] = &m->advance;
    for (k = 0; k < 5; k++) {
        if (all[k]->eval == NULL) continue;
        sz_arg = rc_max(sz_arg, all[k]->sz_arg);
        sz_res = rc_max(sz_res, all[k]->sz_res);
        sz_iw = rc_max(sz_iw, all[k]->sz_iw);
        sz_w = rc_max(sz_w, all[k]->sz_w);
    }
    n_real = m->n_inputs + m->n_outputs + m->n_real_parameters;
    c->real = (double*)calloc((size_t)rc_max(n_real, 1), sizeof(double));
    c->integers = (int*)calloc((size_t)rc_max(m->n_integers, 1), sizeof(int));
    c->booleans = (int*)calloc((size_t)rc_max(m->n_booleans, 1), sizeof(int));
    c->strings = (char**)calloc((size_t)rc_max(m->n_strings, 1), sizeof(char*));
    c->x = (double*)calloc((size_t)rc_max(m->n_states, 1), sizeof(double));
    c->P = (double*)calloc((size_t)rc_max(m->n_symbolic, 1), sizeof(double));
    c->arg = (const double**)calloc((size_t)sz_arg, sizeof(double*));
    c->res = (double**)calloc((size_t)sz_res, sizeof(double*));
    c->iw = (rc_casadi_int*)calloc((size_t)rc_max(sz_iw, 1), sizeof(rc_casadi_int));
    c->w = (double*)calloc((size_t)rc_max(sz_w, 1), sizeof(double));
    c->integrator_work = (double*)calloc((size_t)rc_max(5 * m->n_states, 1), sizeof(double));
    c->check_flags = (double*)calloc((size_t)rc_max(m->n_checks, 1), sizeof(double));
    if (!c->real || !c->integers || !c->booleans || !c->strings || !c->x || !c->P || !c->arg || !c->res
        || !c->iw || !c->w || !c->integrator_work || !c->check_flags) {
        rc_log(c, fmi2Fatal, "out of memory");
        rc_free(c);
        return NULL;
    }
    rc_reset_values(c);
    return (fmi2Component)c;
}

void fmi2FreeInstance(fmi2Component component) { rc_free((rc_instance*)component); }

fmi2Status fmi2SetupExperiment(fmi2Component component, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    rc_instance* c = (rc_instance*)component;
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    if (!rc_allowed(c, "fmi2SetupExperiment", RC_INSTANTIATED)) return fmi2Error;
    c->time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component component) {
    rc_instance* c = (rc_instance*)component;
    if (!rc_allowed(c, "fmi2EnterInitializationMode", RC_INSTANTIATED)) return fmi2Error;
    c->state = RC_INITIALIZATION;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component component) {
    rc_instance* c = (rc_instance*)component;
    if (!rc_allowed(c, "fmi2ExitInitializationMode", RC_INITIALIZATION)) return fmi2Error;
    if (!rc_prepare(c)) {
        c->state = RC_ERROR;
        snprintf(c->failure, sizeof c->failure, "%s", c->message);
        return fmi2Error;
    }
    c->state = RC_STEP_COMPLETE;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component component) {
    rc_instance* c = (rc_instance*)component;
    if (!rc_allowed(c, "fmi2Terminate", RC_STEP_COMPLETE | RC_ERROR)) return fmi2Error;
    c->state = RC_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component component) {
    rc_instance* c = (rc_instance*)component;
    if (c == NULL) return fmi2Error;
    rc_reset_values(c);
    return fmi2OK;
}

/* -- getting and setting values ------------------------------------------------------------- */

#define RC_ANY_STATE (RC_INSTANTIATED | RC_INITIALIZATION | RC_STEP_COMPLETE | RC_TERMINATED | RC_ERROR)

static int rc_bad_reference(rc_instance* c, const char* call, fmi2ValueReference vr) {
    rc_log(c, fmi2Error, "%s: value reference %u is not a variable of this type", call, (unsigned)vr);
    return 0;
}

fmi2Status fmi2GetReal(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    rc_instance* c = (rc_instance*)component;
    const rc_model* m;
    size_t k;
    int n_real;
    if (!rc_allowed(c, "fmi2GetReal", RC_ANY_STATE)) return fmi2Error;
    m = c->model;
    n_real = m->n_inputs + m->n_outputs + m->n_real_parameters;
    for (k = 0; k < nvr; k++) {
        int r = (int)vr[k];
        if (r >= n_real) return rc_bad_reference(c, "fmi2GetReal", vr[k]), fmi2Error;
        if (r >= m->n_inputs && r < m->n_inputs + m->n_outputs) {
            if (c->state == RC_ERROR) {
                value[k] = NAN;
                continue;
            }
            if (!c->prepared) {
                if (!rc_prepare(c)) return fmi2Error;
            }
            if (c->stale) rc_evaluate(c);
        }
        value[k] = c->real[r];
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    rc_instance* c = (rc_instance*)component;
    const rc_model* m;
    size_t k;
    if (!rc_allowed(c, "fmi2SetReal", RC_INSTANTIATED | RC_INITIALIZATION | RC_STEP_COMPLETE)) return fmi2Error;
    m = c->model;
    for (k = 0; k < nvr; k++) {
        int r = (int)vr[k];
        if (r < m->n_inputs) {
            c->real[r] = value[k];
            if (m->feedthrough) c->stale = 1;
        } else if (r < m->n_inputs + m->n_outputs) {
            rc_log(c, fmi2Error, "%s is an output and cannot be set", m->real_names[r]);
            return fmi2Error;
        } else if (r < m->n_inputs + m->n_outputs + m->n_real_parameters) {
            if (c->state == RC_STEP_COMPLETE) {
                rc_log(c, fmi2Error, "parameter %s is fixed after initialisation", m->real_names[r]);
                return fmi2Error;
            }
            if (!rc_check_real_parameter(c, r, value[k])) return fmi2Error;
            c->real[r] = value[k];
            c->prepared = 0;
        } else {
            return rc_bad_reference(c, "fmi2SetReal", vr[k]), fmi2Error;
        }
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    rc_instance* c = (rc_instance*)component;
    size_t k;
    if (!rc_allowed(c, "fmi2GetInteger", RC_ANY_STATE)) return fmi2Error;
    for (k = 0; k < nvr; k++) {
        int i = (int)vr[k] - c->model->first_integer_vr;
        if (i < 0 || i >= c->model->n_integers) return rc_bad_reference(c, "fmi2GetInteger", vr[k]), fmi2Error;
        value[k] = c->integers[i];
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    rc_instance* c = (rc_instance*)component;
    size_t k;
    if (!rc_allowed(c, "fmi2SetInteger", RC_INSTANTIATED | RC_INITIALIZATION)) return fmi2Error;
    for (k = 0; k < nvr; k++) {
        int i = (int)vr[k] - c->model->first_integer_vr;
        const rc_integer_parameter* p;
        if (i < 0 || i >= c->model->n_integers) return rc_bad_reference(c, "fmi2SetInteger", vr[k]), fmi2Error;
        p = &c->model->integers[i];
        if (p->has_min && value[k] < p->min) {
            rc_log(c, fmi2Error, "%s.%s = %d is below its minimum %d", c->model->model_name, p->name, value[k], p->min);
            return fmi2Error;
        }
        if (p->has_max && value[k] > p->max) {
            rc_log(c, fmi2Error, "%s.%s = %d is above its maximum %d", c->model->model_name, p->name, value[k], p->max);
            return fmi2Error;
        }
        c->integers[i] = value[k];
        c->prepared = 0;
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    rc_instance* c = (rc_instance*)component;
    size_t k;
    if (!rc_allowed(c, "fmi2GetBoolean", RC_ANY_STATE)) return fmi2Error;
    for (k = 0; k < nvr; k++) {
        int i = (int)vr[k] - c->model->first_boolean_vr;
        if (i < 0 || i >= c->model->n_booleans) return rc_bad_reference(c, "fmi2GetBoolean", vr[k]), fmi2Error;
        value[k] = c->booleans[i];
    }
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    rc_instance* c = (rc_instance*)component;
    size_t k;
    if (!rc_allowed(c, "fmi2SetBoolean", RC_INSTANTIATED | RC_INITIALIZATION)) return fmi2Error;
    for (k = 0; k < nvr; k++) {
        int i = (int)vr[k] - c->model->first_boolean_vr;
        if (i < 0 || i >= c->model->n_booleans) return rc_bad_reference(c, "fmi2SetBoolean", vr[k]), fmi2Error;
        c->booleans[i] = value[k] ? 1 : 0;
        c->prepared = 0;
    }
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    rc_instance* c = (rc_instance*)component;
    size_t k;
    if (!rc_allowed(c, "fmi2GetString", RC_ANY_STATE)) return fmi2Error;
    for (k = 0; k < nvr; k++) {
        int i = rc_string_index(c->model, vr[k]);
        if (i < 0) return rc_bad_reference(c, "fmi2GetString", vr[k]), fmi2Error;
        value[k] = c->strings[i];
    }
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component component, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    rc_instance* c = (rc_instance*)component;
    size_t k;
    if (!rc_allowed(c, "fmi2SetString", RC_INSTANTIATED | RC_INITIALIZATION)) return fmi2Error;
    for (k = 0; k < nvr; k++) {
        int i = rc_string_index(c->model, vr[k]);
        char* copy;
        if (i < 0) return rc_bad_reference(c, "fmi2SetString", vr[k]), fmi2Error;
        copy = rc_strdup(value[k]);
        if (copy == NULL) return fmi2Fatal;
        free(c->strings[i]);
        c->strings[i] = copy;
        c->prepared = 0;
    }
    return fmi2OK;
}

/* -- co-simulation ---------------------------------------------------------------------------- */

fmi2Status fmi2DoStep(fmi2Component component, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    rc_instance* c = (rc_instance*)component;
    double t = currentCommunicationPoint, h = communicationStepSize;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (c != NULL && c->state == RC_ERROR) {
        rc_log(c, fmi2Error, "cannot step: %s", c->failure[0] ? c->failure : "the FMU failed");
        return fmi2Error;
    }
    if (!rc_allowed(c, "fmi2DoStep", RC_STEP_COMPLETE)) return fmi2Error;
    if (!(h > 0.0)) {
        rc_log(c, fmi2Error, "fmi2DoStep: the step size must be positive, got %g", h);
        return fmi2Error;
    }
    /* LazyEvaluation.step: the model's outputs are brought to t before it advances; what
     * evaluate() leaves for advance() is inside the traced advance (evaluated at t) */
    if (!rc_advance(c, t, h)) {
        c->state = RC_ERROR;
        rc_log(c, fmi2Error, "%s", c->failure);
        return fmi2Error;
    }
    c->time = t + h;
    c->stale = 1;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component component) {
    rc_instance* c = (rc_instance*)component;
    if (c) rc_log(c, fmi2Error, "fmi2CancelStep: steps are not asynchronous");
    return fmi2Error;
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    rc_instance* c = (rc_instance*)component;
    (void)vr; (void)nvr; (void)order; (void)value;
    if (c) rc_log(c, fmi2Error, "fmi2SetRealInputDerivatives: canInterpolateInputs is false");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component component, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    rc_instance* c = (rc_instance*)component;
    (void)vr; (void)nvr; (void)order; (void)value;
    if (c) rc_log(c, fmi2Error, "fmi2GetRealOutputDerivatives: maxOutputDerivativeOrder is 0");
    return fmi2Error;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component component, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    rc_instance* c = (rc_instance*)component;
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    if (c) rc_log(c, fmi2Error, "fmi2GetDirectionalDerivative: providesDirectionalDerivative is false");
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component component, const fmi2StatusKind s, fmi2Status* value) {
    (void)component; (void)s; (void)value;
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component component, const fmi2StatusKind s, fmi2Real* value) {
    rc_instance* c = (rc_instance*)component;
    if (c != NULL && s == fmi2LastSuccessfulTime) {
        *value = c->time;
        return fmi2OK;
    }
    return fmi2Discard;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component component, const fmi2StatusKind s, fmi2Integer* value) {
    (void)component; (void)s; (void)value;
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component component, const fmi2StatusKind s, fmi2Boolean* value) {
    rc_instance* c = (rc_instance*)component;
    if (c != NULL && s == fmi2Terminated) {
        *value = fmi2False;
        return fmi2OK;
    }
    return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component component, const fmi2StatusKind s, fmi2String* value) {
    (void)component; (void)s; (void)value;
    return fmi2Discard;
}

/* -- FMU state ---------------------------------------------------------------------------------- */

static void rc_free_snapshot(const rc_model* m, rc_snapshot* s) {
    int k;
    if (s == NULL) return;
    if (s->strings) {
        for (k = 0; k < m->n_strings; k++) free(s->strings[k]);
    }
    free(s->strings);
    free(s->real);
    free(s->integers);
    free(s->booleans);
    free(s->x);
    free(s->P);
    free(s);
}

static rc_snapshot* rc_new_snapshot(const rc_model* m) {
    rc_snapshot* s = (rc_snapshot*)calloc(1, sizeof(rc_snapshot));
    int n_real = m->n_inputs + m->n_outputs + m->n_real_parameters;
    if (s == NULL) return NULL;
    s->real = (double*)calloc((size_t)rc_max(n_real, 1), sizeof(double));
    s->integers = (int*)calloc((size_t)rc_max(m->n_integers, 1), sizeof(int));
    s->booleans = (int*)calloc((size_t)rc_max(m->n_booleans, 1), sizeof(int));
    s->strings = (char**)calloc((size_t)rc_max(m->n_strings, 1), sizeof(char*));
    s->x = (double*)calloc((size_t)rc_max(m->n_states, 1), sizeof(double));
    s->P = (double*)calloc((size_t)rc_max(m->n_symbolic, 1), sizeof(double));
    if (!s->real || !s->integers || !s->booleans || !s->strings || !s->x || !s->P) {
        rc_free_snapshot(m, s);
        return NULL;
    }
    return s;
}

/* copy the state of `c` into `s` (to_snapshot) or back (!to_snapshot); 0 when out of memory */
static int rc_copy_state(rc_instance* c, rc_snapshot* s, int to_snapshot) {
    const rc_model* m = c->model;
    size_t n_real = (size_t)(m->n_inputs + m->n_outputs + m->n_real_parameters);
    int k;
    if (to_snapshot) {
        s->state = c->state; s->prepared = c->prepared; s->stale = c->stale; s->time = c->time;
        s->integrator = c->integrator; s->substeps = c->substeps;
        memcpy(s->failure, c->failure, sizeof s->failure);
        memcpy(s->real, c->real, n_real * sizeof(double));
        memcpy(s->integers, c->integers, (size_t)m->n_integers * sizeof(int));
        memcpy(s->booleans, c->booleans, (size_t)m->n_booleans * sizeof(int));
        memcpy(s->x, c->x, (size_t)m->n_states * sizeof(double));
        memcpy(s->P, c->P, (size_t)m->n_symbolic * sizeof(double));
        for (k = 0; k < m->n_strings; k++) {
            free(s->strings[k]);
            s->strings[k] = rc_strdup(c->strings[k]);
            if (s->strings[k] == NULL) return 0;
        }
    } else {
        c->state = s->state; c->prepared = s->prepared; c->stale = s->stale; c->time = s->time;
        c->integrator = s->integrator; c->substeps = s->substeps;
        memcpy(c->failure, s->failure, sizeof c->failure);
        memcpy(c->real, s->real, n_real * sizeof(double));
        memcpy(c->integers, s->integers, (size_t)m->n_integers * sizeof(int));
        memcpy(c->booleans, s->booleans, (size_t)m->n_booleans * sizeof(int));
        memcpy(c->x, s->x, (size_t)m->n_states * sizeof(double));
        memcpy(c->P, s->P, (size_t)m->n_symbolic * sizeof(double));
        for (k = 0; k < m->n_strings; k++) {
            char* copy = rc_strdup(s->strings[k]);
            if (copy == NULL) return 0;
            free(c->strings[k]);
            c->strings[k] = copy;
        }
    }
    return 1;
}

fmi2Status fmi2GetFMUstate(fmi2Component component, fmi2FMUstate* FMUstate) {
    rc_instance* c = (rc_instance*)component;
    rc_snapshot* s;
    if (!rc_allowed(c, "fmi2GetFMUstate", RC_ANY_STATE)) return fmi2Error;
    s = (rc_snapshot*)*FMUstate;
    if (s == NULL) s = rc_new_snapshot(c->model);
    if (s == NULL || !rc_copy_state(c, s, 1)) {
        rc_log(c, fmi2Fatal, "out of memory");
        return fmi2Fatal;
    }
    *FMUstate = (fmi2FMUstate)s;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component component, fmi2FMUstate FMUstate) {
    rc_instance* c = (rc_instance*)component;
    if (!rc_allowed(c, "fmi2SetFMUstate", RC_ANY_STATE)) return fmi2Error;
    if (FMUstate == NULL) {
        rc_log(c, fmi2Error, "fmi2SetFMUstate: no state given");
        return fmi2Error;
    }
    if (!rc_copy_state(c, (rc_snapshot*)FMUstate, 0)) {
        rc_log(c, fmi2Fatal, "out of memory");
        return fmi2Fatal;
    }
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component component, fmi2FMUstate* FMUstate) {
    rc_instance* c = (rc_instance*)component;
    if (c == NULL || FMUstate == NULL) return fmi2Error;
    rc_free_snapshot(c->model, (rc_snapshot*)*FMUstate);
    *FMUstate = NULL;
    return fmi2OK;
}

/* Serialized layout: a header of 8 ints (magic, state, prepared, stale, integrator, substeps,
 * length of the strings block, reserved), time, the Real values, x, P as doubles, the Integer
 * and Boolean values as ints, the failure text, then the strings, each NUL-terminated. */
#define RC_MAGIC 0x52435331  /* "RCS1" */

static size_t rc_serialized_size(rc_instance* c, size_t* strings_size) {
    const rc_model* m = c->model;
    size_t n_real = (size_t)(m->n_inputs + m->n_outputs + m->n_real_parameters), size = 0;
    int k;
    *strings_size = 0;
    for (k = 0; k < m->n_strings; k++) *strings_size += strlen(c->strings[k]) + 1;
    size += 8 * sizeof(int) + sizeof(double) * (1 + n_real + (size_t)m->n_states + (size_t)m->n_symbolic);
    size += sizeof(int) * (size_t)(m->n_integers + m->n_booleans) + RC_MESSAGE_SIZE + *strings_size;
    return size;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component component, fmi2FMUstate FMUstate, size_t* size) {
    rc_instance* c = (rc_instance*)component;
    rc_snapshot* s = (rc_snapshot*)FMUstate;
    rc_instance view;
    size_t strings_size;
    if (c == NULL || s == NULL) return fmi2Error;
    view = *c;
    view.strings = s->strings;
    *size = rc_serialized_size(&view, &strings_size);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component component, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                 size_t size) {
    rc_instance* c = (rc_instance*)component;
    rc_snapshot* s = (rc_snapshot*)FMUstate;
    const rc_model* m;
    rc_instance view;
    size_t strings_size, needed, n_real, offset = 0;
    int header[8], k;
    if (c == NULL || s == NULL) return fmi2Error;
    m = c->model;
    view = *c;
    view.strings = s->strings;
    needed = rc_serialized_size(&view, &strings_size);
    if (size < needed) {
        rc_log(c, fmi2Error, "fmi2SerializeFMUstate: %lu bytes given, %lu needed", (unsigned long)size,
               (unsigned long)needed);
        return fmi2Error;
    }
    n_real = (size_t)(m->n_inputs + m->n_outputs + m->n_real_parameters);
    header[0] = RC_MAGIC; header[1] = s->state; header[2] = s->prepared; header[3] = s->stale;
    header[4] = s->integrator; header[5] = s->substeps; header[6] = (int)strings_size; header[7] = 0;
#define RC_PUT(pointer, bytes) do { memcpy(serializedState + offset, (pointer), (bytes)); offset += (bytes); } while (0)
    RC_PUT(header, sizeof header);
    RC_PUT(&s->time, sizeof(double));
    RC_PUT(s->real, n_real * sizeof(double));
    RC_PUT(s->x, (size_t)m->n_states * sizeof(double));
    RC_PUT(s->P, (size_t)m->n_symbolic * sizeof(double));
    RC_PUT(s->integers, (size_t)m->n_integers * sizeof(int));
    RC_PUT(s->booleans, (size_t)m->n_booleans * sizeof(int));
    RC_PUT(s->failure, RC_MESSAGE_SIZE);
    for (k = 0; k < m->n_strings; k++) RC_PUT(s->strings[k], strlen(s->strings[k]) + 1);
#undef RC_PUT
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component component, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate* FMUstate) {
    rc_instance* c = (rc_instance*)component;
    const rc_model* m;
    rc_snapshot* s;
    size_t n_real, offset = 0, fixed;
    int header[8], k;
    if (c == NULL || FMUstate == NULL) return fmi2Error;
    m = c->model;
    n_real = (size_t)(m->n_inputs + m->n_outputs + m->n_real_parameters);
    fixed = 8 * sizeof(int) + sizeof(double) * (1 + n_real + (size_t)m->n_states + (size_t)m->n_symbolic)
          + sizeof(int) * (size_t)(m->n_integers + m->n_booleans) + RC_MESSAGE_SIZE;
    if (size < fixed) {
        rc_log(c, fmi2Error, "fmi2DeSerializeFMUstate: %lu bytes are not a state of this FMU", (unsigned long)size);
        return fmi2Error;
    }
    memcpy(header, serializedState, sizeof header);
    if (header[0] != RC_MAGIC || fixed + (size_t)header[6] != size) {
        rc_log(c, fmi2Error, "fmi2DeSerializeFMUstate: not a serialized state of this FMU");
        return fmi2Error;
    }
    s = rc_new_snapshot(m);
    if (s == NULL) return fmi2Fatal;
    s->state = header[1]; s->prepared = header[2]; s->stale = header[3];
    s->integrator = header[4]; s->substeps = header[5];
    offset = sizeof header;
#define RC_GET(pointer, bytes) do { memcpy((pointer), serializedState + offset, (bytes)); offset += (bytes); } while (0)
    RC_GET(&s->time, sizeof(double));
    RC_GET(s->real, n_real * sizeof(double));
    RC_GET(s->x, (size_t)m->n_states * sizeof(double));
    RC_GET(s->P, (size_t)m->n_symbolic * sizeof(double));
    RC_GET(s->integers, (size_t)m->n_integers * sizeof(int));
    RC_GET(s->booleans, (size_t)m->n_booleans * sizeof(int));
    RC_GET(s->failure, RC_MESSAGE_SIZE);
#undef RC_GET
    s->failure[RC_MESSAGE_SIZE - 1] = '\0';
    for (k = 0; k < m->n_strings; k++) {
        const char* text = (const char*)serializedState + offset;
        size_t length = 0;
        while (offset + length < size && text[length] != '\0') length++;
        if (offset + length >= size) {
            rc_free_snapshot(m, s);
            rc_log(c, fmi2Error, "fmi2DeSerializeFMUstate: truncated strings");
            return fmi2Error;
        }
        s->strings[k] = rc_strdup(text);
        offset += length + 1;
    }
    if (*FMUstate) rc_free_snapshot(m, (rc_snapshot*)*FMUstate);
    *FMUstate = (fmi2FMUstate)s;
    return fmi2OK;
}
