"""What the device must carry to last a shift: ``exolog plan TASK --shift-h H``.

The plan simulates the task's cycle once per parameter sample; neither the battery's
capacity nor the number of tanks changes what a cycle draws, only how long the
stores last. So the sizing projects the same samples onto other stores with the
plan's own projection (which :func:`exolog.analysis.plan.run_plan` passes in), and
reads the same percentile:

1. the tanks: the fewest of the device's tanks (its volume, its start pressure)
   whose air lasts the shift at P10 (the 10th percentile over the samples);
2. the battery: with those tanks, the smallest capacity, in steps of
   :data:`BATTERY_STEP_AH`, whose operating time (the smaller of battery and air,
   sample by sample) lasts the shift at P10.

Both searches bisect: a larger store never lasts less. The result lasts the shift
in a second plan with those sizes, and one size smaller (a tank fewer or a step of
capacity less) does not. Without an ``[uncertainty]`` table there is one run, and
its operating time stands for every percentile.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable

import numpy as np

from ..errors import UsageError
from ..model.limits import DEVICE as DEVICE_RANGES
from ..dynamics.device import DeviceSettings
from .draws import percentiles

if TYPE_CHECKING:
    from .plan import ControllerPlan, Task

#: Battery capacities are searched in steps of this (a pack's capacities come in
#: steps of a cell's; a tenth of an A·h is finer than any).
BATTERY_STEP_AH = 0.1
#: The percentile a store must last the shift at.
PERCENTILE = 10
#: The longest shift ``--shift-h`` takes (six weeks, as a task's duration).
MAX_SHIFT_H = 1000.0


@dataclass
class Sizing:
    """The smallest stores that last ``shift_h`` at P10 (``None``: none can)."""

    shift_h: float
    battery_capacity_Ah: float | None
    tank_count: int | None
    operating_h_p10: float | None
    battery_h_p10: float | None
    air_h_p10: float | None
    note: str | None = None

    def to_dict(self) -> dict:
        return {"shift_h": self.shift_h, "percentile": PERCENTILE,
                "battery_capacity_Ah": self.battery_capacity_Ah,
                "tank_count": self.tank_count, "battery_step_Ah": BATTERY_STEP_AH,
                "operating_h_p10": self.operating_h_p10,
                "battery_h_p10": self.battery_h_p10, "air_h_p10": self.air_h_p10,
                "note": self.note}


#: The plan's projection of one cycle onto a device's stores: ``project(device, task,
#: cycle, min_supply_bar, min_supply_source)`` -> its autonomy (hours of each store).
Projection = Callable[[DeviceSettings, "Task", Any, float, str], Any]


def p10(run: "ControllerPlan", task: "Task", d: DeviceSettings, key: str,
        project: Projection) -> float:
    """The plan's P10 of ``key`` (``operating_h``, ``battery_h``, ``air_h``) on device ``d``.

    ``project`` is the plan's own projection, so the percentile is the plan's.
    """
    def hours(c: object, ms: float, src: str) -> float:
        v = getattr(project(d, task, c, ms, src), key)
        return math.inf if v is None else v

    if not run.sample_cycles:
        return hours(run.cycle, run.autonomy.min_supply_bar, run.autonomy.min_supply_source)
    vals = np.array([hours(*s) for s in run.sample_cycles], dtype=np.float64)
    return float(percentiles(vals, (PERCENTILE,))[0])


def _smallest(lasts: Callable[[int], bool], lo: int, hi: int) -> int | None:
    """The smallest ``k`` in ``[lo, hi]`` with ``lasts(k)`` (monotone), or ``None``."""
    if not lasts(hi):
        return None
    while lo < hi:
        mid = (lo + hi) // 2
        if lasts(mid):
            hi = mid
        else:
            lo = mid + 1
    return lo


def size_for_shift(run: "ControllerPlan", task: "Task", d: DeviceSettings,
                   shift_h: float, project: Projection) -> Sizing:
    """The fewest tanks, then the smallest battery, that last ``shift_h`` at P10.

    Parameters
    ----------
    run : one controller's plan, with its parameter samples' cycles.
    task : the planned task.
    d : the device the plan ran with (its tank volume and start pressure, its battery).
    shift_h : the shift, hours.
    project : the plan's projection of a cycle onto a device (:data:`Projection`).
    """
    if not (math.isfinite(shift_h) and 0 < shift_h <= MAX_SHIFT_H):
        raise UsageError(f"--shift-h must be a number of hours above 0 and up to "
                         f"{MAX_SHIFT_H:g}, got {shift_h:g}")
    def hours(dev: DeviceSettings, key: str) -> float:
        return p10(run, task, dev, key, project)

    tanks = DEVICE_RANGES["tank_count"]
    n = _smallest(lambda k: hours(d.replace(tank_count=k), "air_h") >= shift_h,
                  int(tanks.lo), int(tanks.hi))
    if n is None:
        return Sizing(shift_h, None, None, None, None, None,
                      f"even {int(tanks.hi)} tanks of {d.tank_volume_L:g} L at "
                      f"{d.tank_start_pressure_bar:g} bar do not last {shift_h:g} h; "
                      "larger tanks or a higher pressure are needed")
    top = int(round(DEVICE_RANGES["battery_capacity_Ah"].hi / BATTERY_STEP_AH))

    def sized(k: int) -> DeviceSettings:
        return d.replace(tank_count=n, battery_capacity_Ah=round(k * BATTERY_STEP_AH, 10))

    k = _smallest(lambda k: hours(sized(k), "operating_h") >= shift_h, 1, top)
    if k is None:
        return Sizing(shift_h, None, n, None, None, hours(sized(top), "air_h"),
                      f"even a {top * BATTERY_STEP_AH:g} A·h battery does not last "
                      f"{shift_h:g} h")
    best = sized(k)
    return Sizing(shift_h, best.battery_capacity_Ah, n,
                  hours(best, "operating_h"), hours(best, "battery_h"), hours(best, "air_h"))
