"""A source file decoded into log format v1's topics, before alignment.

Every reader of another logger's file (:mod:`exolog.io.ros2`, :mod:`exolog.io.tdms`,
:mod:`exolog.io.text`) and of v1 itself returns a :class:`DecodedLog`: raw stamps and
values in exolog's units per v1 topic. :meth:`DecodedLog.session` aligns it with
:func:`exolog.io.align.session_from_topics`, the very code that reads v1 logs, so
gaps, duplicates, NaN and truncation are reported the same way.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .align import session_from_topics
from .session import SessionLog
from .logformat import TOPICS, SessionInfo
from .mapping import ChannelMapping

__all__ = ["DecodedLog", "merge_signals", "assemble_topics"]


@dataclass
class DecodedLog:
    """A source file decoded into v1 topics, before alignment.

    ``topics`` maps each v1 data topic to ``(log_time_ns, {v1 field: values})``
    (stamps in file order, values in exolog's units).
    """

    path: Path
    mapping: ChannelMapping
    info: SessionInfo | None
    topics: dict[str, tuple[np.ndarray, dict[str, np.ndarray]]]
    problems: list[tuple[str, str]] = field(default_factory=list)
    truncation: str | None = None
    bytes_lost: int = 0
    size_bytes: int = 0
    unknown_topics: list[str] = field(default_factory=list)

    @property
    def warnings(self) -> list[str]:
        return [f"{self.path}: {m}" for _, m in self.problems]

    def session(self, strict: bool = False) -> SessionLog:
        """Aligned series and quality report (:func:`exolog.io.align.session_from_topics`)."""
        return session_from_topics(self.path, self.info, self.topics, strict=strict,
                                   problems=self.problems, truncation=self.truncation,
                                   bytes_lost=self.bytes_lost, size_bytes=self.size_bytes,
                                   unknown_topics=self.unknown_topics,
                                   wrap_angle=self._wrap())

    def _wrap(self) -> bool | None:
        src = self.mapping.signals.get("angle_rad")
        return None if src is None else src.wrap



def merge_signals(path: Path, topic: str, entries: list[tuple[str, np.ndarray, np.ndarray]],
           problems: list[tuple[str, str]]) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """One v1 topic from signals that may come with different stamps.

    ``entries`` are ``(v1 field, stamps, values)``. Signals sharing stamps (one
    message, one TDMS group) are taken as they are; a signal with stamps of its own
    is matched to the first signal's stamps, nearest within half the topic's
    median interval; its samples without a partner are dropped and counted.
    """
    base_f, base_t, base_v = entries[0]
    cols = {base_f: base_v}
    for f, t, v in entries[1:]:
        if len(t) == len(base_t) and np.array_equal(t, base_t):
            cols[f] = v
            continue
        d = np.diff(np.sort(base_t))
        d = d[d > 0]
        tol = float(np.median(d)) / 2 if len(d) else 0.0
        order = np.argsort(base_t, kind="stable")
        bs = base_t[order]
        j = np.clip(np.searchsorted(bs, t), 1, max(len(bs) - 1, 1))
        left = bs[j - 1] if len(bs) > 1 else bs[np.zeros_like(j)]
        right = bs[j] if len(bs) > 1 else left
        pick = np.where(np.abs(t - left) <= np.abs(right - t), j - 1, j)
        pick = np.clip(pick, 0, len(bs) - 1)
        ok = np.abs(bs[pick] - t) <= tol
        out = np.full(len(base_t), np.nan)
        taken = np.zeros(len(base_t), bool)
        idx = order[pick[ok]]
        first = ~np.isin(np.arange(len(idx)), np.unique(idx, return_index=True)[1])
        out[idx[~first]] = v[ok][~first]
        taken[idx] = True
        dropped = int((~ok).sum() + first.sum())
        if dropped:
            problems.append(("merge", f"{topic} {f}: {dropped} samples without a "
                                      f"{base_f} sample within {tol / 1e6:.1f} ms dropped "
                                      "(signals of one topic from separate sources)"))
        cols[f] = out
    return base_t, cols


def assemble_topics(path: Path, per_signal: dict[str, tuple[np.ndarray, np.ndarray]],
                     mapping: ChannelMapping, problems: list[tuple[str, str]]
                     ) -> dict[str, tuple[np.ndarray, dict[str, np.ndarray]]]:
    """Per-signal ``(stamps, values)`` → per-v1-topic arrays (fields in v1 order)."""
    by_topic: dict[str, list[tuple[str, np.ndarray, np.ndarray]]] = {}
    for sig, (t, v) in per_signal.items():
        topic, f = mapping.signals[sig].v1
        by_topic.setdefault(topic, []).append((f, t, v))
    out = {}
    for topic in TOPICS:
        if topic in by_topic:
            entries = sorted(by_topic[topic], key=lambda e: TOPICS[topic].fields.index(e[0]))
            out[topic] = merge_signals(path, topic, entries, problems)
    return out
