/* Fixed-step integrators of the standalone FMUs: the C twins of plant_models/integrators.py.
 *
 * The operation order is the Python code's, term by term, so that with floating-point
 * contraction off (-ffp-contract=off) and the same libm a step gives the same bits:
 *   rk4:         x + h/6 * (((k1 + 2 k2) + 2 k3) + k4)
 *   trapezoidal: fixed-point iteration from the explicit Euler predictor until successive
 *                iterates differ by at most 1e-12 (1 + max|x|) in every element, at most
 *                50 iterations.
 * Included by robocosim_fmi2.c; everything here has internal linkage.
 */
#include <math.h>

#define RC_TRAPEZOIDAL_TOLERANCE 1e-12
#define RC_TRAPEZOIDAL_MAX_ITERATIONS 50

typedef void (*rc_derivative_fn)(void* context, double t, const double* x, double* dx);

/* One classical Runge-Kutta step of x (n states) in place; work holds 5 n doubles. */
static void rc_rk4_step(rc_derivative_fn f, void* context, double t, double* x, double h, int n,
                        double* work) {
    double* k1 = work;
    double* k2 = work + n;
    double* k3 = work + 2 * n;
    double* k4 = work + 3 * n;
    double* xt = work + 4 * n;
    const double half = 0.5 * h;
    double sixth;
    int i;
    f(context, t, x, k1);
    for (i = 0; i < n; i++) xt[i] = x[i] + half * k1[i];
    f(context, t + half, xt, k2);
    for (i = 0; i < n; i++) xt[i] = x[i] + half * k2[i];
    f(context, t + half, xt, k3);
    for (i = 0; i < n; i++) xt[i] = x[i] + h * k3[i];
    f(context, t + h, xt, k4);
    sixth = h / 6.0;
    for (i = 0; i < n; i++) x[i] = x[i] + sixth * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
}

/* One implicit trapezoidal (Tustin) step of x in place; work holds 4 n doubles.
 * Returns 0, or 1 if the iteration did not converge (x is then unchanged). */
static int rc_trapezoidal_step(rc_derivative_fn f, void* context, double t, double* x, double h, int n,
                               double* work) {
    double* f0 = work;
    double* fn = work + n;
    double* next = work + 2 * n;
    double* candidate = work + 3 * n;
    const double half = 0.5 * h;
    double largest, tolerance;
    int i, iteration, converged;
    f(context, t, x, f0);
    for (i = 0; i < n; i++) next[i] = x[i] + h * f0[i];
    largest = n > 0 ? fabs(x[0]) : 0.0;  /* Python's max(map(abs, x)): replaced only by a larger one */
    for (i = 1; i < n; i++) {
        if (fabs(x[i]) > largest) largest = fabs(x[i]);
    }
    tolerance = RC_TRAPEZOIDAL_TOLERANCE * (1.0 + largest);
    for (iteration = 0; iteration < RC_TRAPEZOIDAL_MAX_ITERATIONS; iteration++) {
        f(context, t + h, next, fn);
        converged = 1;
        for (i = 0; i < n; i++) {
            candidate[i] = x[i] + half * (f0[i] + fn[i]);
            if (!(fabs(candidate[i] - next[i]) <= tolerance)) converged = 0;  /* false on NaN */
        }
        if (converged) {
            for (i = 0; i < n; i++) x[i] = candidate[i];
            return 0;
        }
        for (i = 0; i < n; i++) next[i] = candidate[i];
    }
    return 1;
}
