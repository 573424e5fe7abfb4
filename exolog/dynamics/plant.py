"""The elbow joint's dynamics, written once (docs/model.md: the muscles' force models,
the valve's dead time and lag, the torque offset, the lever or pulley joint).

Every consumer calls these functions: the simulator (:mod:`.simulate`), the
controllers' one-step prediction (:mod:`.controllers`), and through them resim,
plan and the identification's output-error model. The parameters come as the
vector of :meth:`ModelParams.as_vector`, indexed by the names of :mod:`.params`.

State ``x = [theta, omega, p1, p2]`` (rad, rad/s, bar). The torque balance:

    J domega/dt = (F1 s(theta - theta0) L1 - F2 s(theta0 - theta) L2) sin(theta)
                  + tau3 + tau_g sin(theta) - b omega - f_c sign(omega) - tau_0

on the paper's ``lever`` joint; on a ``pulley`` joint the muscles pull over radii
``R1, R2`` at every angle, ``(F1 R1 - F2 R2)`` in place of the first line's muscle
term (:func:`muscle_geometry`, the one function of the angle and the geometry).

Muscles (they only pull):
    ``linear``    ``F_i = k_i p_i``, the paper's model;
    ``mckibben``  ``F_i = k_i p_i ((1 - eps_i)^2 - beta) / (1 - beta)``, clipped at 0,
                  with ``eps_i = eps0 + c * travel_i``: M1 shortens as theta rises above
                  theta0 (``travel_1 = theta - theta0``), M2 as it falls below it
                  (``travel_2 = theta0 - theta``). Chou and Hannaford's static model.
Valve: the pressure command ``clip(u_i / k_nom, 0, p_supply)`` waits ``valve_dead_time_s``
    (whole ticks, a delay line of commands), then the pressure follows it through the
    first-order lag ``pressure_time_constant_s`` (none when 0).
Motor: ``tau3 = k_m clip(u3, -tau_max, tau_max)``.

Two levels of code:

* the equations (:func:`gate`, :func:`muscle_forces`, :func:`joint_torque`,
  :func:`euler_step`, ...), plain Python over numpy: the array functions at the end
  of this module call them on whole series, the simulator's Python tier on scalars.
  :func:`discrete_model` is the Euler step arranged as the paper's ``f0 + f1 u``
  (eq. 11–12), the form the controllers optimise over; a test holds the two equal
  to round-off.
* the tick of the plant, on scalars: :func:`deriv` (the continuous derivative),
  :func:`step` (one tick: the paper's explicit Euler model, or RK4 substeps) and
  :func:`tick` (valve, dead time and motor limit in front of :func:`step`), which
  the simulator's loops (:mod:`.simulate`) run.

Every function here has a C twin of the same name in ``exolog/_native/plant.h``
(``plant_gate``, ...), the same operations in the same order, which the simulator's
compiled loops call: the Python is the reference they are held to bit for bit.
On scalars the Python goes through libm (:func:`sin_of`, :func:`tanh_of`) and one
rule for ``maximum``/``minimum`` as the C does; numpy's SIMD loops may round
``tanh`` differently or break a tie of signed zeros the other way.
"""

from __future__ import annotations

import math

import numpy as np

from . import params as P
from .params import ModelParams

#: Codes of the muscle force models in the kernel vector (``MUSCLE_MODELS`` order).
LINEAR = P.MUSCLE_MODELS.index("linear")
MCKIBBEN = P.MUSCLE_MODELS.index("mckibben")
#: Codes of the joint geometries in the kernel vector (``JOINT_GEOMETRIES`` order).
LEVER = P.JOINT_GEOMETRIES.index("lever")
PULLEY = P.JOINT_GEOMETRIES.index("pulley")

#: Width of the simulated plant's smooth Coulomb friction, ``f_c tanh(omega / w)``:
#: a sign would chatter at rest under RK4. The discrete model keeps the sign.
COULOMB_SMOOTH_RAD_S = 0.005


# -- scalars as the C twins compute them, arrays by numpy ----------------------------------
def sin_of(x):
    """``sin(x)``: libm's on a float (Python's math, as C), numpy's on an array."""
    if isinstance(x, float) and math.isfinite(x):
        return math.sin(x)
    return np.sin(x)


def tanh_of(x):
    """``tanh(x)``: libm's on a float (numpy's SIMD tanh differs in the last bit)."""
    if isinstance(x, float):
        return math.tanh(x)
    return np.tanh(x)


def maximum(a, b):
    """``np.maximum(a, b)``; on two floats: a NaN wins (the first), else ``a if a >= b``.

    numpy's SIMD loops give a tie of ``-0.0`` and ``0.0`` to ``b``, its plain loop to
    ``a``; the floats follow one rule, the C twins' (``plant_maximum``).
    """
    if isinstance(a, float) and isinstance(b, float):
        if a != a or b != b:
            return a if a != a else b
        return a if a >= b else b
    return np.maximum(a, b)


def minimum(a, b):
    """``np.minimum(a, b)``; on two floats: a NaN wins (the first), else ``a if a <= b``."""
    if isinstance(a, float) and isinstance(b, float):
        if a != a or b != b:
            return a if a != a else b
        return a if a <= b else b
    return np.minimum(a, b)


# -- the equations (plain Python on scalars or arrays) ----------------------------------
def gate(z):
    """The muscle selector ``s(z)`` of eq. (2): 1 where ``z >= 0``, else 0."""
    return (z >= 0.0) * 1.0


def muscle_geometry(pv, th):
    """The muscles' moment arms and gates at angle ``th``: ``(a1, a2, s, g1, g2)``.

    Muscle i's moment arm is ``a_i * s * g_i``:

    * ``lever`` (the paper's): ``a_i = L_i``, ``s = sin(theta)``,
      ``g1 = s(theta - theta0)``, ``g2 = s(theta0 - theta)`` (eq. 2);
    * ``pulley``: ``a_i = R_i``, ``s = 1``, ``g1 = g2 = 1``: both muscles act at
      every angle and their co-contraction sets the joint's stiffness.

    The one place the geometry enters the torque: the plant, the controllers'
    prediction and the identification's regressors call it.
    """
    if pv[P.JOINT] == PULLEY:
        return pv[P.R1], pv[P.R2], 1.0, 1.0, 1.0
    return pv[P.L1], pv[P.L2], sin_of(th), gate(th - pv[P.THETA0]), gate(pv[P.THETA0] - th)


def muscle_factor(pv, travel):
    """Force per unit ``k p`` of a muscle shortened by ``travel`` (rad) past theta0.

    1 for the linear model; ``((1 - eps)^2 - beta) / (1 - beta)``, at least 0, for
    McKibben, with ``eps = eps0 + c * travel``.
    """
    if pv[P.MUSCLE_MODEL] == MCKIBBEN:
        r = 1.0 - (pv[P.EPS0] + pv[P.CPR] * travel)
        return maximum((r * r - pv[P.BETA]) / (1.0 - pv[P.BETA]), 0.0)
    return 1.0


def muscle_forces(pv, th, p1, p2):
    """Forces ``F1, F2`` (N) of the muscles at pressures ``p1, p2`` (bar), angle ``th``."""
    F1 = pv[P.K1] * p1
    F2 = pv[P.K2] * p2
    if pv[P.MUSCLE_MODEL] == MCKIBBEN:
        F1 = F1 * muscle_factor(pv, th - pv[P.THETA0])
        F2 = F2 * muscle_factor(pv, pv[P.THETA0] - th)
    return F1, F2


def gravity_torque(pv, th):
    """``tau_g sin(theta)``, the vector holding ``gravity_sign (Mp Lm + m l) g``."""
    return pv[P.TAUG] * sin_of(th)


def actuator_torque(pv, th, F1, F2, tau3, g1, g2):
    """Torque of the gated muscles (forces ``F1, F2``, gates ``g1, g2``) and the motor."""
    a1, a2, s, _, _ = muscle_geometry(pv, th)
    return (F1 * g1 * a1 - F2 * g2 * a2) * s + tau3


def joint_torque(pv, th, om, F1, F2, tau3, g1, g2, smooth):
    """``J domega/dt``: actuators, gravity, viscous and Coulomb friction, the offset.

    ``smooth > 0`` smooths the Coulomb friction as ``tanh(omega / smooth)``; 0 keeps
    ``sign(omega)``.
    """
    torque = actuator_torque(pv, th, F1, F2, tau3, g1, g2) + gravity_torque(pv, th) \
        - pv[P.B] * om
    if smooth > 0.0:
        torque = torque - pv[P.FC] * tanh_of(om / smooth)
    else:
        torque = torque - pv[P.FC] * np.sign(om)
    return torque - pv[P.TAU0]


def command_gains(pv, th):
    """Force per newton of command of each muscle at angle ``th``: ``(k_i / k_nom) m_i``.

    A force command ``u_i`` asks the valve for ``u_i / k_nom`` bar, which the muscle
    turns into ``k_i p_i`` times its force model's factor; 1 for the paper's model.
    """
    w1 = pv[P.K1] / pv[P.KNOM]
    w2 = pv[P.K2] / pv[P.KNOM]
    if pv[P.MUSCLE_MODEL] == MCKIBBEN:
        w1 = w1 * muscle_factor(pv, th - pv[P.THETA0])
        w2 = w2 * muscle_factor(pv, pv[P.THETA0] - th)
    return w1, w2


def discrete_model(pv, th, om):
    """The paper's discrete model (eq. 9–13) in the controller's units, at one state.

    ``x(k+1) = f0(x) + f1(x) u`` for commands ``u = [u1_N, u2_N, u3]`` while no
    actuator saturates and the valve is instant: Euler's step of
    :func:`joint_torque`, arranged as eq. (11)–(12). Returns ``theta(k+1)``,
    ``f0_omega`` and the second row of ``f1`` (its first row is zero).
    """
    ts = pv[P.TS]
    J = pv[P.J]
    s = sin_of(th)
    r1, r2, sm, g1, g2 = muscle_geometry(pv, th)
    w1, w2 = command_gains(pv, th)
    om0 = om * (1.0 - ts * pv[P.B] / J) + ts * pv[P.TAUG] * s / J \
        - ts * pv[P.FC] * np.sign(om) / J - ts * pv[P.TAU0] / J
    a1 = ts * r1 * sm * g1 * w1 / J
    a2 = -ts * r2 * sm * g2 * w2 / J
    return th + ts * om, om0, a1, a2, ts * pv[P.KM] / J


def euler_step(pv, th, om, p1, p2, tau3, th_gate):
    """One explicit Euler step of ``ts`` (eq. 9), the inputs held, gates on ``th_gate``."""
    F1, F2 = muscle_forces(pv, th, p1, p2)
    *_, g1, g2 = muscle_geometry(pv, th_gate)
    torque = joint_torque(pv, th, om, F1, F2, tau3, g1, g2, 0.0)
    return th + pv[P.TS] * om, om + pv[P.TS] * torque / pv[P.J]


def valve_command(pv, u):
    """Pressure command (bar) of a force command ``u`` (N): ``clip(u / k_nom, 0, p_supply)``."""
    return minimum(maximum(u / pv[P.KNOM], 0.0), pv[P.PSUP])


def motor_torque(pv, u3):
    """Torque the motor applies for command ``u3``: ``k_m clip(u3, -tau_max, tau_max)``."""
    return pv[P.KM] * minimum(maximum(u3, -pv[P.TAUMAX]), pv[P.TAUMAX])


# -- one tick of the plant (scalars only) ---------------------------------------------------------------------
def deriv(pv, th, om, p1, p2, pc1, pc2, tau3, lag, th_gate):
    """Continuous dynamics ``d/dt [theta, omega, p1, p2]``.

    ``pc1, pc2`` are the pressure commands reaching the valves (after the dead
    time), ``tau3`` the applied motor torque. The muscle gates switch on
    ``th_gate`` where it is a number, else on ``th``. Without ``lag`` the
    pressures are inputs and do not move.
    """
    tg = th if math.isnan(th_gate) else th_gate
    F1, F2 = muscle_forces(pv, th, p1, p2)
    *_, g1, g2 = muscle_geometry(pv, tg)
    torque = joint_torque(pv, th, om, F1, F2, tau3, g1, g2, COULOMB_SMOOTH_RAD_S)
    if lag:
        return om, torque / pv[P.J], (pc1 - p1) / pv[P.TAUP], (pc2 - p2) / pv[P.TAUP]
    return om, torque / pv[P.J], 0.0, 0.0


def step(pv, x, pc1, pc2, tau3, substeps, pressure_given, th_gate, acc):
    """Advance ``x = [theta, omega, p1, p2]`` over one tick, in place.

    ``pc1, pc2`` are the pressure commands reaching the valves (or, with
    ``pressure_given``, the pressures themselves, held over the tick); ``tau3`` the
    applied motor torque. ``substeps = 0`` is the paper's discrete model (explicit
    Euler, the lag discretised exactly); ``n >= 1`` integrates the continuous
    dynamics by classical RK4 at ``ts/n``, the commands held (a digital
    controller's zero-order hold). ``acc`` accumulates the motor's mechanical work
    (J) and the positive increments of each muscle's pressure (bar), the energy
    truth of a simulation. ``th_gate`` (NaN: none) is an angle to switch the gates
    on instead of the state's: a replay of a log switches them on the measured
    angle, because near ``theta0`` a simulated angle a hair off the measured one
    would flip a muscle.
    """
    ts = pv[P.TS]
    tau_p = pv[P.TAUP]
    lag = False
    if pressure_given:
        x[2] = pc1
        x[3] = pc2
    elif tau_p <= 0.0:
        # No lag: the pressure is at its command at once.
        if pc1 > x[2]:
            acc[1] += pc1 - x[2]
        if pc2 > x[3]:
            acc[2] += pc2 - x[3]
        x[2] = pc1
        x[3] = pc2
    else:
        lag = True
    if substeps <= 0:
        om = x[1]
        th1, om1 = euler_step(pv, x[0], om, x[2], x[3], tau3,
                              x[0] if math.isnan(th_gate) else th_gate)
        acc[0] += tau3 * om * ts
        x[0] = th1
        x[1] = om1
        if lag:
            alpha = 1.0 - math.exp(-ts / tau_p)
            n1 = x[2] + alpha * (pc1 - x[2])
            n2 = x[3] + alpha * (pc2 - x[3])
            if n1 > x[2]:
                acc[1] += n1 - x[2]
            if n2 > x[3]:
                acc[2] += n2 - x[3]
            x[2] = n1
            x[3] = n2
        return
    h = ts / substeps
    for _ in range(substeps):
        th, om, p1, p2 = x[0], x[1], x[2], x[3]
        a0, a1, a2, a3 = deriv(pv, th, om, p1, p2, pc1, pc2, tau3, lag, th_gate)
        b0, b1, b2, b3 = deriv(pv, th + 0.5 * h * a0, om + 0.5 * h * a1, p1 + 0.5 * h * a2,
                               p2 + 0.5 * h * a3, pc1, pc2, tau3, lag, th_gate)
        c0, c1, c2, c3 = deriv(pv, th + 0.5 * h * b0, om + 0.5 * h * b1, p1 + 0.5 * h * b2,
                               p2 + 0.5 * h * b3, pc1, pc2, tau3, lag, th_gate)
        d0, d1, d2, d3 = deriv(pv, th + h * c0, om + h * c1, p1 + h * c2, p2 + h * c3,
                               pc1, pc2, tau3, lag, th_gate)
        dth = h * (a0 + 2.0 * b0 + 2.0 * c0 + d0) / 6.0
        x[0] = th + dth
        x[1] = om + h * (a1 + 2.0 * b1 + 2.0 * c1 + d1) / 6.0
        x[2] = p1 + h * (a2 + 2.0 * b2 + 2.0 * c2 + d2) / 6.0
        x[3] = p2 + h * (a3 + 2.0 * b3 + 2.0 * c3 + d3) / 6.0
        acc[0] += tau3 * dth
        if x[2] > p1:
            acc[1] += x[2] - p1
        if x[3] > p2:
            acc[2] += x[3] - p2


def tick(pv, x, line, k, u1, u2, u3, substeps, th_gate, acc):
    """Tick ``k`` of the plant driven by commands ``u = [u1_N, u2_N, u3_Nm]``.

    The valves turn the force commands into pressure commands, which wait in the
    delay line ``line`` (one row per tick of dead time, a ring indexed by ``k``;
    no rows: no dead time) before they reach :func:`step`; the motor command is
    bounded and scaled by the motor gain. ``th_gate`` as for :func:`step`.
    """
    pc1 = valve_command(pv, u1)
    pc2 = valve_command(pv, u2)
    nd = line.shape[0]
    if nd > 0:
        j = k % nd
        d1 = line[j, 0]
        d2 = line[j, 1]
        line[j, 0] = pc1
        line[j, 1] = pc2
        pc1 = d1
        pc2 = d2
    step(pv, x, pc1, pc2, motor_torque(pv, u3), substeps, False, th_gate, acc)


# -- the plant in numpy, on whole series --------------------------------------------------
def dead_time_ticks(p: ModelParams) -> int:
    """The valve dead time in whole ticks (rounded to the nearest)."""
    return int(round(p.valve_dead_time_s / p.sample_time_s))


def delay_line(p: ModelParams, p_start_bar: tuple[float, float] | np.ndarray) -> np.ndarray:
    """A delay line for :func:`tick`, full of commands that hold ``p_start_bar``."""
    line = np.empty((dead_time_ticks(p), 2))
    line[:] = np.asarray(p_start_bar, dtype=np.float64)
    return line


def delayed_commands(p: ModelParams, pc_bar: np.ndarray, p_start_bar: float) -> np.ndarray:
    """Pressure commands as they reach the valve: ``pc(k - n_dead)``, ``p_start`` before."""
    nd = dead_time_ticks(p)
    pc = np.asarray(pc_bar, dtype=np.float64)
    if nd == 0:
        return pc.copy()
    out = np.empty_like(pc)
    out[:nd] = p_start_bar
    out[nd:] = pc[:len(pc) - nd]
    return out


def gravity_torque_Nm(theta_rad: np.ndarray | float, p: ModelParams) -> np.ndarray:
    """Gravity torque about the joint, ``gravity_sign (Mp Lm + m l) g sin(theta)``."""
    return gravity_torque(p.as_vector(), np.asarray(theta_rad, dtype=np.float64))


def muscle_forces_N(theta_rad: np.ndarray, p1_bar: np.ndarray, p2_bar: np.ndarray,
                    p: ModelParams) -> tuple[np.ndarray, np.ndarray]:
    """Muscle forces (N) at the given pressures and angles, by the params' force model."""
    F1, F2 = muscle_forces(p.as_vector(), np.asarray(theta_rad, dtype=np.float64),
                           np.asarray(p1_bar, dtype=np.float64),
                           np.asarray(p2_bar, dtype=np.float64))
    return np.asarray(F1, dtype=np.float64), np.asarray(F2, dtype=np.float64)


def joint_torque_Nm(theta_rad: np.ndarray | float, F1_N: np.ndarray | float,
                    F2_N: np.ndarray | float, tau3_Nm: np.ndarray | float,
                    p: ModelParams) -> np.ndarray:
    """Actuator torque at the joint (eq. 6 times ``J``): gated muscle forces plus motor."""
    pv = p.as_vector()
    th = np.asarray(theta_rad, dtype=np.float64)
    *_, g1, g2 = muscle_geometry(pv, th)
    return actuator_torque(pv, th, np.asarray(F1_N, dtype=np.float64),
                           np.asarray(F2_N, dtype=np.float64),
                           np.asarray(tau3_Nm, dtype=np.float64), g1, g2)


def angular_acceleration(theta_rad: np.ndarray | float, omega_rad_s: np.ndarray | float,
                         F1_N: np.ndarray | float, F2_N: np.ndarray | float,
                         tau3_Nm: np.ndarray | float, p: ModelParams) -> np.ndarray:
    """``domega/dt`` of eq. (3) with the load in ``J``, Coulomb friction and the offset.

    ``F1``, ``F2`` are the muscle forces (N) and ``tau3`` the torque the motor
    applies (N·m), already including the motor gain.
    """
    pv = p.as_vector()
    th = np.asarray(theta_rad, dtype=np.float64)
    *_, g1, g2 = muscle_geometry(pv, th)
    torque = joint_torque(pv, th, np.asarray(omega_rad_s, dtype=np.float64),
                          np.asarray(F1_N, dtype=np.float64), np.asarray(F2_N, dtype=np.float64),
                          np.asarray(tau3_Nm, dtype=np.float64), g1, g2, 0.0)
    return torque / p.J_kgm2


def f0(x: np.ndarray, p: ModelParams) -> np.ndarray:
    """Drift term of the discrete model (eq. 11), with exolog's gravity convention.

    ``x`` has shape ``(2,)`` or ``(2, n)``; the result has the same shape.
    """
    theta, omega = np.asarray(x, dtype=np.float64)
    th1, om1, *_ = discrete_model(p.as_vector(), theta, omega)
    return np.array([th1, om1])


def f1(x: np.ndarray, p: ModelParams) -> np.ndarray:
    """Input matrix of the discrete model (eq. 12 with the factor ``ts`` of eq. 9).

    Per unit of the commands ``u = [u1_N, u2_N, u3]``, the muscle gates folded in
    (eq. 13): a force command acts through ``p = u / k_nom`` and the muscle's force
    model, the motor command through ``k_m``. Shape ``(2, 3)`` or ``(2, 3, n)``.
    """
    theta, omega = np.asarray(x, dtype=np.float64)
    _, _, a1, a2, a3 = discrete_model(p.as_vector(), theta, omega)
    zero = np.zeros_like(theta)
    return np.array([[zero, zero, zero], [a1 + zero, a2 + zero, a3 + zero]])


def step_discrete(x: np.ndarray, u: np.ndarray, p: ModelParams) -> np.ndarray:
    """One step of the paper's discrete model, ``x(k+1) = f0(x) + f1(x) u``."""
    return f0(x, p) + np.einsum("ij...,j...->i...", f1(x, p), np.asarray(u, dtype=np.float64))
