/* A feedthrough of every variable type, no states: each output is a closed-form function of
 * its input and the parameters offset (Integer, 1), invert (Boolean, true) and label (String,
 * "hello"): y_real = 2 u_real, y_f32 = u_f32 / 2, y_int = u_int + offset, y_i8 = -u_i8,
 * y_u16 = 2 u_u16, y_i64 = u_i64 - 1, y_bool = u_bool xor invert, y_mode = u_mode,
 * y_text = label + ":" + u_text,
 * and `updates` counts the event iterations after initialisation (a discrete input changes
 * only in Event Mode, so the master must enter it).
 * vr: 1 u_real, 2 y_real, 3 u_f32, 4 y_f32, 5 u_int, 6 y_int, 7 u_i8, 8 y_i8, 9 u_u16, 10 y_u16,
 *     11 u_i64, 12 y_i64, 13 u_bool, 14 y_bool, 15 u_mode, 16 y_mode, 17 u_text, 18 y_text,
 *     19 updates, 20 offset, 21 invert, 22 label */
#include <stdio.h>
#include <string.h>
#include "model.h"

const int MODEL_NX = 0;
const int MODEL_NZ = 0;
const unsigned MODEL_STATES[] = {0};
const unsigned MODEL_DERIVATIVES[] = {0};

void model_start(Model *m) {
    m->r[1] = 0.0; m->r[3] = 0.0; m->i[5] = 0; m->i[7] = 0; m->i[9] = 0; m->i[11] = 0; m->b[13] = 0;
    m->i[15] = 1; strcpy(m->s[17], "world"); m->i[19] = 0;
    m->i[20] = 1; m->b[21] = 1; strcpy(m->s[22], "hello");
}

void model_initialize(Model *m) { (void)m; }

void model_calculate(Model *m) {
    m->r[2] = 2.0 * m->r[1];
    m->r[4] = m->r[3] / 2.0;
    m->i[6] = m->i[5] + m->i[20];
    m->i[8] = -m->i[7];
    m->i[10] = 2 * m->i[9];
    m->i[12] = m->i[11] - 1;
    m->b[14] = m->b[13] != m->b[21];
    m->i[16] = m->i[15];
    /* label:text, each cut to fit half the slot */
    snprintf(m->s[18], MAX_STRING, "%.60s:%.60s", m->s[22], m->s[17]);
}

void model_indicators(Model *m, double *z) { (void)m; (void)z; }

void model_event(Model *m) {
    if (m->initialized == 2) m->i[19] += 1;
    else if (m->initialized == 1) m->initialized = 2;  /* the iteration right after initialisation */
    model_calculate(m);
}

size_t model_size(unsigned vr) { (void)vr; return 1; }
