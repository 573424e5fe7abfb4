"""How long is left: the device's state at a session's end, and the time from there.

End state (:func:`session_end_state`)
    The battery from ``/exo/power``: the pack current is the drive's logged current
    plus the board's and the valves' power (from the session's energy, per power
    sample) at the bus voltage; :func:`exolog.analysis.battery.identify_battery` reads
    R0, the RC pair and the state of charge at the start and the end from it. The
    tank from its logged pressure: :func:`exolog.analysis.tank.tank_state` gives its
    end pressure and the leak (its drop less the muscles' air).
Time left (:func:`remaining_time`)
    At the session's duty: the battery power of its complete cycles, sample by
    sample, repeated. The battery until the terminal voltage under the duty's peaks
    first falls below the cut-off (:func:`exolog.dynamics.battery.time_to_cutoff`);
    the air from the end pressure down to the minimum supply at the muscles' draw
    plus the leak. Both are drawn ``DRAWS`` times from the estimates' stds (state of
    charge, R0, R1, the capacity's 5 %, end pressure, leak and the muscles' air,
    anti-correlated with the leak: their sum is what the tank shows) and given as P10, P50 and P90; the
    operating time is the smaller of the two in each draw.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .battery import CAPACITY_STD_FRACTION, BatteryFit, Estimate, identify_battery
from ..dynamics.battery import BatteryModel, time_to_cutoff
from ..dynamics.device import DeviceSettings
from .draws import percentiles
from .energy.session import EnergyReport, session_energy
from .tank import (AIR_ESTIMATE_REL_STD, TankState, air_hours, cumulative_at,
                   session_tank_state)
from ..io import SessionLog

#: Draws of the time left's interval (fixed seed: the same log gives the same answer).
DRAWS = 200
SEED = 20261223


@dataclass
class PackSamples:
    """The power topic's samples with the pack's current: time, bus voltage, current."""

    t_s: np.ndarray
    bus_V: np.ndarray
    pack_A: np.ndarray

    @property
    def power_W(self) -> np.ndarray:
        return self.bus_V * self.pack_A


def pack_samples(log: SessionLog, rep: EnergyReport) -> PackSamples | None:
    """The pack current at each power sample: the drive's plus board and valves at the bus.

    ``None`` when the log has no bus voltage and motor current.
    """
    pr = log.power_raw
    if pr is None or "bus_voltage_V" not in pr or "motor_current_A" not in pr:
        return None
    t = np.asarray(pr["t_s"], dtype=np.float64)
    v = np.asarray(pr["bus_voltage_V"], dtype=np.float64)
    i = np.asarray(pr["motor_current_A"], dtype=np.float64)
    ok = np.isfinite(t) & np.isfinite(v) & np.isfinite(i) & (v > 0)
    t, v, i = t[ok], v[ok], i[ok]
    # strictly increasing stamps: a duplicated or backward sample has no period of its own
    if len(t):
        keep = np.concatenate([[True], t[1:] > np.maximum.accumulate(t)[:-1]])
        t, v, i = t[keep], v[keep], i[keep]
    if len(t) < 2:
        return None
    ts = log.sample_time_s
    if rep.ticks is not None:
        # each sample is the mean over the period before it: so is the rest's power (the
        # board's is constant)
        period = np.diff(t, prepend=t[0] - float(np.median(np.diff(t))))
        end, start = (cumulative_at(rep.ticks.valves_J, ts, x) for x in (t, t - period))
        other_W = (end - start) / period + rep.device.board_power_W
    else:
        other_W = np.full(len(t), rep.device.board_power_W)
    return PackSamples(t, v, i + other_W / v)


@dataclass
class EndState:
    """The device at the end of a session: its battery and its tank."""

    battery: BatteryFit | None
    tank: TankState | None
    pack: PackSamples | None = field(default=None, repr=False)
    notes: list[str] = field(default_factory=list)

    def to_dict(self) -> dict:
        return {"battery": self.battery.to_dict() if self.battery else None,
                "tank": self.tank.to_dict() if self.tank else None, "notes": self.notes}


def session_end_state(log: SessionLog, device: DeviceSettings | None = None,
                      energy: EnergyReport | None = None, params=None) -> EndState:
    """The battery (R0, RC pair, state of charge) and the tank (pressure, leak) at the end.

    ``energy`` is the session's :func:`~exolog.analysis.energy.session_energy` (computed
    here, with ``params``, when not given): its board and valve power per tick enter
    the pack current, its muscles' air the leak. Either part is ``None`` (with a
    note) when the log lacks what it needs. The battery's model, with the identified
    resistances, is ``state.battery.model``; its state of charge ``state.battery.soc_end``;
    the tank's ``state.tank.end_bar`` and ``state.tank.leak_NL_per_min``.
    """
    device = device if device is not None else DeviceSettings()
    if energy is None:
        energy = session_energy(log, params=params, device=device)
    notes: list[str] = []
    where = str(log.path)
    pack = pack_samples(log, energy)
    fit = None
    if pack is None:
        notes.append(f"{where}: no /exo/power bus voltage and motor current: the state of "
                     "charge is not known; the battery time is the full-charge projection's")
    else:
        fit = identify_battery(pack.t_s, pack.bus_V, pack.pack_A,
                               BatteryModel.from_device(device))
        if fit is None:
            notes.append(f"{where}: too few /exo/power samples to read the battery")
        else:
            notes += [f"{where}: {n}" for n in fit.notes]
    air = (energy.ticks.air_NL.sum(axis=1) if energy.ticks is not None
           else np.zeros(len(log.t_s)))
    tank = session_tank_state(log, air, device)
    if tank is not None:
        notes += [f"{where}: {n}" for n in tank.notes]
    if tank is None:
        notes.append(f"{where}: no tank pressure in /exo/power: the air left is counted from "
                     f"the device file's {device.tank_start_pressure_bar:g} bar, without a leak")
    return EndState(fit, tank, pack, notes)


# -- the time left -----------------------------------------------------------------------
@dataclass
class Percentiles:
    p10: float
    p50: float
    p90: float

    @classmethod
    def of(cls, x: np.ndarray) -> "Percentiles":
        """P10, P50, P90 of the draws (``inf`` where the draws are: nothing runs out)."""
        if not len(x):
            return cls(math.nan, math.nan, math.nan)
        return cls(*(float(v) for v in percentiles(x, [10.0, 50.0, 90.0])))

    def to_dict(self) -> dict:
        return {"p10": self.p10, "p50": self.p50, "p90": self.p90}


@dataclass
class Remaining:
    """The time left from a session's end (``autonomy --json``'s ``remaining``)."""

    state_of_charge_start: Estimate | None
    state_of_charge_end: Estimate | None
    battery_internal_resistance_ohm: Estimate
    tank_pressure_bar: float
    leak_NL_per_min: Estimate
    battery_h: Percentiles
    air_h: Percentiles | None
    operating_h: Percentiles
    limiting: str
    min_supply_bar: float
    duty_s: float
    duty_mean_W: float
    notes: list[str]
    battery_source: str = "log"

    def to_dict(self) -> dict:
        soc = None
        if self.state_of_charge_start is not None and self.state_of_charge_end is not None:
            soc = {"start": self.state_of_charge_start.to_dict(),
                   "end": self.state_of_charge_end.to_dict()}
        return {"state_of_charge": soc,
                "battery_internal_resistance_ohm": self.battery_internal_resistance_ohm.to_dict(
                    True),
                "tank_pressure_bar": self.tank_pressure_bar,
                "leak_NL_per_min": self.leak_NL_per_min.to_dict(),
                "battery_h": self.battery_h.to_dict(),
                "air_h": self.air_h.to_dict() if self.air_h else None,
                "operating_h": self.operating_h.to_dict(), "limiting": self.limiting,
                "min_supply_bar": self.min_supply_bar, "duty_s": self.duty_s,
                "duty_mean_W": self.duty_mean_W, "battery_source": self.battery_source,
                "notes": self.notes}


def _duty_window(rep: EnergyReport, t: np.ndarray) -> tuple[np.ndarray, str | None]:
    """The power samples inside the session's complete cycles (all of them without any)."""
    complete = rep.complete_cycles()
    if not complete:
        return np.ones(len(t), dtype=bool), ("no complete task cycle in the log: the duty is "
                                             "the whole session")
    a, b = complete[0].start_s, complete[-1].end_s
    sel = (t > a) & (t <= b)
    if sel.sum() < 2:
        return np.ones(len(t), dtype=bool), None
    return sel, None


def _normal(rng: np.random.Generator, e: Estimate, lo: float = 0.0, hi: float = math.inf
            ) -> np.ndarray:
    return np.clip(rng.normal(e.value, max(e.std, 0.0), DRAWS), lo, hi)


def remaining_time(state: EndState, rep: EnergyReport, device: DeviceSettings,
                   min_supply_bar: float, has_air: bool, full_battery_h: float
                   ) -> Remaining:
    """The time left from ``state`` at the session's duty (see the module docstring).

    ``full_battery_h`` is the full-charge projection's battery time, which stands in
    for the battery when the log has no ``/exo/power`` (said in a note).
    """
    rng = np.random.default_rng(SEED)
    notes = list(state.notes)
    fit = state.battery
    duty_s, duty_W = rep.duration_s, rep.totals.battery_J / max(rep.duration_s, 1e-9)
    if fit is not None and state.pack is not None:
        pk = state.pack
        sel, why = _duty_window(rep, pk.t_s)
        if why:
            notes.append(f"{rep.log}: {why}")
        power = pk.power_W[sel]
        dt = float(np.median(np.diff(pk.t_s)))
        duty_s, duty_W = float(len(power) * dt), float(np.mean(power))
        socs = _normal(rng, fit.soc_end, 0.0, 1.0)
        r0s = _normal(rng, fit.r0_ohm)
        r1s = _normal(rng, fit.r1_ohm)
        # the device file's capacity is a nominal one: each draw's pack differs from it
        caps = np.clip(rng.normal(1.0, CAPACITY_STD_FRACTION, DRAWS), 0.5, 1.5)
        bat = caps * np.asarray(time_to_cutoff(fit.model, socs, dt, power_W=power,
                                               r0_ohm=r0s, r1_ohm=r1s)) / 3600.0
        r0, src = fit.r0_ohm, "log"
    else:
        bat = np.full(DRAWS, full_battery_h)
        r0 = Estimate(device.battery_internal_resistance_ohm,
                      0.3 * device.battery_internal_resistance_ohm, "prior")
        src = "full charge"
    tank = state.tank
    if tank is not None:
        end_bar, leak = tank.end_bar, tank.leak_NL_per_min
        muscles = tank.muscles_NL_per_min
        # the air model's error moves air between the muscles and the leak; the
        # tank's samples alone bound their sum
        err = rng.normal(0.0, AIR_ESTIMATE_REL_STD * muscles, DRAWS)
        leaks = np.maximum(leak.value - err + rng.normal(0.0, tank.leak_samples_std_NL_per_min,
                                                         DRAWS), 0.0)
        draw = np.maximum(muscles + err, 0.0) + leaks
        ends = rng.normal(end_bar.value, end_bar.std, DRAWS)
    else:
        end_bar = Estimate(device.tank_start_pressure_bar, 0.0, "device file")
        leak = Estimate(0.0, 0.0, "not known")
        muscles = rep.totals.air_total_NL / max(rep.duration_s, 1e-9) * 60.0
        draw = np.full(DRAWS, muscles)
        ends = np.full(DRAWS, end_bar.value)
    # no muscles logged: the air time is not known (a leak alone is no duty's air)
    air = air_hours(device, ends, min_supply_bar, draw) if has_air else None
    op = bat if air is None else np.minimum(bat, air)
    bp, ap = Percentiles.of(bat), (Percentiles.of(air) if air is not None else None)
    limiting = "battery" if ap is None or bp.p50 <= ap.p50 else "air"
    if not math.isfinite(min(bp.p50, ap.p50 if ap else math.inf)):
        limiting = "none"
    return Remaining(
        state_of_charge_start=fit.soc_start if fit else None,
        state_of_charge_end=fit.soc_end if fit else None,
        battery_internal_resistance_ohm=r0, tank_pressure_bar=end_bar.value,
        leak_NL_per_min=leak, battery_h=bp, air_h=ap, operating_h=Percentiles.of(op),
        limiting=limiting, min_supply_bar=min_supply_bar, duty_s=duty_s, duty_mean_W=duty_W,
        notes=notes, battery_source=src)
