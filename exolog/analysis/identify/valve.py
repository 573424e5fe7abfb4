"""The valve: lag time constant and dead time from commanded against measured pressure.

The valve model (``docs/model.md``, with a dead time): the pressure follows its
command ``pc = clip(u / k_nom, 0, p_supply)``, held over each tick and delayed by
``d`` whole ticks, through a first-order lag,

    p(k+1) = pc(k - d) + (p(k) - pc(k - d)) e,    e = exp(-ts / tau_p),

where ``p(k)`` is the sample at tick ``k``, taken before that tick's command acts.
:func:`estimate_valve` is the one estimate of ``d`` and ``tau_p`` every stage uses
(identification fixes ``d`` from it before DIDIM refines ``tau_p``; energy's
pressure model can take both).

Method: for each candidate ``d`` the equation above is linear in ``e``, so one
closed-form least squares per ``d`` over every sample gives ``e`` (a start for the
lag). Each ``d``'s ``tau_p`` is then refined by output error (the pressure simulated
from the commands alone), on at most :data:`REFINE_S` seconds of data, which removes
the bias that the measured pressure's noise gives the equation error: on weakly
excited muscles (steps of 0.06 bar against 0.01 bar of noise) the equation error
preferred one tick too many and a lag a third short. The dead time is decided on the
output error, by a test at the noise level: the smallest ``d`` whose residual sum of
squares is within ``ln(N) sigma^2`` of the least (``sigma^2`` the sensor noise, from
the residual's tick-to-tick differences; ``ln N`` is the information criterion's
price of one parameter), so zero is kept unless the data show a delay.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ...filters import first_order_lag, lag_gain
from .data import runs
from .names import MAX_DEAD_TICKS

#: Seconds of data (the start of each series) the output-error refinement uses.
REFINE_S = 120.0


@dataclass(frozen=True)
class ValveEstimate:
    """Valve lag and dead time estimated from commanded against measured pressure."""

    time_constant_s: float
    dead_time_ticks: int
    dead_time_s: float
    rms_bar: float
    samples: int
    #: Residual RMS of the equation error for each dead time tried (0, 1, ... ticks).
    rms_by_dead_time_bar: tuple[float, ...]

    def to_dict(self) -> dict[str, object]:
        return {"time_constant_s": self.time_constant_s,
                "dead_time_ticks": self.dead_time_ticks, "dead_time_s": self.dead_time_s,
                "rms_bar": self.rms_bar, "samples": self.samples,
                "rms_by_dead_time_bar": list(self.rms_by_dead_time_bar)}


def valve_response(pc: np.ndarray, tau_s: float, ts: float, p0: float, dead_ticks: int = 0
                   ) -> np.ndarray:
    """Pressure of the valve model driven by ``pc`` from ``p0`` (see the module docstring)."""
    return first_order_lag(pc, lag_gain(tau_s, ts), p0, dead_ticks)


def estimate_valve(series: list[tuple[np.ndarray, np.ndarray]], ts: float,
                   max_dead_ticks: int = MAX_DEAD_TICKS) -> ValveEstimate | None:
    """Estimate ``tau_p`` and the dead time from ``[(p_measured, p_command), ...]``.

    Each pair is one muscle of one log, per tick, NaN at gaps. Returns ``None`` when
    no pair has a command that moves (nothing to estimate from).
    """
    sums = np.zeros((max_dead_ticks + 1, 3))   # per d: sum z y, sum z z, sum y y
    counts = np.zeros(max_dead_ticks + 1)
    used = []
    for pm, pc in series:
        pm = np.asarray(pm, dtype=np.float64)
        pc = np.asarray(pc, dtype=np.float64)
        if len(pm) < max_dead_ticks + 3 or not np.isfinite(pc).any() \
                or float(np.nanmax(pc) - np.nanmin(pc)) <= 0:
            continue
        used.append((pm, pc))
        n = len(pm)
        for d in range(max_dead_ticks + 1):
            # ticks k = d .. n-2: slices, not an index array (the same elements in order)
            c = pc[:n - 1 - d]
            y = pm[d + 1:] - c
            z = pm[d:n - 1] - c
            ok = np.isfinite(y) & np.isfinite(z)
            if not ok.all():  # a log without gaps is summed as it is, not copied
                one = runs(ok)  # nor one whose samples are one run (the usable part)
                y, z = (y[one[0][0]:one[0][1]], z[one[0][0]:one[0][1]]) if len(one) == 1 \
                    else (y[ok], z[ok])
            # Sums of products, not BLAS dots (whose threads spin on a loaded machine).
            sums[d] += (float(np.sum(z * y)), float(np.sum(z * z)), float(np.sum(y * y)))
            counts[d] += len(y)
    if not used or counts.min() <= 0:
        return None
    zy, zz, yy = sums.T
    e = np.clip(np.where(zz > 0, zy / np.where(zz > 0, zz, 1.0), 0.0), 0.0, 1.0 - 1e-12)
    rss = yy - 2 * e * zy + e * e * zz
    rms = np.sqrt(np.maximum(rss, 0.0) / counts)
    taus = [-ts / math.log(x) if x > 0 else 0.0 for x in e]
    parts = _refine_parts(used, ts)
    if not parts:
        d = int(np.argmin(rms))
        return ValveEstimate(taus[d], d, d * ts, float(rms[d]), int(counts[d]),
                             tuple(float(r) for r in rms))
    # Candidates: up to two ticks past the equation error's choice (its noise bias
    # adds ticks, it does not take them away), not all of them: a refinement each.
    d_eq = int(np.argmin(rms))
    fits = [_refine_tau(parts, ts, d, taus[d]) for d in range(min(max_dead_ticks, d_eq + 2) + 1)]
    rss = [c for _, c in fits]
    best = int(np.argmin(rss))
    d = choose_dead_ticks(rss, _noise_var(parts, ts, fits[best][0], best),
                          sum(int(ok.sum()) for _, _, ok, _ in parts))
    return ValveEstimate(fits[d][0], d, d * ts, float(rms[d]), int(counts[d]),
                         tuple(float(r) for r in rms))


def choose_dead_ticks(rss: list[float], noise_var: float, n: int) -> int:
    """The smallest dead time whose output-error ``rss`` is within ``ln(n)`` noise
    variances of the least: a tick more must buy more than the noise would."""
    best = min(rss)
    margin = math.log(max(n, 2)) * max(noise_var, 0.0)
    return next(d for d, r in enumerate(rss) if r <= best + margin)


def _noise_var(parts: list[tuple], ts: float, tau: float, d: int) -> float:
    """The sensor noise's variance: half the variance of the output-error residual's
    tick-to-tick differences at the best fit (the slow model error cancels in them)."""
    diffs = []
    for pm, pc, ok, p0 in parts:
        r = np.where(ok, pm - valve_response(pc, tau, ts, p0, d), np.nan)
        dr = np.diff(r)
        diffs.append(dr[np.isfinite(dr)])
    dr = np.concatenate(diffs) if diffs else np.zeros(0)
    return float(np.var(dr) / 2.0) if len(dr) > 1 else 0.0


def _refine_parts(series: list[tuple[np.ndarray, np.ndarray]], ts: float) -> list[tuple]:
    """The first :data:`REFINE_S` seconds of each series, for the output error."""
    n_max = int(REFINE_S / ts)
    parts = []
    for pm, pc in series:
        pm, pc = pm[:n_max], np.nan_to_num(pc[:n_max])
        ok = np.isfinite(pm)
        if ok.sum() < 10:
            continue
        parts.append((pm, pc, ok, float(pm[ok][0])))
    return parts


def _refine_tau(parts: list[tuple], ts: float, d: int, tau0: float) -> tuple[float, float]:
    """Output-error ``tau_p`` at dead time ``d`` (bounded, log-spaced search) and its
    residual sum of squares."""

    def cost(z: float) -> float:
        tau = math.exp(z)
        return sum(float(np.sum((pm - valve_response(pc, tau, ts, p0, d))[ok] ** 2))
                   for pm, pc, ok, p0 in parts)

    lo, hi = math.log(1e-4), math.log(1.0)
    guess = math.log(min(max(tau0, 2e-4), 0.9)) if tau0 > 0 else math.log(ts)
    from scipy import optimize  # lazy: scipy.optimize, fits only

    res = optimize.minimize_scalar(cost, bounds=(max(lo, guess - 2.0), min(hi, guess + 2.0)),
                                   method="bounded", options={"xatol": 1e-4})
    return float(math.exp(float(res.x))), float(res.fun)
