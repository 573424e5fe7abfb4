"""DIDIM's segments kernel: the simulation and, in the same pass, its derivatives.

The kernel (:func:`segments_tangent_kernel`) is a discrete map: each tick, the exact
valve lag and RK4 steps of the torque balance. The residual calls it with no
directions (the states alone); the Jacobian with one direction per free parameter:
alongside the state ``[theta, omega, p1, p2]`` each step then carries its derivative
along every free parameter, through the same RK4 stages (the chain rule of each
stage; the gate's switching times are the measured angle's, so they do not move).
The derivative loops only read the states, so these are the same bit for bit
whatever the directions.

One pass gives every column of the Jacobian for about twice the cost of one
simulation, where forward differences cost one simulation a column, and its
columns carry no truncation error (forward differences: about 1e-6 relative).
The start pressures' derivative (through ``tau_p``) comes from the valve model's
warm-up, differentiated the same way.

``codes`` name, for each free parameter, the entry of the kernel vector it moves
(:mod:`exolog.dynamics.params`); ``scales`` are d(entry)/d(parameter) (the gravity
moment enters with the axis's gravity sign).

The loop runs in C (``exo_segments_tangent`` in exolog/_native/identify.c); the
functions here are its Python tier, the same operations in the same order
(tests/test_tiers.py holds the two to one answer bit for bit), which runs when the
library is not built or ``EXOLOG_NO_NATIVE=1``.
"""

from __future__ import annotations

import math

import numpy as np

from ..._native import F64, F64A, I64, I64A, native
from ...dynamics import params as P

#: The McKibben model's code in the kernel vector (:data:`exolog.dynamics.plant.MCKIBBEN`).
MCKIBBEN = P.MUSCLE_MODELS.index("mckibben")
#: The pulley joint's code in the kernel vector (:data:`exolog.dynamics.plant.PULLEY`).
PULLEY = P.JOINT_GEOMETRIES.index("pulley")

#: The kernel vector's entry each identified parameter moves.
PV_INDEX = {
    "inertia_kgm2": P.J, "viscous_friction_Nms": P.B, "coulomb_friction_Nm": P.FC,
    "muscle1_gain_N_per_bar": P.K1, "muscle2_gain_N_per_bar": P.K2, "motor_gain": P.KM,
    "gravity_moment_Nm": P.TAUG, "torque_offset_Nm": P.TAU0,
    "pressure_time_constant_s": P.TAUP, "muscle_beta": P.BETA,
    "muscle_contraction_per_rad": P.CPR, "muscle_precontraction": P.EPS0,
}


def _sin_cos(th: float) -> tuple[float, float]:
    """``sin``, ``cos`` as C's libm gives them, at an infinite angle too (NaN: ``inf -
    inf``, which is libm's NaN bit for bit, where Python's math raises)."""
    if math.isinf(th):
        nan = float(th) - float(th)
        return nan, nan
    return math.sin(th), math.cos(th)


def _factor(pv: np.ndarray, travel: float) -> tuple[float, float, float]:
    """McKibben factor ``m``, dm/d(eps) and dm/d(beta) (1, 0, 0 for the linear model)."""
    if pv[P.MUSCLE_MODEL] != MCKIBBEN:
        return 1.0, 0.0, 0.0
    beta = pv[P.BETA]
    r = 1.0 - (pv[P.EPS0] + pv[P.CPR] * travel)
    m = (r * r - beta) / (1.0 - beta)
    if m <= 0.0:
        return 0.0, 0.0, 0.0
    return m, -2.0 * r / (1.0 - beta), (r * r - 1.0) / ((1.0 - beta) * (1.0 - beta))


def _accel_tangent(th: float, om: float, p1: float, p2: float, tau3: float, u3: float,
                   g1: float, pv: np.ndarray, smooth: float, codes: np.ndarray,
                   dth: np.ndarray, dom: np.ndarray, dp1: np.ndarray, dp2: np.ndarray,
                   out: np.ndarray) -> float:
    """The acceleration (the plant's torque balance over ``J``, as
    :func:`exolog.dynamics.plant.joint_torque`) and, in ``out``, its derivative per
    direction.

    ``dth, dom, dp1, dp2`` are the state's derivatives along each direction.
    """
    s, c = _sin_cos(th)
    # The geometry's arms a1, a2, moment-arm factor sm and M2's gate, as
    # exolog.dynamics.plant.muscle_geometry has them: a lever's arms, sin(theta) and the
    # gate's complement, a pulley's radii, 1 and 1 (no gate, a constant arm).
    pulley = pv[P.JOINT] == PULLEY
    if pulley:
        a1, a2, sm, g2 = pv[P.R1], pv[P.R2], 1.0, 1.0
    else:
        a1, a2, sm, g2 = pv[P.L1], pv[P.L2], s, 1.0 - g1
    tr1 = th - pv[P.THETA0]
    tr2 = pv[P.THETA0] - th
    m1, e1, b1 = _factor(pv, tr1)
    m2, e2, b2 = _factor(pv, tr2)
    J = pv[P.J]
    k1l = pv[P.K1] * g1 * a1
    k2l = pv[P.K2] * g2 * a2
    F1 = pv[P.K1] * p1 * m1
    F2 = pv[P.K2] * p2 * m2
    A = F1 * g1 * a1 - F2 * g2 * a2
    tnh = math.tanh(om / smooth)
    T = A * sm + tau3 + pv[P.TAUG] * s - pv[P.B] * om - pv[P.FC] * tnh - pv[P.TAU0]
    f = T / J
    cpr = pv[P.CPR]
    # d travel1 / d theta = 1, d travel2 / d theta = -1; a lever's arm and gravity
    # share cos(theta), a pulley's arm is constant
    arm_g = pv[P.TAUG] * c if pulley else (A + pv[P.TAUG]) * c
    f_th = ((k1l * p1 * e1 * cpr + k2l * p2 * e2 * cpr) * sm + arm_g) / J
    f_om = (-pv[P.B] - pv[P.FC] * (1.0 - tnh * tnh) / smooth) / J
    f_p1 = k1l * m1 * sm / J
    f_p2 = -k2l * m2 * sm / J
    for d in range(codes.shape[0]):
        q = codes[d]
        if q == P.J:
            fq = -f / J
        elif q == P.B:
            fq = -om / J
        elif q == P.FC:
            fq = -tnh / J
        elif q == P.K1:
            fq = p1 * m1 * g1 * a1 * sm / J
        elif q == P.K2:
            fq = -p2 * m2 * g2 * a2 * sm / J
        elif q == P.KM:
            fq = u3 / J
        elif q == P.TAUG:
            fq = s / J
        elif q == P.TAU0:
            fq = -1.0 / J
        elif q == P.BETA:
            fq = (k1l * p1 * b1 - k2l * p2 * b2) * sm / J
        elif q == P.CPR:
            fq = (k1l * p1 * e1 * tr1 - k2l * p2 * e2 * tr2) * sm / J
        elif q == P.EPS0:
            fq = (k1l * p1 * e1 - k2l * p2 * e2) * sm / J
        else:
            fq = 0.0
        out[d] = f_th * dth[d] + f_om * dom[d] + f_p1 * dp1[d] + f_p2 * dp2[d] + fq
    return f


def _stage_pressures(t: float, e: float, tau_p: float, a1: float, d1: float, a2: float,
                     d2: float, dd1: np.ndarray, dd2: np.ndarray, codes: np.ndarray,
                     dp1: np.ndarray, dp2: np.ndarray) -> tuple[float, float]:
    """Pressures ``a + d e`` at ``t`` into the tick (``e = exp(-t/tau_p)``), and their
    derivatives."""
    de = e * t / (tau_p * tau_p) if tau_p > 0.0 else 0.0
    for d in range(codes.shape[0]):
        dp1[d] = dd1[d] * e
        dp2[d] = dd2[d] * e
        if codes[d] == P.TAUP:
            dp1[d] += d1 * de
            dp2[d] += d2 * de
    return a1 + d1 * e, a2 + d2 * e


def _rk4_tangent(th: float, om: float, ta: float, tm: float, tb: float, ea: float,
                 em: float, eb: float, h: float, a1: float, d1: float, a2: float, d2: float, tau3: float, u3: float,
                 g1: float, pv: np.ndarray, smooth: float, codes: np.ndarray,
                 dth: np.ndarray, dom: np.ndarray, dd1: np.ndarray, dd2: np.ndarray,
                 w: np.ndarray) -> tuple[float, float]:
    """One RK4 step of the motion, the gate held at ``g1``; ``dth, dom`` advanced in place.

    Stage times ``ta, tm, tb`` into the tick, ``ea, em, eb`` the lag's exponential
    there. ``w``: work rows (10, ndir).
    """
    tau_p = pv[P.TAUP]
    dp1, dp2, st, so = w[0], w[1], w[2], w[3]
    k1o_d, k2o_d, k3o_d, k4o_d = w[4], w[5], w[6], w[7]
    nd = codes.shape[0]
    # stage 1
    q1, q2 = _stage_pressures(ta, ea, tau_p, a1, d1, a2, d2, dd1, dd2, codes, dp1, dp2)
    k1t = om
    k1o = _accel_tangent(th, om, q1, q2, tau3, u3, g1, pv, smooth, codes, dth, dom, dp1, dp2,
                         k1o_d)
    # stage 2
    q1, q2 = _stage_pressures(tm, em, tau_p, a1, d1, a2, d2, dd1, dd2, codes, dp1, dp2)
    k2t = om + 0.5 * h * k1o
    for d in range(nd):
        st[d] = dth[d] + 0.5 * h * dom[d]
        so[d] = dom[d] + 0.5 * h * k1o_d[d]
    k2o = _accel_tangent(th + 0.5 * h * k1t, k2t, q1, q2, tau3, u3, g1, pv, smooth, codes,
                         st, so, dp1, dp2, k2o_d)
    # stage 3 (k2t's tangent is so)
    k3t = om + 0.5 * h * k2o
    for d in range(nd):
        st[d] = dth[d] + 0.5 * h * so[d]
    k2t_d = w[8]
    for d in range(nd):
        k2t_d[d] = so[d]
        so[d] = dom[d] + 0.5 * h * k2o_d[d]
    k3o = _accel_tangent(th + 0.5 * h * k2t, k3t, q1, q2, tau3, u3, g1, pv, smooth, codes,
                         st, so, dp1, dp2, k3o_d)
    # stage 4 (k3t's tangent is so)
    q1, q2 = _stage_pressures(tb, eb, tau_p, a1, d1, a2, d2, dd1, dd2, codes, dp1, dp2)
    k4t = om + h * k3o
    k3t_d = w[9]
    for d in range(nd):
        st[d] = dth[d] + h * so[d]
        k3t_d[d] = so[d]
        so[d] = dom[d] + h * k3o_d[d]
    k4o = _accel_tangent(th + h * k3t, k4t, q1, q2, tau3, u3, g1, pv, smooth, codes,
                         st, so, dp1, dp2, k4o_d)
    for d in range(nd):
        # k1t's tangent is dom, k4t's is so
        dth_new = dth[d] + h * (dom[d] + 2.0 * k2t_d[d] + 2.0 * k3t_d[d] + so[d]) / 6.0
        dom[d] = dom[d] + h * (k1o_d[d] + 2.0 * k2o_d[d] + 2.0 * k3o_d[d] + k4o_d[d]) / 6.0
        dth[d] = dth_new
    return (th + h * (k1t + 2.0 * k2t + 2.0 * k3t + k4t) / 6.0,
            om + h * (k1o + 2.0 * k2o + 2.0 * k3o + k4o) / 6.0)


def _lag(t: float, tau_p: float) -> float:
    return math.exp(-t / tau_p) if tau_p > 0.0 else 0.0


#: Argument types of :func:`_segments_tangent` (exolog/_native/identify.c).
_SEGMENTS_ARGS = [F64A, I64A, I64, I64, F64A, F64A, F64A, F64A, F64A, F64A, F64A, I64, F64,
                  I64A, I64, F64A, F64A, F64A, F64A, F64A, F64A]


@native("exo_segments_tangent", None, _SEGMENTS_ARGS)
def _segments_tangent(pv: np.ndarray, starts: np.ndarray, nseg: int, seg_len: int,
                      x0: np.ndarray, dx0: np.ndarray, gate_start: np.ndarray,
                      cross_frac: np.ndarray, pc1: np.ndarray, pc2: np.ndarray,
                      u3: np.ndarray, nsub: int, smooth: float, codes: np.ndarray, nd: int,
                      scales: np.ndarray, th_out: np.ndarray, p_out: np.ndarray,
                      dth_out: np.ndarray, dp_out: np.ndarray, work: np.ndarray) -> None:
    """:func:`segments_tangent_kernel` on checked arrays, ``work`` its scratch
    (``2 nsub + 1 + 14 nd`` floats): the C function's Python tier.

    Its arithmetic is numpy's on float64 scalars, IEEE as C's: a diverging segment
    gives inf and NaN quietly, as the C kernel does (numpy would warn each time).
    """
    with np.errstate(all="ignore"):
        _segments_loop(pv, starts, nseg, seg_len, x0, dx0, gate_start, cross_frac, pc1, pc2,
                       u3, nsub, smooth, codes, nd, scales, th_out, p_out, dth_out, dp_out,
                       work)


def _segments_loop(pv: np.ndarray, starts: np.ndarray, nseg: int, seg_len: int,
                   x0: np.ndarray, dx0: np.ndarray, gate_start: np.ndarray,
                   cross_frac: np.ndarray, pc1: np.ndarray, pc2: np.ndarray, u3: np.ndarray,
                   nsub: int, smooth: float, codes: np.ndarray, nd: int, scales: np.ndarray,
                   th_out: np.ndarray, p_out: np.ndarray, dth_out: np.ndarray,
                   dp_out: np.ndarray, work: np.ndarray) -> None:
    ts = pv[P.TS]
    tau_p = pv[P.TAUP]
    km = pv[P.KM]
    h = ts / nsub
    # The lag's exponential at every half step of a tick: the same for all ticks.
    E = work[:2 * nsub + 1]
    for m in range(2 * nsub + 1):
        E[m] = _lag(m * 0.5 * h, tau_p)
    e_tick = E[2 * nsub]
    de_tick = e_tick * ts / (tau_p * tau_p) if tau_p > 0.0 else 0.0
    o = 2 * nsub + 1
    dth, dom, dd1, dd2 = (work[o + r * nd:o + (r + 1) * nd] for r in range(4))
    w = work[o + 4 * nd:o + 14 * nd].reshape(10, nd)
    for s in range(nseg):
        k0 = starts[s]
        th = x0[s, 0]
        om = x0[s, 1]
        p1 = x0[s, 2]
        p2 = x0[s, 3]
        th_out[s, 0] = th
        p_out[s, 0, 0] = p1
        p_out[s, 0, 1] = p2
        for d in range(nd):
            dth[d] = 0.0
            dom[d] = 0.0
            dd1[d] = dx0[s, 2, d]
            dd2[d] = dx0[s, 3, d]
            dth_out[s, 0, d] = 0.0
            dp_out[s, 0, 0, d] = dd1[d] * scales[d]
            dp_out[s, 0, 1, d] = dd2[d] * scales[d]
        for j in range(seg_len):
            k = k0 + j
            a1 = pc1[k]
            a2 = pc2[k]
            tau3 = km * u3[k]
            d1 = p1 - a1
            d2 = p2 - a2
            g1 = gate_start[k]
            fc = cross_frac[k]
            # here dd1, dd2 hold the derivatives of p1, p2 (= of d1, d2: the commands
            # do not depend on the parameters)
            for i in range(nsub):
                t0 = i * h
                f0 = i / nsub
                f1 = (i + 1.0) / nsub
                if fc >= f0 and fc < f1:
                    hs = (fc - f0) * ts
                    tc = t0 + hs
                    tm = t0 + 0.5 * hs
                    th, om = _rk4_tangent(th, om, t0, tm, tc, E[2 * i], _lag(tm, tau_p),
                                          _lag(tc, tau_p), hs, a1, d1, a2, d2, tau3, u3[k],
                                          g1, pv, smooth, codes, dth, dom, dd1, dd2, w)
                    g1 = 1.0 - g1
                    tm = 0.5 * (tc + t0 + h)
                    th, om = _rk4_tangent(th, om, tc, tm, t0 + h, _lag(tc, tau_p),
                                          _lag(tm, tau_p), E[2 * i + 2], h - hs, a1, d1, a2,
                                          d2, tau3, u3[k], g1, pv, smooth, codes, dth, dom,
                                          dd1, dd2, w)
                else:
                    th, om = _rk4_tangent(th, om, t0, t0 + 0.5 * h, t0 + h, E[2 * i],
                                          E[2 * i + 1], E[2 * i + 2], h, a1, d1, a2, d2,
                                          tau3, u3[k], g1, pv, smooth, codes, dth, dom, dd1,
                                          dd2, w)
            p1 = a1 + d1 * e_tick
            p2 = a2 + d2 * e_tick
            th_out[s, j + 1] = th
            p_out[s, j + 1, 0] = p1
            p_out[s, j + 1, 1] = p2
            for d in range(nd):
                g = de_tick if codes[d] == P.TAUP else 0.0
                dd1[d] = dd1[d] * e_tick + d1 * g
                dd2[d] = dd2[d] * e_tick + d2 * g
                dth_out[s, j + 1, d] = dth[d] * scales[d]
                dp_out[s, j + 1, 0, d] = dd1[d] * scales[d]
                dp_out[s, j + 1, 1, d] = dd2[d] * scales[d]


def _input(a: np.ndarray, dtype: type, shape: tuple[int, ...] | None, name: str
           ) -> np.ndarray:
    """``a`` as a C-contiguous array of ``dtype`` (copied only if it is not one), of
    ``shape`` if given."""
    out: np.ndarray = np.ascontiguousarray(a, dtype=dtype)
    if shape is not None and out.shape != shape:
        raise ValueError(f"{name} has shape {out.shape}, the kernel needs {shape}")
    return out


def _output(a: np.ndarray, shape: tuple[int, ...], name: str) -> np.ndarray:
    """``a`` itself, checked: the kernel writes through it, so no copy may stand in."""
    if a.dtype != np.float64 or not a.flags.c_contiguous or not a.flags.writeable \
            or a.shape != shape:
        raise ValueError(f"{name} must be a writeable C-contiguous float64 array of shape "
                         f"{shape}, got {a.dtype} {a.shape}")
    return a


def segments_tangent_kernel(pv: np.ndarray, starts: np.ndarray, seg_len: int,
                            x0: np.ndarray, dx0: np.ndarray, gate_start: np.ndarray,
                            cross_frac: np.ndarray, pc1: np.ndarray, pc2: np.ndarray,
                            u3: np.ndarray, nsub: int, smooth: float, codes: np.ndarray,
                            scales: np.ndarray, th_out: np.ndarray, p_out: np.ndarray,
                            dth_out: np.ndarray, dp_out: np.ndarray) -> None:
    """Simulate every segment from its start state: angle ``th_out (nseg, L+1)`` and
    pressures ``p_out (nseg, L+1, 2)`` per tick, and their derivatives ``dth_out
    (nseg, L+1, ndir)``, ``dp_out (nseg, L+1, 2, ndir)`` along each free parameter
    (``codes``, ``scales``; none: the simulation alone, ``dx0``, ``dth_out`` and
    ``dp_out`` then of size 0 in their last axis).

    ``x0[s] = [theta, omega, p1, p2]`` at tick ``starts[s]``; ``dx0[s, 2:]`` are the
    start pressures' derivatives ``(2, ndir)`` (the start angle and speed are
    measured). The pressure follows its command exactly within a tick (``p = pc +
    (p_k - pc) exp(-t/tau_p)``); the motion is RK4 with ``nsub`` steps a tick. The
    motor command is applied as recorded, times ``k_m``. The M1 gate is
    ``gate_start[k]`` at the start of tick ``k`` and flips at the fraction
    ``cross_frac[k]`` of the tick (negative: no crossing), where the *measured* angle
    crossed ``theta0``; the step is split there. Switched on the simulated angle
    instead, the gate would repel the simulation from the data (M1 pushes the arm up
    above ``theta0``, M2 down below it); switched at grid points, a 5 ms timing error
    of a 12 N·m jump moves a light arm's speed by tenths of a rad/s.

    One kernel serves the residual and the Jacobian, and the states do not depend on
    the directions asked: the derivative loops only read them. The C kernel
    (exolog/_native/identify.c) does the work, the GIL released (threads split the
    segments); the shapes are checked here, as C does not.

    Raises
    ------
    ValueError
        An array of the wrong shape, an output that is not a writeable C-contiguous
        float64 array, or a segment reaching past the drive arrays.
    """
    starts = _input(starts, np.int64, None, "starts")
    codes = _input(codes, np.int64, None, "codes")
    ns, nd, L1 = starts.shape[0], codes.shape[0], seg_len + 1
    n = len(pc1)
    drive = [_input(a, np.float64, (n,), name) for a, name in
             ((gate_start, "gate_start"), (cross_frac, "cross_frac"), (pc1, "pc1"),
              (pc2, "pc2"), (u3, "u3"))]
    if seg_len < 0 or nsub < 1:
        raise ValueError(f"seg_len must be >= 0 and nsub >= 1, got {seg_len} and {nsub}")
    if ns and seg_len and (starts.min() < 0 or starts.max() + seg_len > n):
        raise ValueError(f"segments of {seg_len} ticks from {starts.min()} to "
                         f"{starts.max()} reach past the {n} ticks of the drive")
    _segments_tangent(_input(pv, np.float64, (P.N_PARAMS,), "pv"), starts, ns, int(seg_len),
                      _input(x0, np.float64, (ns, 4), "x0"),
                      _input(dx0, np.float64, (ns, 4, nd), "dx0"), *drive, int(nsub),
                      float(smooth), codes, nd, _input(scales, np.float64, (nd,), "scales"),
                      _output(th_out, (ns, L1), "th_out"),
                      _output(p_out, (ns, L1, 2), "p_out"),
                      _output(dth_out, (ns, L1, nd), "dth_out"),
                      _output(dp_out, (ns, L1, 2, nd), "dp_out"),
                      np.empty(2 * nsub + 1 + 14 * nd))
