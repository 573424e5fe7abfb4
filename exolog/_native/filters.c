/* Filters: the valve's first-order lag (exolog/filters.py). */
#include "exolog_native.h"

#define TINY 1e-30  /* exolog.filters._TINY: below it the lag's state is flushed to 0 */

/* first_order_lag: y[0] = p0, y[k+1] = y[k] + a (u[k - delay] - y[k]). */
EXO_API void exo_lag(const double *u, int64_t n, double a, double p0, int64_t delay,
                     double *y) {
    double cur = p0;
    for (int64_t k = 0; k < n; ++k) {
        y[k] = cur;
        double v = k < delay ? p0 : u[k - delay];
        cur = cur + a * (v - cur);
        if (fabs(cur) < TINY) cur = 0.0;
    }
}

/* first_order_lag_mse: the mean squared error of the lag against y_meas on ok ticks. */
EXO_API double exo_lag_mse(const double *u, const double *y_meas, const uint8_t *ok,
                           int64_t n, double a, double p0, int64_t delay) {
    double cur = p0, s = 0.0;
    int64_t m = 0;
    for (int64_t k = 0; k < n; ++k) {
        if (ok[k]) {
            double r = y_meas[k] - cur;
            s += r * r;
            m += 1;
        }
        double v = k < delay ? p0 : u[k - delay];
        cur = cur + a * (v - cur);
        if (fabs(cur) < TINY) cur = 0.0;
    }
    return m ? s / (double)m : 0.0;
}

/* sosfilt: transposed direct form II over the ns sections sos (ns x 6), section by
 * section, x (n samples) and the states zi (ns x 2) overwritten. */
EXO_API void exo_sosfilt(const double *sos, int64_t ns, double *x, int64_t n, double *zi) {
    for (int64_t s = 0; s < ns; ++s) {
        const double b0 = sos[6 * s], b1 = sos[6 * s + 1], b2 = sos[6 * s + 2];
        const double a1 = sos[6 * s + 4], a2 = sos[6 * s + 5];
        double z0 = zi[2 * s], z1 = zi[2 * s + 1];
        for (int64_t i = 0; i < n; ++i) {
            const double xc = x[i];
            const double xn = b0 * xc + z0;
            z0 = b1 * xc - a1 * xn + z1;
            z1 = b2 * xc - a2 * xn;
            x[i] = xn;
        }
        zi[2 * s] = z0;
        zi[2 * s + 1] = z1;
    }
}
