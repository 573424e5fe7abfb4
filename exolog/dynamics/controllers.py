"""The controllers (the paper's laws and exolog's, docs/DESIGN.md §1) and the joystick reference of eq. (1).

``suboptimal-paper``
    The paper's one-step law, eq. (24) with ``H`` at the horizon's last step
    (eq. 19): ``u = -[f1' Q f1 + R]^-1 f1' Q (f0(x) - x_ref(k+1))``. Unbounded; the
    actuators clip what they cannot deliver. The first row of ``f1`` is zero, so the
    law sees only the velocity error and never corrects position (docs/DESIGN.md §1).
``suboptimal``
    exolog's variant. The velocity target carries a position correction,
    ``omega_ref + lambda (theta_ref - theta_pred)``, and the weights are stated per
    unit of ``ts/J`` (``Q = q (J/ts)^2``) and per unit of joint torque
    (``R_i = r_i L_i^2`` for a muscle, ``r_3 k_m^2`` for the motor), so that one set
    of weights behaves the same at 10 ms or 50 ms and with or without a load. The
    bounded problem (``0 <= F_i <= F_max``, ``|tau3| <= tau_max``) is solved exactly,
    not clipped afterwards: see :func:`solve_bounded_step`.
``pdg``
    The paper's baseline PD + G, ``tau = Kp e + Kd de - tau_g(theta)``, split over the
    actuators by an allocation: ``paper`` (the same signal to every actuator, as the
    paper did) or ``split`` (a share to the motor, the rest to the muscle the gate
    allows, the motor taking what a muscle cannot).

What the closed loop calls per sample (:func:`controller_step`,
:func:`solve_bounded_step`) is plain Python on scalars, the reference of its C twin in
``exolog/_native/simulate.c`` (``exo_controller_step``, ...), which the compiled loop
runs; the numpy functions :func:`suboptimal_paper_matrix` and
:func:`plant.f0`/:func:`plant.f1` are the readable reference the tests check both
against.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from .._native import F64, F64A, I64, native
from ..errors import UsageError
from . import params as P
from . import plant
from .params import ModelParams
from .plant import f0, f1

CONTROLLERS = ("suboptimal-paper", "suboptimal", "pdg")
#: How the ``suboptimal`` law reads its ``r_*`` (see :class:`SuboptimalParams`).
WEIGHTS = ("resources", "absolute")
#: Length of :func:`controller_vector`.
CV_LEN = 19
CONTROLLER_ID = {"recorded": 0, "suboptimal-paper": 1, "suboptimal": 2, "pdg": 3}


@dataclass(frozen=True)
class SuboptimalPaperParams:
    """Weights of the paper's law (section V-A): ``R = I``, ``Q = H = diag(10, 15)``.

    The weights act on SI units (N, N·m, rad, rad/s). They do not carry over
    between sample times and loads: the law is near dead-beat only while
    ``Q22 (ts/J)^2`` is large against ``R``. ``horizon_steps`` is ``N`` of eq. (14);
    ``H`` replaces ``Q`` at the step before it (eq. 19). 0 means the session's length.
    """

    q_angle: float = 10.0
    q_velocity: float = 15.0
    h_angle: float = 10.0
    h_velocity: float = 15.0
    r_muscle1: float = 1.0
    r_muscle2: float = 1.0
    r_motor: float = 1.0
    horizon_steps: int = 0


@dataclass(frozen=True)
class SuboptimalParams:
    """Weights of exolog's position-correcting, bounded law.

    ``weights = "resources"`` (the default), exolog's law:

    * each input's cost is centred on its share of the feedforward (the torque the
      reference's acceleration and the model's gravity and friction ask for), so the
      weights shape only the feedback on the tracking error and the arm does not sag
      under its load however dear the actuators are;
    * ``q_velocity`` is per second and per unit of ``(ts/J)^2``: ``q ts / (1 + q ts)``
      (with ``r = 1``) is about the share of a velocity error removed in one tick,
      15/s removing 13 % a tick at 10 ms; a law that removes it all in one tick
      (dead-beat) turns the encoder's counts into command chatter;
    * ``r_*`` are costs per (N·m)^2 of joint torque, a muscle's multiplied by its
      price in motor N·m from the device: what a N·m takes from the tanks against
      what it takes from the battery, capped where the motor reaches its continuous
      rating (:func:`exolog.dynamics.law.resource_prices`). ``r = 1`` everywhere
      spends each store as it lasts, so the law leans on the abundant one.

    ``weights = "absolute"``: exolog's law before (no feedforward, ``q`` per unit of
    ``(ts/J)^2`` alone, ``r_*`` as they are); :data:`SUBOPTIMAL_ABSOLUTE` is its old
    default. ``position_gain_1_s`` is ``lambda``, the rate at which a position error is
    turned into a velocity target. ``r_muscle_rise`` weighs the rise of a muscle's
    command above its last one (the rise is what draws air), in the units of
    ``r_muscle*``.
    """

    q_angle: float = 10.0
    q_velocity: float = 15.0
    r_muscle1: float = 1.0
    r_muscle2: float = 1.0
    r_motor: float = 1.0
    position_gain_1_s: float = 10.0
    r_muscle_rise: float = 0.0
    weights: str = "resources"


#: The settings exolog's own law ran with before its weights followed the resources
#: (muscles ten times cheaper per N·m than the motor): the simulator's sessions.
SUBOPTIMAL_ABSOLUTE = {"weights": "absolute", "q_angle": 10.0, "q_velocity": 15.0,
                       "r_muscle1": 0.1, "r_muscle2": 0.1, "r_motor": 1.0,
                       "position_gain_1_s": 5.0}


@dataclass(frozen=True)
class PDGParams:
    """PD + gravity compensation gains and the allocation over the actuators."""

    kp_Nm_per_rad: float = 60.0
    kd_Nms_per_rad: float = 8.0
    allocation: str = "split"
    motor_share: float = 0.2


CONTROLLER_PARAMS: dict[str, type] = {
    "suboptimal-paper": SuboptimalPaperParams,
    "suboptimal": SuboptimalParams,
    "pdg": PDGParams,
}


def _setting_value(controller: str, key: str, value: Any, default: Any) -> Any:
    """``value`` checked against the type of the setting's default."""
    if isinstance(default, str):
        if not isinstance(value, str):
            raise UsageError(f"controller '{controller}' setting {key} must be text, "
                             f"got {value!r}")
        return value
    if (isinstance(value, bool) or not isinstance(value, (int, float))
            or not math.isfinite(value) or value < 0):
        raise UsageError(f"controller '{controller}' setting {key} must be a finite number "
                         f">= 0, got {value!r}")
    if isinstance(default, int):
        if value != int(value) or value > 10**7:
            raise UsageError(f"controller '{controller}' setting {key} must be a whole "
                             f"number up to 10^7, got {value!r}")
        return int(value)
    return float(value)


def controller_params(name: str, settings: Mapping[str, Any] | None = None) -> Any:
    """The parameter object of controller ``name`` with ``settings`` applied.

    Unknown controller names and unknown settings are a :class:`UsageError`.
    """
    if name not in CONTROLLER_PARAMS:
        raise UsageError(
            f"unknown controller '{name}'; choose one of: {', '.join(CONTROLLERS)}")
    cls = CONTROLLER_PARAMS[name]
    settings = dict(settings or {})
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(settings) - names)
    if unknown:
        raise UsageError(
            f"controller '{name}' has no setting {', '.join(unknown)}; "
            f"its settings are: {', '.join(sorted(names))}")
    for f in dataclasses.fields(cls):
        if f.name in settings:
            settings[f.name] = _setting_value(name, f.name, settings[f.name], f.default)
    obj = cls(**settings)
    if name == "pdg" and obj.allocation not in ("paper", "split"):
        raise UsageError("pdg allocation must be 'paper' or 'split'")
    if name == "suboptimal" and obj.weights not in WEIGHTS:
        raise UsageError(f"suboptimal weights must be {' or '.join(repr(w) for w in WEIGHTS)}, "
                         f"got {obj.weights!r}")
    if name == "suboptimal" and min(obj.r_muscle1, obj.r_muscle2, obj.r_motor) <= 0:
        raise UsageError("suboptimal r_muscle1, r_muscle2 and r_motor must be > 0 (a free "
                         "actuator has no finite command)")
    return obj


def nominal_model(p: ModelParams) -> ModelParams:
    """What a device's controller believes about plant ``p``: the paper's model.

    Nominal muscle gains and linear muscles, the default viscous friction, no
    Coulomb friction, valve lag, dead time or torque offset: the firmware does not
    know the muscles' wear or the valves' timing.
    """
    return p.replace(muscle1_gain_N_per_bar=p.muscle_nominal_gain_N_per_bar,
                     muscle2_gain_N_per_bar=p.muscle_nominal_gain_N_per_bar,
                     coulomb_friction_Nm=0.0,
                     viscous_friction_Nms=ModelParams().viscous_friction_Nms,
                     pressure_time_constant_s=0.0, valve_dead_time_s=0.0,
                     torque_offset_Nm=0.0, muscle_model="linear")


def controller_vector(name: str, cp: Any, p: ModelParams, muscle_price: float = 1.0,
                      deadband_N: float = 0.0) -> np.ndarray:
    """Pack a controller's settings into the float vector the kernels take.

    Layout: ``[q11, q12, q22, h11, h12, h22, r1, r2, r3, horizon, lambda, kp, kd,
    allocation, motor_share, deadband_N, rise1, rise2, feedforward]``. The ``suboptimal`` weights
    are turned into SI weights here, once, from ``ts``, ``J``, the lever arms and,
    with ``weights = "resources"``, ``muscle_price`` (a muscle N·m's price in motor
    N·m, :func:`exolog.dynamics.law.resource_prices`). ``deadband_N`` is the valves'
    dead band on the muscle commands, for every law (0: none).
    """
    v = np.zeros(CV_LEN)
    if name == "suboptimal-paper":
        v[:10] = [cp.q_angle, 0.0, cp.q_velocity, cp.h_angle, 0.0, cp.h_velocity,
                  cp.r_muscle1, cp.r_muscle2, cp.r_motor, cp.horizon_steps]
    elif name == "suboptimal":
        resources = cp.weights == "resources"
        # Per unit of (ts/J)^2, and with priced weights per second: q ts is the share of
        # a velocity error the feedback removes in one tick (about), whatever ts is.
        scale = (p.J_kgm2 / p.sample_time_s) ** 2 * (p.sample_time_s if resources else 1.0)
        q = [cp.q_angle * scale, 0.0, cp.q_velocity * scale]
        price = muscle_price if resources else 1.0
        arm1, arm2 = p.muscle_arms_m
        a1, a2 = price * arm1**2, price * arm2**2
        v[:9] = [*q, *q, cp.r_muscle1 * a1, cp.r_muscle2 * a2,
                 cp.r_motor * max(p.motor_gain, 1e-9)**2]
        v[10] = cp.position_gain_1_s
        v[16:18] = [cp.r_muscle_rise * a1, cp.r_muscle_rise * a2]
        v[18] = 1.0 if resources else 0.0
    elif name == "pdg":
        v[11:15] = [cp.kp_Nm_per_rad, cp.kd_Nms_per_rad,
                    0.0 if cp.allocation == "paper" else 1.0, cp.motor_share]
    v[15] = deadband_N
    return v


# -- numpy reference of eq. (24) --------------------------------------------------------
def suboptimal_paper_matrix(x: np.ndarray, x_ref_next: np.ndarray, p: ModelParams,
                            Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Eq. (24) as written: ``-[f1' Q f1 + R]^-1 f1' Q (f0(x) - x_ref(k+1))``."""
    F1 = f1(x, p)
    d = f0(x, p) - np.asarray(x_ref_next, dtype=np.float64)
    return -np.linalg.solve(F1.T @ Q @ F1 + R, F1.T @ Q @ d)


# -- scalar kernels (the simulator's Python tier; their C twins in simulate.c) -----------
def _input_of(lam, a, r, s, up, b, lo, hi, i):
    """Input ``i`` at multiplier ``lambda``: the minimiser of ``r/2 (u - b)^2
    + s/2 (u - up)_+^2 + a lambda u`` in ``[lo, hi]`` (``s = b = 0``: ``clip(-a lambda / r)``)."""
    t = -a[i] * lam
    if s[i] > 0.0 and t > r[i] * (up[i] - b[i]):
        ui = (t + r[i] * b[i] + s[i] * up[i]) / (r[i] + s[i])
    else:
        ui = t / r[i]
        if b[i] != 0.0:
            ui = b[i] + ui
    if ui < lo[i]:
        ui = lo[i]
    elif ui > hi[i]:
        ui = hi[i]
    return ui


def _g_of(lam, c, q22, a, r, s, up, b, lo, hi):
    """``g(lambda) = lambda - c - q22 * sum a_i u_i(lambda)``."""
    acc = 0.0
    for i in range(3):
        acc += a[i] * _input_of(lam, a, r, s, up, b, lo, hi, i)
    return lam - c - q22 * acc


def _insert(pts, n, v):
    """Insert ``v`` into the sorted ``pts[:n]`` (the C twin does the same); returns ``n + 1``."""
    j = n
    while j > 0 and pts[j - 1] > v:
        pts[j] = pts[j - 1]
        j -= 1
    pts[j] = v
    return n + 1


def solve_rise_core(c, q22, a, r, s, up, b, lo, hi, u_out):
    """Exact minimiser of ``q22/2 v^2 + c v + sum [r_i/2 (u_i - b_i)^2 + s_i/2 (u_i - up_i)_+^2]``,
    ``v = a.u``, in the box ``[lo, hi]``: :func:`solve_bounded_step` with each input's
    cost centred on ``b_i`` (a feedforward) and a weight ``s_i`` on its rise above its
    previous value ``up_i``.

    KKT gives each ``u_i`` as a non-decreasing piecewise-linear function of
    ``-a_i lambda`` (:func:`_input_of`), so ``g(lambda)`` is increasing and piecewise
    linear, with at most eight kinks (two bounds an input, one rise an input with
    ``s_i > 0``). The root is found on the right piece and solved for exactly.
    """
    pts = np.empty(9)
    n = 0
    for i in range(3):
        if a[i] != 0.0:
            for bound in (lo[i], hi[i]):
                if math.isfinite(bound):
                    if s[i] > 0.0 and bound > up[i]:
                        t = (r[i] + s[i]) * bound - r[i] * b[i] - s[i] * up[i]
                    else:
                        t = r[i] * (bound - b[i])
                    n = _insert(pts, n, -t / a[i])
            if s[i] > 0.0:
                n = _insert(pts, n, -(r[i] * (up[i] - b[i])) / a[i])
# Find the piece [left, right] on which g changes sign.
    left = -math.inf
    right = math.inf
    for j in range(n):
        if _g_of(pts[j], c, q22, a, r, s, up, b, lo, hi) >= 0.0:
            right = pts[j]
            break
        left = pts[j]
    # g is linear on (left, right): two points inside give it exactly.
    if math.isinf(left) and math.isinf(right):
        l1, l2 = -1.0, 1.0
    elif math.isinf(left):
        l1, l2 = right - 1.0, right
    elif math.isinf(right):
        l1, l2 = left, left + 1.0
    else:
        l1, l2 = left, right
    g1 = _g_of(l1, c, q22, a, r, s, up, b, lo, hi)
    g2 = _g_of(l2, c, q22, a, r, s, up, b, lo, hi)
    slope = (g2 - g1) / (l2 - l1)
    lam = l1 - g1 / slope
    for i in range(3):
        u_out[i] = _input_of(lam, a, r, s, up, b, lo, hi, i)


@native("exo_solve_bounded_step", None, [F64, F64, F64A, F64A, F64A, F64A, F64A])
def solve_bounded_step(c, q22, a, r, lo, hi, u_out):
    """Exact minimiser of ``q22/2 v^2 + c v + 1/2 sum r_i u_i^2``, ``v = a.u``, in a box.

    This is the one-step cost of eq. (24) for any ``Q`` and a diagonal ``R``: with
    ``f1 = [0; a']`` the cost is ``1/2 d'Qd + c v + q22/2 v^2 + 1/2 u'Ru`` with
    ``c = Q[1,:] d``. KKT gives ``u_i = clip(-a_i lambda / r_i)`` with
    ``lambda = c + q22 v``, and ``g(lambda) = lambda - c - q22 a.u(lambda)`` is
    increasing and piecewise linear, with at most six kinks. The root is found on
    the right piece and solved for exactly; with infinite bounds it is eq. (24).
    """
    zero = np.zeros(3)
    solve_rise_core(c, q22, a, r, zero, zero, zero, lo, hi, u_out)


@native("exo_controller_step", None, [I64, F64A, F64A, F64, F64, F64, F64, F64, F64, I64, F64A])
def controller_step(cid, cv, pv, theta, omega, th_ref, om_ref, th_ref_next, om_ref_next,
                    terminal, u_out):
    """One controller output ``u(k)`` from the measured state and the reference.

    On entry ``u_out`` holds the last command (the ``suboptimal`` law's weight on the
    rise of a muscle's command reads it); on return, the new one.

    ``pv`` is :meth:`ModelParams.as_vector` of the model the controller believes,
    ``cv`` :func:`controller_vector`. The prediction is the plant's own discrete
    model (:func:`plant.discrete_model`), in units of the commands: a force
    command ``u_i`` acts as the pressure ``u_i / k_nom``, the motor command as
    ``k_m u3``.
    """
    fmax = pv[P.KNOM] * pv[P.PSUP]
    tmax = pv[P.TAUMAX]
    th_pred, om_pred, a1, a2, a3 = plant.discrete_model(pv, theta, omega)
    a = np.empty(3)
    a[0] = a1
    a[1] = a2
    a[2] = a3
    if cid == 1 or cid == 2:
        om_target = om_ref_next
        if cid == 2:
            om_target = om_ref_next + cv[10] * (th_ref_next - th_pred)
        d1 = th_pred - th_ref_next
        d2 = om_pred - om_target
        if terminal:
            q21, q22 = cv[4], cv[5]
        else:
            q21, q22 = cv[1], cv[2]
        c = q21 * d1 + q22 * d2
        r = np.empty(3)
        r[0] = cv[6]
        r[1] = cv[7]
        r[2] = cv[8]
        lo = np.empty(3)
        hi = np.empty(3)
        if cid == 1:
            for i in range(3):
                lo[i] = -math.inf
                hi[i] = math.inf
            solve_bounded_step.python(c, q22, a, r, lo, hi, u_out)
        else:
            lo[0] = 0.0
            lo[1] = 0.0
            hi[0] = fmax
            hi[1] = fmax
            lo[2] = -tmax
            hi[2] = tmax
            # The rise of a muscle's command above its last one (u_out on entry) costs air.
            rise = np.zeros(3)
            up = np.zeros(3)
            rise[0] = cv[16]
            rise[1] = cv[17]
            up[0] = u_out[0]
            up[1] = u_out[1]
            # Each input's cost is centred on its share of the feedforward: the speed change
            # that keeps the reference's own motion, its gravity and friction taken by the
            # model at the reference state (not the measured one: its noise, and the sign of
            # a speed near zero, stay out of it), split as the weights price the actuators.
            # The weights then shape only the feedback on the tracking error, and do not
            # make the arm sag under its load.
            b = np.zeros(3)
            if cv[18] != 0.0:
                om_ff = plant.discrete_model(pv, th_ref, om_ref)[1]
                v_ff = om_ref_next - om_ff
                spread = 0.0
                for i in range(3):
                    spread += a[i] * a[i] / r[i]
                if spread > 0.0:
                    for i in range(3):
                        b[i] = a[i] * v_ff / (r[i] * spread)
            solve_rise_core(c, q22, a, r, rise, up, b, lo, hi, u_out)
    elif cid == 3:
        # Joint torque per newton of each muscle's command, from the same model.
        r1, r2, s, g1, g2 = plant.muscle_geometry(pv, theta)
        w1, w2 = plant.command_gains(pv, theta)
        arm1 = r1 * s * w1
        arm2 = r2 * s * w2
        km = pv[P.KM]
        tau = cv[11] * (th_ref - theta) + cv[12] * (om_ref - omega) \
            - plant.gravity_torque(pv, theta)
        if cv[13] == 0.0:
            # The paper applied the same signal to every actuator.
            u_out[0] = tau
            u_out[1] = tau
            u_out[2] = tau
        else:
            share = cv[14]
            tau_mus = (1.0 - share) * tau
            u1 = 0.0
            u2 = 0.0
            if tau_mus > 0.0 and g1 > 0.0 and arm1 > 1e-6:
                u1 = min(tau_mus / arm1, fmax)
                tau_mus -= u1 * arm1
            elif tau_mus < 0.0 and g2 > 0.0 and arm2 > 1e-6:
                u2 = min(-tau_mus / arm2, fmax)
                tau_mus += u2 * arm2
            u3 = (share * tau + tau_mus) / km if km > 0.0 else 0.0
            u_out[0] = u1
            u_out[1] = u2
            u_out[2] = max(-tmax, min(tmax, u3))
    else:
        u_out[0] = 0.0
        u_out[1] = 0.0
        u_out[2] = 0.0


# -- the joystick reference (eq. 1) ------------------------------------------------------
@dataclass(frozen=True)
class JoystickParams:
    """Joystick to reference: ``tau_s = (theta_s - theta_s0) k_s`` (eq. 1), speed ∝ ``tau_s``.

    A push of 0.5 rad is 1.5 N·m of the user's and asks for 0.9 rad/s: the user
    steers with a light touch while the actuators carry the load.
    """

    stiffness_Nm_per_rad: float = 3.0
    rest_angle_rad: float = 0.0
    speed_per_torque_rad_s_per_Nm: float = 0.6
    angle_min_rad: float = math.radians(20.0)
    angle_max_rad: float = math.radians(90.0)


def joystick_torque_Nm(joystick_rad: np.ndarray, jp: JoystickParams) -> np.ndarray:
    """Human torque on the joystick, eq. (1)."""
    return (np.asarray(joystick_rad, dtype=np.float64) - jp.rest_angle_rad) * jp.stiffness_Nm_per_rad


def joystick_reference(joystick_rad: np.ndarray, theta_start_rad: float, ts: float,
                       jp: JoystickParams = JoystickParams()) -> tuple[np.ndarray, np.ndarray]:
    """Reference angle and velocity from a joystick trace.

    The speed is proportional to the torque of eq. (1) and integrated into
    ``theta_ref``, which is clipped to the working range; the velocity reference is
    the rate of the clipped angle, so it is zero at a limit.
    """
    speed = joystick_torque_Nm(joystick_rad, jp) * jp.speed_per_torque_rad_s_per_Nm
    theta = np.empty(len(speed))
    th = float(np.clip(theta_start_rad, jp.angle_min_rad, jp.angle_max_rad))
    for k, w in enumerate(speed.tolist()):  # clipping makes this a recursion
        theta[k] = th
        th = min(max(th + ts * w, jp.angle_min_rad), jp.angle_max_rad)
    omega = np.empty_like(theta)
    omega[:-1] = np.diff(theta) / ts
    omega[-1:] = 0.0
    return theta, omega
