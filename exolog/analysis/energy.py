"""Energy of each actuator over a session: ``exolog energy``.

Muscles (air)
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
Motor (battery)
    Measured ``∫ V I dt`` from ``/exo/power`` (each 10 Hz sample's current is the
    mean over the period before it) and modelled from torque and speed,
    ``I = tau / K_T``, ``P = (I^2 R_w + tau omega) / eta``, no regeneration unless
    the device allows it, with their difference. The torque is the commanded one
    (clipped to ``tau_max``, times ``k_m``), the speed the mean over each tick
    from the encoder angle smoothed at 10 Hz (zero phase). The mechanical work is ``Σ tau Δtheta``; the losses split
    into copper ``I^2 R_w``, the drive's ``(1 - eta)`` share and the braking
    power a drive without regeneration burns; electrical = mechanical + losses.
Valves, electronics (battery)
    Each valve's coil power while its command is above zero; the board's constant
    draw over the session.
Phases and cycles
    From the motion: the measured angle smoothed over 0.2 s; a run moving faster
    than 0.05 rad/s by more than 2° is a lift (up) or a lower (down); a still run is
    a rest near the session's lowest angle (within a fifth of the range, at least
    5°) and a hold elsewhere. A task cycle starts at each lift that follows a rest.
Tank check
    Where ``/exo/power`` has the tank pressure, its drop (isothermal,
    ``n V_tank Δp / p_atm``) is compared with the muscles' air; a sudden rise of
    more than 0.5 bar is a tank swap, and the drop is summed over the stretches
    between swaps. The muscles' air is the part their pressure rises draw plus the
    part their volume growth draws; the same air is also summed at a range of
    growths (``V_max / V_rest`` of :data:`GROWTH_CURVE`), and the tank's drop read on
    that curve says which volume at full contraction would make the two agree.
Motor heat
    The commanded output torque's RMS over the drive's thermal time constant
    (:mod:`exolog.analysis.heat`), the session taken as repeating from a cold start.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .._native import F64, F64A, I64, native
from ..dynamics.air import commanded_pressure_bar, muscle_air_ticks_NL, muscle_ticks, volume_growth
from ..dynamics.device import DeviceSettings, air_mass_kg, normal_litres
from .heat import MotorHeat, motor_heat
from ..errors import LogContentError
from ..filters import (first_order_lag, first_order_lag_mse, lag_gain, lowpass_sos,
                       sosfiltfilt)
from ..io import SessionLog
from ..dynamics.params import ModelParams
from ..dynamics.physics import DeviceParams
from .resim import hold_gaps, recorded_effort, session_model
from .resolve import Resolved

#: Residual low-pass of the command-model filter, Hz.
CORRECTION_CUTOFF_HZ = 0.2
#: Measurement-only filter: low-pass cut-off (Hz) and play half-width (bar).
FALLBACK_CUTOFF_HZ = 5.0
FALLBACK_BAND_BAR = 0.03
#: Angle smoothing for the motor's speed, Hz.
SPEED_CUTOFF_HZ = 10.0
#: The angle for the muscles' contraction: low-pass (Hz), then a play (rad) of about
#: an encoder count (E6B2, 2000 lines: 0.79 mrad a count).
ANGLE_CUTOFF_HZ = 5.0
ANGLE_PLAY_RAD = 1e-3
#: Phase detection.
PHASE_SMOOTH_S = 0.2
PHASE_SPEED_RAD_S = 0.05
PHASE_MIN_MOVE_RAD = math.radians(2.0)
PHASE_MIN_S = 0.3
#: A tank pressure rise larger than this (bar, within 1 s) is a tank swap.
TANK_SWAP_BAR = 0.5
#: Volume growths (V_max / V_rest) the tank check sums the muscles' air at.
GROWTH_CURVE = (1.0, 1.2, 1.4, 1.6, 1.8, 2.0, 2.5, 3.0, 4.0)
PHASES = ("lift", "hold", "lower", "rest")


# -- results -------------------------------------------------------------------------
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


@dataclass
class MotorEnergy:
    """The motor's battery energy, measured and modelled, and where it goes."""

    electrical_J: float
    source: str
    mechanical_J: float
    measured_J: float | None
    modelled_J: float | None
    copper_loss_J: float
    drive_loss_J: float
    braking_loss_J: float
    measured_coverage: float | None = None

    @property
    def losses_J(self) -> float:
        """Modelled electrical energy minus the mechanical work."""
        return self.copper_loss_J + self.drive_loss_J + self.braking_loss_J

    @property
    def difference_J(self) -> float | None:
        """Measured minus modelled."""
        if self.measured_J is None or self.modelled_J is None:
            return None
        return self.measured_J - self.modelled_J

    def to_dict(self) -> dict:
        diff = self.difference_J
        pct = None if diff is None or not self.modelled_J else 100.0 * diff / self.modelled_J
        return {"electrical_J": self.electrical_J, "electrical_Wh": self.electrical_J / 3600.0,
                "mechanical_J": self.mechanical_J, "source": self.source,
                "measured_J": self.measured_J, "modelled_J": self.modelled_J,
                "difference_J": diff, "difference_percent": pct,
                "losses_J": self.losses_J, "copper_loss_J": self.copper_loss_J,
                "drive_loss_J": self.drive_loss_J, "braking_loss_J": self.braking_loss_J,
                "measured_coverage": self.measured_coverage}


@dataclass
class EnergyTotals:
    """Energy of every actuator over one stretch of time (a session, phase, cycle)."""

    duration_s: float
    air_NL: tuple[float, float]
    exergy_J: tuple[float, float]
    motor_electrical_J: float
    motor_mechanical_J: float
    valves_electrical_J: float
    electronics_electrical_J: float

    @property
    def battery_J(self) -> float:
        """Everything the battery supplies: motor, valves, board."""
        return self.motor_electrical_J + self.valves_electrical_J + self.electronics_electrical_J

    @property
    def air_total_NL(self) -> float:
        return self.air_NL[0] + self.air_NL[1]

    def to_dict(self) -> dict:
        return {
            "duration_s": self.duration_s,
            "muscle1": {"air_NL": self.air_NL[0], "exergy_J": self.exergy_J[0]},
            "muscle2": {"air_NL": self.air_NL[1], "exergy_J": self.exergy_J[1]},
            "motor": {"electrical_J": self.motor_electrical_J,
                      "mechanical_J": self.motor_mechanical_J},
            "valves": {"electrical_J": self.valves_electrical_J},
            "electronics": {"electrical_J": self.electronics_electrical_J},
            "battery_J": self.battery_J, "battery_Wh": self.battery_J / 3600.0,
            "air_NL": self.air_total_NL,
        }


@dataclass
class PhaseEnergy:
    """All stretches of one phase kind together."""

    phase: str
    count: int
    totals: EnergyTotals

    def to_dict(self) -> dict:
        return {"phase": self.phase, "count": self.count, **self.totals.to_dict()}


@dataclass
class CycleEnergy:
    """One task cycle: from a lift that follows a rest to the next one."""

    index: int
    start_s: float
    end_s: float
    complete: bool
    totals: EnergyTotals

    def to_dict(self) -> dict:
        return {"index": self.index, "start_s": self.start_s, "end_s": self.end_s,
                "complete": self.complete, **self.totals.to_dict()}


@dataclass
class TankCheck:
    """The logged tank pressure against the muscles' air estimate."""

    tank_NL: float
    muscles_NL: float
    swaps: int
    start_bar: float
    end_bar: float
    #: Of ``muscles_NL``, the part the muscles' volume growth draws (NL).
    volume_part_NL: float = 0.0
    #: The device's muscle volumes, at rest and at full contraction (L).
    rest_volume_L: float = math.nan
    contracted_volume_L: float = math.nan
    #: The muscles' air over the same stretches at other growths ``(V_max/V_rest, NL)``.
    growth_curve: list[tuple[float, float]] = field(default_factory=list)

    @property
    def difference_percent(self) -> float:
        return 100.0 * (self.muscles_NL - self.tank_NL) / self.tank_NL if self.tank_NL else math.nan

    @property
    def implied_growth(self) -> float | None:
        """The volume growth ``V_max / V_rest`` at which the muscles' air is the tank's drop.

        Read from :attr:`growth_curve`, linear between its points and beyond its ends
        (below 1: the tank gave less than even a constant volume draws; the estimate
        or the device's volumes are off). ``None`` where the session draws (next to)
        nothing through volume growth.
        """
        c = self.growth_curve
        if len(c) < 2 or not c[-1][1] - c[0][1] > 1e-3 * max(c[0][1], 1e-9):
            return None
        segs = [(g0, a0, g1, a1) for (g0, a0), (g1, a1) in zip(c, c[1:]) if a1 > a0]
        pick = segs[0] if self.tank_NL < segs[0][1] else segs[-1]
        for g0, a0, g1, a1 in segs:
            if a0 <= self.tank_NL <= a1:
                pick = (g0, a0, g1, a1)
                break
        g0, a0, g1, a1 = pick
        return max(g0 + (g1 - g0) * (self.tank_NL - a0) / (a1 - a0), 0.0)

    @property
    def implied_contracted_volume_L(self) -> float | None:
        """The volume at full contraction that :attr:`implied_growth` means, L."""
        g = self.implied_growth
        return None if g is None else g * self.rest_volume_L

    def to_dict(self) -> dict:
        implied = self.implied_contracted_volume_L
        return {"tank_NL": self.tank_NL, "muscles_NL": self.muscles_NL,
                "difference_percent": self.difference_percent, "swaps": self.swaps,
                "start_bar": self.start_bar, "end_bar": self.end_bar,
                "muscles_volume_growth_NL": self.volume_part_NL,
                "implied_volume_at_max_contraction_L": implied,
                "implied_volume_growth": self.implied_growth,
                "growth_curve": [{"volume_growth": g, "muscles_NL": nl}
                                 for g, nl in self.growth_curve]}


@dataclass
class TickEnergy:
    """Energy per controller tick (J, NL), what phases and cycles sum over."""

    air_NL: np.ndarray            # (n, 2)
    motor_electrical_J: np.ndarray
    motor_mechanical_J: np.ndarray
    valves_J: np.ndarray
    electronics_J: np.ndarray
    exergy_J_per_NL: float

    def totals(self, sl: slice = slice(None), ts: float = 0.01) -> EnergyTotals:
        a = self.air_NL[sl]
        n = len(a)
        air = (float(a[:, 0].sum()), float(a[:, 1].sum()))
        return EnergyTotals(
            duration_s=n * ts, air_NL=air,
            exergy_J=(air[0] * self.exergy_J_per_NL, air[1] * self.exergy_J_per_NL),
            motor_electrical_J=float(self.motor_electrical_J[sl].sum()),
            motor_mechanical_J=float(self.motor_mechanical_J[sl].sum()),
            valves_electrical_J=float(self.valves_J[sl].sum()),
            electronics_electrical_J=float(self.electronics_J[sl].sum()))


@dataclass
class Segment:
    """A stretch of one phase kind, ticks ``[start, stop)``."""

    phase: str
    start: int
    stop: int


@dataclass
class EnergyReport:
    """Everything ``exolog energy`` reports."""

    log: str
    duration_s: float
    sample_time_s: float
    totals: EnergyTotals
    motor: MotorEnergy
    air_filters: list[AirFilter]
    phases: list[PhaseEnergy]
    cycles: list[CycleEnergy]
    control_effort: float | None
    tank: TankCheck | None
    highest_pressure_bar: float | None
    ruled_out: dict[str, str]
    warnings: list[str]
    resolved: Resolved | None = field(repr=False, default=None)
    device: DeviceSettings = field(repr=False, default_factory=DeviceSettings)
    ticks: TickEnergy | None = field(repr=False, default=None)
    segments: list[Segment] = field(repr=False, default_factory=list)
    motor_heat: MotorHeat | None = None

    def complete_cycles(self) -> list[CycleEnergy]:
        return [c for c in self.cycles if c.complete]

    def to_dict(self) -> dict:
        t = self.totals
        return {
            "log": self.log,
            "duration_s": self.duration_s,
            "actuators": {
                "muscle1": {"air_NL": t.air_NL[0], "exergy_J": t.exergy_J[0],
                            "filter": self.air_filters[0].to_dict()},
                "muscle2": {"air_NL": t.air_NL[1], "exergy_J": t.exergy_J[1],
                            "filter": self.air_filters[1].to_dict()},
                "motor": self.motor.to_dict(),
                "valves": {"electrical_J": t.valves_electrical_J,
                           "electrical_Wh": t.valves_electrical_J / 3600.0},
                "electronics": {"electrical_J": t.electronics_electrical_J,
                                "electrical_Wh": t.electronics_electrical_J / 3600.0},
            },
            "battery_J": t.battery_J, "battery_Wh": t.battery_J / 3600.0,
            "air_NL": t.air_total_NL,
            "highest_pressure_bar": self.highest_pressure_bar,
            "phases": [p.to_dict() for p in self.phases],
            "cycles": [c.to_dict() for c in self.cycles],
            "control_effort": self.control_effort,
            "tank_check": self.tank.to_dict() if self.tank else None,
            "motor_heat": self.motor_heat.to_dict() if self.motor_heat else None,
            "ruled_out": self.ruled_out,
            "warnings": self.warnings,
            **(self.resolved.to_dict() if self.resolved else {"device": self.device.to_dict()}),
        }


# -- air -----------------------------------------------------------------------------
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
        from .identify.valve import estimate_valve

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


# -- motor ---------------------------------------------------------------------------
@dataclass
class MotorTicks:
    """Per-tick modelled motor energy and its parts (J)."""

    electrical_J: np.ndarray
    mechanical_J: np.ndarray
    copper_J: np.ndarray
    drive_J: np.ndarray
    braking_J: np.ndarray


def motor_model_ticks(torque_Nm: np.ndarray, work_J: np.ndarray, ts: float,
                      d: DeviceSettings) -> MotorTicks:
    """Modelled motor energy per tick from the applied torque and the work it did.

    ``work_J = tau * Δtheta`` over the tick, so ``tau omega = work / ts`` with
    ``omega`` the tick's mean speed (what the simulator's power topic uses).
    ``P_in = (I^2 R + tau omega) / eta`` while positive, else 0 (no regeneration) or
    ``eta (I^2 R + tau omega)`` (regeneration): ``P_in ts = work + copper + drive +
    braking`` exactly.
    """
    tau = np.asarray(torque_Nm, dtype=np.float64)
    work = np.asarray(work_J, dtype=np.float64)
    copper = (tau / d.motor_torque_constant_Nm_per_A) ** 2 * d.motor_winding_resistance_ohm * ts
    shaft = copper + work
    eta = d.drive_efficiency
    if d.motor_regeneration:
        elec = np.where(shaft > 0, shaft / eta, shaft * eta)
        braking = np.zeros_like(shaft)
    else:
        elec = np.maximum(shaft / eta, 0.0)
        braking = np.where(shaft > 0, 0.0, -shaft)
    drive = elec - shaft - braking
    return MotorTicks(elec, work, copper, drive, braking)


def measured_motor_ticks(log: SessionLog, n: int) -> tuple[np.ndarray, float] | None:
    """Measured ``V I`` energy per tick from the raw 10 Hz power samples, and coverage.

    Each sample's current is the mean over the period before it, so its energy
    ``V I Δt`` is spread evenly over the ticks of that period. Periods longer than
    0.25 s (dropped samples) are not measured: NaN.
    """
    pr = log.power_raw
    if pr is None or "bus_voltage_V" not in pr or "motor_current_A" not in pr:
        return None
    t = np.asarray(pr["t_s"], dtype=np.float64)
    pw = np.asarray(pr["bus_voltage_V"], dtype=np.float64) * np.asarray(
        pr["motor_current_A"], dtype=np.float64)
    good = np.isfinite(pw) & np.isfinite(t)
    t, pw = t[good], pw[good]
    if len(t) < 2:
        return None
    period = float(np.median(np.diff(t)))
    ts = log.sample_time_s
    tick_t = np.arange(n) * ts
    # sample j covers (t[j-1], t[j]]; the first one the nominal period before it.
    j = np.searchsorted(t, tick_t + 0.5 * ts - 1e-9, side="left")
    out = np.full(n, np.nan)
    inside = j < len(t)
    jj = j[inside]
    prev = np.where(jj > 0, t[np.maximum(jj - 1, 0)], t[0] - period)
    span = t[jj] - prev
    ok = span <= 0.25 + 1e-9
    vals = np.where(ok, pw[jj] * ts, np.nan)
    # ticks before the first sample's period are not covered either
    vals = np.where(tick_t[inside] + 0.5 * ts >= prev - 1e-9, vals, np.nan)
    out[inside] = vals
    return out, float(np.isfinite(out).mean())


# -- phases --------------------------------------------------------------------------
def find_phases(theta_rad: np.ndarray, ts: float) -> list[Segment]:
    """Split a session into lift, hold, lower and rest stretches from the motion."""
    th, _ = hold_gaps(np.asarray(theta_rad, dtype=np.float64))
    n = len(th)
    if n == 0:
        return []
    w = max(1, int(round(PHASE_SMOOTH_S / ts)))
    kernel = np.ones(w) / w
    pad = np.concatenate([np.full(w, th[0]), th, np.full(w, th[-1])])
    sm = np.convolve(pad, kernel, mode="same")[w:w + n]
    speed = np.gradient(sm, ts) if n > 1 else np.zeros(n)
    state = np.sign(speed) * (np.abs(speed) > PHASE_SPEED_RAD_S)
    # runs of constant state
    edges = np.flatnonzero(np.diff(state)) + 1
    starts = np.concatenate([[0], edges])
    stops = np.concatenate([edges, [n]])
    runs = []
    for a, b in zip(starts, stops):
        s = int(state[a])
        if s != 0 and abs(sm[b - 1] - sm[a]) < PHASE_MIN_MOVE_RAD:
            s = 0
        runs.append([s, int(a), int(b)])
    # merge short runs into the run before them, then equal neighbours
    min_len = int(round(PHASE_MIN_S / ts))
    merged: list[list[int]] = []
    for r in runs:
        if merged and (r[0] == merged[-1][0] or r[2] - r[1] < min_len):
            merged[-1][2] = r[2]
        else:
            merged.append(r)
    lo, hi = float(np.percentile(th, 2)), float(np.percentile(th, 98))
    rest_band = max(math.radians(5.0), 0.2 * (hi - lo))
    segs = []
    for s, a, b in merged:
        if s > 0:
            kind = "lift"
        elif s < 0:
            kind = "lower"
        else:
            kind = "rest" if float(np.mean(sm[a:b])) <= lo + rest_band else "hold"
        if segs and segs[-1].phase == kind:
            segs[-1].stop = b
        else:
            segs.append(Segment(kind, a, b))
    return segs


def find_cycles(segs: list[Segment], n: int) -> list[tuple[int, int, bool]]:
    """Task cycles ``(start, stop, complete)``: from a lift that follows a rest to the next."""
    starts = [s.start for i, s in enumerate(segs)
              if s.phase == "lift" and (i == 0 or segs[i - 1].phase == "rest")]
    out = []
    j = 0  # segments are in time order: walk them once, not once per cycle
    for i, a in enumerate(starts):
        b = starts[i + 1] if i + 1 < len(starts) else n
        while j < len(segs) and segs[j].start < a:
            j += 1
        kinds = []
        while j < len(segs) and segs[j].start < b:
            kinds.append(segs[j].phase)
            j += 1
        complete = "lower" in kinds and (i + 1 < len(starts) or kinds[-1] == "rest")
        out.append((a, b, complete))
    return out


# -- the tank ------------------------------------------------------------------------
@dataclass
class TankWindows:
    """The logged tank pressure's stretches between tank swaps, as controller ticks."""

    ticks: list[tuple[int, int]]   # [i0, i1) of each stretch the drop is read over
    drop_bar: float                # summed over the stretches
    swaps: int
    start_bar: float
    end_bar: float

    def total(self, per_tick: np.ndarray) -> float:
        """``per_tick`` summed over the stretches."""
        return float(sum(per_tick[i0:i1].sum() for i0, i1 in self.ticks))


def tank_windows(log: SessionLog) -> TankWindows | None:
    """The tank pressure's stretches between swaps; ``None`` without a tank pressure.

    A swap: the pressure 1 s later is higher by more than :data:`TANK_SWAP_BAR`.
    Each stretch's drop is read from the medians of its first and last (up to) five
    samples, which stand for the middle of those samples' times: the muscles' air is
    summed over the ticks between them (the tank's first sample already misses the
    air drawn before it).
    """
    pr = log.power_raw
    if pr is None or "tank_pressure_bar" not in pr:
        return None
    t = np.asarray(pr["t_s"], dtype=np.float64)
    p = np.asarray(pr["tank_pressure_bar"], dtype=np.float64)
    good = np.isfinite(p)
    t, p = t[good], p[good]
    if len(p) < 2:
        return None
    lag = max(1, int(np.searchsorted(t, t[0] + 1.0)))
    rise = np.zeros(len(p))
    rise[:-1] = np.maximum(np.diff(p), 0.0)
    jumps = np.flatnonzero(rise > TANK_SWAP_BAR / max(lag, 1))
    # group consecutive rising samples into one swap
    swaps: list[tuple[int, int]] = []
    for j in jumps:
        if swaps and j <= swaps[-1][1] + 1:
            swaps[-1] = (swaps[-1][0], j)
        else:
            swaps.append((j, j))
    swaps = [(a, b) for a, b in swaps if p[min(b + 1, len(p) - 1)] - p[a] > TANK_SWAP_BAR]
    bounds = [0]
    for a, b in swaps:
        bounds += [a + 1, b + 1]
    bounds.append(len(p))
    drop = 0.0
    ticks = []
    ts = log.sample_time_s
    for a, b in zip(bounds[0::2], bounds[1::2]):
        seg = p[a:b]
        if len(seg) < 2:
            continue
        k = min(5, len(seg) // 2) or 1
        drop += float(np.median(seg[:k]) - np.median(seg[-k:]))
        t0, t1 = float(np.median(t[a:a + k])), float(np.median(t[b - k:b]))
        ticks.append((max(int(round(t0 / ts)), 0), max(int(round(t1 / ts)), 0)))
    return TankWindows(ticks, drop, len(swaps), float(p[0]), float(p[-1]))


def tank_check(log: SessionLog, d: DeviceSettings, air_NL: np.ndarray,
               growth_curve: list[tuple[float, float]] | None = None,
               windows: TankWindows | None = None) -> TankCheck | None:
    """Air drawn from the tank by its logged pressure, tank swaps taken out.

    ``air_NL`` is the muscles' air per tick, summed over the tank's stretches
    (:func:`tank_windows`); ``growth_curve`` the muscles' air over the same stretches
    at other volume growths ``(V_max / V_rest, NL)``, from which the growth the
    tank's drop implies is read.
    """
    w = windows if windows is not None else tank_windows(log)
    if w is None:
        return None
    tank_NL = d.tank_count * d.tank_volume_L * w.drop_bar / d.p_atm_bar
    curve = sorted(growth_curve or [])
    constant = next((nl for g, nl in curve if g == 1.0), None)
    muscles = w.total(air_NL)
    return TankCheck(tank_NL=tank_NL, muscles_NL=muscles, swaps=w.swaps,
                     start_bar=w.start_bar, end_bar=w.end_bar,
                     volume_part_NL=0.0 if constant is None else muscles - constant,
                     rest_volume_L=d.muscle_volume_L,
                     contracted_volume_L=d.muscle_volume_contracted_L, growth_curve=curve)


# -- the session ---------------------------------------------------------------------
def _mean_speed_work(theta: np.ndarray, tau: np.ndarray, ts: float) -> np.ndarray:
    """``tau_k (theta_{k+1} - theta_k)``: the motor's work over each tick (last: 0).

    The angle is first smoothed (zero-phase 2nd-order Butterworth, 10 Hz): the
    encoder's 0.8 mrad steps make the raw tick speed jump by 0.08 rad/s, and with
    no regeneration the positive half of that noise would count as energy (+4 % on
    a simulated lift; 0.02 % with the filter).
    """
    th, _ = hold_gaps(theta)
    if len(th) > 12 and SPEED_CUTOFF_HZ < 0.5 / ts:
        th = sosfiltfilt(lowpass_sos(2, SPEED_CUTOFF_HZ, ts), th)
    dth = np.zeros(len(th))
    if len(th) > 1:
        dth[:-1] = np.diff(th)
    return tau * dth


def angle_estimate(theta_rad: np.ndarray, ts: float) -> np.ndarray:
    """The joint angle the muscles' contraction is read from: gaps held, low-passed
    (:data:`ANGLE_CUTOFF_HZ`, zero phase), then a play of :data:`ANGLE_PLAY_RAD`."""
    th, _ = hold_gaps(np.asarray(theta_rad, dtype=np.float64))
    if len(th) > 12 and ANGLE_CUTOFF_HZ < 0.5 / ts:
        th = sosfiltfilt(lowpass_sos(2, ANGLE_CUTOFF_HZ, ts), th)
    return _play(np.ascontiguousarray(th), ANGLE_PLAY_RAD)


def _muscle_air(log: SessionLog, p: ModelParams, d: DeviceSettings, has_cmd: bool,
                warnings: list[str], windows: TankWindows | None
                ) -> tuple[np.ndarray, list[AirFilter], float, list[tuple[float, float]]]:
    """Air per tick of each muscle (NL), its filter, the highest estimated pressure, and
    both muscles' air over the tank's stretches at each growth of :data:`GROWTH_CURVE`
    (with the device's own; empty without a tank pressure or an angle)."""
    sig, where = log.signals, str(log.path)
    air = np.zeros((len(log.t_s), 2))
    filters = [AirFilter("none"), AirFilter("none")]
    peaks = []
    has_angle = log.has("angle_rad") and np.isfinite(sig["angle_rad"]).any()
    if has_angle:
        theta = angle_estimate(sig["angle_rad"], log.sample_time_s)
        dv = d
    else:
        theta = np.zeros(len(log.t_s))
        dv = d.replace(muscle_volume_at_max_contraction_L=d.muscle_volume_L)
        if d.muscle_volume_contracted_L != d.muscle_volume_L:
            warnings.append(f"{where}: no joint angle: the muscles' air at their rest volume "
                            "(what their volume growth draws is not counted)")
    growths = sorted({*GROWTH_CURVE, d.muscle_volume_contracted_L / d.muscle_volume_L}) \
        if windows is not None and has_angle else []
    curve = dict.fromkeys(growths, 0.0)
    total = windows.total if windows is not None else np.sum
    for i, (ps, us) in enumerate((("p1_bar", "u1_N"), ("p2_bar", "u2_N"))):
        est, filt = pressure_estimate(sig[ps], sig[us] if has_cmd else None, p)
        cmd = commanded_pressure_bar(sig[us], p) if has_cmd else None
        ticks = muscle_ticks(est, theta, i + 1, p, dv, p_cmd_bar=cmd)   # dv is d with growths
        own = volume_growth(dv)
        air[:, i] = ticks.air_NL(own)
        for g in growths:
            curve[g] += float(total(air[:, i] if g == own else ticks.air_NL(g)))
        del ticks
        raw, _ = hold_gaps(np.asarray(sig[ps], dtype=np.float64))
        filt.raw_air_NL = float(muscle_air_ticks_NL(raw, theta, i + 1, p, dv,
                                                    p_cmd_bar=cmd).sum())
        del cmd
        filters[i] = filt
        peaks.append(float(np.max(est)) if len(est) else 0.0)
        del est, raw  # log-long: gone before the next muscle's estimate
        if filt.residual_rms_bar is not None and filt.residual_rms_bar > 0.05:
            warnings.append(f"{where}: muscle {i + 1}'s pressure follows its command "
                            f"poorly (residual {filt.residual_rms_bar:.3f} bar RMS); "
                            "its air estimate is uncertain")
    if not has_cmd:
        warnings.append(f"{where}: no /exo/command; air from the pressures alone "
                        f"(low-pass {FALLBACK_CUTOFF_HZ:g} Hz, play ±{FALLBACK_BAND_BAR:g} "
                        "bar): chatter below the sensor noise is not counted")
    return air, filters, max(peaks), list(curve.items())


def _motor_heat(log: SessionLog, p: ModelParams, d: DeviceSettings) -> MotorHeat | None:
    """The motor's heat over the session's commanded output torque, repeated from cold."""
    if not log.has("u3_Nm"):
        return None
    u3, _ = hold_gaps(log.signals["u3_Nm"])
    tau = p.motor_gain * np.clip(u3, -p.motor_torque_max_Nm, p.motor_torque_max_Nm)
    return motor_heat(tau, log.sample_time_s, d)


def _modelled_motor(log: SessionLog, p: ModelParams, d: DeviceSettings) -> MotorTicks:
    """The motor model's energy per tick from the logged torque command."""
    u3, _ = hold_gaps(log.signals["u3_Nm"])
    tau = p.motor_gain * np.clip(u3, -p.motor_torque_max_Nm, p.motor_torque_max_Nm)
    ts = log.sample_time_s
    return motor_model_ticks(tau, _mean_speed_work(log.signals["angle_rad"], tau, ts), ts, d)


def _motor(log: SessionLog, p: ModelParams, d: DeviceSettings, warnings: list[str],
           ruled_out: dict[str, str]) -> tuple[np.ndarray, np.ndarray, MotorEnergy]:
    """The motor's electrical and mechanical energy per tick (J), and its totals.

    Its temporaries (the torque, the model's loss terms, the measured ticks) die
    on return: at 8 h each is 23 MB.
    """
    n, ts, where = len(log.t_s), log.sample_time_s, str(log.path)
    mech = np.zeros(n)
    modelled: MotorTicks | None = None
    if log.has("u3_Nm") and log.has("angle_rad"):
        modelled = _modelled_motor(log, p, d)
        mech = modelled.mechanical_J
    else:
        ruled_out["modelled motor energy"] = "the log has no /exo/command (motor torque)"
    meas = measured_motor_ticks(log, n)
    if meas is None:
        ruled_out["measured motor energy"] = ("the log has no /exo/power bus voltage and "
                                              "motor current")
    measured_J = coverage = None
    if meas is not None:
        m_ticks, coverage = meas
        measured_J = float(np.nansum(m_ticks))
        if (1.0 - coverage) * n * ts > 0.25:  # more than the edges' partial periods
            warnings.append(f"{where}: /exo/power covers {100 * coverage:.1f} % of the "
                            "session; the measured motor energy leaves the rest out")
    if meas is not None and coverage > 0.5:
        m_ticks = meas[0]
        source = "measured"
        if modelled is not None:
            motor_ticks = np.where(np.isfinite(m_ticks), m_ticks, modelled.electrical_J)
            if (1.0 - coverage) * n * ts > 0.25:
                source = "measured, modelled in its gaps"
        else:
            motor_ticks = np.nan_to_num(m_ticks)
    elif modelled is not None:
        motor_ticks = modelled.electrical_J
        source = "modelled"
    else:
        motor_ticks = np.zeros(n)
        source = "none"
    z = np.zeros(n)
    mt = modelled or MotorTicks(z, z, z, z, z)
    motor = MotorEnergy(
        electrical_J=float(motor_ticks.sum()), source=source,
        mechanical_J=float(mech.sum()), measured_J=measured_J,
        modelled_J=float(mt.electrical_J.sum()) if modelled is not None else None,
        copper_loss_J=float(mt.copper_J.sum()), drive_loss_J=float(mt.drive_J.sum()),
        braking_loss_J=float(mt.braking_J.sum()), measured_coverage=coverage)
    return motor_ticks, mech, motor


def _valves(log: SessionLog, d: DeviceSettings, has_p: bool, warnings: list[str],
            ruled_out: dict[str, str]) -> np.ndarray:
    """The valves' electrical energy per tick (J): a valve draws while driven."""
    sig, ts, n = log.signals, log.sample_time_s, len(log.t_s)
    if log.has("u1_N") and log.has("u2_N"):
        u12 = np.column_stack([hold_gaps(sig["u1_N"])[0], hold_gaps(sig["u2_N"])[0]])
        return d.valve_power_W * ts * (u12 > 0.0).sum(axis=1)
    if has_p:
        driven = np.column_stack([np.nan_to_num(sig[s]) > FALLBACK_BAND_BAR
                                  for s in ("p1_bar", "p2_bar")])
        warnings.append(f"{log.path}: no /exo/command; a valve counts as driven while its "
                        f"muscle's pressure is above {FALLBACK_BAND_BAR:g} bar")
        return d.valve_power_W * ts * driven.sum(axis=1)
    ruled_out["valve energy"] = ("the log has no muscle commands (u1_N, u2_N) and no "
                                 "/exo/muscles: no valves to count")
    return np.zeros(n)


def _phases_and_cycles(log: SessionLog, ticks: TickEnergy, ruled_out: dict[str, str]
                       ) -> tuple[list[Segment], list[PhaseEnergy], list[CycleEnergy]]:
    """The session's phases and lift cycles, each with its energy totals."""
    sig, ts, n = log.signals, log.sample_time_s, len(log.t_s)
    segs: list[Segment] = []
    phases: list[PhaseEnergy] = []
    cycles: list[CycleEnergy] = []
    if not (log.has("angle_rad") and np.isfinite(sig["angle_rad"]).any()):
        ruled_out["phases and cycles"] = "the log has no joint angle"
        return segs, phases, cycles
    segs = find_phases(sig["angle_rad"], ts)
    for kind in PHASES:
        mask = np.zeros(n, dtype=bool)
        count = 0
        for s in segs:
            if s.phase == kind:
                mask[s.start:s.stop] = True
                count += 1
        phases.append(PhaseEnergy(kind, count, ticks.totals(mask, ts)))
    for i, (a, b, complete) in enumerate(find_cycles(segs, n)):
        cycles.append(CycleEnergy(i + 1, a * ts, b * ts, complete,
                                  ticks.totals(slice(a, b), ts)))
    return segs, phases, cycles


def _tank(log: SessionLog, d: DeviceSettings, air: np.ndarray, windows: TankWindows | None,
          curve: list[tuple[float, float]], has_p: bool, warnings: list[str],
          ruled_out: dict[str, str]) -> TankCheck | None:
    """The tank's pressure drop against the muscles' air, where /exo/power has it."""
    if log.power_raw is None:
        ruled_out["tank check"] = "the log has no /exo/power"
        return None
    tank = tank_check(log, d, air.sum(axis=1), curve, windows) if windows else None
    if tank is None:
        ruled_out["tank check"] = "/exo/power has no tank pressure"
    elif has_p and tank.tank_NL > 0.05 and abs(tank.difference_percent) > 15.0:
        warnings.append(f"{log.path}: the muscles' air ({tank.muscles_NL:.2f} NL) and the "
                        f"tank's drop ({tank.tank_NL:.2f} NL) differ by "
                        f"{tank.difference_percent:+.0f} % (a leak, or wrong volumes in "
                        "the device file?)" + _implied_text(tank, d))
    return tank


def _implied_text(tank: TankCheck, d: DeviceSettings) -> str:
    v = tank.implied_contracted_volume_L
    if v is None:
        return ""
    return (f"; the tank's drop implies muscle_volume_at_max_contraction_L = {v:.3g} L "
            f"({tank.implied_growth:.2f} × the rest volume; the device says "
            f"{d.muscle_volume_contracted_L:.3g} L)")


def session_energy(log: SessionLog, params: DeviceParams | None = None,
                   device: DeviceSettings | None = None) -> EnergyReport:
    """Energy of each actuator over ``log`` (see the module docstring).

    Parameters
    ----------
    log : the session, from :func:`exolog.open_log`.
    params : the device's physics (default: nominal).
    device : the device's energy settings (default: the default device).

    Raises
    ------
    ConfigError
        A wrong device or parameters file.
    LogContentError
        The log has neither muscle pressures, commands nor power samples: nothing
        to account for.
    """
    d = device if device is not None else DeviceSettings()
    resolved = session_model(log, params, d)
    p = resolved.model
    ts = log.sample_time_s
    n = len(log.t_s)
    warnings: list[str] = list(resolved.warnings)
    ruled_out: dict[str, str] = {}
    has_cmd = all(log.has(s) for s in ("u1_N", "u2_N", "u3_Nm"))
    has_p = all(log.has(s) for s in ("p1_bar", "p2_bar"))
    if not (has_cmd or has_p or log.power_raw is not None):
        raise LogContentError("no /exo/muscles, /exo/command or /exo/power: no energy to "
                              "account for; record at least one of them", log.path)
    # Each part runs in its own function, so its log-long temporaries are gone before
    # the next part allocates its own (the 8 h report's peak was here).
    effort = recorded_effort(log, ts)
    air, filters, highest = np.zeros((n, 2)), [AirFilter("none"), AirFilter("none")], None
    windows = tank_windows(log)
    curve: list[tuple[float, float]] = []
    if has_p:
        air, filters, highest, curve = _muscle_air(log, p, d, has_cmd, warnings, windows)
    else:
        ruled_out["air consumption"] = "the log has no /exo/muscles (muscle pressures)"
    exergy_per_NL = d.exergy_J_per_kg * float(air_mass_kg(1.0, d)) / float(
        normal_litres(air_mass_kg(1.0, d), d))
    motor_ticks, mech, motor = _motor(log, p, d, warnings, ruled_out)
    valves = _valves(log, d, has_p, warnings, ruled_out)
    heat = _motor_heat(log, p, d)
    ticks = TickEnergy(air, motor_ticks, mech, valves, np.full(n, d.board_power_W * ts),
                       exergy_per_NL)
    totals = ticks.totals(slice(None), ts)
    segs, phases, cycles = _phases_and_cycles(log, ticks, ruled_out)
    tank = _tank(log, d, air, windows, curve, has_p, warnings, ruled_out)
    return EnergyReport(
        log=str(log.path), duration_s=n * ts, sample_time_s=ts, totals=totals, motor=motor,
        air_filters=filters, phases=phases, cycles=cycles, control_effort=effort, tank=tank,
        highest_pressure_bar=highest, ruled_out=ruled_out, warnings=warnings, device=d,
        ticks=ticks, segments=segs, resolved=resolved, motor_heat=heat)


# -- text ----------------------------------------------------------------------------
def _f(x: float | None, spec: str = ".2f") -> str:
    return "—" if x is None or not math.isfinite(x) else format(x, spec)


def _totals_row(label: str, t: EnergyTotals) -> str:
    return (f"{label:<16} {t.duration_s:8.1f} {t.air_NL[0]:8.3f} {t.air_NL[1]:8.3f} "
            f"{t.motor_electrical_J:9.2f} {t.valves_electrical_J:9.2f} "
            f"{t.electronics_electrical_J:9.2f} {t.battery_J:9.2f}")


def format_energy(r: EnergyReport) -> str:
    """The report ``exolog energy`` prints."""
    t, m = r.totals, r.motor
    lines = [f"{r.log}: {r.duration_s:.1f} s", "",
             f"{'actuator':<12} {'air NL':>9} {'exergy J':>10} {'elec. J':>10} {'elec. Wh':>9}"]
    lines.append("-" * len(lines[-1]))
    for i in range(2):
        lines.append(f"{'muscle ' + str(i + 1):<12} {t.air_NL[i]:9.3f} {t.exergy_J[i]:10.1f} "
                     f"{'':>10} {'':>9}")
    lines.append(f"{'motor':<12} {'':>9} {'':>10} {m.electrical_J:10.2f} "
                 f"{m.electrical_J / 3600:9.4f}  ({m.source})")
    lines.append(f"{'valves':<12} {'':>9} {'':>10} {t.valves_electrical_J:10.2f} "
                 f"{t.valves_electrical_J / 3600:9.4f}")
    lines.append(f"{'electronics':<12} {'':>9} {'':>10} {t.electronics_electrical_J:10.2f} "
                 f"{t.electronics_electrical_J / 3600:9.4f}")
    lines.append(f"{'battery':<12} {'':>9} {'':>10} {t.battery_J:10.2f} "
                 f"{t.battery_J / 3600:9.4f}")
    lines.append("")
    diff = m.difference_J
    lines.append(f"motor: measured {_f(m.measured_J)} J, modelled {_f(m.modelled_J)} J, "
                 f"difference {_f(diff)} J; mechanical work {m.mechanical_J:.2f} J, losses "
                 f"{m.losses_J:.2f} J (copper {m.copper_loss_J:.2f}, drive "
                 f"{m.drive_loss_J:.2f}, braking {m.braking_loss_J:.2f})")
    for i, f in enumerate(r.air_filters):
        if f.method == "command model":
            lines.append(f"muscle {i + 1} air: command-model filter, valve lag "
                         f"{1e3 * f.time_constant_s:.1f} ms + {f.dead_time_ticks} ticks, "
                         f"residual {f.residual_rms_bar:.4f} bar RMS (raw trace: "
                         f"{_f(f.raw_air_NL, '.2f')} NL)")
        elif f.method != "none":
            lines.append(f"muscle {i + 1} air: {f.method} filter")
    if r.tank is not None:
        tk = r.tank
        lines.append(f"tank check: tank drop {tk.tank_NL:.3f} NL ({tk.swaps} swaps), muscles "
                     f"{tk.muscles_NL:.3f} NL (volume growth {tk.volume_part_NL:.3f}), "
                     f"difference {_f(tk.difference_percent, '+.1f')} %")
        v = tk.implied_contracted_volume_L
        if v is not None:
            lines.append(f"  the tank's drop implies a volume at full contraction of {v:.3f} L "
                         f"({tk.implied_growth:.2f} × rest; device "
                         f"{tk.contracted_volume_L:.3f} L)")

    if r.motor_heat is not None:
        h = r.motor_heat
        when = ("never reached" if math.isinf(h.time_to_limit_s) else
                f"reached after {h.time_to_limit_s / 60:.1f} min" + (
                    " (in this session)" if h.time_to_limit_s <= r.duration_s else
                    " (the session repeated)"))
        lines.append(f"motor heat: RMS torque {h.trace_rms_torque_Nm:.2f} N·m, over "
                     f"{h.time_constant_s:g} s up to {h.rms_torque_Nm:.2f} N·m against "
                     f"{h.continuous_torque_Nm:g} N·m continuous: {when}")
    if r.control_effort is not None:
        lines.append(f"control effort (ts·Σ u'u, R = I): {r.control_effort:.4g}")
    head = (f"{'':<16} {'time s':>8} {'M1 NL':>8} {'M2 NL':>8} {'motor J':>9} "
            f"{'valves J':>9} {'board J':>9} {'batt. J':>9}")
    if r.phases:
        lines += ["", "by phase", head]
        for ph in r.phases:
            lines.append(_totals_row(f"{ph.phase} ({ph.count})", ph.totals))
    if r.cycles:
        lines += ["", f"by cycle ({len(r.complete_cycles())} complete)", head]
        shown = r.cycles if len(r.cycles) <= 12 else r.cycles[:5] + r.cycles[-5:]
        for c in shown:
            if len(r.cycles) > 12 and c is r.cycles[-5]:
                lines.append(f"... {len(r.cycles) - 10} more")
            mark = "" if c.complete else " *"
            lines.append(_totals_row(f"cycle {c.index}{mark}", c.totals))
        if any(not c.complete for c in r.cycles):
            lines.append("* incomplete cycle")
    for analysis, why in r.ruled_out.items():
        lines.append(f"not done: {analysis}: {why}")
    return "\n".join(lines)
