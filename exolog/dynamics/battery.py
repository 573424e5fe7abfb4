"""The battery as an equivalent circuit: open-circuit voltage, R0 and one RC pair.

The pack is the classical Thevenin circuit (the equivalent-circuit model of, for
example, PyBaMM's ``Thevenin`` with one RC element)::

    d soc / dt = -I / (3600 Q)                 Q the capacity, A·h
    d v1 / dt  = (R1 I - v1) / tau1            the polarisation, tau1 = R1 C1
    V          = OCV(soc) - R0 I - v1          the terminal (bus) voltage

with ``I`` the pack current (positive discharging) and ``OCV`` the pack's
open-circuit voltage, piecewise linear between the points of its curve. The device
stops when ``V`` under a current peak falls below its cut-off (the drive's
under-voltage lockout), before the charge is gone, and the sag grows as the
open-circuit voltage falls.

A load that draws a power ``P`` (the drive regulates its motor's power, not its
current) draws ``I = (E - sqrt(E^2 - 4 R0 P)) / (2 R0)`` with ``E = OCV - v1``: the
current grows as the voltage falls.

:func:`discharge` steps the circuit sample by sample (the simulator's battery);
:func:`discharge_curve` and :func:`time_to_cutoff` answer "how long until the
cut-off" for a duty repeated from a state of charge, quasi-statically (below).
Reading R0, the RC pair and the state of charge from a session's ``/exo/power`` is
an analysis of a log: :func:`exolog.analysis.battery.identify_battery`.

A library? PyBaMM's ``Thevenin`` solves the same three equations through CasADi
and a DAE solver, with a lumped thermal model exolog has no data for, at a cost of
seconds a run and a heavy dependency; the forecast needs thousands of
evaluations in milliseconds. The circuit is a few lines of numpy.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from dataclasses import dataclass, replace
from typing import Sequence, overload

import numpy as np

from ..filters import first_order_lag

#: Per-cell open-circuit voltage (rest, 25 °C) against state of charge of the
#: chemistries a device file may name: typical published curves (NMC: 3.0-4.2 V;
#: LiFePO4: the long flat plateau near 3.3 V; lead-acid: a 2 V cell, 1.93-2.12 V).
CELL_OCV: dict[str, tuple[tuple[float, float], ...]] = {
    "nmc": ((0.0, 3.00), (0.05, 3.30), (0.10, 3.45), (0.20, 3.56), (0.30, 3.62),
            (0.40, 3.66), (0.50, 3.71), (0.60, 3.78), (0.70, 3.86), (0.80, 3.95),
            (0.90, 4.06), (1.0, 4.20)),
    "lfp": ((0.0, 2.50), (0.05, 3.00), (0.10, 3.15), (0.20, 3.22), (0.30, 3.25),
            (0.40, 3.27), (0.50, 3.285), (0.60, 3.295), (0.70, 3.305), (0.80, 3.32),
            (0.90, 3.34), (0.95, 3.37), (1.0, 3.60)),
    "lead-acid": ((0.0, 1.93), (0.2, 1.97), (0.4, 2.01), (0.6, 2.05), (0.8, 2.09),
                  (1.0, 2.12)),
}
CHEMISTRIES = tuple(CELL_OCV)
#: How far a real cell's rest voltage strays from its published curve (hysteresis,
#: temperature, ageing), V per cell, one standard deviation: what the voltage can
#: tell about the charge is no better than this.
OCV_STD_V_PER_CELL = 0.010
#: The highest pack voltage a curve may state (the device file's voltage range).
MAX_PACK_V = 1000.0
#: The state-of-charge grid of the quasi-static forecast.
GRID_POINTS = 401


def chemistry_curve(chemistry: str, cells_series: int) -> tuple[tuple[float, float], ...]:
    """The default pack curve: the chemistry's cell curve times the cells in series."""
    return tuple((s, round(v * cells_series, 4)) for s, v in CELL_OCV[chemistry])


def curve_problem(curve: Sequence[Sequence[float]]) -> str | None:
    """What is wrong with an OCV curve (``[[soc, volts], ...]``), or ``None``.

    At least two points; each a pair of finite numbers; state of charge within
    0..1 and strictly ascending, voltage positive and strictly ascending.
    """
    pts = list(curve)
    if len(pts) < 2:
        return "needs at least two [state_of_charge, volts] pairs"
    for i, pt in enumerate(pts):
        if (not isinstance(pt, (list, tuple)) or len(pt) != 2
                or any(isinstance(x, bool) or not isinstance(x, (int, float))
                       or not math.isfinite(x) for x in pt)):
            return f"point {i + 1} is {pt!r}, not a pair [state_of_charge, volts] of numbers"
        if not 0.0 <= pt[0] <= 1.0:
            return f"point {i + 1}'s state of charge {pt[0]!r} is outside 0..1"
        if not 0 < pt[1] <= MAX_PACK_V:
            return (f"point {i + 1}'s voltage {pt[1]!r} is outside its physical range "
                    f"(0, {MAX_PACK_V:g}] V")
    for i in range(1, len(pts)):
        if not pts[i][0] > pts[i - 1][0]:
            return (f"the states of charge are not ascending (point {i + 1}: {pts[i][0]!r} "
                    f"after {pts[i - 1][0]!r}); list the points from empty to full")
        if not pts[i][1] > pts[i - 1][1]:
            return (f"the voltages are not ascending (point {i + 1}: {pts[i][1]!r} V after "
                    f"{pts[i - 1][1]!r} V); the open-circuit voltage rises with the charge")
    return None


@dataclass(frozen=True)
class BatteryModel:
    """A pack: OCV curve, R0, one RC pair, cut-off and capacity (units in the names).

    ``ocv_std_V`` is how well the rest voltage is known against the curve (pack
    level), what the state of charge read from a voltage inherits.
    """

    soc: tuple[float, ...]
    ocv_V: tuple[float, ...]
    capacity_Ah: float
    r0_ohm: float
    r1_ohm: float
    tau1_s: float
    cutoff_V: float
    ocv_std_V: float = OCV_STD_V_PER_CELL * 7

    @classmethod
    def from_device(cls, d, r0_ohm: float | None = None, r1_ohm: float | None = None,
                    tau1_s: float | None = None) -> "BatteryModel":
        """The pack a device file describes (:class:`~exolog.dynamics.device.DeviceSettings`),
        the resistances optionally replaced (by identified values)."""
        curve = d.battery_ocv_curve or chemistry_curve(d.battery_chemistry,
                                                       d.battery_cells_series)
        return cls(soc=tuple(float(p[0]) for p in curve),
                   ocv_V=tuple(float(p[1]) for p in curve),
                   capacity_Ah=float(d.battery_capacity_Ah),
                   r0_ohm=float(d.battery_internal_resistance_ohm if r0_ohm is None
                                else r0_ohm),
                   r1_ohm=float(d.battery_polarisation_resistance_ohm if r1_ohm is None
                                else r1_ohm),
                   tau1_s=float(d.battery_polarisation_time_constant_s if tau1_s is None
                                else tau1_s),
                   cutoff_V=float(d.battery_cutoff_V),
                   ocv_std_V=OCV_STD_V_PER_CELL * d.battery_cells_series)

    def replace(self, **changes) -> "BatteryModel":
        return replace(self, **changes)

    @property
    def full_V(self) -> float:
        return self.ocv_V[-1]

    @overload
    def ocv(self, soc: float) -> float: ...
    @overload
    def ocv(self, soc: np.ndarray) -> np.ndarray: ...

    def ocv(self, soc: np.ndarray | float) -> np.ndarray | float:
        """Open-circuit voltage at ``soc`` (clipped to the curve's ends), V."""
        return np.interp(soc, self.soc, self.ocv_V)

    @overload
    def soc_at(self, ocv_V: float) -> float: ...
    @overload
    def soc_at(self, ocv_V: np.ndarray) -> np.ndarray: ...

    def soc_at(self, ocv_V: np.ndarray | float) -> np.ndarray | float:
        """The state of charge whose open-circuit voltage is ``ocv_V`` (clipped to 0..1)."""
        return np.interp(ocv_V, self.ocv_V, self.soc)

    def slope_V(self, soc: np.ndarray | float) -> np.ndarray:
        """``d OCV / d soc`` at ``soc`` (V per unit of charge), of the curve's segment."""
        s = np.asarray(self.soc)
        v = np.asarray(self.ocv_V)
        k = np.clip(np.searchsorted(s, soc, side="right") - 1, 0, len(s) - 2)
        return (v[k + 1] - v[k]) / (s[k + 1] - s[k])

    def soc_interval(self, ocv_V: float, std_V: float, z: float = 1.0) -> tuple[float, float]:
        """The states of charge of ``ocv_V ∓ z std_V``: on a flat curve, a wide interval."""
        return float(self.soc_at(ocv_V - z * std_V)), float(self.soc_at(ocv_V + z * std_V))


# -- stepping the circuit ----------------------------------------------------------------
@dataclass
class Discharge:
    """A discharge stepped sample by sample (arrays one value a sample)."""

    soc: np.ndarray
    current_A: np.ndarray
    terminal_V: np.ndarray
    polarisation_V: np.ndarray

    def first_below(self, cutoff_V: float) -> int | None:
        """The first sample whose terminal voltage is below ``cutoff_V``, or ``None``."""
        k = np.flatnonzero(self.terminal_V < cutoff_V)
        return int(k[0]) if len(k) else None


def discharge(m: BatteryModel, soc0: float, dt_s: float, *,
              power_W: np.ndarray | None = None, current_A: np.ndarray | None = None,
              v1_V: float = 0.0) -> Discharge:
    """Step the circuit over a load given as power or as current, one sample each ``dt_s``.

    Each sample's load is held over its ``dt_s`` (the sample's terminal voltage is
    the one under that load, before the charge it draws is gone); the RC pair is
    stepped exactly for a held current. A power the pack cannot deliver gives a
    terminal voltage of half the source's (its maximum-power point).
    """
    if (power_W is None) == (current_A is None):
        raise ValueError("give the load as power_W or as current_A")
    load = np.asarray(power_W if power_W is not None else current_A, dtype=np.float64)
    a = math.exp(-dt_s / m.tau1_s) if m.tau1_s > 0 else 0.0
    s, v1 = float(soc0), float(v1_V)
    per_Ah = dt_s / 3600.0 / m.capacity_Ah
    xs, ys = list(m.soc), list(m.ocv_V)
    slopes = [(ys[j + 1] - ys[j]) / (xs[j + 1] - xs[j]) for j in range(len(xs) - 1)]
    last = len(xs) - 2
    by_power = power_W is not None
    r0, r1 = m.r0_ohm, m.r1_ohm
    out_s, out_i, out_v, out_p = [], [], [], []
    lo, hi = xs[0], xs[-1]
    sqrt = math.sqrt
    for x in load.tolist():  # the current depends on the voltage it drives: a recursion
        c = lo if s < lo else (hi if s > hi else s)
        j = bisect_right(xs, c) - 1
        j = 0 if j < 0 else (last if j > last else j)
        e = ys[j] + slopes[j] * (c - xs[j]) - v1
        if not by_power:
            i = x
        elif r0 > 0:
            disc = e * e - 4.0 * r0 * x
            # more than the pack can deliver: the voltage collapses to half the source's
            i = (e - sqrt(disc)) / (2.0 * r0) if disc >= 0 else e / (2.0 * r0)
        else:
            i = x / e
        out_s.append(s)
        out_i.append(i)
        out_v.append(e - r0 * i)
        out_p.append(v1)
        v1 = a * v1 + (1.0 - a) * r1 * i
        s -= i * per_Ah
    soc, cur, vt, pol = (np.array(v, dtype=np.float64) for v in (out_s, out_i, out_v, out_p))
    return Discharge(soc, cur, vt, pol)


# -- the forecast: time until the cut-off under a repeated duty -------------------------------
def _periodic_lowpass(x: np.ndarray, dt_s: float, tau_s: float) -> np.ndarray:
    """``x`` through ``dv/dt = (x - v)/tau`` in its periodic steady state (the duty repeated)."""
    if tau_s <= 0 or len(x) == 0:
        return x.copy()
    a = math.exp(-dt_s / tau_s)
    # the state before each sample from 0, and after the last one
    y = first_order_lag(np.append(x, 0.0), 1.0 - a, 0.0)
    # periodic: the state v0 before the first sample comes back after the last,
    # v0 = a^m v0 + y_end
    am = a ** len(x)
    v0 = y[-1] / (1.0 - am) if am < 1.0 else float(np.mean(x))
    return y[:-1] + v0 * a ** np.arange(len(x))


@dataclass
class DischargeCurve:
    """Time to the cut-off from any state of charge, for one model and one duty.

    Quasi-static: over one repetition of the duty the charge hardly moves, so at each
    state of charge ``s`` on a grid the duty is in its periodic steady state. Its
    polarisation is the RC pair's low-pass of the duty's load, and each sample's
    terminal voltage solves ``V = E(s) - (R0 P_k + R1 L_k) / V`` (``L_k`` the low-passed
    power; a current duty: ``V = E(s) - R0 I_k - R1 L_k``). The cut-off state ``s_cut``
    is where the lowest of them meets the cut-off; the time from ``s`` is
    ``∫_{s_cut}^{s} 3600 Q / Ibar(u) du`` with ``Ibar`` the duty's mean current there.
    The RC pair's transient into the duty (a pack at rest sags less in its first
    minute) is not counted: the forecast is on the safe side by at most ``tau1``.
    """

    soc_grid: np.ndarray
    cum_s: np.ndarray
    soc_cut: float
    mean_current_A: np.ndarray
    min_terminal_V: np.ndarray

    def seconds_from(self, soc0: np.ndarray | float) -> np.ndarray:
        """Seconds until the cut-off from ``soc0`` (0 when already below it)."""
        t0 = np.interp(soc0, self.soc_grid, self.cum_s)
        tc = float(np.interp(self.soc_cut, self.soc_grid, self.cum_s))
        return np.maximum(t0 - tc, 0.0)


def _duty(dt_s: float, power_W, current_A, tau_s: float
          ) -> tuple[np.ndarray, np.ndarray, bool]:
    """The duty's samples, their periodic RC low-pass, and whether they are power."""
    if (power_W is None) == (current_A is None):
        raise ValueError("give the duty as power_W or as current_A")
    x = np.asarray(power_W if power_W is not None else current_A, dtype=np.float64)
    x = x[np.isfinite(x)]
    return x, _periodic_lowpass(x, dt_s, tau_s), power_W is not None


def _curves(m: BatteryModel, x: np.ndarray, lp: np.ndarray, by_power: bool,
            r0: np.ndarray, r1: np.ndarray) -> tuple[np.ndarray, ...]:
    """The discharge curves of ``len(r0)`` packs (``m`` with each R0, R1) under one duty.

    Returns ``(grid, cum_s (D, G), soc_cut (D,), ibar (D, G), vmin (D, G))``.
    """
    s = np.linspace(0.0, 1.0, GRID_POINTS)
    e = m.ocv(s)[None, :]
    r0, r1 = np.atleast_1d(r0)[:, None], np.atleast_1d(r1)[:, None]
    d = len(r0)
    mean = float(np.mean(x)) if len(x) else 0.0
    if mean <= 0:
        inf = np.full((d, len(s)), np.inf)
        return s, inf, np.zeros(d), np.zeros((d, len(s))), np.broadcast_to(e, (d, len(s)))
    # the peak of R0 x + R1 L (R0, R1 >= 0) is among the largest x or the largest L
    k = min(len(x), 256)
    cand = np.unique(np.concatenate([np.argpartition(-x, k - 1)[:k],
                                     np.argpartition(-lp, k - 1)[:k]]))
    peak = np.max(r0 * x[cand][None, :] + r1 * lp[cand][None, :], axis=1)[:, None]
    if by_power:
        disc = e * e - 4.0 * peak
        vmin = np.where(disc >= 0, 0.5 * (e + np.sqrt(np.maximum(disc, 0.0))), 0.0)
        vbar = 0.5 * (e + np.sqrt(np.maximum(e * e - 4.0 * (r0 + r1) * mean, 0.0)))
        ibar = mean / np.maximum(vbar, 1e-9)
    else:
        vmin = e - peak
        ibar = np.full((d, len(s)), mean)
    below = vmin < m.cutoff_V
    cut = np.zeros(d)
    for row in range(d):  # D is small (a forecast's draws): the crossing per row
        bl = np.flatnonzero(below[row])
        if len(bl) == 0:
            continue
        j = int(bl[-1])
        if j >= len(s) - 1:
            cut[row] = 1.0
            continue
        v0, v1 = vmin[row, j] - m.cutoff_V, vmin[row, j + 1] - m.cutoff_V
        cut[row] = s[j] + (s[j + 1] - s[j]) * (-v0) / (v1 - v0) if v1 != v0 else s[j]
    rate = 3600.0 * m.capacity_Ah / np.maximum(ibar, 1e-12)   # seconds per unit of charge
    cum = np.concatenate([np.zeros((d, 1)),
                          np.cumsum(0.5 * (rate[:, 1:] + rate[:, :-1]) * np.diff(s), axis=1)],
                         axis=1)
    return s, cum, cut, ibar, vmin


def discharge_curve(m: BatteryModel, dt_s: float, *, power_W: np.ndarray | None = None,
                    current_A: np.ndarray | None = None) -> DischargeCurve:
    """The :class:`DischargeCurve` of the duty (its samples, ``dt_s`` apart, repeated).

    Give the duty as battery power (W, what the drive, valves and board draw; the
    current then grows as the voltage falls) or as pack current (A).
    """
    x, lp, by_power = _duty(dt_s, power_W, current_A, m.tau1_s)
    s, cum, cut, ibar, vmin = _curves(m, x, lp, by_power, np.array([m.r0_ohm]),
                                      np.array([m.r1_ohm]))
    return DischargeCurve(s, cum[0], float(cut[0]), ibar[0], vmin[0])


def time_to_cutoff(m: BatteryModel, soc0: np.ndarray | float, dt_s: float, *,
                   power_W: np.ndarray | None = None, current_A: np.ndarray | None = None,
                   r0_ohm: np.ndarray | None = None, r1_ohm: np.ndarray | None = None
                   ) -> np.ndarray | float:
    """Seconds from ``soc0`` until the terminal voltage under the duty's peaks first
    falls below the cut-off, the duty (samples ``dt_s`` apart) repeated.

    ``soc0`` may be an array (one answer each); so may ``r0_ohm`` and ``r1_ohm``
    (default: the model's), of the same length, for a forecast's draws. ``inf``
    when the duty draws nothing. See :class:`DischargeCurve`.
    """
    x, lp, by_power = _duty(dt_s, power_W, current_A, m.tau1_s)
    soc = np.atleast_1d(np.asarray(soc0, dtype=np.float64))
    r0 = np.full(len(soc), m.r0_ohm) if r0_ohm is None else np.broadcast_to(r0_ohm, soc.shape)
    r1 = np.full(len(soc), m.r1_ohm) if r1_ohm is None else np.broadcast_to(r1_ohm, soc.shape)
    if r0_ohm is None and r1_ohm is None:   # one curve serves every state of charge
        s, cum, cut, _, _ = _curves(m, x, lp, by_power, r0[:1], r1[:1])
        cum = np.broadcast_to(cum, (len(soc), len(s)))
        cut = np.full(len(soc), cut[0])
    else:
        s, cum, cut, _, _ = _curves(m, x, lp, by_power, np.asarray(r0), np.asarray(r1))
    if not np.isfinite(cum).all():
        out = np.full(len(soc), np.inf)
    else:
        t0 = np.array([np.interp(a, s, c) for a, c in zip(soc, cum)])
        tc = np.array([np.interp(a, s, c) for a, c in zip(cut, cum)])
        out = np.maximum(t0 - tc, 0.0)
    return float(out[0]) if np.ndim(soc0) == 0 else out
