/* The model side of robocosim's C test FMUs: one model per .c file, version-neutral.
 *
 * A shell (fmi2_shell.c or fmi3_shell.c) implements the FMI API on top of these few
 * functions. Every variable lives in one slot per value reference: Float64/Real values in
 * r[], Integer/Enumeration in i[], Boolean in b[], String in s[] (a variable uses the slot
 * of its own type only). An array variable (FMI 3.0) takes `model_size(vr)` consecutive
 * slots starting at its value reference.
 */
#ifndef ROBOCOSIM_TEST_MODEL_H
#define ROBOCOSIM_TEST_MODEL_H

#include <stddef.h>

#define MAX_SLOTS 128
#define MAX_STRING 128
#define COMPLETED_STEPS (MAX_SLOTS - 1) /* i[] slot the shells count fmiXCompletedIntegratorStep calls in */

typedef struct {
    double time;
    double r[MAX_SLOTS];
    long long i[MAX_SLOTS];
    int b[MAX_SLOTS];
    char s[MAX_SLOTS][MAX_STRING];
    /* set by model_event */
    int values_changed;
    int next_time_defined;
    double next_time;
    int terminate;
    int initialized;
} Model;

/* constants each model defines */
extern const int MODEL_NX;                  /* continuous states */
extern const int MODEL_NZ;                  /* event indicators */
extern const unsigned MODEL_STATES[];       /* value references of the states */
extern const unsigned MODEL_DERIVATIVES[];  /* and of their derivatives */

void model_start(Model *m);                 /* start values (at instantiation and reset) */
void model_initialize(Model *m);            /* calculated start values, at exit of initialization */
void model_calculate(Model *m);             /* outputs and derivatives from states, inputs, time */
void model_indicators(Model *m, double *z); /* event indicators */
void model_event(Model *m);                 /* in Event Mode at m->time: update discrete states */
size_t model_size(unsigned vr);             /* elements of variable vr (1 for a scalar) */

#endif
