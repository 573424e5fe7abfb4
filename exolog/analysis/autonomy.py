"""How long the battery and the air last: ``exolog autonomy``.

Battery
    Usable energy ``V_nom * capacity * usable fraction``; the draw is the
    session's mean battery power (motor, measured where the log has it, valves and
    board, from :func:`exolog.analysis.energy.session_energy`). ``battery_h = E / P / 3600``.
Air
    ``NL_usable = n V_tank (p_start - p_min) / p_atm`` (gauge pressures,
    isothermal: a slow draw); ``p_min`` is the minimum supply pressure, by default
    the task's highest muscle pressure plus the valve margin (0.5 bar). The draw is
    the session's mean air rate of both muscles.
Motor heat
    The motor's RMS output torque over its thermal time constant against its
    continuous rating (:mod:`exolog.analysis.heat`), the session (or the task's
    cycle) repeated from a cold start: where it passes the rating, the time it takes
    to get there is a third limit, ``motor heat``.
Operating time
    The smallest of the three; the report names what runs out first.
Time left (``remaining``)
    The answers above are for a full, ideal pack and full tanks. From the device's
    state at the session's end (the state of charge read from the bus voltage, the
    tank's pressure and leak) :mod:`exolog.analysis.remaining` gives the time left
    at the session's duty, with P10-P90; the report leads with it.
    The task cycles that fit come from the mean consumption of the session's
    complete cycles (a session's lead-in and tail do not repeat with the task):
    ``floor(min(E / E_cycle, NL_usable / NL_cycle))``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from ..dynamics.physics import DeviceParams
from .blas import one_blas_thread
from ..dynamics.device import DeviceSettings
from .energy.session import EnergyReport, session_energy
from .heat import MOTOR_HEAT, MotorHeat
from .tank import leak_text
from .remaining import EndState, Percentiles, Remaining, remaining_time, session_end_state
from ..errors import ConfigError, LogContentError, UsageError
from ..io import SessionLog


@dataclass
class Autonomy:
    """Operating time of a device at a given consumption."""

    battery_usable_J: float
    battery_W: float
    battery_h: float
    air_usable_NL: float
    air_NL_per_h: float | None
    air_h: float | None
    min_supply_bar: float
    min_supply_source: str
    operating_h: float
    limiting: str
    cycles: int | None = None
    cycle_s: float | None = None
    cycle_battery_J: float | None = None
    cycle_air_NL: float | None = None
    cycles_battery: float | None = None
    cycles_air: float | None = None
    #: The motor's heat: hours from cold to its continuous rating (inf: never), the
    #: largest RMS torque over the thermal time constant, cycles that fit.
    motor_heat_h: float | None = None
    motor_rms_torque_Nm: float | None = None
    cycles_motor_heat: float | None = None

    def to_dict(self) -> dict:
        return {"battery_h": self.battery_h, "air_h": self.air_h,
                "operating_h": self.operating_h, "limiting": self.limiting,
                "cycles": self.cycles, **{k: v for k, v in self.__dict__.items()
                                          if k not in ("battery_h", "air_h", "operating_h",
                                                       "limiting", "cycles")}}


def _hours(store: float, rate_per_s: float) -> float:
    return math.inf if rate_per_s <= 0 else store / rate_per_s / 3600.0


def resolve_min_supply(d: DeviceSettings, highest_pressure_bar: float | None,
                       min_supply_bar: float | None) -> tuple[float, str]:
    """The minimum supply pressure: set (option, then device file) or auto."""
    if min_supply_bar is not None:
        return float(min_supply_bar), "set"
    if d.min_supply_bar is not None:
        return float(d.min_supply_bar), "device file"
    hp = max(highest_pressure_bar or 0.0, 0.0)
    return hp + d.valve_margin_bar, (f"auto: highest muscle pressure {hp:.2f} bar + "
                                     f"{d.valve_margin_bar:g} bar margin")


def autonomy(d: DeviceSettings, battery_W: float, air_NL_per_s: float | None,
             min_supply_bar: float, min_supply_source: str,
             cycle: tuple[float, float, float] | None = None,
             heat: MotorHeat | None = None) -> Autonomy:
    """Battery, air, the motor's heat and operating time at a mean draw.

    Parameters
    ----------
    d : the device (capacities).
    battery_W : mean battery power, W.
    air_NL_per_s : mean air draw of both muscles, NL/s (``None``: not known).
    min_supply_bar : lowest usable tank pressure, gauge bar.
    cycle : ``(duration_s, battery_J, air_NL)`` of one task cycle, for the cycles
        that fit.
    heat : the motor's heat over the repeated cycle or session (``None``: not known).
    """
    if min_supply_bar >= d.tank_start_pressure_bar:
        raise ConfigError(
            f"the tank pressure at start ({d.tank_start_pressure_bar:g} bar) is not above the "
            f"minimum supply pressure ({min_supply_bar:g} bar, {min_supply_source}); "
            "raise the tank pressure or lower the minimum supply pressure")
    e_J = d.battery_usable_J
    nl = d.usable_air_NL(min_supply_bar)
    bat_h = _hours(e_J, battery_W)
    air_h = None if air_NL_per_s is None else _hours(nl, air_NL_per_s)
    heat_h = None if heat is None else heat.time_to_limit_h
    candidates = {"battery": bat_h, **({"air": air_h} if air_h is not None else {}),
                  **({MOTOR_HEAT: heat_h} if heat_h is not None else {})}
    limiting = min(candidates, key=lambda k: candidates[k])
    op_h = candidates[limiting]
    if math.isinf(op_h):
        limiting = "none"
    out = Autonomy(battery_usable_J=e_J, battery_W=battery_W, battery_h=bat_h,
                   air_usable_NL=nl,
                   air_NL_per_h=None if air_NL_per_s is None else air_NL_per_s * 3600.0,
                   air_h=air_h, min_supply_bar=min_supply_bar,
                   min_supply_source=min_supply_source, operating_h=op_h, limiting=limiting,
                   motor_heat_h=heat_h,
                   motor_rms_torque_Nm=None if heat is None else heat.rms_torque_Nm)
    if cycle is not None:
        cyc_s, cyc_J, cyc_NL = cycle
        out.cycle_s, out.cycle_battery_J, out.cycle_air_NL = cyc_s, cyc_J, cyc_NL
        out.cycles_battery = e_J / cyc_J if cyc_J > 0 else math.inf
        out.cycles_air = (nl / cyc_NL if cyc_NL > 0 else math.inf) \
            if air_NL_per_s is not None else math.inf
        if heat_h is not None:
            out.cycles_motor_heat = heat_h * 3600.0 / cyc_s if cyc_s > 0 else math.inf
        fit = min(out.cycles_battery, out.cycles_air,
                  math.inf if out.cycles_motor_heat is None else out.cycles_motor_heat)
        out.cycles = None if math.isinf(fit) else int(math.floor(fit))
    return out


@dataclass
class AutonomyReport:
    """Everything ``exolog autonomy`` reports."""

    log: str
    duration_s: float
    result: Autonomy
    device: DeviceSettings
    motor_source: str
    complete_cycles: int
    tank_air_NL_per_h: float | None
    warnings: list[str] = field(default_factory=list)
    energy: EnergyReport | None = field(default=None, repr=False)
    remaining: Remaining | None = None
    end_state: EndState | None = field(default=None, repr=False)

    def to_dict(self) -> dict:
        d = self.device
        return {**self.result.to_dict(),
                "remaining": self.remaining.to_dict() if self.remaining else None,
                "log": self.log, "duration_s": self.duration_s,
                "motor_source": self.motor_source,
                "complete_cycles_in_log": self.complete_cycles,
                "tank_air_NL_per_h": self.tank_air_NL_per_h,
                "warnings": self.warnings,
                **(self.energy.resolved.to_dict() if self.energy and self.energy.resolved
                   else {}),
                "device": d.to_dict()}


def _supply_error(d: DeviceSettings, ms: float, src: str, highest_bar: float | None,
                  where: str) -> None:
    """Raise the error for a tank that starts below the minimum supply pressure.

    Who is wrong depends on where the minimum came from. A minimum from the
    session's own muscle pressures that lies above what the supply can deliver
    is the log's fault (a corrupt sample); otherwise the tank setting is too low.
    """
    msg = (f"the tank's {d.tank_start_pressure_bar:g} bar is not above the minimum supply "
           f"pressure {ms:g} bar ({src})")
    if src == "device file":
        raise ConfigError(f"{msg}; lower min_supply_bar or raise tank_start_pressure_bar in "
                          "the device file")
    if src != "set" and highest_bar is not None and highest_bar > d.supply_pressure_bar + 1.0:
        raise LogContentError(f"{msg}: a muscle pressure of {highest_bar:g} bar is above the "
                              f"{d.supply_pressure_bar:g} bar supply; check the pressure "
                              "samples, or set --min-supply-bar", where)
    raise UsageError(f"{msg}; raise --tank-bar (or tank_start_pressure_bar in the device "
                     "file) or lower --min-supply-bar")


def device_with(d: DeviceSettings, battery_Ah: float | None = None,
                tank_L: float | None = None, tanks: int | None = None,
                tank_bar: float | None = None) -> DeviceSettings:
    """``d`` with the command line's battery and tank overrides (each checked)."""
    changes: dict = {}
    for name, value, key in (
            ("--battery-Ah", battery_Ah, "battery_capacity_Ah"),
            ("--tank-L", tank_L, "tank_volume_L"),
            ("--tanks", tanks, "tank_count"),
            ("--tank-bar", tank_bar, "tank_start_pressure_bar")):
        if value is None:
            continue
        if not (math.isfinite(value) and 0 < value < 1e6):
            raise UsageError(f"{name} must be a positive number below 10^6, got {value:g}")
        changes[key] = value
    return d.replace(**changes)


def session_autonomy(log: SessionLog, params: DeviceParams | None = None,
                     device: DeviceSettings | None = None,
                     min_supply_bar: float | None = None,
                     energy: EnergyReport | None = None) -> AutonomyReport:
    """Operating time at ``log``'s measured consumption (see the module docstring).

    Parameters
    ----------
    log : the session.
    params : the device's physics (for the modelled parts of the energy).
    device : battery and tank settings (default: the default device).
    min_supply_bar : the lowest usable tank pressure; ``None``: the device file's, or
        "auto" (the session's highest muscle pressure plus the valve margin).
    energy : the session's energy, when already computed (it is not computed twice).
    """
    d = device if device is not None else DeviceSettings()
    if min_supply_bar is not None and not (math.isfinite(min_supply_bar)
                                           and min_supply_bar >= 0):
        raise UsageError(f"--min-supply-bar must be a number >= 0 or 'auto', "
                         f"got {min_supply_bar:g}")
    rep = energy if energy is not None else session_energy(log, params=params, device=d)
    duration = rep.duration_s
    if duration <= 0:
        raise LogContentError("the session has no duration: nothing to project", log.path)
    warnings = list(rep.warnings)
    has_air = "air consumption" not in rep.ruled_out
    if not has_air:
        warnings.append(f"{log.path}: no /exo/muscles: the air time is not known; the "
                        "operating time is the battery's")
    ms, src = resolve_min_supply(d, rep.highest_pressure_bar, min_supply_bar)
    if ms >= d.tank_start_pressure_bar:
        _supply_error(d, ms, src, rep.highest_pressure_bar, where=str(log.path))
    complete = rep.complete_cycles()
    cycle = None
    if complete:
        k = len(complete)
        cycle = (sum(c.totals.duration_s for c in complete) / k,
                 sum(c.totals.battery_J for c in complete) / k,
                 sum(c.totals.air_total_NL for c in complete) / k)
    res = autonomy(d, rep.totals.battery_J / duration,
                   rep.totals.air_total_NL / duration if has_air else None, ms, src, cycle,
                   heat=rep.motor_heat)
    tank_rate = None
    if rep.tank is not None:
        tank_rate = rep.tank.tank_NL / duration * 3600.0
    # tall, thin least squares: BLAS's threads only spin (10x slower on a busy machine)
    with one_blas_thread():
        state = session_end_state(log, d, rep)
        left = remaining_time(state, rep, d, ms, has_air, res.battery_h)
    warnings += left.notes
    return AutonomyReport(log=str(log.path), duration_s=duration, result=res, device=d,
                          motor_source=rep.motor.source, complete_cycles=len(complete),
                          tank_air_NL_per_h=tank_rate, warnings=warnings, energy=rep,
                          remaining=left, end_state=state)


def _h(x: float | None) -> str:
    if x is None:
        return "unknown"
    if math.isinf(x):
        return "unlimited"
    return f"{x:.2f} h" if x >= 0.1 else f"{x * 60:.1f} min"


def _range(p: Percentiles | None) -> str:
    if p is None:
        return "unknown"
    return f"{_h(p.p50)} (P10-P90 {_h(p.p10)} to {_h(p.p90)})"


def format_remaining(r: Remaining) -> list[str]:
    """The time left, as the text output's first lines."""
    lines = [f"time left  {_range(r.operating_h)}, limited by {r.limiting}"]
    if r.battery_source == "log" and r.state_of_charge_end is not None:
        s0, s1, r0 = r.state_of_charge_start, r.state_of_charge_end, \
            r.battery_internal_resistance_ohm
        assert s0 is not None  # the battery fit gives the start and end charges together
        lines.append(f"  battery  {_range(r.battery_h)} to the cut-off; charge "
                     f"{100 * s0.value:.0f} ± {100 * s0.std:.0f} % at the start, "
                     f"{100 * s1.value:.0f} ± {100 * s1.std:.0f} % now; R0 {r0.value:.3f} ± "
                     f"{r0.std:.3f} ohm ({r0.source})")
    else:
        lines.append(f"  battery  {_range(r.battery_h)} (a full pack: the log has no "
                     "/exo/power)")
    if r.air_h is not None:
        lines.append(f"  air      {_range(r.air_h)} from {r.tank_pressure_bar:.2f} to "
                     f"{r.min_supply_bar:.2f} bar; "
                     + leak_text(r.leak_NL_per_min.value, r.leak_NL_per_min.std))
    return lines


def format_autonomy(r: AutonomyReport) -> str:
    """The report ``exolog autonomy`` prints: the time left first, then a full charge."""
    a, d = r.result, r.device
    lines = [f"{r.log}: {r.duration_s:.1f} s measured (motor {r.motor_source})", ""]
    if r.remaining is not None:
        lines += format_remaining(r.remaining) + ["", "on a full charge and full tanks:"]
    lines.append(f"battery  {d.battery_voltage_V:g} V × {d.battery_capacity_Ah:g} A·h × "
                 f"{d.battery_usable_fraction:g} = {a.battery_usable_J / 3600:.1f} Wh usable; "
                 f"draw {a.battery_W:.2f} W → {_h(a.battery_h)}")
    if a.air_NL_per_h is None:
        lines.append("air      not counted: the session logged no muscle pressures")
    else:
        lines.append(f"air      {d.tank_count} × {d.tank_volume_L:g} L from "
                     f"{d.tank_start_pressure_bar:g} to {a.min_supply_bar:.2f} bar "
                     f"({a.min_supply_source}) = {a.air_usable_NL:.1f} NL usable; draw "
                     f"{a.air_NL_per_h:.1f} NL/h → {_h(a.air_h)}")
    if r.tank_air_NL_per_h is not None:
        lines.append(f"         (the logged tank pressure says {r.tank_air_NL_per_h:.1f} NL/h)")
    if a.motor_rms_torque_Nm is not None:
        heat = ("never reached" if a.motor_heat_h is None or math.isinf(a.motor_heat_h)
                else f"reached after {_h(a.motor_heat_h)}")
        lines.append(f"motor    RMS torque over {d.motor_thermal_time_constant_s:g} s up to "
                     f"{a.motor_rms_torque_Nm:.2f} N·m, rating "
                     f"{d.motor_continuous_torque_Nm:g} N·m: {heat}")
    lines.append(f"operating time {_h(a.operating_h)}, limited by {a.limiting}")
    if a.cycles is not None:
        lines.append(f"task cycles that fit: {a.cycles} (a cycle: {a.cycle_s:.1f} s, "
                     f"{a.cycle_battery_J:.1f} J, {a.cycle_air_NL:.3f} NL; from "
                     f"{r.complete_cycles} complete cycles in the log)")
    else:
        lines.append("task cycles that fit: no complete task cycle in the log")
    return "\n".join(lines)
