/* The simulator: the controllers (exolog/dynamics/controllers.py) and the closed and
 * open loops (exolog/dynamics/simulate.py), over the plant of plant.h. */
#include "exolog_native.h"
#include "plant.h"

/* Python's built-in min(a, b) and max(a, b) on floats: a, unless b is strictly beyond. */
static inline double py_min(double a, double b) { return b < a ? b : a; }
static inline double py_max(double a, double b) { return b > a ? b : a; }

/* -- controllers.py ------------------------------------------------------------------ */
/* An input held in its box [lo, hi] (NaN passes through, as in the Python tier). */
static inline double box_input(double u, double lo, double hi) {
    if (u < lo) return lo;
    if (u > hi) return hi;
    return u;
}

/* _input_of: input i at multiplier lam, with a weight s[i] on its rise above up[i]. */
static inline double input_of(double lam, const double *a, const double *r, const double *s,
                              const double *up, const double *b, const double *lo,
                              const double *hi, int i) {
    const double t = -a[i] * lam;
    double ui;
    if (s[i] > 0.0 && t > r[i] * (up[i] - b[i]))
        ui = (t + r[i] * b[i] + s[i] * up[i]) / (r[i] + s[i]);
    else {
        ui = t / r[i];
        if (b[i] != 0.0) ui = b[i] + ui;
    }
    return box_input(ui, lo[i], hi[i]);
}

static double g_of(double lam, double c, double q22, const double *a, const double *r,
                   const double *s, const double *up, const double *b, const double *lo,
                   const double *hi) {
    double acc = 0.0;
    for (int i = 0; i < 3; ++i) acc += a[i] * input_of(lam, a, r, s, up, b, lo, hi, i);
    return lam - c - q22 * acc;
}

static inline int insert_sorted(double *pts, int n, double v) {
    int j = n;
    while (j > 0 && pts[j - 1] > v) {
        pts[j] = pts[j - 1];
        j -= 1;
    }
    pts[j] = v;
    return n + 1;
}

/* solve_rise_core: the exact minimiser of the one-step cost in the box [lo, hi], with a
 * weight s[i] on the rise of input i above up[i] (s = 0: solve_bounded_step). */
static void solve_rise_core(double c, double q22, const double *a, const double *r,
                            const double *s, const double *up, const double *b,
                            const double *lo, const double *hi, double *u_out) {
    double pts[9];
    int n = 0;
    for (int i = 0; i < 3; ++i) {
        if (a[i] != 0.0) {
            const double bounds[2] = {lo[i], hi[i]};
            for (int k = 0; k < 2; ++k) {
                if (isfinite(bounds[k])) {
                    double t;
                    if (s[i] > 0.0 && bounds[k] > up[i])
                        t = (r[i] + s[i]) * bounds[k] - r[i] * b[i] - s[i] * up[i];
                    else
                        t = r[i] * (bounds[k] - b[i]);
                    n = insert_sorted(pts, n, -t / a[i]);
                }
            }
            if (s[i] > 0.0) n = insert_sorted(pts, n, -(r[i] * (up[i] - b[i])) / a[i]);
        }
    }
    double left = -INFINITY, right = INFINITY;
    for (int j = 0; j < n; ++j) {
        if (g_of(pts[j], c, q22, a, r, s, up, b, lo, hi) >= 0.0) {
            right = pts[j];
            break;
        }
        left = pts[j];
    }
    double l1, l2;
    if (isinf(left) && isinf(right)) {
        l1 = -1.0;
        l2 = 1.0;
    } else if (isinf(left)) {
        l1 = right - 1.0;
        l2 = right;
    } else if (isinf(right)) {
        l1 = left;
        l2 = left + 1.0;
    } else {
        l1 = left;
        l2 = right;
    }
    const double g1 = g_of(l1, c, q22, a, r, s, up, b, lo, hi);
    const double g2 = g_of(l2, c, q22, a, r, s, up, b, lo, hi);
    const double slope = (g2 - g1) / (l2 - l1);
    const double lam = l1 - g1 / slope;
    for (int i = 0; i < 3; ++i) u_out[i] = input_of(lam, a, r, s, up, b, lo, hi, i);
}

/* solve_bounded_step: the exact minimiser of the one-step cost in the box [lo, hi]. */
EXO_API void exo_solve_bounded_step(double c, double q22, const double *a, const double *r,
                                    const double *lo, const double *hi, double *u_out) {
    const double zero[3] = {0.0, 0.0, 0.0};
    solve_rise_core(c, q22, a, r, zero, zero, zero, lo, hi, u_out);
}

/* controller_step: one controller output u(k) from the measured state and the reference. */
EXO_API void exo_controller_step(int64_t cid, const double *cv, const double *pv, double theta,
                                 double omega, double th_ref, double om_ref,
                                 double th_ref_next, double om_ref_next, int64_t terminal,
                                 double *u_out) {
    const double fmax = pv[P_KNOM] * pv[P_PSUP];
    const double tmax = pv[P_TAUMAX];
    double dm[5];
    plant_discrete_model(pv, theta, omega, dm);
    const double th_pred = dm[0], om_pred = dm[1];
    const double a[3] = {dm[2], dm[3], dm[4]};
    if (cid == 1 || cid == 2) {
        double om_target = om_ref_next;
        if (cid == 2) om_target = om_ref_next + cv[10] * (th_ref_next - th_pred);
        const double d1 = th_pred - th_ref_next;
        const double d2 = om_pred - om_target;
        const double q21 = terminal ? cv[4] : cv[1];
        const double q22 = terminal ? cv[5] : cv[2];
        const double c = q21 * d1 + q22 * d2;
        const double r[3] = {cv[6], cv[7], cv[8]};
        double lo[3], hi[3];
        if (cid == 1) {
            for (int i = 0; i < 3; ++i) {
                lo[i] = -INFINITY;
                hi[i] = INFINITY;
            }
            exo_solve_bounded_step(c, q22, a, r, lo, hi, u_out);
        } else {
            lo[0] = 0.0;
            lo[1] = 0.0;
            hi[0] = fmax;
            hi[1] = fmax;
            lo[2] = -tmax;
            hi[2] = tmax;
            /* The rise of a muscle's command above its last one (u_out on entry). */
            const double rise[3] = {cv[16], cv[17], 0.0};
            const double up[3] = {u_out[0], u_out[1], 0.0};
            /* Each input's cost centred on its share of the feedforward, the model at the
             * reference state (controllers.py). */
            double b[3] = {0.0, 0.0, 0.0};
            if (cv[18] != 0.0) {
                double dr[5];
                plant_discrete_model(pv, th_ref, om_ref, dr);
                const double v_ff = om_ref_next - dr[1];
                double spread = 0.0;
                for (int i = 0; i < 3; ++i) spread += a[i] * a[i] / r[i];
                if (spread > 0.0)
                    for (int i = 0; i < 3; ++i) b[i] = a[i] * v_ff / (r[i] * spread);
            }
            solve_rise_core(c, q22, a, r, rise, up, b, lo, hi, u_out);
        }
    } else if (cid == 3) {
        double r1, r2, s, g1, g2;
        plant_muscle_geometry(pv, theta, &r1, &r2, &s, &g1, &g2);
        double w1, w2;
        plant_command_gains(pv, theta, &w1, &w2);
        const double arm1 = r1 * s * w1;
        const double arm2 = r2 * s * w2;
        const double km = pv[P_KM];
        const double tau = cv[11] * (th_ref - theta) + cv[12] * (om_ref - omega)
                           - plant_gravity_torque(pv, theta);
        if (cv[13] == 0.0) {
            u_out[0] = tau;
            u_out[1] = tau;
            u_out[2] = tau;
        } else {
            const double share = cv[14];
            double tau_mus = (1.0 - share) * tau;
            double u1 = 0.0, u2 = 0.0;
            if (tau_mus > 0.0 && g1 > 0.0 && arm1 > 1e-6) {
                u1 = py_min(tau_mus / arm1, fmax);
                tau_mus -= u1 * arm1;
            } else if (tau_mus < 0.0 && g2 > 0.0 && arm2 > 1e-6) {
                u2 = py_min(-tau_mus / arm2, fmax);
                tau_mus += u2 * arm2;
            }
            const double u3 = km > 0.0 ? (share * tau + tau_mus) / km : 0.0;
            u_out[0] = u1;
            u_out[1] = u2;
            u_out[2] = py_max(-tmax, py_min(tmax, u3));
        }
    } else {
        u_out[0] = 0.0;
        u_out[1] = 0.0;
        u_out[2] = 0.0;
    }
}

/* -- simulate.py --------------------------------------------------------------------- */
static inline double quantize(double v, double step) {
    if (step <= 0.0) return v;
    return step * floor(v / step + 0.5);
}

/* _closed_loop_kernel: reference -> sensors -> controller -> plant, tick by tick. Arrays
 * of n rows: ref_th, ref_om, theta/omega outputs (n), u_add, u_out, acc_out (n x 3),
 * p_noise, p_out, p_meas (n x 2); line and line_c are nd x 2 and nd_c x 2. */
EXO_API void exo_closed_loop(const double *pv, const double *cpv, int64_t cid,
                             const double *cv, const double *ref_th, const double *ref_om,
                             int64_t n, const double *u_add, double *x, double *line,
                             int64_t nd, double *line_c, int64_t nd_c, int64_t substeps,
                             int64_t horizon, double enc_step, const double *p_noise,
                             double p_step, double obs_alpha, double obs_beta,
                             double *theta_out, double *omega_out, double *theta_meas,
                             double *omega_meas, double *p_out, double *p_meas, double *u_out,
                             double *acc_out) {
    double u[3] = {0.0, 0.0, 0.0};
    double acc[3] = {0.0, 0.0, 0.0};
    double scratch[3] = {0.0, 0.0, 0.0};
    double xp[4] = {x[0], x[1], x[2], x[3]};
    const double ts = pv[P_TS];
    double th_hat = quantize(x[0], enc_step);
    double om_hat = x[1];
    const int ideal = enc_step <= 0.0 && obs_alpha >= 1.0;
    /* The muscle commands the valves hold (the law's last, after its dead band). */
    double held0 = x[2] * cpv[P_KNOM];
    double held1 = x[3] * cpv[P_KNOM];
    const double band = cv[15];
    for (int64_t k = 0; k < n; ++k) {
        const double thm = quantize(x[0], enc_step);
        if (ideal) {
            th_hat = thm;
            om_hat = x[1];
        } else if (k > 0) {
            plant_tick(cpv, xp, line_c, nd_c, k - 1, u[0], u[1], u[2], 0, NAN, scratch);
            const double resid = thm - xp[0];
            th_hat = xp[0] + obs_alpha * resid;
            om_hat = xp[1] + obs_beta * resid / ts;
        }
        xp[0] = th_hat;
        xp[1] = om_hat;
        theta_out[k] = x[0];
        omega_out[k] = x[1];
        theta_meas[k] = thm;
        omega_meas[k] = om_hat;
        p_out[2 * k] = x[2];
        p_out[2 * k + 1] = x[3];
        p_meas[2 * k] = quantize(x[2] + p_noise[2 * k], p_step);
        p_meas[2 * k + 1] = quantize(x[3] + p_noise[2 * k + 1], p_step);
        const int64_t kn = k + 1 < n ? k + 1 : k;
        const int64_t terminal = horizon > 0 && (k % horizon) == horizon - 1;
        u[0] = held0;
        u[1] = held1;
        exo_controller_step(cid, cv, cpv, thm, om_hat, ref_th[k], ref_om[k], ref_th[kn],
                            ref_om[kn], terminal, u);
        /* Where the valve cannot follow: a change within the dead band holds the command. */
        if (band > 0.0) {
            if (fabs(u[0] - held0) < band) u[0] = held0;
            if (fabs(u[1] - held1) < band) u[1] = held1;
        }
        held0 = u[0];
        held1 = u[1];
        for (int i = 0; i < 3; ++i) {
            u[i] += u_add[3 * k + i];
            u_out[3 * k + i] = u[i];
            acc[i] = 0.0;
        }
        plant_tick(pv, x, line, nd, k, u[0], u[1], u[2], substeps, NAN, acc);
        for (int i = 0; i < 3; ++i) acc_out[3 * k + i] = acc[i];
    }
}

/* _open_loop_kernel: recorded inputs (n x 3) -> plant, restarted from x_start[k] (n x 4)
 * every `every` ticks (0: never); line is the nd x 2 delay line. */
EXO_API void exo_open_loop(const double *pv, const double *inputs, int64_t n,
                           int64_t pressure_given, const double *x_start, int64_t every,
                           int64_t substeps, const double *gate_theta, double *x, double *line,
                           int64_t nd, double *theta_out, double *omega_out, double *p_out,
                           double *acc_out) {
    double acc[3];
    for (int64_t k = 0; k < n; ++k) {
        if (k == 0 || (every > 0 && k % every == 0)) {
            for (int i = 0; i < 4; ++i) x[i] = x_start[4 * k + i];
            for (int64_t j = k - nd; j < k; ++j) {
                const int64_t r = (j + nd) % nd;
                if (j >= 0) {
                    line[2 * r] = plant_valve_command(pv, inputs[3 * j]);
                    line[2 * r + 1] = plant_valve_command(pv, inputs[3 * j + 1]);
                } else {
                    line[2 * r] = x[2];
                    line[2 * r + 1] = x[3];
                }
            }
        }
        theta_out[k] = x[0];
        omega_out[k] = x[1];
        p_out[2 * k] = x[2];
        p_out[2 * k + 1] = x[3];
        for (int i = 0; i < 3; ++i) acc[i] = 0.0;
        if (pressure_given)
            plant_step(pv, x, py_max(inputs[3 * k], 0.0), py_max(inputs[3 * k + 1], 0.0),
                       plant_motor_torque(pv, inputs[3 * k + 2]), substeps, 1, gate_theta[k],
                       acc);
        else
            plant_tick(pv, x, line, nd, k, inputs[3 * k], inputs[3 * k + 1], inputs[3 * k + 2],
                       substeps, gate_theta[k], acc);
        for (int i = 0; i < 3; ++i) acc_out[3 * k + i] = acc[i];
    }
}
