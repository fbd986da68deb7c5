/* A stateless gain with array variables of three types (FMI 3.0, co-simulation):
 * y = K u (Float64, K 2 x 2 row-major), n_out = 2 n_in (Int32[2]), positive = u > 0 (Boolean[2]).
 * vr (first slot of each array): 1 K[2,2], 5 u[2], 7 y[2], 9 n_in[2] (in i[]), 11 n_out[2] (i[]),
 *     13 positive[2] (b[]) */
#include "model.h"

const int MODEL_NX = 0;
const int MODEL_NZ = 0;
const unsigned MODEL_STATES[] = {0};
const unsigned MODEL_DERIVATIVES[] = {0};

void model_start(Model *m) {
    m->r[1] = 1.0; m->r[2] = 0.0; m->r[3] = 0.0; m->r[4] = 1.0;
    m->r[5] = 1.0; m->r[6] = -2.0;
    m->i[9] = 3; m->i[10] = -4;
}

void model_initialize(Model *m) { (void)m; }

void model_calculate(Model *m) {
    const double *K = &m->r[1], *u = &m->r[5];
    m->r[7] = K[0] * u[0] + K[1] * u[1];
    m->r[8] = K[2] * u[0] + K[3] * u[1];
    m->i[11] = 2 * m->i[9];
    m->i[12] = 2 * m->i[10];
    m->b[13] = u[0] > 0;
    m->b[14] = u[1] > 0;
}

void model_indicators(Model *m, double *z) { (void)m; (void)z; }

void model_event(Model *m) { model_calculate(m); }

size_t model_size(unsigned vr) {
    switch (vr) {
        case 1: return 4;
        case 5: case 7: case 9: case 11: case 13: return 2;
        default: return 1;
    }
}
