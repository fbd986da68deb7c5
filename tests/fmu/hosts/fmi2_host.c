/* A minimal FMI 2.0 co-simulation master in C, with no Python anywhere: the test of the
 * standalone FMUs (tests/fmu/test_standalone.py) compiles it and runs seed 004 simulation 1.
 *
 * It runs robocosim's Gauss-Seidel algorithm (DESIGN.md, "Master semantics") on the system
 * described by a plan file (argv[1]), whose lines are
 *
 *   component <index> <library> <guid> <instance name>   (in evaluation order)
 *   real|integer|string <component> <value reference> <value>   (parameters)
 *   connect <source component> <vr> <target component> <vr>
 *   record <component> <vr>
 *   run <start time> <step> <number of steps>
 *
 * At each t_k = t0 + k h: every component in order gets those of its inputs whose sources
 * were read in this pass, then reports its outputs; the remaining inputs are set; the row is
 * printed ("%.17g" per value, t first); then every component steps to t_k + h.
 * The loop's time per step goes to stderr as "us_per_step <value>"; with a second argument
 * --no-rows nothing is printed per row (the loop is then the FMUs' calls alone).
 */
#ifndef _WIN32
#define _POSIX_C_SOURCE 200809L  /* clock_gettime */
#endif
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifdef _WIN32
#include <windows.h>
typedef HMODULE library_t;
static library_t open_library(const char* path) { return LoadLibraryA(path); }
static void* symbol(library_t library, const char* name) { return (void*)GetProcAddress(library, name); }
static double now_us(void) {
    LARGE_INTEGER count, frequency;
    QueryPerformanceCounter(&count);
    QueryPerformanceFrequency(&frequency);
    return (double)count.QuadPart * 1e6 / (double)frequency.QuadPart;
}
#else
#include <dlfcn.h>
#include <time.h>
typedef void* library_t;
static library_t open_library(const char* path) { return dlopen(path, RTLD_NOW | RTLD_LOCAL); }
static void* symbol(library_t library, const char* name) { return dlsym(library, name); }
static double now_us(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e6 + (double)ts.tv_nsec / 1e3;
}
#endif

#include "fmi2Functions.h"

#define MAX_COMPONENTS 8
#define MAX_ITEMS 256

typedef struct {
    fmi2InstantiateTYPE* instantiate;
    fmi2FreeInstanceTYPE* free_instance;
    fmi2SetupExperimentTYPE* setup_experiment;
    fmi2EnterInitializationModeTYPE* enter_initialization;
    fmi2ExitInitializationModeTYPE* exit_initialization;
    fmi2TerminateTYPE* terminate;
    fmi2SetRealTYPE* set_real;
    fmi2GetRealTYPE* get_real;
    fmi2SetIntegerTYPE* set_integer;
    fmi2SetStringTYPE* set_string;
    fmi2DoStepTYPE* do_step;
    fmi2Component instance;
    char name[128];
} component_t;

typedef struct { int source, source_vr, target, target_vr; } connection_t;
typedef struct { int component, vr; } record_t;

static void logger(fmi2ComponentEnvironment environment, fmi2String instance, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    va_list args;
    (void)environment;
    va_start(args, message);
    fprintf(stderr, "[%s %d %s] ", instance, (int)status, category);
    vfprintf(stderr, message, args);
    fprintf(stderr, "\n");
    va_end(args);
}

static void fail(const char* what, const char* detail) {
    fprintf(stderr, "host: %s %s\n", what, detail ? detail : "");
    exit(1);
}

#define CHECK(call, what) do { if ((call) > fmi2Warning) fail("failed:", what); } while (0)

static void* need(library_t library, const char* name) {
    void* f = symbol(library, name);
    if (f == NULL) fail("missing symbol", name);
    return f;
}

int main(int argc, char** argv) {
    static component_t components[MAX_COMPONENTS];
    static connection_t connections[MAX_ITEMS];
    static record_t records[MAX_ITEMS];
    static int applied[MAX_ITEMS];
    static double values[MAX_ITEMS];
    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    int n_components = 0, n_connections = 0, n_records = 0, print_rows;
    double t0 = 0.0, h = 0.0, start, elapsed;
    long n_steps = 0, k;
    char kind[32];
    FILE* plan;
    int i, j;
    if (argc < 2 || argc > 3) fail("usage: host <plan file> [--no-rows]", NULL);
    print_rows = !(argc == 3 && strcmp(argv[2], "--no-rows") == 0);
    plan = fopen(argv[1], "r");
    if (plan == NULL) fail("cannot open", argv[1]);
    while (fscanf(plan, "%31s", kind) == 1) {
        if (strcmp(kind, "component") == 0) {
            char library_path[1024], guid[128];
            library_t library;
            component_t* c;
            if (fscanf(plan, "%d %1023s %127s", &i, library_path, guid) != 3 || i != n_components) fail("bad component line", NULL);
            c = &components[n_components++];
            if (fscanf(plan, "%127s", c->name) != 1) fail("bad component name", NULL);
            library = open_library(library_path);
            if (library == NULL) fail("cannot load", library_path);
            c->instantiate = (fmi2InstantiateTYPE*)need(library, "fmi2Instantiate");
            c->free_instance = (fmi2FreeInstanceTYPE*)need(library, "fmi2FreeInstance");
            c->setup_experiment = (fmi2SetupExperimentTYPE*)need(library, "fmi2SetupExperiment");
            c->enter_initialization = (fmi2EnterInitializationModeTYPE*)need(library, "fmi2EnterInitializationMode");
            c->exit_initialization = (fmi2ExitInitializationModeTYPE*)need(library, "fmi2ExitInitializationMode");
            c->terminate = (fmi2TerminateTYPE*)need(library, "fmi2Terminate");
            c->set_real = (fmi2SetRealTYPE*)need(library, "fmi2SetReal");
            c->get_real = (fmi2GetRealTYPE*)need(library, "fmi2GetReal");
            c->set_integer = (fmi2SetIntegerTYPE*)need(library, "fmi2SetInteger");
            c->set_string = (fmi2SetStringTYPE*)need(library, "fmi2SetString");
            c->do_step = (fmi2DoStepTYPE*)need(library, "fmi2DoStep");
            c->instance = c->instantiate(c->name, fmi2CoSimulation, guid, "", &callbacks, fmi2False, fmi2False);
            if (c->instance == NULL) fail("cannot instantiate", c->name);
        } else if (strcmp(kind, "real") == 0 || strcmp(kind, "integer") == 0 || strcmp(kind, "string") == 0) {
            unsigned int vr;
            char text[256];
            if (fscanf(plan, "%d %u %255s", &i, &vr, text) != 3 || i >= n_components) fail("bad parameter line", NULL);
            if (kind[0] == 'r') {
                double value = strtod(text, NULL);
                CHECK(components[i].set_real(components[i].instance, &vr, 1, &value), text);
            } else if (kind[0] == 'i') {
                int value = atoi(text);
                CHECK(components[i].set_integer(components[i].instance, &vr, 1, &value), text);
            } else {
                fmi2String value = text;
                CHECK(components[i].set_string(components[i].instance, &vr, 1, &value), text);
            }
        } else if (strcmp(kind, "connect") == 0) {
            connection_t* c = &connections[n_connections++];
            if (fscanf(plan, "%d %d %d %d", &c->source, &c->source_vr, &c->target, &c->target_vr) != 4) fail("bad connect line", NULL);
        } else if (strcmp(kind, "record") == 0) {
            record_t* r = &records[n_records++];
            if (fscanf(plan, "%d %d", &r->component, &r->vr) != 2) fail("bad record line", NULL);
        } else if (strcmp(kind, "run") == 0) {
            if (fscanf(plan, "%lf %lf %ld", &t0, &h, &n_steps) != 3) fail("bad run line", NULL);
        } else {
            fail("unknown plan line", kind);
        }
    }
    fclose(plan);
    for (i = 0; i < n_components; i++) {
        component_t* c = &components[i];
        CHECK(c->setup_experiment(c->instance, fmi2False, 0.0, t0, fmi2True, t0 + n_steps * h), "fmi2SetupExperiment");
        CHECK(c->enter_initialization(c->instance), "fmi2EnterInitializationMode");
        CHECK(c->exit_initialization(c->instance), "fmi2ExitInitializationMode");
    }
    start = now_us();
    for (k = 0; k <= n_steps; k++) {
        double t = t0 + k * h;
        for (j = 0; j < n_connections; j++) applied[j] = 0;
        for (i = 0; i < n_components; i++) {
            component_t* c = &components[i];
            for (j = 0; j < n_connections; j++) {  /* inputs whose sources were read in this pass */
                connection_t* x = &connections[j];
                if (x->target == i && x->source < i) {
                    fmi2ValueReference vr = (fmi2ValueReference)x->target_vr;
                    CHECK(c->set_real(c->instance, &vr, 1, &values[j]), "fmi2SetReal");
                    applied[j] = 1;
                }
            }
            for (j = 0; j < n_connections; j++) {  /* this component's outputs that feed others */
                connection_t* x = &connections[j];
                if (x->source == i) {
                    fmi2ValueReference vr = (fmi2ValueReference)x->source_vr;
                    CHECK(c->get_real(c->instance, &vr, 1, &values[j]), "fmi2GetReal");
                }
            }
        }
        for (j = 0; j < n_connections; j++) {  /* the remaining inputs */
            connection_t* x = &connections[j];
            if (!applied[j]) {
                fmi2ValueReference vr = (fmi2ValueReference)x->target_vr;
                CHECK(components[x->target].set_real(components[x->target].instance, &vr, 1, &values[j]), "fmi2SetReal");
            }
        }
        if (print_rows) printf("%.17g", t);
        for (j = 0; j < n_records && print_rows; j++) {
            fmi2ValueReference vr = (fmi2ValueReference)records[j].vr;
            double value;
            CHECK(components[records[j].component].get_real(components[records[j].component].instance, &vr, 1, &value), "fmi2GetReal");
            printf(",%.17g", value);
        }
        if (print_rows) printf("\n");
        if (k == n_steps) break;
        for (i = 0; i < n_components; i++) {
            CHECK(components[i].do_step(components[i].instance, t, h, fmi2True), "fmi2DoStep");
        }
    }
    elapsed = now_us() - start;
    fprintf(stderr, "us_per_step %.4f\n", elapsed / (double)(n_steps > 0 ? n_steps : 1));
    for (i = 0; i < n_components; i++) {
        components[i].terminate(components[i].instance);
        components[i].free_instance(components[i].instance);
    }
    return 0;
}
