"""A session log on the controller's grid: :class:`SessionLog`, what every reader returns.

Each reader (:mod:`exolog.io.v1`, :mod:`~exolog.io.ros2`, :mod:`~exolog.io.tdms`,
:mod:`~exolog.io.text`) hands its samples to :mod:`exolog.io.align`, which puts them on
the grid ``t_k = t0 + k*ts`` and reports each topic's quality
(:class:`TopicQuality`); every analysis above reads the result through this class.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Iterable, Iterator, Mapping

import numpy as np

from ..errors import LogContentError
from .logformat import SIGNAL_NAMES, SessionInfo

__all__ = ["SessionLog", "TopicQuality", "ValidMasks"]

_TOPIC_OF_SIGNAL = {sig: topic for topic, m in SIGNAL_NAMES.items() for sig in m.values()}


@dataclass
class TopicQuality:
    """Data quality of one topic.

    Times are in s from ``t0`` (the first ``/exo/joint`` stamp). Gaps count grid
    slots with no sample between the topic's first and last sample (for
    ``/exo/power``: slots that could not be interpolated); ``longest_gap_s`` is the
    longest run of missing slots times ``ts``. ``resampled`` says the topic was
    interpolated or held from its own stamps (not one sample per slot);
    ``interval_s`` holds the spread of its stamp intervals (min, median, max, std);
    ``max_jitter_s`` is the largest distance of a stamp from its slot (read slot by
    slot) or of an interval from the period (resampled).
    """

    topic: str
    count: int = 0
    rate_hz: float | None = None
    first_s: float | None = None
    last_s: float | None = None
    duration_s: float = 0.0
    gap_slots: int = 0
    gap_runs: int = 0
    longest_gap_s: float = 0.0
    duplicates: int = 0
    out_of_order: int = 0
    outside_grid: int = 0
    max_jitter_s: float | None = None
    resampled: bool = False
    interval_s: dict[str, float] = field(default_factory=dict)
    fields: list[str] = field(default_factory=list)
    nan: dict[str, int] = field(default_factory=dict)
    out_of_range: dict[str, int] = field(default_factory=dict)
    saturated: dict[str, int] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (no NaN) copy."""
        return {
            "count": self.count, "rate_hz": finite_or_none(self.rate_hz), "first_s": finite_or_none(self.first_s),
            "last_s": finite_or_none(self.last_s), "duration_s": finite_or_none(self.duration_s),
            "gaps": {"slots": self.gap_slots, "runs": self.gap_runs,
                     "longest_s": finite_or_none(self.longest_gap_s)},
            "duplicates": self.duplicates, "out_of_order": self.out_of_order,
            "outside_grid": self.outside_grid,
            "max_jitter_ms": None if self.max_jitter_s is None else finite_or_none(self.max_jitter_s * 1e3),
            "resampled": self.resampled,
            "interval_ms": {k: finite_or_none(v * 1e3) for k, v in self.interval_s.items()},
            "fields": list(self.fields), "nan": dict(self.nan),
            "out_of_range": dict(self.out_of_range), "saturated": dict(self.saturated),
        }


class ValidMasks(Mapping[str, np.ndarray]):
    """``np.isfinite`` of each signal, computed when asked for (not held: 13 masks
    are 37 MB for an 8 h log, and no analysis needs them all at once)."""

    def __init__(self, signals: Mapping[str, np.ndarray]) -> None:
        self._signals = signals

    def __getitem__(self, name: str) -> np.ndarray:
        return np.isfinite(self._signals[name])

    def __iter__(self) -> Iterator[str]:
        return iter(self._signals)

    def __len__(self) -> int:
        return len(self._signals)


@dataclass
class SessionLog:
    """A session log on the controller's grid (see :mod:`exolog.io.align`).

    ``signals`` holds one float64 array per aligned signal name of
    :data:`exolog.io.logformat.SIGNAL_NAMES` that the log has; ``valid`` the matching
    masks (``False`` at gaps and NaN). ``power_raw`` holds ``t_s`` (s from ``t0``) and
    the three power fields on the 10 Hz base, or is ``None`` without ``/exo/power``.
    """

    path: Path
    info: SessionInfo | None
    start_ns: int
    sample_time_s: float
    t_s: np.ndarray
    signals: dict[str, np.ndarray]
    valid: Mapping[str, np.ndarray]
    power_raw: dict[str, np.ndarray] | None
    topics: dict[str, TopicQuality]
    missing_topics: list[str]
    ruled_out: dict[str, str]
    warnings: list[str]
    truncated: bool = False
    bytes_lost: int = 0
    size_bytes: int = 0
    unknown_topics: list[str] = field(default_factory=list)
    #: The ``/exo/joint`` stamp (ns) kept in each grid slot, -1 where no sample is in
    #: the slot (a gap, or a resampled joint);
    #: writers of derived channels use it so their samples share the original times.
    joint_stamp_ns: np.ndarray | None = None

    @property
    def duration_s(self) -> float:
        """Grid span: last minus first ``/exo/joint`` slot, in s."""
        return float(self.t_s[-1]) if len(self.t_s) else 0.0

    def keeping(self, signal_names: Iterable[str]) -> SessionLog:
        """This log with only the named signals (those it has); the rest is shared.

        An analysis that reads a few signals of a long log lets the others go
        (an 8 h log's signal is 23 MB); what the log lacks, its quality report and
        warnings stay as they were. The writers' ``joint_stamp_ns`` goes too.
        """
        keep = {k: v for k, v in self.signals.items() if k in set(signal_names)}
        return replace(self, signals=keep, valid=ValidMasks(keep), joint_stamp_ns=None)

    def has(self, signal_name: str) -> bool:
        """Whether the log has aligned signal ``signal_name``."""
        return signal_name in self.signals

    def require(self, *signal_names: str, analysis: str) -> None:
        """Raise :class:`LogContentError` unless every signal is present.

        The message names the missing topic (or field) and ``analysis``.
        """
        for name in signal_names:
            if name in self.signals:
                continue
            topic = _TOPIC_OF_SIGNAL.get(name)
            if topic is None:
                raise ValueError(f"unknown signal name {name!r}")
            if topic in self.missing_topics:
                what = f"no {topic} topic"
            else:
                what = f"{topic} has no field {_field_of(topic, name)!r}"
            raise LogContentError(
                f"{what}, which {analysis} needs ({name}); record that topic, "
                "or run an analysis this log allows (see `exolog info`)", self.path)


def _field_of(topic: str, signal: str) -> str:
    return next(f for f, s in SIGNAL_NAMES[topic].items() if s == signal)


def finite_or_none(x: float | None) -> float | None:
    """A float for JSON: NaN/inf become None."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None



# -----
