"""The tank as a session leaves it: its pressure at the end, its leak, the air left.

The leak (:func:`leak_estimate`, the one estimate of it: the time left, the fleet's
row and the report's column across sessions all take it from here)
    The tank's drop in normal litres, ``n V_tank (p_0 - p(t)) / p_atm`` (gauge
    pressures, isothermal), is the muscles' air plus a leak upstream of them (a
    fitting, the regulator). With the muscles' air counted up to each tank sample
    (``A(t)``, from the air model of :mod:`exolog.analysis.energy`), the leak is the
    slope of ``drop(t) - A(t) = c_k + leak * t``: one least-squares line over the whole
    session with one intercept ``c_k`` for each stretch between tank swaps (a rise of
    more than :data:`TANK_STEP_BAR` from one sample to the next starts a stretch). The
    leak is the device's, not a tank's, so every stretch counts: a session with swaps
    reads it over all its minutes, not only over its last tank's.

    Its std has two parts in quadrature. The tank's samples' part is a delete-one-block
    jackknife over :data:`LEAK_BLOCKS` contiguous blocks, which holds whatever the
    residuals' correlation in time is (the sensor's noise is white, the air model's
    error is not). The muscles' air part is :data:`AIR_ESTIMATE_REL_STD` of their air
    rate: the air model's error in one session is mostly a bias of its rate (of a
    percent or so), a straight line in time that the leak's slope takes up whole and
    no residual shows. Against the simulator's truth (``leak_NL_per_min``) over 40
    seeds each, the per-session error of the muscles' air is 1.7 % (std) on 34 s
    lifts, 1.2 % on 90 s and 0.9 % on 120 s lifts, 0.6 % on 60 s joystick sessions;
    the constant is the short lifts', which the fleet's sessions are. The leak is not
    clipped at zero: a trend over sessions needs its errors unbiased, and a tank that
    drops significantly less than the muscles draw is said in a note instead.

The end pressure (:func:`tank_state`)
    From the last stretch alone, the tank the device ends with: the end of a straight
    line through that stretch's ``drop(t) - A(t)``, plus ``A``.

The air left is ``n V_tank (p_end - p_min) / p_atm`` NL, drawn at the muscles' rate
plus the leak.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..io import SessionLog
from .battery import Estimate, least_squares

#: How well the muscles' air estimate is known: one std of its rate, as a fraction
#: (the module docstring says how it was measured).
AIR_ESTIMATE_REL_STD = 0.015
#: A rise of the tank pressure by more than this (bar) from one sample to the next
#: starts a new stretch (a tank swap); 17 stds of the difference of two samples of a
#: 3 mbar sensor, and a missed swap would bias the leak where a false one costs little.
TANK_STEP_BAR = 0.05
#: Contiguous blocks of the leak's jackknife; a leak needs twice as many samples.
LEAK_BLOCKS = 10
#: A leak estimate this many stds below zero is called out in a note.
LEAK_SIGNIFICANCE = 2.0
#: Below this draw of the muscles (NL/min) a tank that drops less says nothing.
MIN_RATE_NL_PER_MIN = 0.05


def leak_text(value_NL_per_min: float, std_NL_per_min: float) -> str:
    """The leak as a reader takes it: "leak 0.56 ± 0.27 NL/min", or, when the estimate is
    within :data:`LEAK_SIGNIFICANCE` stds of zero (it may then be slightly negative, as an
    unbiased estimate is), "no leak seen (-0.03 ± 0.05 NL/min)"."""
    shown = f"{value_NL_per_min:.2f} ± {std_NL_per_min:.2f} NL/min"
    if abs(value_NL_per_min) <= LEAK_SIGNIFICANCE * std_NL_per_min:
        return f"no leak seen ({shown})"
    return f"leak {shown}"


@dataclass
class Leak:
    """The leak upstream of the muscles (NL/min) and what it was read from."""

    leak_NL_per_min: Estimate
    #: The part of the leak's std that the tank's samples give (the jackknife's).
    samples_std_NL_per_min: float
    #: The muscles' air rate over the session's tank samples (NL/min).
    muscles_NL_per_min: float
    #: The stretches between tank swaps (one more than the swaps).
    stretches: int


@dataclass
class TankState:
    """The tank at the end of a session and the leak it shows."""

    end_bar: Estimate
    leak_NL_per_min: Estimate
    muscles_NL_per_min: float
    span_s: float
    notes: list[str]
    #: The part of the leak's std that the tank's samples give (the rest is the air's).
    leak_samples_std_NL_per_min: float = 0.0

    def to_dict(self) -> dict:
        return {"tank_pressure_bar": self.end_bar.value,
                "tank_pressure_std_bar": self.end_bar.std,
                "leak_NL_per_min": self.leak_NL_per_min.to_dict(),
                "muscles_NL_per_min": self.muscles_NL_per_min, "tank_span_s": self.span_s}


def _usable(t_s: np.ndarray, tank_bar: np.ndarray, muscles_cum_NL: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t, p, a = (np.asarray(x, dtype=np.float64) for x in (t_s, tank_bar, muscles_cum_NL))
    ok = np.isfinite(t) & np.isfinite(p) & np.isfinite(a)
    return t[ok], p[ok], a[ok]


def stretch_labels(tank_bar: np.ndarray) -> np.ndarray:
    """Each sample's stretch, 0, 1, …: a rise of more than :data:`TANK_STEP_BAR` starts one."""
    p = np.asarray(tank_bar, dtype=np.float64)
    return np.concatenate([[0], np.cumsum(np.diff(p) > TANK_STEP_BAR)]).astype(np.int64)


def _slope(sums: np.ndarray) -> float:
    """The common slope of lines with one intercept per stretch, from per-stretch sums.

    ``sums[k] = (n, Σt, Σy, Σt², Σty)`` of stretch ``k`` (Frisch-Waugh: each stretch's
    mean taken out).
    """
    n, st, sy, stt, sty = sums.T
    has = n > 0
    nn = np.where(has, n, 1.0)
    sxx = float(np.sum(np.where(has, stt - st * st / nn, 0.0)))
    sxy = float(np.sum(np.where(has, sty - st * sy / nn, 0.0)))
    return sxy / sxx if sxx > 0 else math.nan


def leak_estimate(t_s: np.ndarray, tank_bar: np.ndarray, muscles_cum_NL: np.ndarray, d
                  ) -> Leak | None:
    """The leak upstream of the muscles from the tank's samples (see the module docstring).

    Parameters
    ----------
    t_s, tank_bar : the tank's pressure samples (gauge); NaN ones are left out.
    muscles_cum_NL : the muscles' air drawn up to each of those samples, NL.
    d : the device (:class:`~exolog.dynamics.device.DeviceSettings`): tanks, ``p_atm``.

    Returns ``None`` with fewer than ``2 LEAK_BLOCKS`` usable samples or no time span.
    """
    t, p, a = _usable(t_s, tank_bar, muscles_cum_NL)
    if len(p) < 2 * LEAK_BLOCKS or not t[-1] > t[0]:
        return None
    nv = d.tank_count * d.tank_volume_L / d.p_atm_bar   # NL per bar
    y = nv * (p[0] - p) - (a - a[0])
    tm = (t - t[0]) / 60.0
    lab = stretch_labels(p)
    blocks = np.repeat(np.arange(LEAK_BLOCKS), [len(b) for b in np.array_split(tm, LEAK_BLOCKS)])
    # the sums of every (block, stretch) cell: the fit and each jackknife fit from them
    k = lab.max() + 1
    cell = blocks * k + lab
    sums = np.stack([np.bincount(cell, w, minlength=LEAK_BLOCKS * k)
                     for w in (np.ones_like(tm), tm, y, tm * tm, tm * y)], axis=-1
                    ).reshape(LEAK_BLOCKS, k, 5)
    total = sums.sum(axis=0)
    leak = _slope(total)
    jack = np.array([_slope(total - sums[b]) for b in range(LEAK_BLOCKS)])
    jack = jack[np.isfinite(jack)]
    m = len(jack)
    samples_var = (m - 1) / m * float(np.sum((jack - jack.mean()) ** 2)) if m > 1 else 0.0
    muscles = float(a[-1] - a[0]) / float(tm[-1])
    std = math.sqrt(samples_var + (AIR_ESTIMATE_REL_STD * muscles) ** 2)
    return Leak(Estimate(float(leak), std, "tank drop less the muscles' air"),
                math.sqrt(samples_var), muscles, int(k))


def tank_state(t_s: np.ndarray, tank_bar: np.ndarray, muscles_cum_NL: np.ndarray, d
               ) -> TankState | None:
    """The tank's end pressure (its last stretch) and the leak (:func:`leak_estimate`).

    Parameters as :func:`leak_estimate`'s. Returns ``None`` where it does, or with fewer
    than 10 samples in the last stretch.
    """
    est = leak_estimate(t_s, tank_bar, muscles_cum_NL, d)
    if est is None:
        return None
    t, p, a = _usable(t_s, tank_bar, muscles_cum_NL)
    notes: list[str] = []
    last = stretch_labels(p) == est.stretches - 1
    rises = np.diff(p) > TANK_STEP_BAR
    swaps = int(np.sum(rises[1:] & ~rises[:-1]) + rises[:1].sum())   # a run of rises is one
    if swaps:
        notes.append(f"tank: swapped {swaps} time(s); the leak is read over every tank, "
                     "the pressure from the last")
    if last.sum() < 10:
        return None
    t, p, a = t[last], p[last], a[last]
    nv = d.tank_count * d.tank_volume_L / d.p_atm_bar   # NL per bar
    y = nv * (p[0] - p) - (a - a[0])
    tt = t - t[0]
    coef, std, resid = least_squares([np.ones_like(tt), tt], y)
    span = float(tt[-1])
    leak, muscles = est.leak_NL_per_min, est.muscles_NL_per_min
    if leak.value < -LEAK_SIGNIFICANCE * leak.std and -leak.value > 0.1 * muscles \
            and muscles > MIN_RATE_NL_PER_MIN:
        notes.append(f"tank: the muscles' air ({muscles:.3f} NL/min) is more than the "
                     f"tank's drop shows ({muscles + leak.value:.3f} NL/min): wrong muscle "
                     "or tank volumes in the device file?")
    # the end pressure from the line, not from the last (noisy) sample
    end_drop = coef[0] + coef[1] * span + (a[-1] - a[0])
    end_bar = float(p[0] - end_drop / nv)
    end_std = float(np.std(resid)) / nv / math.sqrt(max(min(len(p), 50), 1)) + std[0] / nv
    return TankState(end_bar=Estimate(end_bar, end_std, "tank pressure"),
                     leak_NL_per_min=leak, muscles_NL_per_min=muscles, span_s=span,
                     notes=notes, leak_samples_std_NL_per_min=est.samples_std_NL_per_min)


def cumulative_at(per_tick: np.ndarray, ts: float, t_s: np.ndarray) -> np.ndarray:
    """The sum of a per-tick quantity up to each of ``t_s`` (tick ``k`` ends at ``(k+1) ts``)."""
    c = np.concatenate([[0.0], np.cumsum(np.nan_to_num(per_tick))])
    return np.interp(t_s, np.arange(len(c)) * ts, c)


def session_tank_state(log: SessionLog, air_NL_per_tick: np.ndarray, d) -> TankState | None:
    """:func:`tank_state` of a log's ``/exo/power`` tank pressure; ``None`` without one.

    ``air_NL_per_tick`` is the muscles' air each controller tick (both muscles, NL).
    """
    pr = log.power_raw
    if pr is None or "tank_pressure_bar" not in pr:
        return None
    t = np.asarray(pr["t_s"], dtype=np.float64)
    return tank_state(t, pr["tank_pressure_bar"],
                      cumulative_at(air_NL_per_tick, log.sample_time_s, t), d)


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
