/* Identification's kernels (exolog/analysis/identify): DIDIM's segments simulation
 * with its forward sensitivities (sensitivity.py: _segments_tangent and its helpers,
 * each C function named after the Python one it twins), the segments' start pressures
 * (didim.py) and IDIM's per-block Gram sums (idim.py). Each is the C twin of the
 * Python function named in its comment, the same operations in the same order. */
#include "exolog_native.h"
#include "params.h"

/* -- DIDIM's segments kernel (sensitivity.py) ------------------------------------- */

/* _factor: the McKibben factor m, dm/d(eps), dm/d(beta) (1, 0, 0 for the linear model). */
static void factor(const double *pv, double travel, double *m, double *dm_eps,
                   double *dm_beta) {
    if (pv[P_MUSCLE_MODEL] != P_MUSCLE_MCKIBBEN) {
        *m = 1.0; *dm_eps = 0.0; *dm_beta = 0.0;
        return;
    }
    const double beta = pv[P_BETA];
    const double r = 1.0 - (pv[P_EPS0] + pv[P_CPR] * travel);
    const double mm = (r * r - beta) / (1.0 - beta);
    if (mm <= 0.0) {
        *m = 0.0; *dm_eps = 0.0; *dm_beta = 0.0;
        return;
    }
    *m = mm;
    *dm_eps = -2.0 * r / (1.0 - beta);
    *dm_beta = (r * r - 1.0) / ((1.0 - beta) * (1.0 - beta));
}

/* _accel_tangent: the acceleration, and in out[d] its derivative along direction d. */
static double accel_tangent(double th, double om, double p1, double p2, double tau3,
                            double u3, double g1, const double *pv, double smooth,
                            const int64_t *codes, int64_t nd, const double *dth,
                            const double *dom, const double *dp1, const double *dp2,
                            double *out) {
    const double s = sin(th);
    const double c = cos(th);
    /* the geometry's moment-arm factor and M2's gate (plant_muscle_geometry) */
    const int pulley = pv[P_JOINT] == JOINT_PULLEY;
    const double a1 = pulley ? pv[P_R1] : pv[P_L1];
    const double a2 = pulley ? pv[P_R2] : pv[P_L2];
    const double sm = pulley ? 1.0 : s;
    const double g2 = pulley ? 1.0 : 1.0 - g1;
    const double tr1 = th - pv[P_THETA0];
    const double tr2 = pv[P_THETA0] - th;
    double m1, e1, b1, m2, e2, b2;
    factor(pv, tr1, &m1, &e1, &b1);
    factor(pv, tr2, &m2, &e2, &b2);
    const double J = pv[P_J];
    const double k1l = pv[P_K1] * g1 * a1;
    const double k2l = pv[P_K2] * g2 * a2;
    const double F1 = pv[P_K1] * p1 * m1;
    const double F2 = pv[P_K2] * p2 * m2;
    const double A = F1 * g1 * a1 - F2 * g2 * a2;
    const double tnh = tanh(om / smooth);
    const double T = A * sm + tau3 + pv[P_TAUG] * s - pv[P_B] * om - pv[P_FC] * tnh
                     - pv[P_TAU0];
    const double f = T / J;
    const double cpr = pv[P_CPR];
    const double arm_g = pulley ? pv[P_TAUG] * c : (A + pv[P_TAUG]) * c;
    const double f_th = ((k1l * p1 * e1 * cpr + k2l * p2 * e2 * cpr) * sm + arm_g) / J;
    const double f_om = (-pv[P_B] - pv[P_FC] * (1.0 - tnh * tnh) / smooth) / J;
    const double f_p1 = k1l * m1 * sm / J;
    const double f_p2 = -k2l * m2 * sm / J;
    for (int64_t d = 0; d < nd; ++d) {
        double fq;
        switch (codes[d]) {
        case P_J: fq = -f / J; break;
        case P_B: fq = -om / J; break;
        case P_FC: fq = -tnh / J; break;
        case P_K1: fq = p1 * m1 * g1 * a1 * sm / J; break;
        case P_K2: fq = -p2 * m2 * g2 * a2 * sm / J; break;
        case P_KM: fq = u3 / J; break;
        case P_TAUG: fq = s / J; break;
        case P_TAU0: fq = -1.0 / J; break;
        case P_BETA: fq = (k1l * p1 * b1 - k2l * p2 * b2) * sm / J; break;
        case P_CPR: fq = (k1l * p1 * e1 * tr1 - k2l * p2 * e2 * tr2) * sm / J; break;
        case P_EPS0: fq = (k1l * p1 * e1 - k2l * p2 * e2) * sm / J; break;
        default: fq = 0.0;
        }
        out[d] = f_th * dth[d] + f_om * dom[d] + f_p1 * dp1[d] + f_p2 * dp2[d] + fq;
    }
    return f;
}

/* _stage_pressures: pressures a + d e at t into the tick, and their derivatives. */
static void stage_pressures(double t, double e, double tau_p, double a1, double d1,
                            double a2, double d2, const double *dd1, const double *dd2,
                            const int64_t *codes, int64_t nd, double *dp1, double *dp2,
                            double *q1, double *q2) {
    const double de = tau_p > 0.0 ? e * t / (tau_p * tau_p) : 0.0;
    for (int64_t d = 0; d < nd; ++d) {
        dp1[d] = dd1[d] * e;
        dp2[d] = dd2[d] * e;
        if (codes[d] == P_TAUP) {
            dp1[d] += d1 * de;
            dp2[d] += d2 * de;
        }
    }
    *q1 = a1 + d1 * e;
    *q2 = a2 + d2 * e;
}

/* _rk4_tangent: one RK4 step of the motion, the gate held at g1; *th, *om and the
 * tangents dth, dom advanced in place. w: work rows (10, nd). */
static void rk4_tangent(double *th_io, double *om_io, double ta, double tm, double tb,
                        double ea, double em, double eb, double h, double a1, double d1,
                        double a2, double d2, double tau3, double u3, double g1,
                        const double *pv, double smooth, const int64_t *codes, int64_t nd,
                        double *dth, double *dom, const double *dd1, const double *dd2,
                        double *w) {
    const double th = *th_io, om = *om_io;
    const double tau_p = pv[P_TAUP];
    double *dp1 = w, *dp2 = w + nd, *st = w + 2 * nd, *so = w + 3 * nd;
    double *k1o_d = w + 4 * nd, *k2o_d = w + 5 * nd, *k3o_d = w + 6 * nd,
           *k4o_d = w + 7 * nd, *k2t_d = w + 8 * nd, *k3t_d = w + 9 * nd;
    double q1, q2;
    /* stage 1 */
    stage_pressures(ta, ea, tau_p, a1, d1, a2, d2, dd1, dd2, codes, nd, dp1, dp2, &q1, &q2);
    const double k1t = om;
    const double k1o = accel_tangent(th, om, q1, q2, tau3, u3, g1, pv, smooth, codes, nd,
                                     dth, dom, dp1, dp2, k1o_d);
    /* stage 2 */
    stage_pressures(tm, em, tau_p, a1, d1, a2, d2, dd1, dd2, codes, nd, dp1, dp2, &q1, &q2);
    const double k2t = om + 0.5 * h * k1o;
    for (int64_t d = 0; d < nd; ++d) {
        st[d] = dth[d] + 0.5 * h * dom[d];
        so[d] = dom[d] + 0.5 * h * k1o_d[d];
    }
    const double k2o = accel_tangent(th + 0.5 * h * k1t, k2t, q1, q2, tau3, u3, g1, pv,
                                     smooth, codes, nd, st, so, dp1, dp2, k2o_d);
    /* stage 3 (k2t's tangent is so) */
    const double k3t = om + 0.5 * h * k2o;
    for (int64_t d = 0; d < nd; ++d) st[d] = dth[d] + 0.5 * h * so[d];
    for (int64_t d = 0; d < nd; ++d) {
        k2t_d[d] = so[d];
        so[d] = dom[d] + 0.5 * h * k2o_d[d];
    }
    const double k3o = accel_tangent(th + 0.5 * h * k2t, k3t, q1, q2, tau3, u3, g1, pv,
                                     smooth, codes, nd, st, so, dp1, dp2, k3o_d);
    /* stage 4 (k3t's tangent is so) */
    stage_pressures(tb, eb, tau_p, a1, d1, a2, d2, dd1, dd2, codes, nd, dp1, dp2, &q1, &q2);
    const double k4t = om + h * k3o;
    for (int64_t d = 0; d < nd; ++d) {
        st[d] = dth[d] + h * so[d];
        k3t_d[d] = so[d];
        so[d] = dom[d] + h * k3o_d[d];
    }
    const double k4o = accel_tangent(th + h * k3t, k4t, q1, q2, tau3, u3, g1, pv, smooth,
                                     codes, nd, st, so, dp1, dp2, k4o_d);
    for (int64_t d = 0; d < nd; ++d) {
        /* k1t's tangent is dom, k4t's is so */
        const double dth_new = dth[d] + h * (dom[d] + 2.0 * k2t_d[d] + 2.0 * k3t_d[d]
                                             + so[d]) / 6.0;
        dom[d] = dom[d] + h * (k1o_d[d] + 2.0 * k2o_d[d] + 2.0 * k3o_d[d] + k4o_d[d]) / 6.0;
        dth[d] = dth_new;
    }
    *th_io = th + h * (k1t + 2.0 * k2t + 2.0 * k3t + k4t) / 6.0;
    *om_io = om + h * (k1o + 2.0 * k2o + 2.0 * k3o + k4o) / 6.0;
}

/* _lag: the valve lag's exponential t into a tick. */
static double lag(double t, double tau_p) { return tau_p > 0.0 ? exp(-t / tau_p) : 0.0; }

/* _segments_tangent: every segment simulated from its start state, with the
 * derivatives along the nd directions codes (times scales). Shapes (C order):
 * x0 (nseg, 4), dx0 (nseg, 4, nd), th_out (nseg, L+1), p_out (nseg, L+1, 2),
 * dth_out (nseg, L+1, nd), dp_out (nseg, L+1, 2, nd), L = seg_len; the drive arrays
 * reach starts[s] + seg_len - 1. work: 2 nsub + 1 + 14 nd doubles of scratch. */
EXO_API void exo_segments_tangent(
        const double *pv, const int64_t *starts, int64_t nseg, int64_t seg_len,
        const double *x0, const double *dx0, const double *gate_start,
        const double *cross_frac, const double *pc1, const double *pc2, const double *u3,
        int64_t nsub, double smooth, const int64_t *codes, int64_t nd,
        const double *scales, double *th_out, double *p_out, double *dth_out,
        double *dp_out, double *work) {
    const double ts = pv[P_TS];
    const double tau_p = pv[P_TAUP];
    const double km = pv[P_KM];
    const double h = ts / (double)nsub;
    const int64_t L1 = seg_len + 1;
    /* The lag's exponential at every half step of a tick: the same for all ticks. */
    double *E = work;
    for (int64_t m = 0; m < 2 * nsub + 1; ++m) E[m] = lag((double)m * 0.5 * h, tau_p);
    const double e_tick = E[2 * nsub];
    const double de_tick = tau_p > 0.0 ? e_tick * ts / (tau_p * tau_p) : 0.0;
    double *dth = work + 2 * nsub + 1, *dom = dth + nd, *dd1 = dom + nd, *dd2 = dd1 + nd;
    double *w = dd2 + nd;
    for (int64_t s = 0; s < nseg; ++s) {
        const int64_t k0 = starts[s];
        double th = x0[4 * s], om = x0[4 * s + 1], p1 = x0[4 * s + 2], p2 = x0[4 * s + 3];
        th_out[s * L1] = th;
        p_out[2 * s * L1] = p1;
        p_out[2 * s * L1 + 1] = p2;
        for (int64_t d = 0; d < nd; ++d) {
            dth[d] = 0.0;
            dom[d] = 0.0;
            dd1[d] = dx0[(4 * s + 2) * nd + d];
            dd2[d] = dx0[(4 * s + 3) * nd + d];
            dth_out[s * L1 * nd + d] = 0.0;
            dp_out[2 * s * L1 * nd + d] = dd1[d] * scales[d];
            dp_out[(2 * s * L1 + 1) * nd + d] = dd2[d] * scales[d];
        }
        for (int64_t j = 0; j < seg_len; ++j) {
            const int64_t k = k0 + j;
            const double a1 = pc1[k], a2 = pc2[k];
            const double tau3 = km * u3[k];
            const double d1 = p1 - a1, d2 = p2 - a2;
            double g1 = gate_start[k];
            const double fc = cross_frac[k];
            /* here dd1, dd2 hold the derivatives of p1, p2 (= of d1, d2) */
            for (int64_t i = 0; i < nsub; ++i) {
                const double t0 = (double)i * h;
                const double f0 = (double)i / (double)nsub;
                const double f1 = ((double)i + 1.0) / (double)nsub;
                if (fc >= f0 && fc < f1) {
                    const double hs = (fc - f0) * ts;
                    const double tc = t0 + hs;
                    double tm = t0 + 0.5 * hs;
                    rk4_tangent(&th, &om, t0, tm, tc, E[2 * i], lag(tm, tau_p),
                                lag(tc, tau_p), hs, a1, d1, a2, d2, tau3, u3[k], g1, pv,
                                smooth, codes, nd, dth, dom, dd1, dd2, w);
                    g1 = 1.0 - g1;
                    tm = 0.5 * (tc + t0 + h);
                    rk4_tangent(&th, &om, tc, tm, t0 + h, lag(tc, tau_p), lag(tm, tau_p),
                                E[2 * i + 2], h - hs, a1, d1, a2, d2, tau3, u3[k], g1, pv,
                                smooth, codes, nd, dth, dom, dd1, dd2, w);
                } else {
                    rk4_tangent(&th, &om, t0, t0 + 0.5 * h, t0 + h, E[2 * i], E[2 * i + 1],
                                E[2 * i + 2], h, a1, d1, a2, d2, tau3, u3[k], g1, pv, smooth,
                                codes, nd, dth, dom, dd1, dd2, w);
                }
            }
            p1 = a1 + d1 * e_tick;
            p2 = a2 + d2 * e_tick;
            const int64_t r = s * L1 + j + 1;
            th_out[r] = th;
            p_out[2 * r] = p1;
            p_out[2 * r + 1] = p2;
            for (int64_t d = 0; d < nd; ++d) {
                const double g = codes[d] == P_TAUP ? de_tick : 0.0;
                dd1[d] = dd1[d] * e_tick + d1 * g;
                dd2[d] = dd2[d] * e_tick + d2 * g;
                dth_out[r * nd + d] = dth[d] * scales[d];
                dp_out[2 * r * nd + d] = dd1[d] * scales[d];
                dp_out[(2 * r + 1) * nd + d] = dd2[d] * scales[d];
            }
        }
    }
}

/* -- the segments' start pressures (didim.py: _start_pressure_kernel) ------------- */

/* The valve model p(k+1) = pc(k) + (p(k) - pc(k)) e from warm ticks before each start
 * (from the measured pressure there, or the command where it is not finite), or on
 * from the previous start when nearer; starts non-decreasing. dout: d(p)/d(tau_p),
 * the recursion differentiated (de = de/dtau_p). */
EXO_API void exo_start_pressures(const double *pc, const double *pm, double e, double de,
                                 const int64_t *starts, int64_t nstarts, int64_t warm,
                                 double *out, double *dout) {
    int64_t k = -1;
    double p = 0.0, dp = 0.0;
    for (int64_t s = 0; s < nstarts; ++s) {
        const int64_t t = starts[s];
        if (k < 0 || t - warm > k) {
            k = t - warm > 0 ? t - warm : 0;
            p = isfinite(pm[k]) ? pm[k] : pc[k];
            dp = 0.0;
        }
        while (k < t) {
            dp = dp * e + (p - pc[k]) * de;
            p = pc[k] + (p - pc[k]) * e;
            k += 1;
        }
        out[s] = p;
        dout[s] = dp;
    }
}

/* -- IDIM's Gram sums (idim.py: _gram_kernel, numpy) ------------------------------ */

/* One row's products added to its block's sum: o += ci row' for each nonzero ci. */
static inline void gram_row(const double *restrict row, int64_t m, double *restrict o) {
    for (int64_t i = 0; i < m; ++i) {
        const double ci = row[i];
        if (ci == 0.0) continue;
        for (int64_t j = 0; j < m; ++j) o[i * m + j] += ci * row[j];
    }
}

/* out[block[r]] += C[idx[r]] C[idx[r]]' over the n rows in order, C (rows, m), out
 * (blocks, m, m); a row's zero entries skipped (the numpy tier adds +0.0 there, which
 * changes no sum of an out that starts at zeros: such a sum is never -0.0). IDIM's
 * twelve columns get a loop of known length, which the compiler vectorises (the same
 * products and sums, element by element). */
EXO_API void exo_gram(const double *C, int64_t m, const int64_t *idx, int64_t n,
                      const int64_t *block, double *out) {
    for (int64_t r = 0; r < n; ++r) {
        const double *row = C + idx[r] * m;
        double *o = out + block[r] * m * m;
        if (m == 12)
            gram_row(row, 12, o);
        else
            gram_row(row, m, o);
    }
}
