"""The pack read from a session: R0, the RC pair and the state of charge.

:func:`identify_battery` fits the equivalent circuit of :mod:`exolog.dynamics.battery`
to a session's ``/exo/power`` (bus voltage and pack current): R0 and the RC pair by
least squares, the state of charge at the start and the end from the voltage
corrected for them, tied together by the charge counted in between.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..dynamics.battery import BatteryModel
from ..filters import first_order_lag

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

    def to_dict(self, with_source: bool = False) -> dict[str, Any]:
        out: dict[str, Any] = {"value": self.value, "std": self.std}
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
