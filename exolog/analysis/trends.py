"""Trends over calendar time: wear, leaks, drift. The one trend fit of exolog.

The fleet (:mod:`exolog.app.batch.runner`, per device: the load-independent device
parameters, air per cycle, the leak indicator, the pack's identified resistance: a
pack ages as it grows) and the report's comparison of several sessions
(:mod:`exolog.report.data`) both fit with :func:`trend` and test with
:func:`device_trends`. :func:`trend` fits ``y = a + b t`` over the sessions' start
times ``t`` (days since the first session).

* Weights. Each estimate is weighted by ``1 / std²`` (weighted least squares): the
  sessions' stds differ a great deal (the muscle gain of three simulated lifts,
  identified on each, has stds of 0.07, 0.11 and 2.1 N/bar), and an unweighted line
  gives the session that hardly determined the parameter the same say as the one
  that pinned it down. An estimate without a std (NaN, or not above 0) cannot be
  weighted against those with one: when at least :data:`MIN_SESSIONS` estimates have
  a std, the fit is weighted over those and the rest are left out (``without_std``
  counts them); with fewer (none at all, as for the report's air per cycle), unless
  every estimate has one, the fit is unweighted over every estimate and the scatter
  alone sets the slope's std.
* The slope's std is the weighted least-squares one scaled by the Birge ratio
  ``sqrt(chi² / (n - 2))`` when that exceeds 1: when the sessions scatter more than
  their stds say (the identification's stds cover noise, not a session's model error),
  the scatter sets the uncertainty. It is never scaled down: stds that are too large
  for the scatter stay (a ratio below 1 over a handful of sessions is chance as often
  as not).
* The p-value is two-sided, from Student's t with ``n - 2`` degrees of freedom.
* ``significant``: the p-value adjusted by Holm's step-down method over the
  quantities tested for that device (the fleet) or over the report's sessions
  (family-wise error at most ``level``) is below ``level`` (default 0.05): nine
  quantities tested at 5 % each would flag one by chance on a third of the devices.
* ``since``: where the change started, from a one-break fit ``y = a + b max(0, t - t_c)``
  with ``t_c`` at one of the session times (the first: a change over the whole span).

Fewer than :data:`MIN_SESSIONS` estimates give a slope with no std and no test.
"""

from __future__ import annotations

import datetime as dt
import math
from typing import Any

import numpy as np
from scipy import special

#: Sessions a trend needs for a test (a line through 2 points has no scatter to judge).
MIN_SESSIONS = 3
DAY_S = 86400.0
DEFAULT_LEVEL = 0.05
#: How the fit and its test are made, as ``fleet.json`` says it.
FIT = ("least squares over calendar time, weighted 1/std² over the estimates with a std "
       "(unweighted over all when fewer than 3 have one and not all do); the slope's std "
       "scaled by the Birge ratio when the sessions scatter more than their stds; "
       "two-sided Student t with n - 2 degrees of freedom")


def _wls(t: np.ndarray, y: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Coefficients ``[a, b]``, their covariance (weights as 1/variance) and chi²."""
    X = np.column_stack([np.ones_like(t), t])
    sw = np.sqrt(w)
    coef, *_ = np.linalg.lstsq(X * sw[:, None], y * sw, rcond=None)
    cov = np.linalg.pinv((X * w[:, None]).T @ X)
    chi2 = float((w * (y - X @ coef) ** 2).sum())
    return coef, cov, chi2


def _since(t: np.ndarray, y: np.ndarray, w: np.ndarray) -> int:
    """Index of the session where a one-break (hinge) fit puts the start of the change."""
    best, best_i = math.inf, 0
    for i in range(max(1, len(t) - 2)):
        x = np.maximum(0.0, t - t[i])
        X = np.column_stack([np.ones_like(t), x])
        sw = np.sqrt(w)
        coef, *_ = np.linalg.lstsq(X * sw[:, None], y * sw, rcond=None)
        sse = float((w * (y - X @ coef) ** 2).sum())
        # a later break must fit clearly better: ties go to the earlier date
        if i == 0 or sse < best - 1e-9 * max(best, 1e-300):
            best, best_i = sse, i
    return best_i


def _iso(t: dt.datetime) -> str:
    return t.astimezone(dt.timezone.utc).isoformat().replace("+00:00", "Z")


def trend(times: list[dt.datetime], values: list[float], stds: list[float]) -> dict[str, Any] | None:
    """The weighted least-squares trend of one quantity of one device.

    Parameters
    ----------
    times : the sessions' UTC start times.
    values, stds : each session's estimate and its std (NaN: none).

    Returns
    -------
    dict or None
        ``slope_per_day``, ``std``, ``p_value``, ``n`` (the estimates fitted),
        ``without_std`` (estimates left out of a weighted fit for want of a std),
        ``first`` and ``last`` (``{"time_utc", "value", "std"}``), ``since`` (UTC
        time), ``weighted``; ``None`` without two finite estimates. ``significant`` is
        added by :func:`device_trends`. The weighting: the module docstring.
    """
    v = np.asarray(values, dtype=np.float64)
    s = np.asarray(stds, dtype=np.float64)
    ok = np.isfinite(v)
    has_std = ok & np.isfinite(s) & (s > 0)
    weighted = bool(has_std[ok].all()) or int(has_std.sum()) >= MIN_SESSIONS
    idx = np.flatnonzero(has_std if weighted else ok)
    if len(idx) < 2:
        return None
    order = sorted(idx, key=lambda i: times[i])
    tt = [times[i] for i in order]
    t0 = tt[0]
    t = np.array([(x - t0).total_seconds() / DAY_S for x in tt])
    y = v[order]
    sd = s[order]
    w = 1.0 / sd ** 2 if weighted else np.ones_like(y)
    n = len(y)
    out: dict[str, Any] = {
        "n": n, "weighted": weighted, "without_std": int(ok.sum()) - n,
        "first": {"time_utc": _iso(tt[0]), "value": float(y[0]),
                  "std": float(sd[0]) if math.isfinite(sd[0]) else None},
        "last": {"time_utc": _iso(tt[-1]), "value": float(y[-1]),
                 "std": float(sd[-1]) if math.isfinite(sd[-1]) else None},
    }
    if np.ptp(t) <= 0:
        out.update(slope_per_day=None, std=None, p_value=None, since=None)
        return out
    coef, cov, chi2 = _wls(t, y, w)
    out["slope_per_day"] = float(coef[1])
    out["intercept"] = float(coef[0])
    if n < MIN_SESSIONS:
        out.update(std=None, p_value=None, since=None)
        return out
    dof = n - 2
    # Weighted: the stds are the scale, inflated by the scatter when it is larger;
    # unweighted: the scatter alone is the scale.
    scale = max(1.0, chi2 / dof) if weighted else chi2 / dof
    sb = math.sqrt(max(cov[1, 1] * scale, 0.0))
    out["std"] = sb
    out["birge_ratio"] = math.sqrt(chi2 / dof)
    if sb > 0:
        # Student t's survival function, as scipy.stats.t.sf computes it (importing
        # scipy.stats for it would cost the batch 0.7 s)
        out["p_value"] = float(2.0 * special.stdtr(dof, -abs(coef[1]) / sb))
    else:
        out["p_value"] = 0.0 if coef[1] != 0 else 1.0
    out["since"] = _iso(tt[_since(t, y, w)])
    return out


def holm(p_values: dict[str, float]) -> dict[str, float]:
    """Holm's step-down adjusted p-values (family-wise error control)."""
    names = sorted(p_values, key=lambda k: p_values[k])
    m = len(names)
    out: dict[str, float] = {}
    running = 0.0
    for i, k in enumerate(names):
        running = max(running, min(1.0, (m - i) * p_values[k]))
        out[k] = running
    return out


def device_trends(times: list[dt.datetime], columns: dict[str, tuple[list[float], list[float]]],
                  level: float = DEFAULT_LEVEL) -> dict[str, dict[str, Any]]:
    """Trends of every quantity of one device, with Holm's correction over them.

    ``columns`` maps a quantity to its ``(values, stds)`` over the device's sessions
    (in the order of ``times``). Quantities with fewer than two estimates are left out.
    """
    out: dict[str, dict[str, Any]] = {}
    for name, (values, stds) in columns.items():
        tr = trend(times, values, stds)
        if tr is not None:
            out[name] = tr
    tested = {k: v["p_value"] for k, v in out.items() if v.get("p_value") is not None}
    adjusted = holm(tested)
    for k, v in out.items():
        v["p_value_adjusted"] = adjusted.get(k)
        v["significant"] = bool(k in adjusted and adjusted[k] < level)
    return out
