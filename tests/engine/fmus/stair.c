/* A stair: y = floor(t / period) steps up at every multiple of period (time events), and
 * x' = y integrates it. Closed form with k = floor(t / period):
 * x(t) = period k (k - 1) / 2 + k (t - k period).
 * vr: 1 x, 2 der(x), 3 y (discrete output), 4 period (parameter), 5 steps (Integer output) */
#include <math.h>
#include "model.h"

const int MODEL_NX = 1;
const int MODEL_NZ = 0;
const unsigned MODEL_STATES[] = {1};
const unsigned MODEL_DERIVATIVES[] = {2};

void model_start(Model *m) { m->r[1] = 0.0; m->r[3] = 0.0; m->r[4] = 0.25; m->i[5] = 0; }

void model_initialize(Model *m) { m->r[1] = 0.0; m->r[3] = 0.0; m->i[5] = 0; }

void model_calculate(Model *m) { m->r[2] = m->r[3]; }

void model_indicators(Model *m, double *z) { (void)m; (void)z; }

void model_event(Model *m) {
    double period = m->r[4];
    /* the step number this instant belongs to (a time event lands on k * period) */
    long long k = (long long)floor(m->time / period + 1e-9);
    if (k != m->i[5]) { m->i[5] = k; m->r[3] = (double)k; }
    m->next_time_defined = 1;
    m->next_time = (double)(k + 1) * period;
}

size_t model_size(unsigned vr) { (void)vr; return 1; }
