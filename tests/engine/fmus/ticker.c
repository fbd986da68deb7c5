/* A ticker: outputs of every FMI 2.0 type, closed-form functions of time (no states, so it is
 * built for co-simulation too). With k = floor(t / period):
 * count = k (Integer), odd = k mod 2 == 1 (Boolean), level = t (Real),
 * mode = 1 + k mod 3 (Enumeration Mode: off, slow, fast), label = "tick <k>" (String).
 * vr: 1 count, 2 odd, 3 level, 4 mode, 5 label, 6 period (parameter) */
#include <math.h>
#include <stdio.h>
#include "model.h"

const int MODEL_NX = 0;
const int MODEL_NZ = 0;
const unsigned MODEL_STATES[] = {0};
const unsigned MODEL_DERIVATIVES[] = {0};

void model_start(Model *m) { m->r[6] = 0.1; model_calculate(m); }

void model_initialize(Model *m) { model_calculate(m); }

void model_calculate(Model *m) {
    long long k = (long long)floor(m->time / m->r[6] + 1e-9);
    m->i[1] = k;
    m->b[2] = (int)(k % 2 == 1);
    m->r[3] = m->time;
    m->i[4] = 1 + k % 3;
    snprintf(m->s[5], MAX_STRING, "tick %lld", k);
}

void model_indicators(Model *m, double *z) { (void)m; (void)z; }

void model_event(Model *m) { model_calculate(m); }

size_t model_size(unsigned vr) { (void)vr; return 1; }
