"""Where a planned task starts: its battery's charge and circuit, its tank, the leak.

A task file may state ``battery_soc_start`` (0..1; default full) and
``tank_start_bar`` (default the device's). ``plan TASK --from LOG`` starts the task
where a session ended instead (:func:`state_from_log`): the state of charge at the
session's end, with its std, and the pack's circuit as the log shows it (R0 and
the RC pair identified from ``/exo/power``), the tank's end pressure and the leak
it shows (:func:`exolog.analysis.remaining.session_end_state`).

The plan's battery is the circuit of :mod:`exolog.dynamics.battery` (open-circuit
voltage curve, R0, RC pair, cut-off) run under the simulated cycle's power, tick by
tick, repeated: the time from the start charge until the terminal voltage under
the cycle's peaks first falls below the cut-off (:func:`battery_h_per_Ah`). That
time is proportional to the capacity (the charge per unit of state of charge; the
voltages do not depend on it), so a plan keeps it per A·h and the sizing scales it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import overload

import numpy as np

from ..dynamics.battery import BatteryModel, time_to_cutoff
from ..dynamics.device import DeviceSettings
from ..dynamics.physics import DeviceParams
from ..io import SessionLog
from .energy.session import session_energy
from .remaining import session_end_state


@dataclass(frozen=True)
class StartState:
    """The device at a task's start.

    ``battery``: the pack's circuit (``None``: the device file's); ``tank_bar``: the
    tank's gauge pressure (``None``: the device file's); ``leak_NL_per_min``: what the
    tank loses besides the muscles' air, through the whole task.
    """

    soc: float = 1.0
    soc_std: float = 0.0
    battery: BatteryModel | None = None
    #: The identified R0's and RC pair's std (0: the pack is taken as stated).
    r0_std_ohm: float = 0.0
    r1_std_ohm: float = 0.0
    tank_bar: float | None = None
    leak_NL_per_min: float = 0.0
    source: str = "task file"
    notes: tuple[str, ...] = ()

    def model(self, d: DeviceSettings) -> BatteryModel:
        """The pack (the identified circuit with the device's capacity, or the device's)."""
        if self.battery is None:
            return BatteryModel.from_device(d)
        return self.battery.replace(capacity_Ah=float(d.battery_capacity_Ah))

    @property
    def uncertain(self) -> bool:
        """Whether the state itself has a spread (a state read from a log)."""
        return self.soc_std > 0 or self.r0_std_ohm > 0 or self.r1_std_ohm > 0

    def to_dict(self, d: DeviceSettings | None = None) -> dict:
        m = self.model(d) if d is not None else self.battery
        return {"source": self.source,
                "state_of_charge": {"value": self.soc, "std": self.soc_std},
                "tank_pressure_bar": self.tank_bar if self.tank_bar is not None or d is None
                else d.tank_start_pressure_bar, "leak_NL_per_min": self.leak_NL_per_min,
                "battery_internal_resistance_ohm": None if m is None else m.r0_ohm,
                "battery_internal_resistance_std_ohm": self.r0_std_ohm,
                "battery_polarisation_resistance_ohm": None if m is None else m.r1_ohm,
                "battery_polarisation_time_constant_s": None if m is None else m.tau1_s,
                "battery_cutoff_V": None if m is None else m.cutoff_V,
                "notes": list(self.notes)}


def task_state(soc_start: float | None, tank_start_bar: float | None) -> StartState:
    """The start a task file states (full and the device's tank where it states none)."""
    return StartState(soc=1.0 if soc_start is None else float(soc_start),
                      tank_bar=tank_start_bar)


@overload
def battery_h_per_Ah(duty_W: np.ndarray, dt_s: float, soc0: float,
                     m: BatteryModel) -> float: ...
@overload
def battery_h_per_Ah(duty_W: np.ndarray, dt_s: float, soc0: np.ndarray,
                     m: BatteryModel) -> float | np.ndarray: ...


def battery_h_per_Ah(duty_W: np.ndarray, dt_s: float, soc0: float | np.ndarray,
                     m: BatteryModel) -> float | np.ndarray:
    """Hours to the cut-off per A·h of capacity, the duty (W, ``dt_s`` apart) repeated."""
    s = time_to_cutoff(m.replace(capacity_Ah=1.0), soc0, dt_s, power_W=duty_W)
    return np.asarray(s) / 3600.0 if np.ndim(s) else float(s) / 3600.0


def state_from_log(log: SessionLog, device: DeviceSettings | None = None,
                   params: DeviceParams | None = None,
                   ) -> StartState:
    """The device where ``log``'s session ended: charge, circuit, tank and leak.

    Whatever the log cannot tell (no ``/exo/power``, no tank pressure) stays the
    device file's (full, its start pressure, no leak), said in a note.
    """
    d = device if device is not None else DeviceSettings()
    rep = session_energy(log, params=params, device=d)
    end = session_end_state(log, d, rep)
    fit, tank = end.battery, end.tank
    soc, std = (1.0, 0.0) if fit is None else (fit.soc_end.value, fit.soc_end.std)
    return StartState(
        soc=min(max(float(soc), 0.0), 1.0), soc_std=max(float(std), 0.0),
        battery=None if fit is None else fit.model,
        r0_std_ohm=0.0 if fit is None else max(float(fit.r0_ohm.std), 0.0),
        r1_std_ohm=0.0 if fit is None else max(float(fit.r1_ohm.std), 0.0),
        tank_bar=None if tank is None else float(tank.end_bar.value),
        leak_NL_per_min=0.0 if tank is None else max(float(tank.leak_NL_per_min.value), 0.0),
        source=str(log.path), notes=tuple(end.notes))


@dataclass(frozen=True)
class StartDraw:
    """One draw of the start: the charge and the pack's resistances."""

    soc: float
    r0_ohm: float
    r1_ohm: float

    def model(self, m: BatteryModel) -> BatteryModel:
        return m.replace(r0_ohm=self.r0_ohm, r1_ohm=self.r1_ohm)


def draw_starts(st: StartState, m: BatteryModel, n: int, rng: np.random.Generator
                ) -> list[StartDraw]:
    """``n`` draws of the start (normal, the charge cut to 0..1, resistances at 0)."""
    def normal(mean: float, std: float, lo: float, hi: float) -> np.ndarray:
        if std <= 0:
            return np.full(n, mean)
        return np.clip(rng.normal(mean, std, n), lo, hi)

    socs = normal(st.soc, st.soc_std, 0.0, 1.0)
    r0s = normal(m.r0_ohm, st.r0_std_ohm, 0.0, np.inf)
    r1s = normal(m.r1_ohm, st.r1_std_ohm, 0.0, np.inf)
    return [StartDraw(float(a), float(b), float(c)) for a, b, c in zip(socs, r0s, r1s)]


def state_samples(c, dt_s: float, draws: list[StartDraw], m: BatteryModel) -> list:
    """Copies of cycle ``c`` (a :class:`~exolog.analysis.plan.CycleResult` with its
    duty), one a draw of the start, each with its hours to the cut-off per A·h: the
    samples of a plan whose only spread is its start state."""
    socs = np.array([x.soc for x in draws])
    per = np.asarray(time_to_cutoff(m.replace(capacity_Ah=1.0), socs, dt_s, power_W=c.duty_W,
                                    r0_ohm=np.array([x.r0_ohm for x in draws]),
                                    r1_ohm=np.array([x.r1_ohm for x in draws]))) / 3600.0
    return [dataclasses.replace(c, duty_W=None, battery_h_per_Ah=float(h)) for h in per]


def start_from_log(task, log: SessionLog, device: DeviceSettings | None = None,
                   params: DeviceParams | None = None):
    """``task`` (:class:`~exolog.analysis.plan.Task`) starting where ``log`` ended.

    The log's state replaces what the task file states (``battery_soc_start``,
    ``tank_start_bar``); a note says so when the file stated them.
    """
    st = state_from_log(log, device, params)
    stated = [k for k, v in (("battery_soc_start", task.battery_soc_start),
                             ("tank_start_bar", task.tank_start_bar)) if v is not None]
    if stated:
        st = dataclasses.replace(st, notes=st.notes + (
            f"{task.path}: {' and '.join(stated)} replaced by the end state of {log.path}",))
    return dataclasses.replace(task, start_state=st)
