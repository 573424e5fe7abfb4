"""The motor's heat: its RMS torque over the drive's thermal time constant.

A drive's winding heats with its copper losses, ``I² R ∝ tau²``, and cools through
its housing with a time constant ``T`` (``motor_thermal_time_constant_s``). Its
rated continuous torque ``tau_c`` (``motor_continuous_torque_Nm``) is the constant
torque whose steady temperature is the limit. As a first-order model, the
temperature rise is proportional to the exponentially weighted mean square of the
output torque::

    m[k+1] = m[k] + a (tau[k]² - m[k]),   a = 1 - exp(-ts / T),   m[0] = 0 (cold)

and the drive is within its rating while ``sqrt(m) <= tau_c``. A constant torque
``tau > tau_c`` from cold reaches the limit at ``t = -T ln(1 - tau_c² / tau²)``.

A task cycle (or a session) repeated from a cold start settles to a periodic
``m``: its largest value is the *RMS torque over the thermal time constant* this
module reports (:attr:`MotorHeat.rms_torque_Nm`); above ``tau_c`` the motor's heat
ends the shift, at the first tick where ``m`` crosses ``tau_c²``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..filters import first_order_lag, lag_gain
from ..dynamics.device import DeviceSettings

#: What ends a shift when the motor reaches its rating (the autonomy's ``limiting``).
MOTOR_HEAT = "motor heat"


@dataclass
class MotorHeat:
    """The motor against its continuous rating over one repeated trace."""

    rms_torque_Nm: float            # largest RMS over T, repeated trace, steady state
    trace_rms_torque_Nm: float      # plain RMS over the trace (a cycle, a session)
    continuous_torque_Nm: float
    time_constant_s: float
    time_to_limit_s: float          # from cold; inf if never reached
    exceeds: bool

    @property
    def time_to_limit_h(self) -> float:
        return self.time_to_limit_s / 3600.0

    def to_dict(self) -> dict:
        return {"rms_torque_Nm": self.rms_torque_Nm,
                "trace_rms_torque_Nm": self.trace_rms_torque_Nm,
                "continuous_torque_Nm": self.continuous_torque_Nm,
                "thermal_time_constant_s": self.time_constant_s,
                "exceeds": self.exceeds,
                "time_to_limit_h": None if math.isinf(self.time_to_limit_s)
                else self.time_to_limit_h}


def mean_square_torque(torque_Nm: np.ndarray, ts: float, time_constant_s: float,
                       m0: float = 0.0) -> np.ndarray:
    """The exponentially weighted mean square of the torque (N·m)², tick by tick.

    ``m[k]`` is the value before tick ``k``'s torque acts (``m[0] = m0``); see the
    module docstring.
    """
    tau = np.nan_to_num(np.asarray(torque_Nm, dtype=np.float64))
    return first_order_lag(np.ascontiguousarray(tau * tau), lag_gain(time_constant_s, ts),
                           float(m0))


def motor_heat(torque_Nm: np.ndarray, ts: float, d: DeviceSettings) -> MotorHeat:
    """The motor's heat over ``torque_Nm`` (output torque per tick) repeated from cold.

    The trace is one period: a task cycle, or a session taken as repeating (as the
    autonomy takes its mean draw). Returns the steady largest RMS torque over the
    thermal time constant and the time from a cold start until it reaches the
    continuous rating (``inf`` when it never does).
    """
    tau = np.nan_to_num(np.asarray(torque_Nm, dtype=np.float64))
    T, limit = d.motor_thermal_time_constant_s, d.motor_continuous_torque_Nm
    n = len(tau)
    if n == 0:
        return MotorHeat(0.0, 0.0, limit, T, math.inf, False)
    a = lag_gain(T, ts)
    m = mean_square_torque(tau, ts, T)
    b = np.append(m, m[-1] + a * (tau[-1] ** 2 - m[-1]))  # from cold over one period
    decay = np.exp(np.arange(n + 1) * math.log1p(-a))     # (1 - a)^j
    A, B = float(decay[-1]), float(b[-1])
    m_inf = B / (1.0 - A) if A < 1.0 else B               # start of a period, steady
    steady = decay * m_inf + b
    peak = float(np.max(steady))
    lim2 = limit * limit
    t_limit = _time_to_limit(b, decay, A, m_inf, lim2, n, ts) if peak > lim2 else math.inf
    return MotorHeat(rms_torque_Nm=math.sqrt(peak),
                     trace_rms_torque_Nm=float(np.sqrt(np.mean(tau * tau))),
                     continuous_torque_Nm=limit, time_constant_s=T,
                     time_to_limit_s=t_limit, exceeds=peak > lim2)


def _time_to_limit(b: np.ndarray, decay: np.ndarray, A: float, m_inf: float, lim2: float,
                   n: int, ts: float) -> float:
    """First time ``m`` reaches ``lim2`` when the period repeats from cold.

    At the start of period ``k``, ``M_k = m_inf (1 - A^k)`` (rising); within it,
    ``m = decay[j] M_k + b[j]``. The first period with a crossing is the first whose
    ``M_k`` passes the smallest threshold ``(lim2 - b[j]) / decay[j]``.
    """
    thr = float(np.min((lim2 - b) / decay))
    if thr <= 0.0:
        k = 0
    else:
        # M_k >= thr  <=>  A^k <= 1 - thr / m_inf
        k = int(math.ceil(math.log1p(-thr / m_inf) / math.log(A))) if A < 1.0 else 0
        while m_inf * (1.0 - A ** k) < thr:  # rounding of the logarithms
            k += 1
    M = m_inf * (1.0 - A ** k)
    j = int(np.argmax(decay * M + b >= lim2))
    return (k * n + j) * ts
