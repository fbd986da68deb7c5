/* A ball dropped from h0 onto the floor: h' = v, v' = -g; at impact (h <= 0 falling) it
 * rebounds at e times its speed; below v_min it comes to rest. Closed form: first impact at
 * t1 = sqrt(2 h0 / g) with speed v1 = g t1, then t(k+1) - t(k) = 2 e^k v1 / g.
 * vr: 1 h, 2 der(h), 3 v, 4 der(v), 5 g, 6 e, 7 v_min, 8 h0, 9 t_impact, 10 bounces (Integer),
 *     11 resting (Boolean) */
#include <float.h>
#include "model.h"

const int MODEL_NX = 2;
const int MODEL_NZ = 1;
const unsigned MODEL_STATES[] = {1, 3};
const unsigned MODEL_DERIVATIVES[] = {2, 4};

void model_start(Model *m) {
    m->r[1] = 1.0; m->r[3] = 0.0; m->r[5] = 9.81; m->r[6] = 0.7; m->r[7] = 0.1; m->r[8] = 1.0;
    m->r[9] = 0.0; m->i[10] = 0; m->b[11] = 0;
}

void model_initialize(Model *m) { m->r[1] = m->r[8]; m->r[3] = 0.0; }

void model_calculate(Model *m) {
    m->r[2] = m->r[3];
    m->r[4] = m->b[11] ? 0.0 : -m->r[5];
}

void model_indicators(Model *m, double *z) { z[0] = m->b[11] ? 1.0 : m->r[1]; }

void model_event(Model *m) {
    if (!m->b[11] && m->r[1] <= 0 && m->r[3] < 0) {
        m->r[1] = DBL_MIN;  /* just above the floor: the indicator is positive again */
        m->r[3] = -m->r[6] * m->r[3];
        m->r[9] = m->time;
        m->i[10] += 1;
        if (m->r[3] < m->r[7]) { m->r[1] = 0.0; m->r[3] = 0.0; m->b[11] = 1; }
        m->values_changed = 1;
    }
}

size_t model_size(unsigned vr) { (void)vr; return 1; }
