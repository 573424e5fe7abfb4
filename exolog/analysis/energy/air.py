"""The muscles' air: each muscle's pressure estimated from its noisy sensor.

Air drawn from the supply is the sum of the positive increments of each
muscle's air mass ``m = p_abs V(eps) / (R T)`` (isothermal, muscle plus tube
volume), the muscle's volume growing as it contracts (:mod:`exolog.dynamics.air`):
a pressure rise draws ``V dp``, a muscle that holds its pressure while it
shortens draws ``p_abs dV``. The contraction comes from the joint angle, smoothed
(zero-phase 2nd-order Butterworth, 5 Hz) and passed through a play of 1 mrad
(about an encoder count): the encoder's count-to-count flicker at a still joint
moves no air. Without an angle in the log the volume is the rest volume. The
pressure sensors are noisy (about 0.01 bar, 12 bit), and on the
device a muscle's pressure really does move by that much from tick to tick
(the valves trim the force at every encoder count): a low-pass filter that
removes the noise removes that real air too (a 2 Hz filter found a fifth of
the truth on a simulated lift), and the raw trace counts the noise as air
(3.4 times the truth). So exolog filters with the command:

*Command-model filter* (the log has ``/exo/command``). The valve makes the
pressure follow its command ``p_cmd = clip(u / k_nom, 0, p_supply)`` through a
first-order lag; the lag ``tau_p`` (and a dead time of 0–3 ticks) is fitted to
the measured pressure by least squares, and the model pressure, which has no
sensor noise, carries the fast part. The measurement carries the slow part:
the residual (measured minus model) is low-passed (2nd-order Butterworth,
0.2 Hz, zero phase) and added back, so an offset of the valve or sensor still
counts. Air is the sum of the positive increments of that estimate.

*Measurement-only filter* (no command). A zero-phase 2nd-order Butterworth at
5 Hz, then a play (backlash) operator of half-width 0.03 bar (three noise
standard deviations): a rise is counted only once it leaves the noise band.
Chatter smaller than the noise cannot be seen this way; the report says so.

Exergy: ``∫ R T ln(p_supply,abs / p_atm) dm`` at the regulated supply pressure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..._native import F64, F64A, I64, native
from ...dynamics.device import DeviceSettings, air_mass_kg, normal_litres
from ...dynamics.params import ModelParams
from ...filters import first_order_lag, first_order_lag_mse, lag_gain, lowpass_sos, sosfiltfilt
from ..session import hold_gaps

__all__ = ["CORRECTION_CUTOFF_HZ", "FALLBACK_CUTOFF_HZ", "FALLBACK_BAND_BAR", "ANGLE_CUTOFF_HZ",
           "ANGLE_PLAY_RAD", "AirFilter", "pressure_estimate", "air_per_tick_NL",
           "angle_estimate"]


#: Residual low-pass of the command-model filter, Hz.
CORRECTION_CUTOFF_HZ = 0.2
#: Measurement-only filter: low-pass cut-off (Hz) and play half-width (bar).
FALLBACK_CUTOFF_HZ = 5.0
FALLBACK_BAND_BAR = 0.03
#: The angle for the muscles' contraction: low-pass (Hz), then a play (rad) of about
#: an encoder count (E6B2, 2000 lines: 0.79 mrad a count).
ANGLE_CUTOFF_HZ = 5.0
ANGLE_PLAY_RAD = 1e-3


@dataclass
class AirFilter:
    """How one muscle's air was estimated."""

    method: str
    time_constant_s: float | None = None
    dead_time_ticks: int | None = None
    residual_rms_bar: float | None = None
    raw_air_NL: float | None = None

    def to_dict(self) -> dict:
        return dict(self.__dict__)


def _lag(pc: np.ndarray, tau_s: float, ts: float, p0: float, delay: int = 0) -> np.ndarray:
    """Pressure of a first-order valve lag driven by ``pc`` held over each tick.

    ``p[k+1] = p[k] + a (pc[k - delay] - p[k])``, ``a = 1 - exp(-ts/tau)``: the
    sample at tick ``k`` is taken before that tick's command acts, as the device
    logs it.
    """
    return first_order_lag(pc, lag_gain(tau_s, ts), p0, delay)


@native("exo_play", None, [F64A, I64, F64, F64A])
def _play_kernel(x: np.ndarray, n: int, half_width: float, y: np.ndarray) -> None:
    """:func:`_play` of the ``n`` samples ``x`` into ``y``, in Python floats (the C twin:
    ``exo_play``, exolog/_native/energy.c)."""
    out = x[:n].tolist()
    cur = out[0] if out else 0.0
    for k, v in enumerate(out):
        if v > cur + half_width:
            cur = v - half_width
        elif v < cur - half_width:
            cur = v + half_width
        out[k] = cur
    y[:n] = out


def _play(x: np.ndarray, half_width: float) -> np.ndarray:
    """Play (backlash) operator: the output moves only when ``x`` leaves ``±half_width``."""
    x = np.ascontiguousarray(x, dtype=np.float64)
    y = np.empty(x.shape[0])
    _play_kernel(x, x.shape[0], float(half_width), y)
    return y


def pressure_estimate(p_meas_bar: np.ndarray, u_N: np.ndarray | None, p: ModelParams
                      ) -> tuple[np.ndarray, AirFilter]:
    """The filtered pressure of one muscle (see the module docstring).

    Parameters
    ----------
    p_meas_bar : measured gauge pressure per tick (NaN at gaps).
    u_N : the muscle's force command per tick, or ``None`` when the log has none.
    p : model parameters (``k_nom``, ``p_supply``, ``ts``).
    """
    ts = p.sample_time_s
    pm, gap = hold_gaps(np.asarray(p_meas_bar, dtype=np.float64))
    ok = ~gap
    if u_N is not None and np.isfinite(u_N).any():
        uc, _ = hold_gaps(np.asarray(u_N, dtype=np.float64))
        pc = np.clip(uc / p.muscle_nominal_gain_N_per_bar, 0.0, p.supply_pressure_bar)
        # the model starts from the first sample (a median would smear an initial fill)
        p0 = float(pm[ok][0]) if ok.any() else 0.0

        # The same valve estimate as identification's (one estimate, used everywhere):
        # the dead time in whole ticks by equation error, then the lag by output error.
        from ..identify.valve import estimate_valve  # lazy: identification, 0.16 s; no command, no call

        v = estimate_valve([(np.where(ok, pm, np.nan), pc)], ts)
        tau, delay = (v.time_constant_s, v.dead_time_ticks) if v is not None else (0.0, 0)
        r0 = math.sqrt(first_order_lag_mse(pc, pm, ok, lag_gain(tau, ts), p0, delay))
        model = _lag(pc, tau, ts, p0, delay)
        resid = np.where(ok, pm - model, 0.0)
        if len(resid) > 12:
            sos = lowpass_sos(2, CORRECTION_CUTOFF_HZ, ts)
            corr = sosfiltfilt(sos, resid)
        else:
            corr = np.full_like(resid, resid.mean() if len(resid) else 0.0)
        est = model + corr
        return est, AirFilter("command model", tau, delay, r0, None)
    if len(pm) > 12:
        sos = lowpass_sos(2, FALLBACK_CUTOFF_HZ, ts)
        lp = sosfiltfilt(sos, pm)
    else:
        lp = pm.copy()
    est = _play(np.ascontiguousarray(lp), FALLBACK_BAND_BAR)
    return est, AirFilter("measurement only", None, None, None, None)


def air_per_tick_NL(p_est_bar: np.ndarray, d: DeviceSettings) -> np.ndarray:
    """Normal litres drawn at each tick at the rest volume: positive increments of the
    estimated pressure (what the muscles' pressure rises alone draw).

    The increment from tick ``k`` to ``k+1`` is booked at tick ``k`` (the command of
    tick ``k`` drew it); the last tick draws nothing.
    """
    rise = np.zeros(len(p_est_bar))
    if len(p_est_bar) > 1:
        rise[:-1] = np.maximum(np.diff(p_est_bar), 0.0)
    return np.asarray(normal_litres(air_mass_kg(rise, d), d))


def angle_estimate(theta_rad: np.ndarray, ts: float) -> np.ndarray:
    """The joint angle the muscles' contraction is read from: gaps held, low-passed
    (:data:`ANGLE_CUTOFF_HZ`, zero phase), then a play of :data:`ANGLE_PLAY_RAD`."""
    th, _ = hold_gaps(np.asarray(theta_rad, dtype=np.float64))
    if len(th) > 12 and ANGLE_CUTOFF_HZ < 0.5 / ts:
        th = sosfiltfilt(lowpass_sos(2, ANGLE_CUTOFF_HZ, ts), th)
    return _play(np.ascontiguousarray(th), ANGLE_PLAY_RAD)
