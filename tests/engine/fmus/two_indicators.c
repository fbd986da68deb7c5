/* Two event indicators, one crossing rising and one falling: p' = 1, s' = p (p = t,
 * s = t^2 / 2 from zero), z1 = s - a rises through zero at t = sqrt(2 a), z2 = b - p falls
 * through zero at t = b. Each event stores its time and switches a rate: q' = rate, with
 * rate 0 before sqrt(2 a), 1 after, and 3 after b.
 * vr: 1 p, 2 der(p), 3 s, 4 der(s), 5 q, 6 der(q), 7 a, 8 b, 9 t_rise, 10 t_fall, 11 rate,
 *     12 events (Integer), 13 z1, 14 z2 (the indicators as variables) */
#include "model.h"

const int MODEL_NX = 3;
const int MODEL_NZ = 2;
const unsigned MODEL_STATES[] = {1, 3, 5};
const unsigned MODEL_DERIVATIVES[] = {2, 4, 6};

void model_start(Model *m) {
    m->r[1] = 0.0; m->r[3] = 0.0; m->r[5] = 0.0; m->r[7] = 0.5; m->r[8] = 1.7;
    m->r[9] = -1.0; m->r[10] = -1.0; m->r[11] = 0.0; m->i[12] = 0;
}

void model_initialize(Model *m) { (void)m; }

void model_calculate(Model *m) {
    m->r[2] = 1.0; m->r[4] = m->r[1]; m->r[6] = m->r[11];
    m->r[13] = m->r[3] - m->r[7]; m->r[14] = m->r[8] - m->r[1];
}

void model_indicators(Model *m, double *z) { z[0] = m->r[3] - m->r[7]; z[1] = m->r[8] - m->r[1]; }

void model_event(Model *m) {
    if (m->r[9] < 0 && m->r[3] - m->r[7] > 0) { m->r[9] = m->time; m->r[11] += 1.0; m->i[12] += 1; }
    if (m->r[10] < 0 && m->r[8] - m->r[1] <= 0) { m->r[10] = m->time; m->r[11] += 2.0; m->i[12] += 1; }
}

size_t model_size(unsigned vr) { (void)vr; return 1; }
