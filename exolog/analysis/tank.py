"""The tank as a session leaves it: its pressure at the end, its leak, the air left.

The tank's drop in normal litres, ``n V_tank (p_0 - p(t)) / p_atm`` (gauge pressures,
isothermal), is the muscles' air plus a leak upstream of them (a fitting, the
regulator). With the muscles' air counted up to each tank sample (``A(t)``, from
whatever air model :mod:`exolog.analysis.energy` uses), the leak is the slope of
``drop(t) - A(t) = c + leak * t``, a least-squares line whose std counts the
residual's autocorrelation; the muscles' air estimate itself is taken as known to
``MUSCLE_AIR_STD_FRACTION``, and that share of its rate enters the leak's std. Only the
stretch after the last tank swap (a rise of more than 0.5 bar) is used: it is the
tank the device ends with.

The air left is ``n V_tank (p_end - p_min) / p_atm`` NL, drawn at the muscles' rate
plus the leak.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .battery import Estimate, least_squares

#: How well the muscles' air estimate is known (fraction, one std).
MUSCLE_AIR_STD_FRACTION = 0.10
#: A rise of the tank pressure by more than this (bar) between samples is a swap.
SWAP_BAR = 0.5
#: A leak estimate within this many stds of zero is called none.
LEAK_SIGNIFICANCE = 2.0
#: Below this draw of the muscles (NL/min) a tank that drops less says nothing.
MIN_RATE_NL_PER_MIN = 0.05


@dataclass
class TankState:
    """The tank at the end of a session and the leak it shows."""

    end_bar: Estimate
    leak_NL_per_min: Estimate
    muscles_NL_per_min: float
    span_s: float
    notes: list[str]

    def to_dict(self) -> dict:
        return {"tank_pressure_bar": self.end_bar.value,
                "tank_pressure_std_bar": self.end_bar.std,
                "leak_NL_per_min": self.leak_NL_per_min.to_dict(),
                "muscles_NL_per_min": self.muscles_NL_per_min, "tank_span_s": self.span_s}


def tank_state(t_s: np.ndarray, tank_bar: np.ndarray, muscles_cum_NL: np.ndarray, d
               ) -> TankState | None:
    """The tank's end pressure and leak from its samples (see the module docstring).

    Parameters
    ----------
    t_s, tank_bar : the tank's pressure samples (gauge), NaN ones left out.
    muscles_cum_NL : the muscles' air drawn up to each of those samples, NL.
    d : the device (:class:`~exolog.dynamics.device.DeviceSettings`): tanks, ``p_atm``.

    Returns ``None`` with fewer than 10 usable samples.
    """
    t, p, a = (np.asarray(x, dtype=np.float64) for x in (t_s, tank_bar, muscles_cum_NL))
    ok = np.isfinite(t) & np.isfinite(p) & np.isfinite(a)
    t, p, a = t[ok], p[ok], a[ok]
    notes: list[str] = []
    if len(p) >= 2:
        swaps = np.flatnonzero(np.diff(p) > SWAP_BAR)
        if len(swaps):
            k = int(swaps[-1]) + 1
            t, p, a = t[k:], p[k:], a[k:]
            notes.append(f"tank: swapped {len(swaps)} time(s); the leak is read after the "
                         "last swap")
    if len(p) < 10:
        return None
    nv = d.tank_count * d.tank_volume_L / d.p_atm_bar   # NL per bar
    drop = nv * (p[0] - p)
    y = drop - (a - a[0])
    tt = t - t[0]
    coef, std, resid = least_squares([np.ones_like(tt), tt], y)
    span = float(tt[-1])
    muscles_rate = float(a[-1] - a[0]) / span * 60.0 if span > 0 else 0.0
    leak = coef[1] * 60.0
    leak_std = math.hypot(std[1] * 60.0, MUSCLE_AIR_STD_FRACTION * muscles_rate)
    if leak < 0:
        if leak < -LEAK_SIGNIFICANCE * leak_std and -leak > 0.1 * muscles_rate \
                and muscles_rate > MIN_RATE_NL_PER_MIN:
            notes.append(f"tank: the muscles' air ({muscles_rate:.3f} NL/min) is more than "
                         f"the tank's drop shows ({muscles_rate + leak:.3f} NL/min): wrong "
                         "muscle or tank volumes in the device file?")
        leak = 0.0
    # the end pressure from the line, not from the last (noisy) sample
    end_drop = coef[0] + coef[1] * span + (a[-1] - a[0])
    end_bar = float(p[0] - end_drop / nv)
    end_std = float(np.std(resid)) / nv / math.sqrt(max(min(len(p), 50), 1)) + std[0] / nv
    return TankState(end_bar=Estimate(end_bar, end_std, "tank pressure"),
                     leak_NL_per_min=Estimate(float(leak), float(leak_std), "tank drop less "
                                              "the muscles' air"),
                     muscles_NL_per_min=muscles_rate, span_s=span, notes=notes)


def air_hours(d, end_bar: np.ndarray | float, min_supply_bar: float,
              draw_NL_per_min: np.ndarray | float) -> np.ndarray:
    """Hours of air from ``end_bar`` down to ``min_supply_bar`` at ``draw_NL_per_min``.

    ``n V_tank (p_end - p_min) / p_atm`` NL at the draw; 0 when the tank is already
    at or below the minimum, ``inf`` when nothing is drawn.
    """
    nl = d.tank_count * d.tank_volume_L * np.maximum(np.asarray(end_bar) - min_supply_bar,
                                                     0.0) / d.p_atm_bar
    rate = np.asarray(draw_NL_per_min, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(rate > 0, nl / np.maximum(rate, 1e-300) / 60.0,
                        np.where(nl > 0, np.inf, 0.0))
