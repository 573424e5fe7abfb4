"""The times and the schedule of a task file: durations, ``duration``, ``period``.

A task's cycle repeats in one of three ways::

    repetitions = 10            # ten cycles
    repetitions = "until empty" # as many as the battery and the air allow
    duration = "2 h"            # as many as start within two hours (the last is finished)

and ``period = "20 s"`` makes a cycle start every 20 s, the device idle at the
start angle in between (the arm at rest, the controller holding it, the board on).

A time is a number and a unit: ``ms``, ``s`` (``sec``, ``second(s)``), ``min``
(``minute(s)``) or ``h`` (``hr``, ``hour(s)``). Every time has a range
(``exolog.model.limits.TASK``): a step from 1 ms to 1 h, the cycle's steps together and a
period up to 1 h (they are run tick by tick), a duration up to 1000 h. A time outside its range is a
task-file error, never a result.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import ConfigError
from ..model.limits import TASK as TASK_RANGES

#: The units a time may carry (a regular expression group).
UNITS_RE = (r"(ms|s|sec|secs|second|seconds|min|mins|minute|minutes|h|hr|hrs|hour|hours)")
_NUM = r"([-+]?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?|[-+]?\.\d+(?:[eE][-+]?\d+)?)"
_TIME_RE = re.compile(r"^\s*" + _NUM + r"\s*" + UNITS_RE + r"\s*$", re.I)
#: Keys of a task file this module reads.
SCHEDULE_KEYS = ("repetitions", "duration", "period")


def seconds(value: float, unit: str) -> float:
    """``value`` in ``unit`` (one of :data:`UNITS_RE`) as seconds."""
    u = unit.lower()
    if u == "ms":
        return value / 1e3
    if u.startswith("min"):
        return value * 60.0
    if u.startswith("h"):
        return value * 3600.0
    return value


def _span(s: float) -> str:
    """A readable time: ``1 ms``, ``20 s``, ``2 h``."""
    if s >= 3600.0:
        return f"{s / 3600.0:g} h"
    if s >= 60.0:
        return f"{s / 60.0:g} min"
    return f"{s * 1e3:g} ms" if s < 1.0 else f"{s:g} s"


def check_time(duration_s: float, key: str, what: str, path: str | Path) -> float:
    """``duration_s`` if it lies in ``TASK[key]``; otherwise a :class:`ConfigError`.

    ``what`` names the place (``cycle[1] 'hold for 1e20 s'``, ``period``).
    """
    rng = TASK_RANGES[key]
    if not duration_s > 0:
        raise ConfigError(f"{what}: the duration must be positive, got {duration_s:g} s", path)
    if not rng.holds(duration_s):
        raise ConfigError(f"{what}: {duration_s:g} s is outside the range of a "
                          f"{key.removesuffix('_s')} ({_span(rng.lo)} to {_span(rng.hi)}); "
                          "give a time inside it", path)
    return duration_s


def parse_time(value: Any, key: str, path: str | Path) -> float:
    """A task file's time string (``"2 h"``, ``"20 s"``) under ``key`` as seconds."""
    m = _TIME_RE.match(value) if isinstance(value, str) else None
    if m is None:
        raise ConfigError(f"{key} must be a time with its unit, such as \"2 h\", \"20 s\" or "
                          f"\"90 min\", got {value!r}", path)
    return check_time(seconds(float(m.group(1)), m.group(2)), f"{key}_s", f"{key} {value!r}",
                      path)


@dataclass(frozen=True)
class Schedule:
    """How a task's cycle repeats.

    ``repetitions`` is the number of cycles (``None``: until empty); a ``duration``
    sets it to the cycles that start within the time. ``period_s`` is the time from
    one cycle's start to the next (``None``: back to back).
    """

    repetitions: int | None
    duration_s: float | None = None
    period_s: float | None = None

    def to_dict(self) -> dict:
        return {"repetitions": self.repetitions if self.repetitions is not None
                else "until empty", "duration_s": self.duration_s, "period_s": self.period_s}


def _repetitions(raw: Any, path: str | Path) -> int | None:
    if isinstance(raw, str):
        if raw.strip().lower().replace("_", " ") != "until empty":
            raise ConfigError(f"repetitions must be a whole number or \"until empty\", got "
                              f"{raw!r}", path)
        return None
    rng = TASK_RANGES["repetitions"]
    if isinstance(raw, bool) or not isinstance(raw, int) or raw < 1:
        raise ConfigError(f"repetitions must be a whole number >= 1 or \"until empty\", got "
                          f"{raw!r}", path)
    if not rng.holds(raw):
        raise ConfigError(f"repetitions = {raw} is more than {rng.hi:g} cycles; write "
                          "\"until empty\" or a duration such as duration = \"8 h\"", path)
    return int(raw)


def parse_schedule(doc: dict, cycle_s: float, path: str | Path) -> Schedule:
    """The schedule of a task file ``doc`` whose steps take ``cycle_s``."""
    check_time(cycle_s, "cycle_s", "cycle (its steps together)", path)
    if "repetitions" in doc and "duration" in doc:
        raise ConfigError("give repetitions or duration, not both: a duration sets the "
                          "number of cycles", path)
    period = parse_time(doc["period"], "period", path) if "period" in doc else None
    if period is not None and period < cycle_s - 1e-9:
        raise ConfigError(f"period {doc['period']!r} is shorter than the cycle's "
                          f"{cycle_s:g} s: a cycle cannot start before the last one ends; "
                          "lengthen the period or shorten the steps", path)
    if "duration" not in doc:
        return Schedule(_repetitions(doc.get("repetitions", 1), path), None, period)
    duration = parse_time(doc["duration"], "duration", path)
    # The cycles that start within the duration; the last one is finished.
    every = period if period is not None else cycle_s
    cycles = max(1, math.ceil(duration / every * (1.0 - 1e-12)))
    if not TASK_RANGES["repetitions"].holds(cycles):
        raise ConfigError(f"duration {doc['duration']!r} holds {cycles} cycles of "
                          f"{every:g} s, more than {TASK_RANGES['repetitions'].hi:g}; "
                          "write repetitions = \"until empty\"", path)
    return Schedule(cycles, duration, period)


def parse_soc(doc: dict, path: str | Path) -> float | None:
    """The task's ``battery_soc_start`` (0..1), or ``None`` when it states none."""
    if "battery_soc_start" not in doc:
        return None
    v = doc["battery_soc_start"]
    if not TASK_RANGES["battery_soc_start"].holds(v):
        raise ConfigError(f"battery_soc_start must be the state of charge at the start, a "
                          f"number from 0 (empty) to 1 (full), got {v!r}", path)
    return float(v)


def check_sample_time(steps: list, sample_time_s: float, path: str | Path) -> None:
    """A step shorter than the controller's tick is no step it can run: an error."""
    for i, st in enumerate(steps):
        if st.duration_s < sample_time_s - 1e-12:
            raise ConfigError(f"cycle[{i}] '{st.text}': {_span(st.duration_s)} is shorter "
                              f"than the controller's sample time ({_span(sample_time_s)}); "
                              "a step takes at least one tick", path)
