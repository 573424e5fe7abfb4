"""Closed-loop and open-loop simulation of the elbow joint.

Two plants share one tick function, :func:`_advance`:

``discrete`` (``substeps = 0``)
    The paper's model, eq. (10): one explicit Euler step of ``ts`` per tick, the
    pressure lag discretised exactly (``p += (1 - exp(-ts/tau_p)) (p_cmd - p)``).
    ``resim`` uses it: it is the model the controllers were designed on.
``continuous`` (``substeps = n >= 1``)
    The same equations integrated with classical RK4 at ``ts/n``, the commands held
    over the tick (a digital controller's zero-order hold), Coulomb friction
    smoothed over 5 mrad/s. The simulator uses it as the "real device", so that an
    identification on its logs meets a realistic model mismatch.

The closed loop is a recursion over samples (the controller reads the state the
last command produced), so it cannot be vectorised over time; the loop runs in a
compiled kernel (numba) instead. An hour at 10 ms, 360,000 ticks, takes a fraction
of a second that way against minutes in per-sample Python.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .._jit import njit
from .controllers import CONTROLLER_ID, controller_params, controller_step, controller_vector
from ..errors import UsageError
from . import params as P
from .params import ModelParams


@njit
def _deriv(pv: np.ndarray, th: float, om: float, p1: float, p2: float, pc1: float,
           pc2: float, tau3: float, lag: bool, th_gate: float, out: np.ndarray) -> None:
    """Continuous dynamics ``d/dt [theta, omega, p1, p2]`` (eq. 3 with the valve lag).

    The muscle gates switch on ``th_gate`` where it is a number, else on ``th``.
    """
    J = pv[P.J]
    s = math.sin(th)
    tg = th if math.isnan(th_gate) else th_gate
    g1 = 1.0 if tg - pv[P.THETA0] >= 0.0 else 0.0
    g2 = 1.0 if pv[P.THETA0] - tg >= 0.0 else 0.0
    F1 = pv[P.K1] * p1
    F2 = pv[P.K2] * p2
    torque = (F1 * g1 * pv[P.L1] - F2 * g2 * pv[P.L2]) * s + tau3 + pv[P.TAUG] * s - pv[P.B] * om
    torque -= pv[P.FC] * math.tanh(om / 0.005)
    out[0] = om
    out[1] = torque / J
    if lag:
        out[2] = (pc1 - p1) / pv[P.TAUP]
        out[3] = (pc2 - p2) / pv[P.TAUP]
    else:
        out[2] = 0.0
        out[3] = 0.0


@njit
def _advance(pv: np.ndarray, x: np.ndarray, pc1: float, pc2: float, tau3: float,
             substeps: int, pressure_given: bool, th_gate: float, acc: np.ndarray) -> None:
    """Advance ``x = [theta, omega, p1, p2]`` over one tick, in place.

    ``pc1, pc2`` are the pressure commands (or, with ``pressure_given``, the
    pressures themselves); ``tau3`` the applied motor torque. ``acc`` accumulates,
    per tick, the motor's mechanical work (J) and the positive increments of each
    muscle's absolute pressure (bar), for the energy truth of a simulation.
    ``th_gate`` (NaN: none) is an angle to switch the muscle gates on instead of the
    state's: a replay of a log switches them on the measured angle, because near
    ``theta0`` a simulated angle a hair off the measured one would flip a muscle.
    """
    ts = pv[P.TS]
    tau_p = pv[P.TAUP]
    if pressure_given:
        x[2] = pc1
        x[3] = pc2
        lag = False
    elif tau_p <= 0.0:
        # No lag: the pressure is at its command at once.
        lag = False
        dp1 = pc1 - x[2]
        dp2 = pc2 - x[3]
        if dp1 > 0.0:
            acc[1] += dp1
        if dp2 > 0.0:
            acc[2] += dp2
        x[2] = pc1
        x[3] = pc2
    else:
        lag = True
    if substeps <= 0:
        # The paper's discrete model: explicit Euler at ts.
        th = x[0]
        om = x[1]
        s = math.sin(th)
        sgn = 0.0
        if om > 0.0:
            sgn = 1.0
        elif om < 0.0:
            sgn = -1.0
        tgate = th if math.isnan(th_gate) else th_gate
        g1 = 1.0 if tgate - pv[P.THETA0] >= 0.0 else 0.0
        g2 = 1.0 if pv[P.THETA0] - tgate >= 0.0 else 0.0
        torque = (pv[P.K1] * x[2] * g1 * pv[P.L1] - pv[P.K2] * x[3] * g2 * pv[P.L2]) * s + tau3 \
            + pv[P.TAUG] * s - pv[P.B] * om - pv[P.FC] * sgn
        acc[0] += tau3 * om * ts
        x[0] = th + ts * om
        x[1] = om + ts * torque / pv[P.J]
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
    k1 = np.empty(4)
    k2 = np.empty(4)
    k3 = np.empty(4)
    k4 = np.empty(4)
    for _ in range(substeps):
        th, om, p1, p2 = x[0], x[1], x[2], x[3]
        _deriv(pv, th, om, p1, p2, pc1, pc2, tau3, lag, th_gate, k1)
        _deriv(pv, th + 0.5 * h * k1[0], om + 0.5 * h * k1[1], p1 + 0.5 * h * k1[2],
               p2 + 0.5 * h * k1[3], pc1, pc2, tau3, lag, th_gate, k2)
        _deriv(pv, th + 0.5 * h * k2[0], om + 0.5 * h * k2[1], p1 + 0.5 * h * k2[2],
               p2 + 0.5 * h * k2[3], pc1, pc2, tau3, lag, th_gate, k3)
        _deriv(pv, th + h * k3[0], om + h * k3[1], p1 + h * k3[2], p2 + h * k3[3],
               pc1, pc2, tau3, lag, th_gate, k4)
        dth = h * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]) / 6.0
        x[0] = th + dth
        x[1] = om + h * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]) / 6.0
        x[2] = p1 + h * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2]) / 6.0
        x[3] = p2 + h * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3]) / 6.0
        acc[0] += tau3 * dth
        if x[2] > p1:
            acc[1] += x[2] - p1
        if x[3] > p2:
            acc[2] += x[3] - p2


@njit
def _quantize(v: float, step: float) -> float:
    if step <= 0.0:
        return v
    return step * math.floor(v / step + 0.5)


@njit
def _closed_loop_kernel(pv: np.ndarray, cpv: np.ndarray, cid: int, cv: np.ndarray,
                        ref_th: np.ndarray, ref_om: np.ndarray, u_add: np.ndarray,
                        x0: np.ndarray, substeps: int, horizon: int, enc_step: float, p_noise: np.ndarray,
                        p_step: float, obs_alpha: float, obs_beta: float,
                        theta_out: np.ndarray,
                        omega_out: np.ndarray, theta_meas: np.ndarray,
                        omega_meas: np.ndarray, p_out: np.ndarray, p_meas: np.ndarray,
                        u_out: np.ndarray, acc_out: np.ndarray) -> None:
    n = ref_th.shape[0]
    x = x0.copy()
    u = np.zeros(3)
    acc = np.zeros(3)
    xp = np.zeros(4)
    knom = pv[P.KNOM]
    psup = pv[P.PSUP]
    km = pv[P.KM]
    tmax = pv[P.TAUMAX]
    ts = pv[P.TS]
    # The device's state estimate: an alpha-beta observer whose prediction is the
    # controller's own discrete model driven by the last command (no lag).
    th_hat = _quantize(x[0], enc_step)
    om_hat = x[1]
    ideal = enc_step <= 0.0 and obs_alpha >= 1.0
    for k in range(n):
        thm = _quantize(x[0], enc_step)
        if ideal:
            th_hat = thm
            om_hat = x[1]
        elif k > 0:
            _advance(cpv, xp, min(max(u[0] / knom, 0.0), psup),
                     min(max(u[1] / knom, 0.0), psup), km * min(max(u[2], -tmax), tmax),
                     0, False, math.nan, acc)
            resid = thm - xp[0]
            th_hat = xp[0] + obs_alpha * resid
            om_hat = xp[1] + obs_beta * resid / ts
        xp[0] = th_hat
        xp[1] = om_hat
        theta_out[k] = x[0]
        omega_out[k] = x[1]
        theta_meas[k] = thm
        omega_meas[k] = om_hat
        omm = om_hat
        p_out[k, 0] = x[2]
        p_out[k, 1] = x[3]
        p_meas[k, 0] = _quantize(x[2] + p_noise[k, 0], p_step)
        p_meas[k, 1] = _quantize(x[3] + p_noise[k, 1], p_step)
        kn = k + 1 if k + 1 < n else k
        terminal = horizon > 0 and (k % horizon) == horizon - 1
        controller_step(cid, cv, cpv, thm, omm, ref_th[k], ref_om[k], ref_th[kn],
                        ref_om[kn], terminal, u)
        u[0] += u_add[k, 0]
        u[1] += u_add[k, 1]
        u[2] += u_add[k, 2]
        u_out[k, 0] = u[0]
        u_out[k, 1] = u[1]
        u_out[k, 2] = u[2]
        pc1 = min(max(u[0] / knom, 0.0), psup)
        pc2 = min(max(u[1] / knom, 0.0), psup)
        tau3 = km * min(max(u[2], -tmax), tmax)
        acc[0] = 0.0
        acc[1] = 0.0
        acc[2] = 0.0
        _advance(pv, x, pc1, pc2, tau3, substeps, False, math.nan, acc)
        acc_out[k, 0] = acc[0]
        acc_out[k, 1] = acc[1]
        acc_out[k, 2] = acc[2]


@njit
def _open_loop_kernel(pv: np.ndarray, inputs: np.ndarray, pressure_given: bool,
                      x_start: np.ndarray, every: int, substeps: int, gate_theta: np.ndarray,
                      theta_out: np.ndarray,
                      omega_out: np.ndarray, p_out: np.ndarray, acc_out: np.ndarray) -> None:
    # Restart from x_start[k] every ``every`` ticks (multiple shooting); 0: never.
    n = inputs.shape[0]
    x = x_start[0].copy()
    acc = np.zeros(3)
    knom = pv[P.KNOM]
    psup = pv[P.PSUP]
    km = pv[P.KM]
    tmax = pv[P.TAUMAX]
    for k in range(n):
        if every > 0 and k % every == 0:
            for i in range(4):
                x[i] = x_start[k, i]
        theta_out[k] = x[0]
        omega_out[k] = x[1]
        p_out[k, 0] = x[2]
        p_out[k, 1] = x[3]
        if pressure_given:
            pc1 = max(inputs[k, 0], 0.0)
            pc2 = max(inputs[k, 1], 0.0)
        else:
            pc1 = min(max(inputs[k, 0] / knom, 0.0), psup)
            pc2 = min(max(inputs[k, 1] / knom, 0.0), psup)
        tau3 = km * min(max(inputs[k, 2], -tmax), tmax)
        acc[0] = 0.0
        acc[1] = 0.0
        acc[2] = 0.0
        _advance(pv, x, pc1, pc2, tau3, substeps, pressure_given, gate_theta[k], acc)
        acc_out[k, 0] = acc[0]
        acc_out[k, 1] = acc[1]
        acc_out[k, 2] = acc[2]


@dataclass(frozen=True)
class SensorModel:
    """What the simulated device's sensors do to the truth.

    Encoder: Omron E6B2-CWZ3E, 2000 pulses/rev decoded x4. Pressure: about
    0.01 bar of noise and a 12-bit converter over 0–10 bar. Speed: a filtered
    backward difference of the encoder, as the myRIO computes it.
    """

    encoder_counts_per_rev: int = 8000
    pressure_noise_bar: float = 0.01
    pressure_full_scale_bar: float = 10.0
    pressure_bits: int = 12
    observer_alpha: float = 0.5
    observer_beta: float = 0.15

    @property
    def encoder_step_rad(self) -> float:
        return 2.0 * math.pi / self.encoder_counts_per_rev if self.encoder_counts_per_rev else 0.0

    @property
    def pressure_step_bar(self) -> float:
        return self.pressure_full_scale_bar / 2**self.pressure_bits if self.pressure_bits else 0.0


#: A perfect sensor: what the discrete re-simulation of a log uses.
IDEAL_SENSORS = SensorModel(encoder_counts_per_rev=0, pressure_noise_bar=0.0, pressure_bits=0,
                            observer_alpha=1.0)


@dataclass
class Trajectory:
    """A simulated run on the controller's grid (one row a tick)."""

    t_s: np.ndarray
    theta_rad: np.ndarray
    omega_rad_s: np.ndarray
    p_bar: np.ndarray
    u: np.ndarray
    motor_work_J: np.ndarray
    pressure_rise_bar: np.ndarray
    theta_meas_rad: np.ndarray | None = None
    omega_meas_rad_s: np.ndarray | None = None
    p_meas_bar: np.ndarray | None = None
    params: ModelParams | None = None
    controller: str = ""
    extra: dict = field(default_factory=dict)

    @property
    def motor_torque_Nm(self) -> np.ndarray:
        """Torque the motor applied (command clipped to ``tau_max``, times ``k_m``)."""
        p = self.params
        assert p is not None
        return p.motor_gain * np.clip(self.u[:, 2], -p.motor_torque_max_Nm, p.motor_torque_max_Nm)


def closed_loop(
    p: ModelParams,
    controller: str,
    ref_theta_rad: np.ndarray,
    ref_omega_rad_s: np.ndarray,
    x0: tuple[float, float] | np.ndarray | None = None,
    settings: dict | None = None,
    substeps: int = 0,
    sensors: SensorModel = IDEAL_SENSORS,
    seed: int | None = 0,
    controller_model: ModelParams | None = None,
    horizon_steps: int | None = None,
    p0_bar: tuple[float, float] = (0.0, 0.0),
    input_excitation: np.ndarray | None = None,
) -> Trajectory:
    """Simulate reference → controller → plant.

    Parameters
    ----------
    p : the plant's parameters (the truth, in a simulation).
    controller : ``suboptimal-paper``, ``suboptimal`` or ``pdg``.
    ref_theta_rad, ref_omega_rad_s : the reference at each tick; the controller at
        tick ``k`` aims at the reference of tick ``k+1``.
    x0 : initial ``[theta, omega]``; default the first reference sample at rest.
    substeps : 0 for the paper's discrete model, ``n`` for RK4 at ``ts/n``.
    sensors : sensor model (default ideal).
    controller_model : the parameters the controller believes (default ``p``).
    horizon_steps : ``N`` of eq. (14) for ``suboptimal-paper`` (default: the run).
    input_excitation : ``(n, 3)`` signal added to the controller's output before it
        goes to the actuators (an identification experiment's excitation); the
        logged command includes it.
    """
    cid = CONTROLLER_ID.get(controller)
    if cid is None or cid == 0:
        raise UsageError(f"unknown controller '{controller}'; choose one of: "
                         "suboptimal-paper, suboptimal, pdg")
    cp = controller_params(controller, settings)
    cmodel = controller_model or p
    cv = controller_vector(controller, cp, cmodel)
    ref_th = np.ascontiguousarray(ref_theta_rad, dtype=np.float64)
    ref_om = np.ascontiguousarray(ref_omega_rad_s, dtype=np.float64)
    n = len(ref_th)
    if x0 is None:
        x0 = (ref_th[0], 0.0)
    xs = np.array([x0[0], x0[1], p0_bar[0], p0_bar[1]], dtype=np.float64)
    if horizon_steps is None:
        horizon_steps = int(getattr(cp, "horizon_steps", 0)) or n
    rng = np.random.default_rng(seed)
    p_noise = rng.normal(0.0, sensors.pressure_noise_bar, (n, 2)) \
        if sensors.pressure_noise_bar > 0 else np.zeros((n, 2))
    out = {k: np.empty(n) for k in ("th", "om", "thm", "omm")}
    p_out = np.empty((n, 2))
    p_meas = np.empty((n, 2))
    u = np.empty((n, 3))
    acc = np.empty((n, 3))
    u_add = np.zeros((n, 3)) if input_excitation is None else \
        np.ascontiguousarray(input_excitation, dtype=np.float64)
    if u_add.shape != (n, 3):
        raise UsageError(f"input_excitation must have shape ({n}, 3), got {u_add.shape}")
    _closed_loop_kernel(p.as_vector(), cmodel.as_vector(), cid, cv, ref_th, ref_om, u_add, xs,
                        int(substeps), int(horizon_steps), sensors.encoder_step_rad, p_noise,
                        sensors.pressure_step_bar, sensors.observer_alpha,
                        sensors.observer_beta, out["th"],
                        out["om"], out["thm"], out["omm"], p_out, p_meas, u, acc)
    return Trajectory(
        t_s=np.arange(n) * p.sample_time_s, theta_rad=out["th"], omega_rad_s=out["om"],
        p_bar=p_out, u=u, motor_work_J=acc[:, 0], pressure_rise_bar=acc[:, 1:],
        theta_meas_rad=out["thm"], omega_meas_rad_s=out["omm"], p_meas_bar=p_meas,
        params=p, controller=controller,
    )


def open_loop(
    p: ModelParams,
    inputs: np.ndarray,
    pressure_given: bool,
    x0: tuple[float, float] | np.ndarray,
    substeps: int = 0,
    p0_bar: tuple[float, float] = (0.0, 0.0),
) -> Trajectory:
    """Drive the plant with recorded inputs, one row a tick, from ``x0`` to the end.

    ``inputs`` is ``[u1_N, u2_N, u3_Nm]`` (commands, through the valves and the
    lag) or, with ``pressure_given``, ``[p1_bar, p2_bar, u3_Nm]`` (measured
    pressures, held over the tick).
    """
    start = np.zeros((len(inputs), 4))
    start[0] = [x0[0], x0[1], p0_bar[0], p0_bar[1]]
    return open_loop_segments(p, inputs, pressure_given, start, 0, substeps)


def open_loop_segments(
    p: ModelParams,
    inputs: np.ndarray,
    pressure_given: bool,
    x_start: np.ndarray,
    every: int,
    substeps: int = 0,
    gate_theta_rad: np.ndarray | None = None,
) -> Trajectory:
    """Open loop restarted from ``x_start[k] = [theta, omega, p1, p2]`` every ``every`` ticks.

    This is the multiple-shooting view of a log: each segment predicts ``every``
    ticks ahead from a measured state. ``every = 0`` runs from ``x_start[0]`` to
    the end. ``gate_theta_rad`` (default: the simulated angle) is the angle the
    muscle gates switch on, tick by tick; NaN entries fall back to the state.
    """
    inp = np.ascontiguousarray(inputs, dtype=np.float64)
    n = inp.shape[0]
    xs = np.ascontiguousarray(x_start, dtype=np.float64)
    if xs.shape != (n, 4):
        raise UsageError(f"x_start must have shape ({n}, 4), got {xs.shape}")
    th = np.empty(n)
    om = np.empty(n)
    p_out = np.empty((n, 2))
    acc = np.empty((n, 3))
    gates = np.full(n, np.nan) if gate_theta_rad is None else \
        np.ascontiguousarray(gate_theta_rad, dtype=np.float64)
    _open_loop_kernel(p.as_vector(), inp, bool(pressure_given), xs, int(every), int(substeps),
                      gates, th, om, p_out, acc)
    u = inp if not pressure_given else np.column_stack(
        [inp[:, 0] * p.muscle_nominal_gain_N_per_bar, inp[:, 1] * p.muscle_nominal_gain_N_per_bar,
         inp[:, 2]])
    return Trajectory(t_s=np.arange(n) * p.sample_time_s, theta_rad=th, omega_rad_s=om,
                      p_bar=p_out, u=u, motor_work_J=acc[:, 0], pressure_rise_bar=acc[:, 1:],
                      params=p, controller="recorded")
