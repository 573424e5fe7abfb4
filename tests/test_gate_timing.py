"""The M1 gate's crossing times against scipy's not-a-knot cubic spline.

:func:`exolog.analysis.identify.data.crossing_times` builds the spline through eight
samples itself (scipy.interpolate costs 0.1-0.6 s to import for it); scipy's
``CubicSpline(...).roots()`` is the independent truth, on smooth crossings, noisy
ones and windows with several roots.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline

from exolog.analysis.identify.data import crossing_times


def _scipy_time(y: np.ndarray) -> float:
    roots = [float(r) for r in CubicSpline(np.arange(-3, 5), y).roots() if -1.0 <= r < 2.0]
    return min(roots, key=lambda r: abs(r - 0.5)) if roots else float("nan")


def test_crossing_times_match_scipy_cubic_spline():
    rng = np.random.default_rng(7)
    x = np.arange(-3, 5)
    rows = [np.sin(0.3 * (x - c)) * a for c, a in zip(rng.uniform(-0.9, 1.9, 200),
                                                       rng.uniform(0.01, 1.0, 200))]
    rows += [0.02 * (x - c) + rng.normal(0, 0.01, 8) for c in rng.uniform(-1, 2, 200)]
    rows += [rng.normal(0, 1, 8) for _ in range(200)]  # several roots, or none in [-1, 2)
    rows.append(0.1 * (x - 0.25))  # a straight line: every piece of lower degree
    y = np.array(rows)
    got = crossing_times(y)
    want = np.array([_scipy_time(r) for r in y])
    assert np.array_equal(np.isnan(got), np.isnan(want))
    assert np.isfinite(want).sum() > 500
    ok = np.isfinite(want)
    assert np.max(np.abs(got[ok] - want[ok])) < 1e-9
