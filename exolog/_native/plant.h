/* The elbow joint's plant (exolog/dynamics/plant.py), on scalars, for the C kernels.
 *
 * Each function is the twin of the Python function of the same name without the
 * "plant_" prefix, the same operations in the same order (exolog_native.h), so the
 * simulator's loops in C give the Python tier's numbers bit for bit. The parameters
 * are ModelParams.as_vector(), indexed by the names of params.h (P_J, ...), which
 * tests/test_native_params.py checks against exolog/dynamics/params.py.
 */
#ifndef EXOLOG_PLANT_H
#define EXOLOG_PLANT_H

#include "exolog_native.h"
#include "params.h"

/* plant.COULOMB_SMOOTH_RAD_S: width of the RK4 plant's smooth Coulomb friction. */
#define PLANT_COULOMB_SMOOTH_RAD_S 0.005

/* -- numpy's element rules on scalars -------------------------------------------------- */
/* np.maximum / np.minimum as exolog's Python tier applies them to floats
 * (plant.maximum): a NaN wins (the first), else a >= b ? a : b (a <= b). */
static inline double plant_maximum(double a, double b) {
    if (isnan(a)) return a;
    if (isnan(b)) return b;
    return a >= b ? a : b;
}

static inline double plant_minimum(double a, double b) {
    if (isnan(a)) return a;
    if (isnan(b)) return b;
    return a <= b ? a : b;
}

/* np.sign: 1, -1, +0 for either zero, NaN for NaN. */
static inline double plant_sign(double x) {
    if (x > 0.0) return 1.0;
    if (x < 0.0) return -1.0;
    if (x == 0.0) return 0.0;
    return x;
}

/* -- the equations --------------------------------------------------------------------- */
static inline double plant_gate(double z) { return z >= 0.0 ? 1.0 : 0.0; }

/* The muscles' moment arms and gates at th: muscle i's moment arm is a_i * s * g_i.
 * Lever: the arms L_i, s = sin(th), gates at theta0 (eq. 2); pulley: the radii R_i, 1, 1, 1. */
static inline void plant_muscle_geometry(const double *pv, double th, double *a1, double *a2,
                                         double *s, double *g1, double *g2) {
    if (pv[P_JOINT] == JOINT_PULLEY) {
        *a1 = pv[P_R1];
        *a2 = pv[P_R2];
        *s = 1.0;
        *g1 = 1.0;
        *g2 = 1.0;
        return;
    }
    *a1 = pv[P_L1];
    *a2 = pv[P_L2];
    *s = sin(th);
    *g1 = plant_gate(th - pv[P_THETA0]);
    *g2 = plant_gate(pv[P_THETA0] - th);
}

static inline double plant_muscle_factor(const double *pv, double travel) {
    if (pv[P_MUSCLE_MODEL] == P_MUSCLE_MCKIBBEN) {
        const double r = 1.0 - (pv[P_EPS0] + pv[P_CPR] * travel);
        return plant_maximum((r * r - pv[P_BETA]) / (1.0 - pv[P_BETA]), 0.0);
    }
    return 1.0;
}

static inline void plant_muscle_forces(const double *pv, double th, double p1, double p2,
                                       double *F1, double *F2) {
    double f1 = pv[P_K1] * p1;
    double f2 = pv[P_K2] * p2;
    if (pv[P_MUSCLE_MODEL] == P_MUSCLE_MCKIBBEN) {
        f1 = f1 * plant_muscle_factor(pv, th - pv[P_THETA0]);
        f2 = f2 * plant_muscle_factor(pv, pv[P_THETA0] - th);
    }
    *F1 = f1;
    *F2 = f2;
}

static inline double plant_gravity_torque(const double *pv, double th) {
    return pv[P_TAUG] * sin(th);
}

static inline double plant_actuator_torque(const double *pv, double th, double F1, double F2,
                                           double tau3, double g1, double g2) {
    double a1, a2, s, h1, h2;
    plant_muscle_geometry(pv, th, &a1, &a2, &s, &h1, &h2);
    return (F1 * g1 * a1 - F2 * g2 * a2) * s + tau3;
}

static inline double plant_joint_torque(const double *pv, double th, double om, double F1,
                                        double F2, double tau3, double g1, double g2,
                                        double smooth) {
    double torque = plant_actuator_torque(pv, th, F1, F2, tau3, g1, g2)
                    + plant_gravity_torque(pv, th) - pv[P_B] * om;
    if (smooth > 0.0)
        torque = torque - pv[P_FC] * tanh(om / smooth);
    else
        torque = torque - pv[P_FC] * plant_sign(om);
    return torque - pv[P_TAU0];
}

static inline void plant_command_gains(const double *pv, double th, double *w1, double *w2) {
    double a = pv[P_K1] / pv[P_KNOM];
    double b = pv[P_K2] / pv[P_KNOM];
    if (pv[P_MUSCLE_MODEL] == P_MUSCLE_MCKIBBEN) {
        a = a * plant_muscle_factor(pv, th - pv[P_THETA0]);
        b = b * plant_muscle_factor(pv, pv[P_THETA0] - th);
    }
    *w1 = a;
    *w2 = b;
}

/* The discrete model at one state: out = [theta(k+1), f0_omega, a1, a2, a3]. */
static inline void plant_discrete_model(const double *pv, double th, double om, double *out) {
    const double ts = pv[P_TS];
    const double J = pv[P_J];
    const double s = sin(th);
    double r1, r2, sm, g1, g2;
    plant_muscle_geometry(pv, th, &r1, &r2, &sm, &g1, &g2);
    double w1, w2;
    plant_command_gains(pv, th, &w1, &w2);
    const double om0 = om * (1.0 - ts * pv[P_B] / J) + ts * pv[P_TAUG] * s / J
                       - ts * pv[P_FC] * plant_sign(om) / J - ts * pv[P_TAU0] / J;
    out[0] = th + ts * om;
    out[1] = om0;
    out[2] = ts * r1 * sm * g1 * w1 / J;
    out[3] = -ts * r2 * sm * g2 * w2 / J;
    out[4] = ts * pv[P_KM] / J;
}

static inline void plant_euler_step(const double *pv, double th, double om, double p1,
                                    double p2, double tau3, double th_gate, double *th1,
                                    double *om1) {
    double F1, F2, r1, r2, sg, g1, g2;
    plant_muscle_forces(pv, th, p1, p2, &F1, &F2);
    plant_muscle_geometry(pv, th_gate, &r1, &r2, &sg, &g1, &g2);
    const double torque = plant_joint_torque(pv, th, om, F1, F2, tau3, g1, g2, 0.0);
    *th1 = th + pv[P_TS] * om;
    *om1 = om + pv[P_TS] * torque / pv[P_J];
}

static inline double plant_valve_command(const double *pv, double u) {
    return plant_minimum(plant_maximum(u / pv[P_KNOM], 0.0), pv[P_PSUP]);
}

static inline double plant_motor_torque(const double *pv, double u3) {
    return pv[P_KM] * plant_minimum(plant_maximum(u3, -pv[P_TAUMAX]), pv[P_TAUMAX]);
}

/* -- one tick of the plant ------------------------------------------------------------- */
/* d/dt [theta, omega, p1, p2] into d[4]. */
static inline void plant_deriv(const double *pv, double th, double om, double p1, double p2,
                               double pc1, double pc2, double tau3, int lag, double th_gate,
                               double *d) {
    const double tg = isnan(th_gate) ? th : th_gate;
    double F1, F2, r1, r2, sg, g1, g2;
    plant_muscle_forces(pv, th, p1, p2, &F1, &F2);
    plant_muscle_geometry(pv, tg, &r1, &r2, &sg, &g1, &g2);
    const double torque = plant_joint_torque(pv, th, om, F1, F2, tau3, g1, g2,
                                             PLANT_COULOMB_SMOOTH_RAD_S);
    d[0] = om;
    d[1] = torque / pv[P_J];
    if (lag) {
        d[2] = (pc1 - p1) / pv[P_TAUP];
        d[3] = (pc2 - p2) / pv[P_TAUP];
    } else {
        d[2] = 0.0;
        d[3] = 0.0;
    }
}

/* Advance x = [theta, omega, p1, p2] over one tick in place; acc += [work, rise1, rise2]. */
static inline void plant_step(const double *pv, double *x, double pc1, double pc2, double tau3,
                              int64_t substeps, int pressure_given, double th_gate,
                              double *acc) {
    const double ts = pv[P_TS];
    const double tau_p = pv[P_TAUP];
    int lag = 0;
    if (pressure_given) {
        x[2] = pc1;
        x[3] = pc2;
    } else if (tau_p <= 0.0) {
        if (pc1 > x[2]) acc[1] += pc1 - x[2];
        if (pc2 > x[3]) acc[2] += pc2 - x[3];
        x[2] = pc1;
        x[3] = pc2;
    } else {
        lag = 1;
    }
    if (substeps <= 0) {
        const double om = x[1];
        double th1, om1;
        plant_euler_step(pv, x[0], om, x[2], x[3], tau3, isnan(th_gate) ? x[0] : th_gate,
                         &th1, &om1);
        acc[0] += tau3 * om * ts;
        x[0] = th1;
        x[1] = om1;
        if (lag) {
            const double alpha = 1.0 - exp(-ts / tau_p);
            const double n1 = x[2] + alpha * (pc1 - x[2]);
            const double n2 = x[3] + alpha * (pc2 - x[3]);
            if (n1 > x[2]) acc[1] += n1 - x[2];
            if (n2 > x[3]) acc[2] += n2 - x[3];
            x[2] = n1;
            x[3] = n2;
        }
        return;
    }
    const double h = ts / (double)substeps;
    for (int64_t i = 0; i < substeps; ++i) {
        const double th = x[0], om = x[1], p1 = x[2], p2 = x[3];
        double a[4], b[4], c[4], d[4];
        plant_deriv(pv, th, om, p1, p2, pc1, pc2, tau3, lag, th_gate, a);
        plant_deriv(pv, th + 0.5 * h * a[0], om + 0.5 * h * a[1], p1 + 0.5 * h * a[2],
                    p2 + 0.5 * h * a[3], pc1, pc2, tau3, lag, th_gate, b);
        plant_deriv(pv, th + 0.5 * h * b[0], om + 0.5 * h * b[1], p1 + 0.5 * h * b[2],
                    p2 + 0.5 * h * b[3], pc1, pc2, tau3, lag, th_gate, c);
        plant_deriv(pv, th + h * c[0], om + h * c[1], p1 + h * c[2], p2 + h * c[3], pc1, pc2,
                    tau3, lag, th_gate, d);
        const double dth = h * (a[0] + 2.0 * b[0] + 2.0 * c[0] + d[0]) / 6.0;
        x[0] = th + dth;
        x[1] = om + h * (a[1] + 2.0 * b[1] + 2.0 * c[1] + d[1]) / 6.0;
        x[2] = p1 + h * (a[2] + 2.0 * b[2] + 2.0 * c[2] + d[2]) / 6.0;
        x[3] = p2 + h * (a[3] + 2.0 * b[3] + 2.0 * c[3] + d[3]) / 6.0;
        acc[0] += tau3 * dth;
        if (x[2] > p1) acc[1] += x[2] - p1;
        if (x[3] > p2) acc[2] += x[3] - p2;
    }
}

/* Tick k driven by commands u1_N, u2_N, u3_Nm; line is the (nd x 2) ring of the dead time. */
static inline void plant_tick(const double *pv, double *x, double *line, int64_t nd, int64_t k,
                              double u1, double u2, double u3, int64_t substeps, double th_gate,
                              double *acc) {
    double pc1 = plant_valve_command(pv, u1);
    double pc2 = plant_valve_command(pv, u2);
    if (nd > 0) {
        const int64_t j = k % nd;
        const double d1 = line[2 * j], d2 = line[2 * j + 1];
        line[2 * j] = pc1;
        line[2 * j + 1] = pc2;
        pc1 = d1;
        pc2 = d2;
    }
    plant_step(pv, x, pc1, pc2, plant_motor_torque(pv, u3), substeps, 0, th_gate, acc);
}

#endif
