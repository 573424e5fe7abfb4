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
cut-off" for a duty repeated from a state of charge, quasi-statically (below); and
:func:`identify_battery` reads R0, the RC pair and the state of charge from a
session's ``/exo/power``.

A library? PyBaMM's ``Thevenin`` solves the same three equations through CasADi
and a DAE solver, with a lumped thermal model exolog has no data for, at a cost of
seconds a run and a heavy dependency; the forecast needs thousands of
evaluations in milliseconds. The circuit is a few lines of numpy.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from dataclasses import dataclass, replace
from typing import Sequence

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
        """The pack a device file describes (:class:`~exolog.analysis.device.DeviceSettings`),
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

    def ocv(self, soc: np.ndarray | float) -> np.ndarray:
        """Open-circuit voltage at ``soc`` (clipped to the curve's ends), V."""
        return np.interp(soc, self.soc, self.ocv_V)

    def soc_at(self, ocv_V: np.ndarray | float) -> np.ndarray:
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


# -- reading the pack from a session ----------------------------------------------------------
#: Time constants the RC pair is searched over, s (those above a third of the session
#: are left out: a polarisation that never settles is the OCV's drift).
TAU_GRID_S = (2.0, 4.0, 8.0, 15.0, 30.0, 60.0, 120.0, 240.0)
#: The current must vary this much (A, std of its sample-to-sample part) for R0 to be
#: read at all; then the fit must give R0 to a quarter of its value.
MIN_CURRENT_STD_A = 0.002
R0_MAX_REL_STD = 0.25
#: The window at each end of the session the state of charge is read over, s.
SOC_WINDOW_S = 30.0
#: How well the device file's capacity is known (fraction, one std): the counted
#: charge's share of the end state's uncertainty.
CAPACITY_STD_FRACTION = 0.05
#: Above this std (of a state of charge, 0..1) a note says the curve is too flat.
FLAT_STD = 0.06
#: The RC pair's time constant is ranked on every this many samples (10 Hz: 0.4 s).
SEARCH_STRIDE = 4
#: The least identified resistance std, a fraction of its value: a fit's own std
#: counts the noise, not what the circuit misses.
FIT_STD_FLOOR = 0.02
#: The prior's std, a fraction of its value, where the data do not tell.
PRIOR_STD_FRACTION = 0.3


@dataclass
class Estimate:
    """A value with its standard deviation (and where it came from)."""

    value: float
    std: float
    source: str = "identified"

    def to_dict(self, with_source: bool = False) -> dict:
        out = {"value": self.value, "std": self.std}
        if with_source:
            out["source"] = self.source
        return out


@dataclass
class BatteryFit:
    """The pack as a session's ``/exo/power`` shows it."""

    r0_ohm: Estimate
    r1_ohm: Estimate
    tau1_s: float
    soc_start: Estimate
    soc_end: Estimate
    soc_start_voltage: Estimate
    soc_end_voltage: Estimate
    counted_Ah: float
    model: BatteryModel
    residual_rms_V: float
    notes: list[str]

    def to_dict(self) -> dict:
        return {"battery_internal_resistance_ohm": self.r0_ohm.to_dict(True),
                "battery_polarisation_resistance_ohm": self.r1_ohm.to_dict(True),
                "battery_polarisation_time_constant_s": self.tau1_s,
                "state_of_charge": {"start": self.soc_start.to_dict(),
                                    "end": self.soc_end.to_dict()},
                "state_of_charge_from_voltage": {"start": self.soc_start_voltage.to_dict(),
                                                 "end": self.soc_end_voltage.to_dict()},
                "counted_Ah": self.counted_Ah, "voltage_residual_rms_V": self.residual_rms_V}


def _lowpass(x: np.ndarray, a: float) -> np.ndarray:
    """``y[k] = a y[k-1] + (1 - a) x[k]`` from ``y[-1] = 0``: the state after sample ``k``."""
    return first_order_lag(np.append(x, 0.0), 1.0 - a, 0.0)[1:]


def _inflation(resid: np.ndarray) -> float:
    """How much an LS std understates with correlated residuals: ``sqrt((1+r)/(1-r))``."""
    ss = float(resid @ resid)
    if len(resid) < 3 or ss <= 0:
        return 1.0
    r = float(resid[:-1] @ resid[1:]) / ss   # lag-1 autocorrelation (the mean is ~0)
    r = min(max(r, 0.0), 0.998)
    return math.sqrt((1.0 + r) / (1.0 - r))


class _Design:
    """Least squares on fixed columns, for many right-hand sides.

    By the normal equations of the scaled columns (a handful of columns, tens of
    thousands of rows: the cheap way, and well conditioned once scaled); the
    matrix is formed once (column-major: each product runs along a column), each
    ``solve`` is one product.
    """

    def __init__(self, cols: list[np.ndarray]) -> None:
        self.scale = np.array([max(float(np.max(np.abs(c))), 1e-12) for c in cols])
        self.a = np.empty((len(cols[0]), len(cols)), order="F")
        for j, c in enumerate(cols):
            np.divide(c, self.scale[j], out=self.a[:, j])
        self.inv = np.linalg.pinv(self.a.T @ self.a)

    def rss(self, y: np.ndarray) -> float:
        """The residual sum of squares alone: ``y'y - b' A'y``."""
        aty = self.a.T @ y
        return float(y @ y - aty @ (self.inv @ aty))

    def coef(self, y: np.ndarray) -> np.ndarray:
        """The coefficients alone."""
        return (self.inv @ (self.a.T @ y)) / self.scale

    def solve(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Coefficients, their std (residual autocorrelation counted) and the residual."""
        coef = self.inv @ (self.a.T @ y)
        resid = y - self.a @ coef
        s2 = float(resid @ resid) / max(len(y) - self.a.shape[1], 1)
        std = np.sqrt(np.maximum(np.diag(self.inv) * s2, 0.0)) * _inflation(resid)
        return coef / self.scale, std / self.scale, resid


def least_squares(cols: list[np.ndarray], y: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Least squares: coefficients, their std (residual autocorrelation counted), residual."""
    return _Design(cols).solve(y)


class _Circuit:
    """The pack's fit to a session: ``V - OCV(s0 - x) = c0 + c1 x - R0 I - R1 y - c2 a^k``.

    ``x`` is the charge drawn (a fraction of the capacity), so ``OCV(s0 - x)`` is the
    curve along the session; ``c0 + c1 x`` is what the start ``s0`` and the curve are
    off by; ``y`` the current through the RC pair's low-pass; ``a^k`` the polarisation
    the session started with. A time constant of 0: no RC pair.
    """

    def __init__(self, v: np.ndarray, i: np.ndarray, x: np.ndarray, dt: float) -> None:
        self.v, self.i, self.x, self.dt = v, i, x, dt
        self.base = [np.ones_like(x), x, -i]
        self._designs: dict[tuple[float, int], _Design] = {}

    def design(self, tau: float, stride: int = 1) -> _Design:
        key = (tau, stride)
        if key not in self._designs:
            cols = list(self.base)
            if tau > 0:
                a = math.exp(-self.dt / tau)
                cols += [-_lowpass(self.i, a), -a ** np.arange(len(self.i), dtype=float)]
            self._designs[key] = _Design([c[::stride] for c in cols])
        return self._designs[key]

    def search(self, shape: np.ndarray, span_s: float, stride: int) -> float:
        """The time constant with the least residual (0: none), ranked on every
        ``stride``-th sample: grid, then a golden section between its neighbours."""
        y = (self.v - shape)[::stride]
        taus = [tau for tau in TAU_GRID_S if tau <= span_s / 3.0]
        rss = {tau: self.design(tau, stride).rss(y) for tau in [0.0] + taus}
        best = min(rss, key=lambda k: rss[k])
        if best == 0.0:
            return 0.0
        f = lambda lt: _probe_rss(self, math.exp(lt), stride, y)  # noqa: E731
        lo, hi = math.log(best / 2.0), math.log(min(2.0 * best, span_s / 3.0))
        g = (math.sqrt(5.0) - 1.0) / 2.0
        a_, b_ = hi - g * (hi - lo), lo + g * (hi - lo)
        fa, fb = f(a_), f(b_)
        for _ in range(5):
            if fa < fb:
                hi, b_, fb = b_, a_, fa
                a_ = hi - g * (hi - lo)
                fa = f(a_)
            else:
                lo, a_, fa = a_, b_, fb
                b_ = lo + g * (hi - lo)
                fb = f(b_)
        return math.exp(0.5 * (lo + hi))

    def fit(self, tau: float, shape: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.design(tau).solve(self.v - shape)

    def coef(self, tau: float, shape: np.ndarray) -> np.ndarray:
        return self.design(tau).coef(self.v - shape)


def _probe_rss(c: _Circuit, tau: float, stride: int, y: np.ndarray) -> float:
    """The residual of a golden-section probe (its design is not kept)."""
    cols = list(b[::stride] for b in c.base)
    a = math.exp(-c.dt / tau)
    cols += [-_lowpass(c.i, a)[::stride], -a ** np.arange(0, len(c.i), stride, dtype=float)]
    return _Design(cols).rss(y)


def _soc_window(m: BatteryModel, ocv: np.ndarray, x: np.ndarray, x_ref: float, sel: slice,
                extra_std_V: float) -> Estimate:
    """The state of charge at ``x_ref`` read from the corrected voltage over ``sel``."""
    o = ocv[sel]
    socs = m.soc_at(o) + (x[sel] - x_ref)
    value = float(np.clip(np.mean(socs), 0.0, 1.0))
    noise = float(np.std(o)) / math.sqrt(max(len(o), 1))
    std_V = math.sqrt(m.ocv_std_V ** 2 + extra_std_V ** 2 + noise ** 2)
    mid = float(m.ocv(value))
    lo, hi = m.soc_interval(mid, std_V)
    return Estimate(value, max((hi - lo) / 2.0, 1e-4), "voltage")


def _fit_pack(t: np.ndarray, v: np.ndarray, i: np.ndarray, x: np.ndarray, dt: float,
              prior: BatteryModel, w: int, notes: list[str]
              ) -> tuple[Estimate, Estimate, float, np.ndarray, np.ndarray]:
    """R0, R1, the time constant, the polarisation at each sample and the fit's residual."""
    span = float(t[-1] - t[0])
    circuit = _Circuit(v, i, x, dt)
    # the start's charge, refined with the fit: the curve's offset c0 moves it
    s0 = float(np.mean(prior.soc_at(v[:w] + prior.r0_ohm * i[:w]) + x[:w]))

    def settle(tau: float) -> tuple:
        """The fit at a held time constant, the start's charge refined with it."""
        nonlocal s0
        for _ in range(8):
            c0 = float(circuit.coef(tau, prior.ocv(s0 - x))[0])
            s_new = float(prior.soc_at(prior.ocv(s0) + c0))
            if abs(s_new - s0) < 1e-4:
                break
            s0 = s_new
        return circuit.fit(tau, prior.ocv(s0 - x))

    fast = float(np.std(np.diff(i))) / math.sqrt(2.0)   # the current's sample-to-sample part
    tau = 0.0
    coef, std, resid = settle(0.0)   # first without the RC pair: a fair start's charge
    ls_std = std
    if fast >= MIN_CURRENT_STD_A:    # then the time constant searched, the charge again
        tau = circuit.search(prior.ocv(s0 - x), span, SEARCH_STRIDE)
        coef, std, resid = settle(tau)
        ls_std = std.copy()
        if tau > 0:  # what the time constant's own doubt (x1.5 either way) does to them
            shape = prior.ocv(s0 - x)
            up = circuit.coef(min(1.5 * tau, span), shape)
            down = circuit.coef(tau / 1.5, shape)
            std = np.hypot(std, 0.5 * np.abs(up - down))
        # a fit's std understates what it misses (the circuit is a model): at least 2 %
        std[2:4] = np.maximum(std[2:4], FIT_STD_FLOOR * np.abs(coef[2:4]))
    r0 = Estimate(float(coef[2]), float(std[2]))
    if fast < MIN_CURRENT_STD_A or not (r0.value > 0 and r0.std < R0_MAX_REL_STD * r0.value):
        why = ("the current hardly varies" if fast < MIN_CURRENT_STD_A
               else f"the fit gave {r0.value:.3g} ± {r0.std:.2g} ohm")
        notes.append(f"battery resistance: the device file's prior ({prior.r0_ohm:g} ohm): "
                     f"{why}")
        r0 = Estimate(prior.r0_ohm, PRIOR_STD_FRACTION * prior.r0_ohm, "prior")
    # the data show the RC pair when its polarisation stands out of the noise (the fit's
    # own std); how large R1 is depends on the time constant too (the wider std)
    if tau > 0 and coef[3] > 0 and coef[3] > 3.0 * ls_std[3]:
        a = math.exp(-dt / tau)
        v1 = coef[3] * _lowpass(i, a) + coef[4] * a ** np.arange(len(i))
        return r0, Estimate(float(coef[3]), float(std[3])), tau, v1, resid
    r1 = Estimate(prior.r1_ohm, PRIOR_STD_FRACTION * prior.r1_ohm, "prior")
    return r0, r1, prior.tau1_s, r1.value * _lowpass(i, math.exp(-dt / prior.tau1_s)), resid


def _read_charge(m: BatteryModel, ocv: np.ndarray, i: np.ndarray, v1: np.ndarray,
                 x: np.ndarray, w: int, r0: Estimate, r1: Estimate, q_Ah: float,
                 notes: list[str]) -> tuple[Estimate, Estimate, Estimate, Estimate]:
    """The charge at each end by voltage, and both tied by the charge counted."""
    n = len(ocv)
    head, tail = slice(0, w), slice(n - w, n)

    def sag_std(sl: slice) -> float:
        return math.hypot(float(np.mean(i[sl])) * r0.std,
                          float(np.mean(v1[sl])) * r1.std / max(r1.value, 1e-9))

    s_a = _soc_window(m, ocv, x, 0.0, head, sag_std(head))
    s_b = _soc_window(m, ocv, x, float(x[-1]), tail, sag_std(tail))
    drawn = float(x[-1])
    d_std = CAPACITY_STD_FRACTION * drawn
    # the two readings of the start: the voltage at the start, and the end's plus the charge
    b_start = Estimate(s_b.value + drawn, math.hypot(s_b.std, d_std))
    wa, wb = 1.0 / s_a.std ** 2, 1.0 / b_start.std ** 2
    start = (wa * s_a.value + wb * b_start.value) / (wa + wb)
    # the curve's own error is common to both readings: no credit for averaging it
    start_std = (wa * s_a.std + wb * b_start.std) / (wa + wb)
    if abs(s_a.value - b_start.value) > 3.0 * math.hypot(s_a.std, b_start.std):
        notes.append(f"state of charge: the voltage says {s_a.value:.2f} at the start and "
                     f"{s_b.value:.2f} at the end, {drawn:.3f} apart by the charge counted "
                     f"({q_Ah:.3f} A·h of {m.capacity_Ah:g}): the capacity or the OCV "
                     "curve in the device file is off")
    how = "voltage and counted charge"
    s_start = Estimate(float(np.clip(start, 0.0, 1.0)), start_std, how)
    s_end = Estimate(float(np.clip(start - drawn, 0.0, 1.0)), math.hypot(start_std, d_std), how)
    if s_end.std > FLAT_STD:
        slope = float(m.slope_V(s_end.value))
        notes.append(f"state of charge: the OCV curve is flat here ({1e3 * slope / 100:.1f} mV "
                     f"per % of charge at {s_end.value:.2f}): the voltage reads the charge "
                     f"only to ±{s_end.std:.2f}")
    return s_a, s_b, s_start, s_end


def identify_battery(t_s: np.ndarray, bus_V: np.ndarray, pack_A: np.ndarray,
                     prior: BatteryModel) -> BatteryFit | None:
    """R0, the RC pair and the state of charge at the start and end, from a session.

    Parameters
    ----------
    t_s, bus_V, pack_A : the power topic's samples: time, terminal voltage and the
        pack's current (each the mean over the period before it), finite ones only
        are used.
    prior : the device's pack (curve, capacity, the resistances' prior, cut-off).

    Returns ``None`` when fewer than 50 samples are usable. R0 is read when the
    current varies enough (else the prior, its std 30 %); the RC pair where the fit
    shows it (its resistance above three stds), else the prior. The state of charge
    at each end is read from the voltage corrected for both (over 30 s) and the two
    are tied by the charge counted between them; its std is the curve's: a volt of
    doubt is a wide interval where the curve is flat.
    """
    ok = np.isfinite(t_s) & np.isfinite(bus_V) & np.isfinite(pack_A)
    t, v, i = (np.asarray(a, dtype=np.float64)[ok] for a in (t_s, bus_V, pack_A))
    if len(t) < 50:
        return None
    dts = np.diff(t)
    dt = float(np.median(dts))
    if not dt > 0:
        return None
    notes: list[str] = []
    per = np.concatenate([[dt], np.clip(dts, 0.0, 10.0 * dt)])
    q_Ah = np.cumsum(i * per) / 3600.0
    x = q_Ah / prior.capacity_Ah
    w = max(5, min(int(round(SOC_WINDOW_S / dt)), len(t) // 4))
    r0, r1, tau1, v1, resid = _fit_pack(t, v, i, x, dt, prior, w, notes)
    m = prior.replace(r0_ohm=r0.value, r1_ohm=r1.value, tau1_s=tau1)
    s_a, s_b, s_start, s_end = _read_charge(m, v + r0.value * i + v1, i, v1, x, w, r0, r1,
                                            float(q_Ah[-1]), notes)
    return BatteryFit(r0_ohm=r0, r1_ohm=r1, tau1_s=tau1, soc_start=s_start, soc_end=s_end,
                      soc_start_voltage=s_a, soc_end_voltage=s_b, counted_Ah=float(q_Ah[-1]),
                      model=m, residual_rms_V=float(np.sqrt(np.mean(resid ** 2))), notes=notes)
