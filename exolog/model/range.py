"""A physical range, ``lo <= x <= hi``, and the messages for values outside one.

The ground floor of the parameter table (:mod:`exolog.model.table`); imports only
the standard library. :mod:`exolog.model.limits` gathers the ranges by container.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping


@dataclass(frozen=True)
class Range:
    """``lo <= x <= hi`` (``lo < x`` when ``lo_open``; ``x < hi`` when ``hi_open``)."""

    lo: float
    hi: float
    unit: str = ""
    lo_open: bool = False
    hi_open: bool = False

    def holds(self, x: Any) -> bool:
        """Whether ``x`` is a finite number inside the range."""
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
            return False
        low = x > self.lo if self.lo_open else x >= self.lo
        high = x < self.hi if self.hi_open else x <= self.hi
        return low and high

    def __str__(self) -> str:
        unit = f" {self.unit}" if self.unit else ""
        return (f"{'(' if self.lo_open else '['}{self.lo:g}, {self.hi:g}"
                f"{')' if self.hi_open else ']'}{unit}")


def outside(name: str, value: Any, rng: Range) -> str | None:
    """``"name = value is outside its physical range [lo, hi] unit"``, or None if it holds."""
    if rng.holds(value):
        return None
    return f"{name} = {value!r} is outside its physical range {rng}"


def first_outside(values: Mapping[str, Any], ranges: Mapping[str, Range],
                  prefix: str = "") -> str | None:
    """The message of the first of ``values`` outside its range (None values skipped)."""
    for name, rng in ranges.items():
        if name in values and values[name] is not None:
            msg = outside(prefix + name, values[name], rng)
            if msg:
                return msg
    return None
