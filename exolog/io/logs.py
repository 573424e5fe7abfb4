"""Opening any supported log: the one entry point the rest of exolog calls.

:func:`open_log` reads a v1 log by :func:`exolog.io.v1.read_log` (the fast path) or,
with a mapping or session facts, decodes it (:func:`decode_log`: v1, ROS 2 bag,
TDMS, CSV or LVM) and aligns the result. :func:`describe_log` is what
``exolog info`` shows.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Callable

import numpy as np
import orjson

from ..errors import LogContentError, UsageError
from .align import truncation_message
from .session import SessionLog, finite_or_none
from .decoded import DecodedLog
from .logformat import check_session_facts, iso_utc
from .mapping import V1, ChannelMapping, load_mapping, session_info
from .reader import open_regular
from .ros2 import read_bag
from .tdms import read_tdms
from .text import read_text
from .v1 import read_log, read_v1_topics

__all__ = ["FOREIGN_SUFFIXES", "decode_log", "open_log", "describe_log", "describe_session",
           "format_info"]

#: Suffixes of files that are never v1 logs: they need a channel mapping.
FOREIGN_SUFFIXES = (".tdms", ".csv", ".tsv", ".lvm", ".txt")


def _mapping_of(mapping: ChannelMapping | str | Path | None) -> ChannelMapping:
    if mapping is None:
        return V1
    if isinstance(mapping, ChannelMapping):
        return mapping
    return load_mapping(mapping)


def _decode_v1(path: Path, progress: Callable[[int, int], None] | None) -> DecodedLog:
    """A v1 log as decoded topics; a file without v1 data is named as not a v1 log."""
    topics, info, problems, res = read_v1_topics(path, progress)
    if "/exo/joint" not in topics:
        have = ", ".join(sorted(res.counts)) or "none"
        raise LogContentError(f"this is not a v1 log (no /exo/joint; topics: {have}); give "
                              "--mapping FILE saying where each signal is (a ROS 2 bag: "
                              "examples/mappings/ros2_jointstate.toml)", path)
    return DecodedLog(path, V1, info, topics, problems, truncation_message(res, res.salvaged),
                      res.bytes_lost, res.size, sorted(res.skipped))


def _ts_from_stamps(joint: tuple[Any, dict] | None) -> float | None:
    if joint is None or len(joint[0]) < 2:
        return None
    d = np.diff(np.sort(joint[0]))
    d = d[d > 0]
    if not len(d):
        return None
    ts = round(float(np.median(d)) / 1e9, 4)
    return ts if ts > 0 else None


def decode_log(path: str | Path, mapping: ChannelMapping | str | Path | None = None,
               facts: dict[str, Any] | None = None,
               progress: Callable[[int, int], None] | None = None) -> DecodedLog:
    """Decode ``path`` through ``mapping`` (a file, a parsed mapping, or None for v1).

    ``facts`` (``--fact``) override the mapping's ``[session]`` and the log's own.

    Raises
    ------
    ConfigError
        A wrong mapping file or fact, or a mapped field that is not a number.
    LogContentError
        The mapping names a topic, joint, field, group, channel or column the log
        lacks (the message lists what it has); without a mapping, a file that is
        not a v1 log.
    LogError
        An unreadable file, or a mapped topic whose message encoding has no decoder.
    """
    path = Path(path)
    m = _mapping_of(mapping)
    open_regular(path).close()
    if m is V1:
        dec = _decode_v1(path, progress)
    elif m.format == "mcap":
        dec = read_bag(path, m, progress)
    elif m.format == "tdms":
        dec = read_tdms(path, m)
    else:
        dec = read_text(path, m)
    base = dec.info
    merged = {**m.session, **(facts or {})}
    if base is None or merged:
        ts_guess = _ts_from_stamps(dec.topics.get("/exo/joint"))
        info, notes = session_info(merged, base=base, ts_from_stamps_s=ts_guess,
                                   where="session facts", path=m.path)
        dec.info = info
        dec.problems.extend(("session", n) for n in notes)
    if dec.info is not None:
        check_session_facts(dec.info, path, facts, m.session, m.path)
    return dec


def open_log(path: str | Path, mapping: ChannelMapping | str | Path | None = None,
             facts: dict[str, Any] | None = None, *, strict: bool = False,
             progress: Callable[[int, int], None] | None = None) -> SessionLog:
    """Read any supported log into a :class:`~exolog.io.session.SessionLog`.

    Parameters
    ----------
    path
        The log: a v1 ``.mcap``, or with ``mapping`` a ROS 2 bag, TDMS, CSV or LVM file.
    mapping
        A channel mapping (file or parsed, :mod:`exolog.io.mapping`); None for v1.
    facts
        Session facts that override the log's and the mapping's (``--fact``).
    strict
        Data-quality problems are errors (:func:`exolog.io.v1.read_log`).
    progress
        Called as ``progress(bytes_done, bytes_total)`` while an MCAP file is read.
    """
    path = Path(path)
    if mapping is None and not facts:
        if path.suffix.lower() in FOREIGN_SUFFIXES:
            kind = path.suffix.lower().lstrip(".").upper()
            raise UsageError(f"{path}: a {kind} file is not a v1 log; give --mapping FILE "
                             "saying where each signal is (see examples/mappings/)")
        return read_log(path, strict=strict, progress=progress)
    return decode_log(path, mapping, facts, progress).session(strict=strict)


def describe_log(path: str | Path, strict: bool = False, mapping: str | Path | None = None,
                 facts: dict[str, Any] | None = None) -> dict[str, Any]:
    """What ``exolog info LOG [--json]`` shows, as a JSON-serialisable dict.

    Keys: ``file``, ``size_bytes``, ``start_time_utc``, ``start_ns``, ``duration_s``,
    ``sample_time_s``, ``samples``, ``session`` (all fields, or None), ``topics``
    (per topic: :meth:`~exolog.io.session.TopicQuality.to_dict`), ``truncated``,
    ``bytes_lost``, ``missing_topics``, ``ruled_out``, ``unknown_topics``, ``warnings``.
    """
    return describe_session(open_log(path, mapping=mapping, facts=facts, strict=strict))


def describe_session(log: SessionLog) -> dict[str, Any]:
    """The :func:`describe_log` dict of a session already read."""
    session = None
    if log.info is not None:
        session = log.info.to_message()
        session["geometry"] = dict(session["geometry"])
        session = json.loads(orjson.dumps(session, option=orjson.OPT_SERIALIZE_NUMPY,
                                          default=str))
    return {
        "file": str(log.path),
        "size_bytes": log.size_bytes,
        "start_time_utc": iso_utc(log.start_ns),
        "start_ns": log.start_ns,
        "duration_s": finite_or_none(log.duration_s),
        "sample_time_s": finite_or_none(log.sample_time_s),
        "samples": len(log.t_s),
        "session": session,
        "topics": {t: q.to_dict() for t, q in log.topics.items()},
        "truncated": log.truncated,
        "bytes_lost": log.bytes_lost,
        "missing_topics": list(log.missing_topics),
        "ruled_out": dict(log.ruled_out),
        "unknown_topics": list(log.unknown_topics),
        "warnings": list(log.warnings),
    }


def _fmt(x: Any, spec: str = "") -> str:
    if x is None:
        return "-"
    return format(x, spec) if spec else str(x)


def _size(n: int) -> str:
    return f"{n / 1e6:.1f} MB" if n >= 1e5 else f"{n} B"


def format_info(d: dict[str, Any]) -> str:
    """Human-readable, aligned text of a :func:`describe_log` dict."""
    lines = []

    def kv(k: str, v: str) -> None:
        lines.append(f"{k:<20}{v}")

    kv("file", f"{d['file']} ({_size(d['size_bytes'])})")
    kv("start", d["start_time_utc"])
    kv("duration", f"{_fmt(d['duration_s'], '.2f')} s ({d['samples']} samples at "
                   f"{_fmt(d['sample_time_s'], 'g')} s)")
    if d["truncated"]:
        kv("truncated", f"yes, {d['bytes_lost']} bytes in the incomplete last record")
    else:
        kv("truncated", "no")
    s = d["session"]
    if s is None:
        kv("session", "none (no /exo/session; defaults apply)")
    else:
        kv("session", "")
        for k, v in s.items():
            if isinstance(v, dict):
                v = ", ".join(f"{a}={b}" for a, b in v.items()) or "{}"
            kv(f"  {k}", str(v))
    lines.append("")
    head = (f"{'topic':<15}{'count':>8}{'rate_Hz':>9}{'dur_s':>9}{'gaps':>7}{'runs':>6}"
            f"{'longest_s':>10}{'dup':>5}{'ooo':>5}{'NaN':>6}{'sat':>6}{'oor':>6}"
            f"{'jitter_ms':>10}")
    lines.append(head)
    lines.append("-" * len(head))
    for t, q in d["topics"].items():
        lines.append(
            f"{t:<15}{q['count']:>8}{_fmt(q['rate_hz'], '.2f'):>9}"
            f"{_fmt(q['duration_s'], '.2f'):>9}{q['gaps']['slots']:>7}{q['gaps']['runs']:>6}"
            f"{_fmt(q['gaps']['longest_s'], '.2f'):>10}{q['duplicates']:>5}"
            f"{q['out_of_order']:>5}{sum(q['nan'].values()):>6}"
            f"{sum(q['saturated'].values()):>6}{sum(q['out_of_range'].values()):>6}"
            f"{_fmt(q['max_jitter_ms'], '.2f'):>10}")
    lines.append("")
    kv("missing", ", ".join(d["missing_topics"]) or "none")
    for a, r in d["ruled_out"].items():
        kv("  ruled out", f"{a}: {r}")
    if d["unknown_topics"]:
        kv("ignored", ", ".join(d["unknown_topics"]))
    kv("warnings", str(len(d["warnings"])))
    return "\n".join(lines)
