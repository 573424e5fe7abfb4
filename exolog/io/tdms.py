"""LabVIEW TDMS files through a channel mapping (npTDMS).

A signal's time is its channel's waveform properties (``wf_start_time``,
``wf_increment``) or a time channel. A waveform start that is absent or relative
(LabVIEW's zero time, 1904-01-01, plus an offset: a waveform recorded without a
clock) is placed at the mapping's ``start_time`` when given, else at the file's
own timestamp (its ``DateTime`` property, else its modification time), with a
note; no time before 1970 reaches a writer. An incomplete last segment is read as
far as it goes, with a warning. A channel of text is a mapping error naming the
entry.
"""

from __future__ import annotations

import logging
import os
import re
import warnings as _warnings
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError, LogContentError, LogError
from ..extras import require
from .decoded import DecodedLog, assemble_topics
from .mapping import ChannelMapping, SignalSource, times_ns
from .reader import open_regular

__all__ = ["read_tdms"]

_NS = 1_000_000_000
_TDMS_EPOCH_S = 2_082_844_800  # 1904-01-01 (LabVIEW's epoch) to 1970-01-01
#: A waveform start before this (1970-01-02) is a relative time, not a clock's.
_RELATIVE_BEFORE_NS = 86_400 * _NS


class _Capture(logging.Handler):
    """Collects npTDMS's warnings (they must not reach the user's terminal)."""

    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.lines: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.lines.append(record.getMessage())


def _tdms_ns(value: Any) -> np.ndarray:
    """LabVIEW timestamps (seconds since 1904 + 2^-64 s fractions) → int64 ns, rounded.

    npTDMS's own conversion truncates the fraction (and its default stops at µs).
    """
    if hasattr(value, "second_fractions"):
        sec = np.asarray(value.seconds, dtype=np.int64) - _TDMS_EPOCH_S
        frac = np.asarray(value.second_fractions, dtype=np.uint64).astype(np.float64)
        return sec * _NS + np.rint(frac * (1e9 / 2.0**64)).astype(np.int64)
    return np.asarray(np.asarray(value).astype("datetime64[ns]").astype(np.int64))


def _one_ns(value: Any) -> int:
    return int(np.asarray(_tdms_ns(value)).reshape(-1)[0])


def _open(path: Path) -> tuple[Any, list[str]]:
    """The TDMS file and npTDMS's notes saying it is incomplete."""
    TdmsFile = require("nptdms", "tdms", "reading LabVIEW TDMS files").TdmsFile

    open_regular(path).close()
    cap = _Capture()
    log = logging.getLogger("nptdms")
    log.addHandler(cap)
    propagate, log.propagate = log.propagate, False
    try:
        with _warnings.catch_warnings(record=True) as caught:
            _warnings.simplefilter("always")
            try:
                tf = TdmsFile.read(path, raw_timestamps=True)
            except Exception as exc:  # noqa: BLE001 - npTDMS raises plain ValueErrors
                raise LogError(f"not a readable TDMS file ({exc}); give a .tdms file "
                               "written by LabVIEW", path) from None
    finally:
        log.removeHandler(cap)
        log.propagate = propagate
    notes = cap.lines + [str(w.message) for w in caught]
    incomplete = [n for n in notes if re.search(r"incomplete|unknown size|not enough|"
                                                r"truncat|fewer", n, re.IGNORECASE)]
    return tf, incomplete


class _FileTime:
    """The file's own timestamp, looked up once when a relative time needs it."""

    def __init__(self, path: Path, tf: Any) -> None:
        self.path, self.tf = path, tf
        self._ns: int | None = None

    @property
    def ns(self) -> int:
        if self._ns is None:
            props = getattr(self.tf, "properties", {}) or {}
            stamp = next((props[k] for k in ("DateTime", "datetime", "wf_start_time")
                          if k in props), None)
            ns = None
            if stamp is not None:
                try:
                    ns = _one_ns(stamp)
                except (TypeError, ValueError, OverflowError):
                    ns = None
            if ns is None or ns < _RELATIVE_BEFORE_NS:
                ns = int(os.stat(self.path).st_mtime_ns)
            self._ns = ns
        return self._ns


def _channel(path: Path, m: ChannelMapping, sig: str, src: SignalSource,
             groups: dict[str, Any]) -> tuple[str, Any]:
    """The group name and channel object a signal is read from."""
    gname = src.group
    if gname is None:
        if len(groups) != 1:
            raise ConfigError(f"signals.{sig}: give group = ...; the TDMS file {path} has "
                              f"groups {', '.join(groups)}", m.path)
        gname = next(iter(groups))
    if gname not in groups:
        raise LogContentError(f"{m.name}: signals.{sig}: TDMS group {gname!r} is not in "
                              f"the file; it has: {', '.join(groups) or 'none'}; fix the "
                              "mapping", path)
    chans = {c.name: c for c in groups[gname].channels()}
    if src.channel not in chans:
        raise LogContentError(f"{m.name}: signals.{sig}: TDMS channel {src.channel!r} is "
                              f"not in group {gname!r}; it has: {', '.join(chans)}; fix "
                              "the mapping", path)
    return gname, chans[src.channel]


def _waveform_times(path: Path, m: ChannelMapping, sig: str, src: SignalSource, ch: Any,
                    n: int, file_time: _FileTime, problems: list[tuple[str, str]]
                    ) -> np.ndarray:
    props = ch.properties
    if "wf_increment" not in props:
        raise LogContentError(f"{m.name}: signals.{sig}: channel {src.channel!r} has "
                              "no waveform properties (wf_increment); name a time "
                              "channel with time = \"...\"", path)
    inc_ns = float(props["wf_increment"]) * 1e9
    if not (inc_ns > 0 and np.isfinite(inc_ns)):
        raise LogContentError(f"{m.name}: signals.{sig}: channel {src.channel!r} has "
                              f"wf_increment = {props['wf_increment']!r}, not a positive time "
                              "step; name a time channel with time = \"...\"", path)
    t0 = _one_ns(props["wf_start_time"]) if "wf_start_time" in props else None
    if t0 is None or t0 < _RELATIVE_BEFORE_NS:
        offset = 0 if t0 is None else t0 + _TDMS_EPOCH_S * _NS  # time since 1904-01-01
        what = "no wf_start_time" if t0 is None else "a relative wf_start_time (1904-based)"
        if m.start_time_ns is not None:
            base, source = m.start_time_ns, "the mapping's start_time"
        else:
            base, source = file_time.ns, "the file's own time; set start_time to fix it"
        problems.append(("time", f"{src.channel}: {what}; times start at {source}"))
        t0 = base + offset
    t0 += int(round(float(props.get("wf_start_offset", 0.0)) * 1e9))
    t = t0 + np.rint(np.arange(n) * inc_ns).astype(np.int64)
    if n and (t[0] < 0 or t0 + n * inc_ns > 2**63 - 1):
        raise LogContentError(f"{m.name}: signals.{sig}: channel {src.channel!r}'s waveform "
                              "times fall outside 1970..2262; set start_time in the mapping",
                              path)
    return t


def _channel_times(path: Path, m: ChannelMapping, gname: str, groups: dict[str, Any],
                   tsrc: str, file_time: _FileTime, problems: list[tuple[str, str]]
                   ) -> np.ndarray:
    tg = groups.get(m.time_group or gname)
    tchans = {c.name: c for c in tg.channels()} if tg is not None else {}
    if tsrc not in tchans:
        raise LogContentError(f"{m.name}: time channel {tsrc!r} is not in group "
                              f"{m.time_group or gname!r}; it has: "
                              f"{', '.join(tchans) or 'nothing'}; fix the mapping", path)
    tv = tchans[tsrc][:]
    if hasattr(tv, "second_fractions"):
        return _tdms_ns(tv)
    return times_ns(np.asarray(tv), m, problems, tsrc, path,
                    start_default_ns=None if m.start_time_ns is not None else file_time.ns)


def _values(path: Path, m: ChannelMapping, sig: str, src: SignalSource, ch: Any
            ) -> np.ndarray:
    data = ch[:]
    try:
        raw = np.asarray(data, dtype=np.float64)
    except (TypeError, ValueError):
        kind = "text" if np.asarray(data).dtype.kind in "OUS" else str(np.asarray(data).dtype)
        raise ConfigError(f"signals.{sig}: TDMS channel {src.channel!r} of {path} holds "
                          f"{kind}, not numbers; map a numeric channel", m.path) from None
    return raw


def _convert(path: Path, m: ChannelMapping, sig: str, src: SignalSource, ch: Any,
             raw: np.ndarray) -> np.ndarray:
    prop = next((k for k in ("unit_string", "NI_UnitDescription") if ch.properties.get(k)),
                None)
    unit = ch.properties.get(prop) if prop and src.unit is None else None
    try:
        return src.convert(raw, unit)
    except ConfigError:
        raise ConfigError(f"signals.{sig}: the TDMS channel {src.channel!r} of {path} says "
                          f"its unit ({prop}) is {unit!r}, which is not a unit of this "
                          "signal; give unit = ... (or \"counts\" with scale) in the mapping",
                          m.path) from None


def read_tdms(path: Path, m: ChannelMapping) -> DecodedLog:
    """A TDMS file through mapping ``m`` (module docstring)."""
    tf, incomplete = _open(path)
    problems: list[tuple[str, str]] = []
    groups = {g.name: g for g in tf.groups()}
    file_time = _FileTime(path, tf)
    per_signal: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for sig, src in m.signals.items():
        gname, ch = _channel(path, m, sig, src, groups)
        raw = _values(path, m, sig, src, ch)
        if not len(raw):
            problems.append(("field", f"signals.{sig}: TDMS channel {src.channel!r} is "
                                      "empty (not logged)"))
            continue
        tsrc = src.time or m.time
        if tsrc == "waveform":
            t = _waveform_times(path, m, sig, src, ch, len(raw), file_time, problems)
        else:
            t = _channel_times(path, m, gname, groups, tsrc, file_time, problems)
        k = min(len(t), len(raw))
        if len(t) != len(raw):
            problems.append(("truncated" if incomplete else "time",
                             f"{src.channel}: {len(raw)} values but {len(t)} times; "
                             f"used the first {k}"))
        ok = t[:k] != np.iinfo(np.int64).min
        per_signal[sig] = (t[:k][ok], _convert(path, m, sig, src, ch, raw[:k])[ok])
    topics = assemble_topics(path, per_signal, m, problems)
    truncation = None
    if incomplete:
        truncation = ("the last TDMS segment is incomplete (power cut while logging?); read "
                      "as far as it goes, recovered {end_s} s (npTDMS: "
                      + incomplete[0].rstrip(".") + ")")
    return DecodedLog(path, m, None, topics, problems, truncation, 0, path.stat().st_size, [])
