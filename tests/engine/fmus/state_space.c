/* A state-space model with array variables (FMI 3.0): x' = A x + B u, y = C x + D u, two
 * states, two inputs, two outputs, every matrix 2 x 2 in row-major order (FMI 3.0's
 * serialization), the dimension given by the structural parameter n = 2.
 * vr (first slot of each array): 1 x[2], 3 der(x)[2], 5 A[2,2], 9 B[2,2], 13 C[2,2],
 *     17 D[2,2], 21 u[2], 23 y[2], 25 n (structural parameter, UInt64, in i[]) */
#include "model.h"

const int MODEL_NX = 2;
const int MODEL_NZ = 0;
const unsigned MODEL_STATES[] = {1, 2};
const unsigned MODEL_DERIVATIVES[] = {3, 4};

static const double IDENTITY[4] = {1, 0, 0, 1};

void model_start(Model *m) {
    for (int k = 0; k < 4; k++) {
        m->r[5 + k] = -IDENTITY[k];  /* A = -I */
        m->r[9 + k] = IDENTITY[k];   /* B = I */
        m->r[13 + k] = IDENTITY[k];  /* C = I */
        m->r[17 + k] = 0.0;          /* D = 0 */
    }
    m->r[1] = m->r[2] = 0.0;
    m->r[21] = 1.0; m->r[22] = 2.0;
    m->i[25] = 2;
}

void model_initialize(Model *m) { (void)m; }

void model_calculate(Model *m) {
    const double *x = &m->r[1], *A = &m->r[5], *B = &m->r[9], *C = &m->r[13], *D = &m->r[17], *u = &m->r[21];
    for (int i = 0; i < 2; i++) {
        m->r[3 + i] = A[2 * i] * x[0] + A[2 * i + 1] * x[1] + B[2 * i] * u[0] + B[2 * i + 1] * u[1];
        m->r[23 + i] = C[2 * i] * x[0] + C[2 * i + 1] * x[1] + D[2 * i] * u[0] + D[2 * i + 1] * u[1];
    }
}

void model_indicators(Model *m, double *z) { (void)m; (void)z; }

void model_event(Model *m) { (void)m; }

size_t model_size(unsigned vr) {
    switch (vr) {
    case 1: case 3: case 21: case 23: return 2;
    case 5: case 9: case 13: case 17: return 4;
    default: return 1;
    }
}
