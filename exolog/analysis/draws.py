"""Percentiles of Monte Carlo draws in which a store may never run out (``inf``).

``np.percentile`` interpolates between neighbouring draws; between two infinities
that is ``inf - inf``, NaN. A percentile here is ``inf`` where its upper neighbour
is (nothing runs out there), and ``np.percentile``'s linear value elsewhere, to the
last bit when every draw is finite.
"""

from __future__ import annotations

import numpy as np

__all__ = ["percentiles"]

_BIG = np.finfo(np.float64).max


def percentiles(values: np.ndarray, q: "list[float] | tuple[float, ...]") -> np.ndarray:
    """The ``q`` percentiles (0-100) of ``values``, ``inf`` allowed (module docstring)."""
    x = np.asarray(values, dtype=np.float64)
    finite = np.percentile(np.where(np.isposinf(x), _BIG, x), q)
    upper = np.percentile(x, q, method="higher")
    return np.where(np.isposinf(upper), np.inf, finite)
