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
last command produced), so it cannot be vectorised over time; both loops run in C
(``exolog/_native/simulate.c`` over ``plant.h``), built at install time. Their
Python tier below is the reference, the same operations in the same order, bit for
bit (``tests/test_tiers.py``): it runs only without the library or with
``EXOLOG_NO_NATIVE=1``. An hour at 10 ms, 360,000 ticks, takes a fraction of a
second in C against tens of seconds in per-sample Python. The sensors' noise is
drawn by numpy before the loop, so both tiers see the same stream.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from .._native import F64, F64A, I64, native
from .controllers import CONTROLLER_ID, controller_params, controller_step, controller_vector
from ..errors import UsageError
from . import params as P
from . import plant
from .params import ModelParams

if TYPE_CHECKING:
    from .device import DeviceSettings


def _quantize(v: float, step: float) -> float:
    """``v`` rounded half up to a multiple of ``step`` (none when ``step <= 0``).

    ``np.floor``, not ``math.floor``: it keeps NaN and infinities as C's ``floor`` does.
    """
    if step <= 0.0:
        return v
    return step * np.floor(v / step + 0.5)


@native("exo_closed_loop", None,
        [F64A, F64A, I64, F64A, F64A, F64A, I64, F64A, F64A, F64A, I64, F64A, I64, I64, I64,
         F64, F64A, F64, F64, F64, F64A, F64A, F64A, F64A, F64A, F64A, F64A, F64A])
def _closed_loop_kernel(pv, cpv, cid, cv, ref_th, ref_om, n, u_add, x, line, nd, line_c, nd_c,
                        substeps, horizon, enc_step, p_noise, p_step, obs_alpha, obs_beta,
                        theta_out, omega_out, theta_meas, omega_meas, p_out, p_meas, u_out,
                        acc_out):
    """Reference → sensors → controller → plant, tick by tick (``x``: the start state).

    ``pv`` is the plant, ``cpv`` the model the controller and its observer believe;
    ``line`` and ``line_c`` are their valves' delay lines (:func:`plant.delay_line`,
    ``nd`` and ``nd_c`` rows). Every array is C-contiguous float64: ``n`` rows of
    the reference, the noise ``p_noise`` (n, 2), ``u_add`` (n, 3) and the outputs.
    """
    assert line.shape[0] == nd and line_c.shape[0] == nd_c
    step = controller_step.python
    u = np.zeros(3)
    acc = np.zeros(3)
    scratch = np.zeros(3)
    xp = x.copy()
    ts = pv[P.TS]
    # The device's state estimate: an alpha-beta observer whose prediction is the
    # controller's own discrete model driven by the last command.
    th_hat = _quantize(x[0], enc_step)
    om_hat = x[1]
    ideal = enc_step <= 0.0 and obs_alpha >= 1.0
    # The muscle commands the valves hold (the law's last, after its dead band); at the
    # start, the ones that hold the start pressures.
    held0 = x[2] * cpv[P.KNOM]
    held1 = x[3] * cpv[P.KNOM]
    band = cv[15]
    for k in range(n):
        thm = _quantize(x[0], enc_step)
        if ideal:
            th_hat = thm
            om_hat = x[1]
        elif k > 0:
            plant.tick(cpv, xp, line_c, k - 1, u[0], u[1], u[2], 0, math.nan, scratch)
            resid = thm - xp[0]
            th_hat = xp[0] + obs_alpha * resid
            om_hat = xp[1] + obs_beta * resid / ts
        xp[0] = th_hat
        xp[1] = om_hat
        theta_out[k] = x[0]
        omega_out[k] = x[1]
        theta_meas[k] = thm
        omega_meas[k] = om_hat
        p_out[k, 0] = x[2]
        p_out[k, 1] = x[3]
        p_meas[k, 0] = _quantize(x[2] + p_noise[k, 0], p_step)
        p_meas[k, 1] = _quantize(x[3] + p_noise[k, 1], p_step)
        kn = k + 1 if k + 1 < n else k
        terminal = horizon > 0 and (k % horizon) == horizon - 1
        u[0] = held0
        u[1] = held1
        step(cid, cv, cpv, thm, om_hat, ref_th[k], ref_om[k], ref_th[kn], ref_om[kn],
             terminal, u)
        # Where the valve cannot follow: a change within the dead band holds the command.
        if band > 0.0:
            if abs(u[0] - held0) < band:
                u[0] = held0
            if abs(u[1] - held1) < band:
                u[1] = held1
        held0 = u[0]
        held1 = u[1]
        for i in range(3):
            u[i] += u_add[k, i]
            u_out[k, i] = u[i]
            acc[i] = 0.0
        plant.tick(pv, x, line, k, u[0], u[1], u[2], substeps, math.nan, acc)
        for i in range(3):
            acc_out[k, i] = acc[i]


@native("exo_open_loop", None,
        [F64A, F64A, I64, I64, F64A, I64, I64, F64A, F64A, F64A, I64, F64A, F64A, F64A, F64A])
def _open_loop_kernel(pv, inputs, n, pressure_given, x_start, every, substeps, gate_theta, x,
                      line, nd, theta_out, omega_out, p_out, acc_out):
    """Recorded inputs → plant; restart from ``x_start[k]`` every ``every`` ticks (0: never).

    ``inputs`` (n, 3), ``x_start`` (n, 4), ``line`` the valves' delay line (nd, 2);
    ``pressure_given`` is 0 or 1.
    """
    assert line.shape[0] == nd
    acc = np.zeros(3)
    for k in range(n):
        if k == 0 or (every > 0 and k % every == 0):
            for i in range(4):
                x[i] = x_start[k, i]
            # The commands already in the valves' delay line: the log's own, and before
            # the log began, ones that held the start pressures.
            for j in range(k - nd, k):
                r = (j + nd) % nd
                if j >= 0:
                    line[r, 0] = plant.valve_command(pv, inputs[j, 0])
                    line[r, 1] = plant.valve_command(pv, inputs[j, 1])
                else:
                    line[r, 0] = x[2]
                    line[r, 1] = x[3]
        theta_out[k] = x[0]
        omega_out[k] = x[1]
        p_out[k, 0] = x[2]
        p_out[k, 1] = x[3]
        for i in range(3):
            acc[i] = 0.0
        if pressure_given:
            plant.step(pv, x, max(inputs[k, 0], 0.0), max(inputs[k, 1], 0.0),
                       plant.motor_torque(pv, inputs[k, 2]), substeps, True, gate_theta[k], acc)
        else:
            plant.tick(pv, x, line, k, inputs[k, 0], inputs[k, 1], inputs[k, 2], substeps,
                       gate_theta[k], acc)
        for i in range(3):
            acc_out[k, i] = acc[i]


def law_terms(controller: str, cp: object, cmodel: ModelParams,
              device: "DeviceSettings | None") -> tuple[float, float]:
    """``(muscle_price, deadband_N)`` of :func:`controller_vector` for ``device``."""
    from .device import DeviceSettings
    from .law import resource_prices

    price = 1.0
    if controller == "suboptimal" and getattr(cp, "weights", "") == "resources":
        price = resource_prices(device or DeviceSettings(), cmodel).muscle_price
    band = 0.0 if device is None else \
        device.valve_deadband_bar * cmodel.muscle_nominal_gain_N_per_bar
    return price, band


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
    device: "DeviceSettings | None" = None,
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
    device : the device's settings: the prices of the ``suboptimal`` law's weights
        (:func:`exolog.dynamics.law.resource_prices`, the default device's when None)
        and the valves' dead band on the muscle commands (``valve_deadband_bar``;
        none without a device).
    """
    cid = CONTROLLER_ID.get(controller)
    if cid is None or cid == 0:
        raise UsageError(f"unknown controller '{controller}'; choose one of: "
                         "suboptimal-paper, suboptimal, pdg")
    cp = controller_params(controller, settings)
    cmodel = controller_model or p
    cv = controller_vector(controller, cp, cmodel, *law_terms(controller, cp, cmodel, device))
    ref_th = np.ascontiguousarray(ref_theta_rad, dtype=np.float64)
    ref_om = np.ascontiguousarray(ref_omega_rad_s, dtype=np.float64)
    n = len(ref_th)
    if ref_th.shape != (n,) or ref_om.shape != (n,):
        raise UsageError(f"the reference angle and velocity must be two series of one "
                         f"length, got shapes {ref_th.shape} and {ref_om.shape}")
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
    line, line_c = plant.delay_line(p, p0_bar), plant.delay_line(cmodel, p0_bar)
    _closed_loop_kernel(p.as_vector(), cmodel.as_vector(), cid, cv, ref_th, ref_om, n, u_add,
                        xs, line, len(line), line_c, len(line_c), int(substeps),
                        int(horizon_steps), float(sensors.encoder_step_rad), p_noise,
                        float(sensors.pressure_step_bar), float(sensors.observer_alpha),
                        float(sensors.observer_beta), out["th"], out["om"], out["thm"],
                        out["omm"], p_out, p_meas, u, acc)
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
    if inp.shape != (n, 3) or gates.shape != (n,):
        raise UsageError(f"inputs must have shape ({n}, 3) and gate_theta_rad ({n},), got "
                         f"{inp.shape} and {gates.shape}")
    line = plant.delay_line(p, xs[0, 2:]) if n else np.zeros((0, 2))
    _open_loop_kernel(p.as_vector(), inp, n, int(bool(pressure_given)), xs, int(every),
                      int(substeps), gates, np.empty(4), line, len(line), th, om, p_out, acc)
    u = inp if not pressure_given else np.column_stack(
        [inp[:, 0] * p.muscle_nominal_gain_N_per_bar, inp[:, 1] * p.muscle_nominal_gain_N_per_bar,
         inp[:, 2]])
    return Trajectory(t_s=np.arange(n) * p.sample_time_s, theta_rad=th, omega_rad_s=om,
                      p_bar=p_out, u=u, motor_work_J=acc[:, 0], pressure_rise_bar=acc[:, 1:],
                      params=p, controller="recorded")
