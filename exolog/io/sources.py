"""Readers of other loggers' files: ROS 2 MCAP bags, LabVIEW TDMS, CSV and LVM.

Each reader turns a file and a channel mapping (:mod:`exolog.io.mapping`) into the
per-topic arrays of log format v1 — raw stamps and values in exolog's units — and
:func:`exolog.io.ingest.session_from_topics` aligns them with the very code that reads
v1 logs, so gaps, duplicates, NaN and truncation are reported the same way.

ROS 2 bags (CDR)
    Messages are found by exolog's own record walker (:class:`exolog.io.ingest._Reader`:
    truncated files, CRCs, chunks in file order) and decoded with
    mcap-ros2-support's decoder. Decoding every message with it runs at about 20k
    messages/s, too slow for an hour of 100 Hz topics, so it decodes *one*
    message per layout: a tracing reader records where each numeric leaf lies and
    a decode with those leaves replaced by sentinels says which leaf is which
    field. Every message of the same length whose other bytes (string and sequence
    lengths, joint names, frame id, padding) equal that message's has the same
    layout, and its values are read for all messages at once with numpy. The
    first and last message of each chunk are checked against the full decoder;
    any message of another layout (joints renamed or reordered, a longer frame id)
    is decoded by mcap-ros2-support message by message. See ``bench/bench_ros2.py``.
JSON
    ROS-style JSON messages (``header.stamp.{sec,nanosec}``, ``name``/``position``
    arrays) are parsed with orjson one chunk at a time.
TDMS
    npTDMS; the time is the waveform properties (``wf_start_time``,
    ``wf_increment``) or a time channel; an incomplete last segment is read as far
    as it goes, with a warning.
CSV and LVM
    pandas; an optional unit row under the header supplies units the mapping
    leaves out; LVM's header gives the start time and decimal separator.
"""

from __future__ import annotations

import logging
import math
import re
import struct
import warnings as _warnings
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np
import orjson

from ..errors import ConfigError, LogContentError, LogError, UsageError
from .ingest import (_FOREIGN_SUFFIXES, SessionLog, check_session_facts, _assemble, _Group,
                     _Reader, read_log, session_from_topics)
from .logformat import TOPICS, SessionInfo
from .mapping import V1, ChannelMapping, load_mapping, session_info

__all__ = ["DecodedLog", "decode_log", "open_log", "read_source"]

_NS = 1_000_000_000
#: Layouts of one topic decoded by template before the rest go message by message.
_MAX_TEMPLATES = 8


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
        """Aligned series and quality report (:func:`exolog.io.ingest.session_from_topics`)."""
        return session_from_topics(self.path, self.info, self.topics, strict=strict,
                                   problems=self.problems, truncation=self.truncation,
                                   bytes_lost=self.bytes_lost, size_bytes=self.size_bytes,
                                   unknown_topics=self.unknown_topics)


# --------------------------------------------------------------------------- entry points


def _mapping_of(mapping: ChannelMapping | str | Path | None) -> ChannelMapping:
    if mapping is None:
        return V1
    if isinstance(mapping, ChannelMapping):
        return mapping
    return load_mapping(mapping)


def decode_log(path: str | Path, mapping: ChannelMapping | str | Path | None = None,
               facts: dict[str, Any] | None = None,
               progress: Callable[[int, int], None] | None = None) -> DecodedLog:
    """Decode ``path`` through ``mapping`` (a file, a parsed mapping, or None for v1).

    ``facts`` (``--fact``) override the mapping's ``[session]`` and the log's own.

    Raises
    ------
    ConfigError
        A wrong mapping file or fact.
    LogContentError
        The mapping names a topic, joint, field, group, channel or column the log
        lacks (the message lists what it has).
    LogError
        An unreadable file, or a mapped topic whose message encoding has no decoder.
    """
    path = Path(path)
    m = _mapping_of(mapping)
    if not path.exists():
        raise LogError("no such file; check the path", path)
    if m is V1:
        dec = _read_v1(path, progress)
    elif m.format == "mcap":
        dec = _read_mcap(path, m, progress)
    elif m.format == "tdms":
        dec = _read_tdms(path, m)
    else:
        dec = _read_text(path, m)
    base = dec.info
    merged = {**m.session, **(facts or {})}
    if base is None or merged:
        ts_guess = _ts_from_stamps(dec.topics.get("/exo/joint"))
        info, notes = session_info(merged, base=base, ts_from_stamps_s=ts_guess,
                                   where=m.name, path=m.path)
        dec.info = info
        dec.problems.extend(("session", n) for n in notes)
    if dec.info is not None:
        check_session_facts(dec.info, path, facts, m.session, m.path)
    return dec


def open_log(path: str | Path, mapping: ChannelMapping | str | Path | None = None,
             facts: dict[str, Any] | None = None, strict: bool = False,
             progress: Callable[[int, int], None] | None = None) -> SessionLog:
    """Read any supported log into a :class:`~exolog.io.ingest.SessionLog`.

    Without a mapping or facts a v1 log is read by :func:`exolog.io.ingest.read_log`
    (the fast path); otherwise :func:`decode_log` then
    :func:`~exolog.io.ingest.session_from_topics`.
    """
    path = Path(path)
    if mapping is None and not facts:
        if path.suffix.lower() in _FOREIGN_SUFFIXES:
            kind = path.suffix.lower().lstrip(".").upper()
            raise UsageError(f"{path}: a {kind} file is not a v1 log; give --mapping FILE "
                             "saying where each signal is (see examples/mappings/)")
        return read_log(path, strict=strict, progress=progress)
    return decode_log(path, mapping, facts, progress).session(strict=strict)


def read_source(path: str | Path, mapping: ChannelMapping | str | Path | None = None,
                facts: dict[str, Any] | None = None) -> DecodedLog:
    """Alias of :func:`decode_log` (the name the converters use)."""
    return decode_log(path, mapping, facts)


def _ts_from_stamps(joint: tuple[np.ndarray, dict] | None) -> float | None:
    if joint is None or len(joint[0]) < 2:
        return None
    d = np.diff(np.sort(joint[0]))
    d = d[d > 0]
    if not len(d):
        return None
    ts = round(float(np.median(d)) / 1e9, 4)
    return ts if ts > 0 else None


# --------------------------------------------------------------------------- merging


def _merge(path: Path, topic: str, entries: list[tuple[str, np.ndarray, np.ndarray]],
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


def _assemble_topics(path: Path, per_signal: dict[str, tuple[np.ndarray, np.ndarray]],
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
            out[topic] = _merge(path, topic, entries, problems)
    return out


# --------------------------------------------------------------------------- field paths

_PART = re.compile(r"([^.\[\]]+)|\[(\d+)\]")


def _parts(path: str) -> list[str | int]:
    return [int(i) if i else k for k, i in _PART.findall(path)]


class _Missing(Exception):
    """A field path or joint not in a message: ``what`` it was, ``has`` the alternatives."""

    def __init__(self, what: str, has: list[str]) -> None:
        super().__init__(what)
        self.what, self.has = what, has


def _fields_of(obj: Any) -> list[str]:
    if isinstance(obj, dict):
        return list(obj)
    slots = getattr(type(obj), "__slots__", None)
    return list(slots) if slots else [k for k in vars(obj)] if hasattr(obj, "__dict__") else []


def _get(obj: Any, part: str | int, path: str) -> Any:
    if isinstance(part, int):
        try:
            return obj[part]
        except (IndexError, TypeError, KeyError):
            n = len(obj) if hasattr(obj, "__len__") else 0
            raise _Missing(f"index {part} in {path!r}", [f"0..{n - 1}" if n else "(empty)"]) \
                from None
    if isinstance(obj, dict):
        if part in obj:
            return obj[part]
    elif part in _fields_of(obj):
        return getattr(obj, part)
    raise _Missing(f"field {part!r} (of {path!r})", _fields_of(obj))


def _leaf(msg: Any, parts: list[str | int], joint: str | None, path: str) -> Any:
    obj = msg
    if joint is not None:
        names = list(_get(msg, "name", "name"))
        try:
            idx = names.index(joint)
        except ValueError:
            raise _Missing(f"joint {joint!r}", [str(n) for n in names]) from None
        for p in parts:
            obj = _get(obj, p, path)
        try:
            return obj[idx]
        except IndexError:
            return math.nan  # JointState allows empty velocity/effort arrays
    for p in parts:
        obj = _get(obj, p, path)
    return obj


#: A leaf to read: (field path, joint name or None).
_Spec = tuple[str, str | None]
_SEC: _Spec = ("header.stamp.sec", None)
_NSEC: _Spec = ("header.stamp.nanosec", None)


def _number(v: Any) -> float:
    if isinstance(v, bool):
        return float(v)
    if isinstance(v, (int, float)):
        return float(v)
    if v is None:
        return math.nan
    raise TypeError(type(v).__name__)


# --------------------------------------------------------------------------- MCAP


class _BagReader(_Reader):
    """exolog's record walker keeping every channel's raw messages (no v1 checks)."""

    def __init__(self, path: Path, wanted: set[str],
                 progress: Callable[[int, int], None] | None) -> None:
        super().__init__(path, progress)
        self.wanted = wanted
        self.groups: dict[int, list[tuple[tuple[int, int], _Group]]] = {}
        self.counts: dict[str, int] = {}

    def _resolve(self, cid: int) -> str | None | bool:
        if cid in self.checked:
            return self.checked[cid]
        ch = self.channels.get(cid)
        if ch is None:
            return False
        topic, _enc, sid = ch
        if sid != 0 and sid not in self.schemas:
            return False
        self.checked[cid] = topic
        return topic

    def _decode(self, topic: str, key: tuple[int, int], grp: _Group) -> None:
        self.counts[topic] = self.counts.get(topic, 0) + len(grp.times)
        if topic in self.wanted:
            self.groups.setdefault(grp.cid, []).append((key, grp))


class _Template:
    """One message layout: its bytes, which of them are structure, and where each leaf is."""

    __slots__ = ("length", "smask", "sbytes", "where")

    def __init__(self, data: bytes, smask: np.ndarray,
                 where: dict[_Spec, tuple[int, int, np.dtype]]) -> None:
        self.length = len(data)
        self.smask = smask
        self.sbytes = np.frombuffer(data, np.uint8)[smask]
        self.where = where


class _CdrTopic:
    """Decodes one ROS 2 topic's messages with mcap-ros2-support (module docstring)."""

    def __init__(self, topic: str, schema_name: str, schema_text: str,
                 specs: list[_Spec]) -> None:
        from mcap_ros2._dynamic import generate_dynamic

        self.topic = topic
        self.schema_name = schema_name
        self.decode = generate_dynamic(schema_name, schema_text)[schema_name]
        self.specs = specs
        self.templates: list[_Template] = []
        self.fast = True
        try:  # the tracing needs the decoder's internals; without them, message by message
            from mcap_ros2._cdr import CdrReader
            from mcap_ros2._dynamic import TimeDefinition, _for_each_msgdef, _read_complex_type

            msgdefs: dict[str, Any] = {"builtin_interfaces/Time": TimeDefinition,
                                       "builtin_interfaces/Duration": TimeDefinition}

            def keep(cur: str, short: str, msgdef: Any) -> None:
                msgdefs[cur] = msgdefs[short] = msgdef

            _for_each_msgdef(schema_name, schema_text, keep)
            self._msgdefs = msgdefs
            self._read_complex = _read_complex_type
            self._tracer = _tracer_class(CdrReader)
        except Exception:  # noqa: BLE001 - any change of internals means: no fast path
            self.fast = False

    # -- layout discovery
    def _trace(self, data: bytes) -> tuple[list[tuple[int, int, str]], int]:
        """The numbers read from ``data`` (offset, size, struct format) and the end offset."""
        r = self._tracer(data)
        self._read_complex(self._msgdefs[self.schema_name], self._msgdefs, r, {})
        return r.numeric, r.offset

    def template(self, data: bytes) -> _Template | None:
        """The layout of message ``data``, or None if it cannot be read by layout."""
        try:
            regions, end = self._trace(data)
            offsets = [o for o, _, _ in regions]
            little = data[1] & 1 == 1
            order = "little" if little else "big"
            leaves = []
            for o, size, fmt in regions:
                if fmt[-1] in "Ii":
                    # A uint32 may be a string length (sequence lengths are read apart):
                    # made huge, a length moves every later offset or breaks the decode.
                    trial = bytearray(data)
                    val = int.from_bytes(data[o:o + size], order)
                    trial[o:o + size] = (val ^ 0x40000000).to_bytes(size, order)
                    try:
                        t_regions, t_end = self._trace(bytes(trial))
                        same = t_end == end and [x for x, _, _ in t_regions] == offsets
                    except Exception:  # noqa: BLE001 - the decoder failed: structure
                        same = False
                    if not same:
                        continue
                leaves.append((o, size, fmt))
            buf = bytearray(data)
            sentinel: dict[Any, tuple[int, int, str]] = {}
            for i, (o, size, fmt) in enumerate(leaves):
                base, step = {8: (0x3FF0000000000000, 1 << 20), 4: (0x3F800000, 1 << 4),
                              2: (0x3C00, 1)}.get(size, (None, 0))
                if base is None:
                    continue
                raw = (base + (i + 1) * step).to_bytes(size, "little" if little else "big")
                buf[o:o + size] = raw
                sentinel[struct.unpack(fmt, raw)[0]] = (o, size, fmt)
            smsg = self.decode(bytes(buf))
            where = {}
            for spec in self.specs:
                v = _leaf(smsg, _parts(spec[0]), spec[1], spec[0])
                hit = sentinel.get(v) if isinstance(v, (int, float)) and not isinstance(
                    v, bool) else None
                if hit is None:
                    return None
                where[spec] = (hit[0], hit[1], np.dtype(hit[2]))
            smask = np.ones(len(data), bool)
            for o, size, _ in leaves:
                smask[o:o + size] = False
            return _Template(data, smask, where)
        except Exception:  # noqa: BLE001 - an odd layout (or a missing joint): decode it
            return None    # message by message, which reports what is missing

    # -- decoding
    def slow(self, data: bytes) -> dict[_Spec, float]:
        msg = self.decode(data)
        return {s: _number(_leaf(msg, _parts(s[0]), s[1], s[0])) for s in self.specs}

    def run(self, grp: _Group, out: dict[_Spec, np.ndarray], start: int,
            bad: list[tuple[int, _Missing]]) -> None:
        """Fill ``out[spec][start:start + n]`` with the values of group ``grp``."""
        n = len(grp.lens)
        done = np.zeros(n, bool)
        src, offs, lens = grp.src, grp.offs, grp.lens
        if self.fast:
            for _ in range(_MAX_TEMPLATES + 1):
                for tpl in self.templates:
                    todo = np.flatnonzero(~done)
                    cand = todo[lens[todo] == tpl.length]
                    if not len(cand):
                        continue
                    rows = src[offs[cand][:, None] + np.arange(tpl.length)]
                    ok = (rows[:, tpl.smask] == tpl.sbytes).all(axis=1)
                    if not ok.any():
                        continue
                    hit, rows = cand[ok], rows[ok]
                    for spec, (o, size, dt) in tpl.where.items():
                        out[spec][start + hit] = np.ascontiguousarray(
                            rows[:, o:o + size]).view(dt).ravel().astype(np.float64)
                    done[hit] = True
                todo = np.flatnonzero(~done)
                if not len(todo) or len(self.templates) >= _MAX_TEMPLATES:
                    break
                tpl = self.template(grp.message(int(todo[0])))
                if tpl is None:
                    break  # that layout is read message by message
                self.templates.append(tpl)
            # Check the layout reading against the full decoder on this group's ends.
            fast_idx = np.flatnonzero(done)
            for i in sorted({int(fast_idx[0]), int(fast_idx[-1])}) if len(fast_idx) else ():
                ref = self.slow(grp.message(i))
                for spec, v in ref.items():
                    got = out[spec][start + i]
                    if not (got == v or (math.isnan(got) and math.isnan(v))):
                        self.fast = False  # never again for this topic
                        done[:] = False
                        break
                if not self.fast:
                    break
        for i in np.flatnonzero(~done).tolist():
            try:
                vals = self.slow(grp.message(i))
            except _Missing as miss:
                bad.append((start + i, miss))
                continue
            for spec, v in vals.items():
                out[spec][start + i] = v


def _tracer_class(base: type) -> type:
    class _Tracing(base):  # type: ignore[misc, valid-type]
        """A CdrReader that records the offset, size and format of every number read."""

        __slots__ = ("numeric", "_quiet")

        def __init__(self, data: bytes) -> None:
            super().__init__(data)
            self.numeric: list[tuple[int, int, str]] = []
            self._quiet = 0

        def _unpack(self, fn: Any, size: int) -> Any:
            if size > 1:
                self._align(size)
            o = self.offset
            v = fn(self.data, o)[0]
            self.offset += size
            if not self._quiet:
                self.numeric.append((o, size, fn.__self__.format))
            return v

        def sequence_length(self) -> int:
            self._quiet += 1
            try:
                return super().sequence_length()
            finally:
                self._quiet -= 1

    return _Tracing


def _json_values(rows: list[Any], specs: list[_Spec], out: dict[_Spec, np.ndarray],
                 start: int, bad: list[tuple[int, _Missing]]) -> None:
    parsed = [(s, _parts(s[0])) for s in specs]
    for i, d in enumerate(rows):
        try:
            for s, parts in parsed:
                if s == _SEC or s == _NSEC:
                    try:
                        st = d["header"]["stamp"]
                        v = st["sec"] if s == _SEC else st.get("nanosec", st.get("nsec"))
                    except (KeyError, TypeError):
                        raise _Missing("header.stamp {sec, nanosec}",
                                       _fields_of(d) if isinstance(d, dict) else []) from None
                else:
                    v = _leaf(d, parts, s[1], s[0])
                out[s][start + i] = _number(v)
        except _Missing as miss:
            bad.append((start + i, miss))
        except TypeError:
            bad.append((start + i, _Missing("a number", [])))


def _read_mcap(path: Path, m: ChannelMapping, progress: Callable[[int, int], None] | None
               ) -> DecodedLog:
    wanted = set(m.topics())
    rd = _BagReader(path, wanted, progress)
    rd.run()
    problems: list[tuple[str, str]] = []
    have = rd.counts
    listing = ", ".join(f"{t} ({n})" for t, n in sorted(have.items())) or "none"
    for t in m.topics():
        if t not in have:
            sigs = [s for s, src in m.signals.items() if src.topic == t]
            raise LogContentError(f"{m.name}: signals.{sigs[0]}: topic {t} is not in the log; "
                                  f"the log has: {listing}; fix the mapping", path)
    by_topic: dict[str, list[int]] = {}
    for cid, (topic, _e, _s) in rd.channels.items():
        by_topic.setdefault(topic, []).append(cid)
    ignored = sorted(t for t in have if t not in wanted)
    if ignored:
        problems.append(("unknown_topics", "topics the mapping does not use: "
                         + ", ".join(f"{t} ({have[t]})" for t in ignored)))

    per_signal: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    info = None
    for topic in wanted:
        cids = [c for c in by_topic.get(topic, []) if c in rd.groups]
        if not cids:
            continue
        pieces = sorted((k, g) for c in cids for k, g in rd.groups[c])
        sigs = [s for s, src in m.signals.items() if src.topic == topic]
        enc, sname, senc, sdata = _encoding(rd, cids[0])
        for c in cids[1:]:
            if _encoding(rd, c)[:3] != (enc, sname, senc):
                raise LogError(f"topic {topic} has channels of different encodings; "
                               "exolog reads one encoding a topic", path)
        uses_header = any((m.signals[s].time or m.time) == "header" for s in sigs)
        specs: list[_Spec] = list(dict.fromkeys(
            (m.signals[s].field or "data", m.signals[s].joint) for s in sigs))
        if uses_header:
            specs += [_SEC, _NSEC]
        n = sum(len(g.lens) for _k, g in pieces)
        times = np.concatenate([g.times for _k, g in pieces])
        if len(times) and int(times.max()) > 2**63 - 1:
            raise LogError(f"{topic}: a log_time beyond year 2262 (corrupt stamp)", path)
        log_ns = times.astype(np.int64)
        out = {s: np.full(n, np.nan) for s in specs}
        bad: list[tuple[int, _Missing]] = []
        if enc == "cdr" and senc == "ros2msg":
            try:
                dec = _CdrTopic(topic, sname, sdata.decode("utf-8", "replace"), specs)
            except Exception as exc:  # noqa: BLE001 - the decoder's parse errors vary
                raise LogError(f"topic {topic}: schema {sname!r} does not parse as a "
                               f"ROS 2 message definition ({exc})", path) from None
            start = 0
            for _k, g in pieces:
                dec.run(g, out, start, bad)
                start += len(g.lens)
        elif enc == "json":
            start = 0
            for _k, g in pieces:
                try:
                    rows = orjson.loads(g.joined)
                except orjson.JSONDecodeError:
                    raise LogError(f"topic {topic}: messages are not valid JSON; the "
                                   "file is corrupt", path) from None
                _json_values(rows, specs, out, start, bad)
                start += len(g.lens)
        else:
            what = f"message encoding {enc!r}" + (f" (schema encoding {senc!r})"
                                                   if senc else "")
            raise LogError(f"topic {topic} has {what}, which exolog cannot decode; it "
                           "decodes cdr (ROS 2, ros2msg schemas) and json; re-record or "
                           "convert that topic", path)
        if bad:
            if len(bad) == n or bad[0][0] == 0:
                miss = bad[0][1]
                sig = next((x for x in sigs if m.signals[x].joint
                            and repr(m.signals[x].joint) in miss.what), sigs[0])
                raise LogContentError(
                    f"{m.name}: signals.{sig}: {miss.what} is not in topic {topic} "
                    f"({sname}); the message has: {', '.join(miss.has) or 'nothing'}; fix "
                    "the mapping", path)
            problems.append(("field", f"{topic}: {len(bad)} messages lack a mapped field or "
                                      f"joint ({bad[0][1].what}); those samples are NaN"))
        if uses_header:
            hdr = np.rint(out[_SEC]).astype(np.int64) * _NS + np.rint(
                np.nan_to_num(out[_NSEC])).astype(np.int64)
        for s in sigs:
            src = m.signals[s]
            t = hdr if (src.time or m.time) == "header" else log_ns
            per_signal[s] = (t, src.convert(out[(src.field or "data", src.joint)]))

    truncation, lost = None, 0
    if rd.truncated_at is not None:
        lost = rd.size - rd.truncated_at
        truncation = (f"truncated at byte {rd.truncated_at} of {rd.size} (power cut while "
                      "logging?); recovered {end_s} s, the rest is lost")
    topics = _assemble_topics(path, per_signal, m, problems)
    return DecodedLog(path, m, info, topics, problems, truncation, lost, rd.size,
                      sorted(t for t in have if t not in wanted))


def _read_v1(path: Path, progress: Callable[[int, int], None] | None) -> DecodedLog:
    """A v1 log as decoded topics (for converting it, or reading it with other facts)."""
    rd = _Reader(path, progress)
    rd.run()
    problems: list[tuple[str, str]] = []
    topics = {}
    for topic in TOPICS:
        if topic in rd.accs:
            t, cols, ooo, _back = _assemble(rd.accs[topic])
            topics[topic] = (t, cols)
            if ooo:
                problems.append(("out_of_order", f"{topic}: log_time goes backwards {ooo} "
                                                 "times; sorted by time"))
    info = None
    if rd.session_rows:
        row = sorted(rd.session_rows, key=lambda r: r[0])[0][1]
        try:
            info = SessionInfo.from_message(row)
        except ConfigError as exc:
            raise LogError(f"{exc.message}; fix the logger's session record", path) from None
    truncation, lost = None, 0
    if rd.truncated_at is not None:
        lost = rd.size - rd.truncated_at
        truncation = (f"truncated at byte {rd.truncated_at} of {rd.size} (power cut while "
                      "logging?); recovered {end_s} s, the rest is lost")
    return DecodedLog(path, V1, info, topics, problems, truncation, lost, rd.size,
                      sorted(rd.unknown))


def _encoding(rd: _BagReader, cid: int) -> tuple[str, str, str, bytes]:
    _topic, enc, sid = rd.channels[cid]
    name, senc = rd.schemas.get(sid, ("", ""))
    return enc, name, senc, rd.schema_data.get(sid, b"")


# --------------------------------------------------------------------------- TDMS


class _Capture(logging.Handler):
    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.lines: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.lines.append(record.getMessage())


_TDMS_EPOCH_S = 2_082_844_800  # 1904-01-01 (LabVIEW's epoch) to 1970-01-01


def _tdms_ns(value: Any) -> np.ndarray:
    """LabVIEW timestamps (seconds since 1904 + 2^-64 s fractions) → int64 ns, rounded.

    npTDMS's own conversion truncates the fraction (and its default stops at µs).
    """
    if hasattr(value, "second_fractions"):
        sec = np.asarray(value.seconds, dtype=np.int64) - _TDMS_EPOCH_S
        frac = np.asarray(value.second_fractions, dtype=np.uint64).astype(np.float64)
        return sec * _NS + np.rint(frac * (1e9 / 2.0**64)).astype(np.int64)
    return np.asarray(np.asarray(value).astype("datetime64[ns]").astype(np.int64))


def _dt64_ns(value: Any) -> int:
    return int(np.asarray(_tdms_ns(value)).reshape(-1)[0])


def _read_tdms(path: Path, m: ChannelMapping) -> DecodedLog:
    from nptdms import TdmsFile

    problems: list[tuple[str, str]] = []
    cap = _Capture()
    log = logging.getLogger("nptdms")
    log.addHandler(cap)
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
    notes = cap.lines + [str(w.message) for w in caught]
    incomplete = [n for n in notes if re.search(r"incomplete|unknown size|not enough|"
                                                r"truncat|fewer", n, re.I)]
    groups = {g.name: g for g in tf.groups()}
    per_signal: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    start_default = m.start_time_ns
    for sig, src in m.signals.items():
        gname = src.group
        if gname is None:
            if len(groups) != 1:
                raise ConfigError(f"{m.name}: signals.{sig}: give group = ...; the file has "
                                  f"groups {', '.join(groups)}", m.path)
            gname = next(iter(groups))
        if gname not in groups:
            raise LogContentError(f"{m.name}: signals.{sig}: TDMS group {gname!r} is not in "
                                  f"the file; it has: {', '.join(groups) or 'none'}; fix the "
                                  "mapping", path)
        g = groups[gname]
        chans = {c.name: c for c in g.channels()}
        if src.channel not in chans:
            raise LogContentError(f"{m.name}: signals.{sig}: TDMS channel {src.channel!r} is "
                                  f"not in group {gname!r}; it has: {', '.join(chans)}; fix "
                                  "the mapping", path)
        ch = chans[src.channel]
        raw = np.asarray(ch[:], dtype=np.float64)
        tsrc = src.time or m.time
        if tsrc == "waveform":
            props = ch.properties
            if "wf_increment" not in props:
                raise LogContentError(f"{m.name}: signals.{sig}: channel {src.channel!r} has "
                                      "no waveform properties (wf_increment); name a time "
                                      "channel with time = \"...\"", path)
            inc_ns = float(props["wf_increment"]) * 1e9
            if "wf_start_time" in props:
                t0 = _dt64_ns(props["wf_start_time"])
            elif start_default is not None:
                t0 = start_default
            else:
                t0 = 0
                problems.append(("time", f"{src.channel}: no wf_start_time; times count "
                                         "from the Unix epoch (set start_time)"))
            t0 += int(round(float(props.get("wf_start_offset", 0.0)) * 1e9))
            t = t0 + np.rint(np.arange(len(raw)) * inc_ns).astype(np.int64)
        else:
            tg = groups.get(m.time_group or gname)
            tchans = {c.name: c for c in tg.channels()} if tg is not None else {}
            if tsrc not in tchans:
                raise LogContentError(f"{m.name}: time channel {tsrc!r} is not in group "
                                      f"{m.time_group or gname!r}; it has: "
                                      f"{', '.join(tchans) or 'nothing'}; fix the mapping", path)
            tv = tchans[tsrc][:]
            if hasattr(tv, "second_fractions"):
                t = _tdms_ns(tv)
            else:
                t = _times(np.asarray(tv), m, problems, tsrc)
        k = min(len(t), len(raw))
        if len(t) != len(raw):
            problems.append(("truncated" if incomplete else "time",
                             f"{src.channel}: {len(raw)} values but {len(t)} times; "
                             f"used the first {k}"))
        unit = ch.properties.get("unit_string") or ch.properties.get("NI_UnitDescription")
        per_signal[sig] = (t[:k], src.convert(raw[:k], unit if src.unit is None else None))
    topics = _assemble_topics(path, per_signal, m, problems)
    truncation = None
    if incomplete:
        truncation = ("the last TDMS segment is incomplete (power cut while logging?); read "
                      "as far as it goes, recovered {end_s} s (npTDMS: "
                      + incomplete[0].rstrip(".") + ")")
    size = path.stat().st_size
    return DecodedLog(path, m, None, topics, problems, truncation, 0, size, [])


def _times(tv: np.ndarray, m: ChannelMapping, problems: list[tuple[str, str]],
           name: str) -> np.ndarray:
    """A time channel or column → int64 ns since the epoch."""
    if np.issubdtype(tv.dtype, np.datetime64):
        return tv.astype("datetime64[ns]").astype(np.int64)
    if m.time_unit == "datetime" or tv.dtype == object:
        import pandas as pd

        try:
            ts = pd.to_datetime(pd.Series(tv), utc=True)
        except (ValueError, TypeError) as exc:
            raise LogContentError(f"time {name!r}: not times ({exc})", m.path) from None
        return ts.astype("int64").to_numpy()
    scale = {"s": 1e9, "ms": 1e6, "us": 1e3, "ns": 1.0}[m.time_unit]
    rel = np.asarray(tv, dtype=np.float64) * scale
    start = m.start_time_ns
    if start is None:
        start = 0
        problems.append(("time", f"time {name!r} is relative and no start_time is given; "
                                 "times count from the Unix epoch"))
    return start + np.rint(rel).astype(np.int64)


# --------------------------------------------------------------------------- CSV / LVM


def _lvm_header(path: Path) -> tuple[int, dict[str, str]]:
    """Lines before the column header of an LVM file, and its header fields."""
    fields: dict[str, str] = {}
    ends = 0
    with open(path, "r", encoding="latin-1") as fh:
        for i, line in enumerate(fh):
            cells = line.rstrip("\r\n").split("\t")
            if cells[0].startswith("***End_of_Header***"):
                ends += 1
                if ends == 2:
                    return i + 1, fields
                continue
            if len(cells) > 1 and cells[0] and cells[0] not in fields:
                fields[cells[0]] = cells[1]
            if i > 10000:
                break
    if ends == 1:
        return 0, fields  # a header-less data part follows ...
    raise LogError("not a LabVIEW measurement file: no ***End_of_Header*** line", path)


def _read_text(path: Path, m: ChannelMapping) -> DecodedLog:
    import pandas as pd

    problems: list[tuple[str, str]] = []
    skip = m.skip_rows
    sep = m.delimiter
    decimal = m.decimal
    start = m.start_time_ns
    if m.format == "lvm":
        skip, hdr = _lvm_header(path)
        sep = sep or {"Tab": "\t", "Comma": ",", "Semicolon": ";"}.get(
            hdr.get("Separator", "Tab"), "\t")
        decimal = hdr.get("Decimal_Separator", decimal) or decimal
        if start is None and "Date" in hdr and "Time" in hdr:
            from .mapping import parse_time

            t = hdr["Time"].replace(",", ".")
            start = parse_time(f"{hdr['Date'].replace('/', '-')}T{t}", "LVM header", path)
    try:
        df = pd.read_csv(path, sep=sep or None, decimal=decimal, skiprows=skip,
                         engine="python" if sep is None else "c", dtype=str,
                         skipinitialspace=True, on_bad_lines="warn")
    except (ValueError, pd.errors.ParserError, UnicodeDecodeError) as exc:
        raise LogError(f"not a readable {m.format.upper()} table ({exc})", path) from None
    df.columns = [str(c).strip() for c in df.columns]
    units: dict[str, str] = {}
    if m.unit_row and len(df):
        units = {c: str(df.iloc[0][c]).strip() for c in df.columns
                 if isinstance(df.iloc[0][c], str)}
        df = df.iloc[1:]
    cols = list(df.columns)
    mm = replace(m, start_time_ns=start)
    if m.time not in cols:
        raise LogContentError(f"{m.name}: time column {m.time!r} is not in the file; it has: "
                              f"{', '.join(cols)}; fix the mapping", path)

    def num(c: str) -> np.ndarray:
        s = df[c].fillna("").str.strip()
        if decimal != ".":
            s = s.str.replace(decimal, ".", regex=False)
        return pd.to_numeric(s, errors="coerce").to_numpy(dtype=np.float64)

    tcol = df[m.time]
    if m.time_unit == "datetime":
        t = _times(tcol.to_numpy(dtype=object), mm, problems, m.time)
    else:
        tv = num(m.time)
        bad_t = ~np.isfinite(tv)
        if bad_t.any():
            problems.append(("time", f"{int(bad_t.sum())} rows without a time dropped"))
        t = _times(tv, mm, problems, m.time)
        t = np.where(bad_t, np.iinfo(np.int64).min, t)
    keep = t != np.iinfo(np.int64).min
    per_signal: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for sig, src in m.signals.items():
        if src.column not in cols:
            raise LogContentError(f"{m.name}: signals.{sig}: column {src.column!r} is not in "
                                  f"the file; it has: {', '.join(cols)}; fix the mapping", path)
        unit = units.get(src.column) if src.unit is None else None
        cell = df[src.column]
        # An empty cell is "no sample" (a slower signal's row), unlike a NaN token.
        present = keep & ~(cell.isna() | (cell.str.strip() == "")).to_numpy()
        per_signal[sig] = (t[present], src.convert(num(src.column)[present], unit))
    topics = _assemble_topics(path, per_signal, m, problems)
    return DecodedLog(path, m, None, topics, problems, None, 0, path.stat().st_size, [])


def iter_topics(dec: DecodedLog) -> Iterable[str]:
    """The v1 topics a decoded log has, in SPEC order."""
    return [t for t in TOPICS if t in dec.topics]
