"""The session's energy: each actuator's energy per tick, summed over the
session, its phases and its cycles (``exolog energy``).

The muscles' air (:mod:`.air`), the motor (:mod:`.motor`), the valves and the
board, the phases (:mod:`.phases`) and the tank check (:mod:`.tank`) put
together.

Valves, electronics (battery)
    Each valve's coil power while its command is above zero; the board's constant
    draw over the session.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ...dynamics.air import commanded_pressure_bar, muscle_air_ticks_NL, muscle_ticks, volume_growth
from ...dynamics.device import DeviceSettings, air_mass_kg, normal_litres
from ...dynamics.params import ModelParams
from ...dynamics.physics import DeviceParams
from ...errors import LogContentError
from ...io import SessionLog
from ..heat import MotorHeat
from ..resim import recorded_effort
from ..resolve import Resolved
from ..session import hold_gaps, session_model
from .air import FALLBACK_BAND_BAR, FALLBACK_CUTOFF_HZ, AirFilter, angle_estimate, pressure_estimate
from .motor import MotorEnergy, motor_energy, session_motor_heat
from .phases import PHASES, Segment, find_cycles, find_phases
from .tank import GROWTH_CURVE, TankCheck, TankWindows, session_tank_check, tank_windows

__all__ = ["EnergyTotals", "PhaseEnergy", "CycleEnergy", "TickEnergy", "EnergyReport",
           "session_energy"]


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
class TickEnergy:
    """Energy per controller tick (J, NL), what phases and cycles sum over."""

    air_NL: np.ndarray            # (n, 2)
    motor_electrical_J: np.ndarray
    motor_mechanical_J: np.ndarray
    valves_J: np.ndarray
    electronics_J: np.ndarray
    exergy_J_per_NL: float

    def totals(self, sl: slice | np.ndarray = slice(None), ts: float = 0.01) -> EnergyTotals:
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
    one_bar = np.asarray(1.0)
    exergy_per_NL = d.exergy_J_per_kg * float(air_mass_kg(one_bar, d)) / float(
        normal_litres(air_mass_kg(one_bar, d), d))
    motor_ticks, mech, motor = motor_energy(log, p, d, warnings, ruled_out)
    valves = _valves(log, d, has_p, warnings, ruled_out)
    heat = session_motor_heat(log, p, d)
    ticks = TickEnergy(air, motor_ticks, mech, valves, np.full(n, d.board_power_W * ts),
                       exergy_per_NL)
    totals = ticks.totals(slice(None), ts)
    segs, phases, cycles = _phases_and_cycles(log, ticks, ruled_out)
    tank = session_tank_check(log, d, air, windows, curve, has_p, warnings, ruled_out)
    return EnergyReport(
        log=str(log.path), duration_s=n * ts, sample_time_s=ts, totals=totals, motor=motor,
        air_filters=filters, phases=phases, cycles=cycles, control_effort=effort, tank=tank,
        highest_pressure_bar=highest, ruled_out=ruled_out, warnings=warnings, device=d,
        ticks=ticks, segments=segs, resolved=resolved, motor_heat=heat)
