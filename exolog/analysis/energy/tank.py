"""The tank check: the logged tank pressure's drop against the muscles' air.

Where ``/exo/power`` has the tank pressure, its drop (isothermal,
``n V_tank Δp / p_atm``) is compared with the muscles' air; a sudden rise of
more than 0.5 bar is a tank swap, and the drop is summed over the stretches
between swaps. The muscles' air is the part their pressure rises draw plus the
part their volume growth draws; the same air is also summed at a range of
growths (``V_max / V_rest`` of :data:`GROWTH_CURVE`), and the tank's drop read on
that curve says which volume at full contraction would make the two agree.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ...dynamics.device import DeviceSettings
from ...io import SessionLog

__all__ = ["TANK_SWAP_BAR", "GROWTH_CURVE", "TankCheck", "TankWindows", "tank_windows",
           "tank_check", "session_tank_check"]


#: A tank pressure rise larger than this (bar, within 1 s) is a tank swap.
TANK_SWAP_BAR = 0.5
#: Volume growths (V_max / V_rest) the tank check sums the muscles' air at.
GROWTH_CURVE = (1.0, 1.2, 1.4, 1.6, 1.8, 2.0, 2.5, 3.0, 4.0)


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
    for j in jumps.tolist():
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


def session_tank_check(log: SessionLog, d: DeviceSettings, air: np.ndarray,
                       windows: TankWindows | None, curve: list[tuple[float, float]],
                       has_p: bool, warnings: list[str],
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
