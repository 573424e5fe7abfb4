"""Reading log format v1: the channels, their JSON, the session record.

:func:`read_log` walks the file with :class:`~exolog.io.reader.RecordWalker`,
decodes each v1 topic's groups with :class:`V1JsonDecoder` and hands the samples to
:func:`exolog.io.align.align_topics`.

Decoding
--------
A group of messages that are all flat ``{"k1": num, ...}`` objects with one key order
has its keys stripped by one pass (:func:`_values`, compiled by numba once a
process has read tens of megabytes, ``re`` before; any JSON whitespace, as
``json.dumps`` writes by default, is skipped) and its values decoded by one
``orjson`` call into one ``n x keys`` float array. Anything else (strings,
booleans, nesting, NaN tokens, differing keys) goes through the general path: one
``orjson`` call on the joined ``[m1,m2,...]`` (stdlib ``json`` for NaN/Infinity
tokens), one float array per field. A message nested deeper than
:data:`MAX_JSON_DEPTH` is a bad sample (counted, all its fields NaN), never a crash.
About 27x faster than ``mcap``'s ``make_reader(f).iter_messages()`` + ``json.loads``;
see ``bench/bench_ingest.py``.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
import orjson

from .._jit import njit, tiered
from ..errors import ConfigError, LogContentError, LogError
from .align import (Problems, SessionLog, TopicSamples, align_topics,
                    truncation_message)
from .decoder import DecodedGroup, FieldSpec, decoder_for
from .logformat import TOPICS, SessionInfo, check_session_facts, iso_utc
from .reader import Channel, MessageGroup, RecordWalker, Schema, WalkResult

__all__ = ["MAX_JSON_DEPTH", "V1JsonDecoder", "V1JsonDecoders", "V1Topics", "read_log",
           "read_v1_topics"]

#: JSON nesting a message may have (v1 messages are flat; the session has 3 levels).
MAX_JSON_DEPTH = 64
_I64_MAX = 2**63 - 1


# --------------------------------------------------------------------------- fast path


@njit
def _ws(src: np.ndarray, p: int, e: int) -> int:
    """First position at or after ``p`` that is not JSON whitespace."""
    while p < e and (src[p] == 32 or src[p] == 9 or src[p] == 10 or src[p] == 13):
        p += 1
    return p


#: JSON whitespace and a value the fast path takes (``null`` or a number's characters).
_WS = rb"[ \t\n\r]*"
_VALUE = rb"(null|[-0-9][-+.eE0-9]*)"
#: A key of the first message, its value, and a comma (or the closing brace, the end).
_FIRST_KEY = re.compile(rb'"([^"\\]*)"' + _WS + rb":" + _WS + _VALUE + _WS
                        + rb"(?:(,)" + _WS + rb"|\}" + _WS + rb"\Z)")
_OPEN = re.compile(_WS + rb"\{" + _WS)
#: Bytes the message pattern matches outside its keys: never the separator.
_SYNTAX = frozenset(b' \t\n\r{}":,-+.eE0123456789nul')
#: Message bytes a process strips with ``re`` before compiling :func:`_values`: at
#: 30-60 MB/s about the second of CPU numba takes to compile it (the bundled sessions
#: are 1 MB each, an hour of log 90 MB).
VALUES_COMPILE_FROM_BYTES = 32 * 2**20


def _first_keys(src: np.ndarray, pos: int, end: int) -> tuple[list[bytes], list[int]] | None:
    """Keys of the flat numeric message ``src[pos:end]`` and where they start (None: not
    that form)."""
    o = _OPEN.match(src, pos, end)
    if o is None:
        return None
    keys, starts, pos = [], [], o.end()
    while True:
        kv = _FIRST_KEY.match(src, pos, end)
        if kv is None:
            return None
        keys.append(kv.group(1))
        starts.append(kv.start(1))
        if kv.group(3) is None:  # the closing brace, then only whitespace
            return keys, starts
        pos = kv.end()


def _message_pattern(sep: int, keys: list[bytes]) -> re.Pattern[bytes]:
    """The byte ``sep``, then one message with exactly ``keys`` in order, each value
    captured, up to the next ``sep`` or the end."""
    pairs = (rb'"' + re.escape(k) + rb'"' + _WS + rb":" + _WS + _VALUE + _WS for k in keys)
    s = re.escape(bytes([sep]))
    return re.compile(s + _OPEN.pattern + (rb"," + _WS).join(pairs) + rb"\}" + _WS
                      + rb"(?=" + s + rb"|\Z)")


def _values_py(src: np.ndarray, offs: np.ndarray, lens: np.ndarray
               ) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_values` for small groups, with ``re``: the same answer, bit for bit.

    The first message gives the keys; a pattern made of them (the keys literal, each
    value captured) must then match every message whole. The messages are joined
    with a separator byte that no key holds and that the pattern matches only as
    its first byte, a match running up to the next separator: as many matches as
    separators as messages are the messages one by one.
    """
    fail = (0, np.empty(0, np.int64), np.empty(0, np.int64), np.empty(0, np.uint8))
    n = len(offs)
    if n == 0:
        return fail
    first = _first_keys(src, int(offs[0]), int(offs[0] + lens[0]))
    if first is None:
        return fail
    keys, starts = first
    sep = next(b for b in range(256) if b not in _SYNTAX and all(b not in k for k in keys))
    # Slices of bytes are the quickest to join: the chunk's own bytes when src is them.
    whole = src.base if type(src.base) is bytes and len(src.base) == src.size else \
        src.tobytes()
    s = bytes([sep])
    body = s + s.join([whole[o:o + m] for o, m in zip(offs.tolist(), lens.tolist())])
    rows = _message_pattern(sep, keys).findall(body)
    if len(rows) != n or body.count(sep) != n:
        return fail
    flat = rows if len(keys) == 1 else [v for row in rows for v in row]
    out = np.frombuffer(b"[" + b",".join(flat) + b"]", np.uint8).copy()
    return (len(keys), np.array(starts, np.int64), np.array([len(k) for k in keys], np.int64),
            out)


@tiered(_values_py, work=lambda src, offs, lens: int(lens.sum()),
        compile_from=VALUES_COMPILE_FROM_BYTES)
def _values(src: np.ndarray, offs: np.ndarray, lens: np.ndarray
            ) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:
    """The values of flat, numeric messages as one JSON array ``[v11,v12,..,v21,..]``.

    Succeeds only if every message is ``{"k1":v1,"k2":v2,...}`` (JSON whitespace
    anywhere between tokens, no escapes in keys) with the keys of the first message
    in the same order, and every value is ``null`` or a token of ``-+.eE0-9``
    starting with ``-`` or a digit (orjson then checks it is a JSON number).
    Returns ``(number of keys (0: not that form), key offsets and lengths in src
    (of the first message), JSON buffer)``.
    """
    n = offs.shape[0]
    kpos = np.empty(lens[0] // 4 + 1, np.int64)
    klen = np.empty(lens[0] // 4 + 1, np.int64)
    fail = (0, kpos, klen, np.empty(0, np.uint8))
    total = 1
    for i in range(n):
        total += lens[i]
    out = np.empty(total, np.uint8)
    out[0] = 91  # '['
    w = 1
    nk = 0
    for i in range(n):
        p = offs[i]
        e = p + lens[i]
        p = _ws(src, p, e)
        if e - p < 2 or src[p] != 123:  # '{'
            return fail
        p = _ws(src, p + 1, e)
        k = 0
        while True:
            # key
            if p >= e or src[p] != 34:  # '"'
                return fail
            p += 1
            if i == 0:
                q = p
                while q < e and src[q] != 34:
                    if src[q] == 92:  # backslash
                        return fail
                    q += 1
                if q + 1 >= e:
                    return fail
                kpos[k] = p
                klen[k] = q - p
                nk += 1
                p = q + 1
            else:
                if k >= nk:
                    return fail
                kl = klen[k]
                kp = kpos[k]
                if p + kl + 1 >= e or src[p + kl] != 34:
                    return fail
                for j in range(kl):
                    if src[p + j] != src[kp + j]:
                        return fail
                p += kl + 1
            p = _ws(src, p, e)
            if p >= e or src[p] != 58:  # ':'
                return fail
            p = _ws(src, p + 1, e)
            # value
            c = src[p] if p < e else 0
            if c == 110:  # 'n'
                if p + 4 > e or src[p + 1] != 117 or src[p + 2] != 108 or src[p + 3] != 108:
                    return fail
                for j in range(4):
                    out[w + j] = src[p + j]
                w += 4
                p += 4
            elif c == 45 or 48 <= c <= 57:  # '-' or a digit
                while p < e:
                    c = src[p]
                    if (48 <= c <= 57) or c == 45 or c == 43 or c == 46 or c == 101 \
                            or c == 69:
                        out[w] = c
                        w += 1
                        p += 1
                    else:
                        break
            else:
                return fail
            out[w] = 44  # ','
            w += 1
            k += 1
            p = _ws(src, p, e)
            if p >= e:
                return fail
            if src[p] == 44:
                p = _ws(src, p + 1, e)
                continue
            if src[p] == 125 and _ws(src, p + 1, e) == e:  # '}' ends the message
                break
            return fail
        if k != nk:
            return fail
    if nk == 0:
        return fail
    out[w - 1] = 93  # ']' replaces the last ','
    return nk, kpos[:nk], klen[:nk], out[:w]


# --------------------------------------------------------------------------- decoder


class V1JsonDecoder:
    """Decodes one v1 topic's flat JSON messages (module docstring)."""

    def __init__(self, path: Path, topic: str, fields: Sequence[FieldSpec]) -> None:
        self.path, self.topic = path, topic
        self.fields = list(fields)

    def _err(self, msg: str) -> LogError:
        return LogError(msg, self.path)

    def decode(self, group: MessageGroup) -> DecodedGroup:
        cols = self._fast(group)
        if cols is not None:
            n = len(group)
            present = {s for s in self.fields if s[0] in cols}
            return DecodedGroup({s: cols[s[0]] if s[0] in cols else np.full(n, np.nan)
                                 for s in self.fields}, present)
        rows, bad = self.parse(group)
        out = DecodedGroup({}, bad=bad)
        for spec in self.fields:
            f = spec[0]
            try:
                vals = [None if d is None else d.get(f) for d in rows]
            except AttributeError:
                t = next(t for t, d in zip(group.times.tolist(), rows)
                         if d is not None and not isinstance(d, dict))
                raise self._err(f"{self.topic}: message at log_time {t} ns ({iso_utc(t)}) is "
                                "not a JSON object; the file is corrupt or not format v1") \
                    from None
            if any(d is not None and f in d for d in rows):
                out.present.add(spec)
            out.values[spec] = _floats(vals, spec, out.non_numeric)
        return out

    def _fast(self, group: MessageGroup) -> dict[str, np.ndarray] | None:
        """The fields of a group of flat, numeric messages with one key order, or None."""
        nk, kpos, klen, vals = _values(group.src, group.offs, group.lens)
        if nk == 0:
            return None
        src = group.src
        try:
            keys = [bytes(src[p:p + n]).decode("utf-8")
                    for p, n in zip(kpos.tolist(), klen.tolist())]
        except UnicodeDecodeError:
            return None
        if len(set(keys)) != nk:
            return None
        try:
            arr = np.array(orjson.loads(memoryview(vals)), dtype=np.float64)
        except (orjson.JSONDecodeError, OverflowError, TypeError, ValueError):
            return None
        arr = arr.reshape(len(group), nk)
        wanted = {s[0] for s in self.fields}
        # Each field its own array (not a view of ``arr``): alignment releases a
        # topic's pieces field by field, which frees memory only if they share nothing.
        return {k: arr[:, j].copy() for j, k in enumerate(keys) if k in wanted}

    def parse(self, group: MessageGroup) -> tuple[list[Any], int]:
        """Every message as a Python object (None for one nested too deeply), and how
        many were None."""
        try:
            return orjson.loads(group.joined), 0
        except orjson.JSONDecodeError:
            pass
        try:
            rows = json.loads(bytes(group.joined))  # accepts NaN / Infinity tokens
            if _depth_ok(rows):
                return rows, 0
        except (ValueError, UnicodeDecodeError, RecursionError):
            pass
        rows, bad = [], 0
        for i, t in enumerate(group.times.tolist()):
            try:
                row = json.loads(group.message(i))
                ok = _depth_ok(row)
            except RecursionError:
                ok = False
            except (ValueError, UnicodeDecodeError) as exc:
                raise self._err(
                    f"{self.topic}: message at log_time {t} ns ({iso_utc(t)}) is not valid "
                    f"JSON ({exc}); the file is corrupt, re-export it from the logger") \
                    from None
            rows.append(row if ok else None)
            bad += not ok
        return rows, bad


def _depth_ok(obj: Any, limit: int = MAX_JSON_DEPTH) -> bool:
    """Whether ``obj`` nests at most ``limit`` levels (iteratively: no recursion)."""
    stack = [(obj, 0)]
    while stack:
        o, d = stack.pop()
        if isinstance(o, dict):
            o = o.values()
        elif not isinstance(o, list):
            continue
        if d >= limit:
            return False
        stack.extend((x, d + 1) for x in o if isinstance(x, (dict, list)))
    return True


def _floats(vals: list[Any], spec: FieldSpec, non_numeric: dict[FieldSpec, tuple[int, Any]]
            ) -> np.ndarray:
    """Float array; None (JSON null) → NaN; other non-numbers → NaN, counted."""
    if set(map(type, vals)) <= {float, int, type(None)}:
        try:
            return np.array(vals, dtype=np.float64)
        except OverflowError:
            pass
    bad = [v for v in vals if v is not None and (type(v) not in (float, int)
                                                 or abs(v) > 1.7e308)]
    if bad:
        n, example = non_numeric.get(spec, (0, bad[0]))
        non_numeric[spec] = (n + len(bad), example)
    return np.array([v if type(v) is float or (type(v) is int and abs(v) <= 1.7e308)
                     else None for v in vals], dtype=np.float64)


class V1JsonDecoders:
    """:class:`~exolog.io.decoder.DecoderFactory` of log format v1's JSON channels."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def decoder_for(self, channel: Channel, schema: Schema | None,
                    fields: Sequence[FieldSpec]) -> V1JsonDecoder | None:
        if channel.message_encoding != "json":
            return None
        return V1JsonDecoder(self.path, channel.topic, fields)


# --------------------------------------------------------------------------- the sink


class V1Topics:
    """A :class:`~exolog.io.reader.ChannelSink` taking the v1 topics of a file."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.factories = [V1JsonDecoders(path)]
        self.samples: dict[str, TopicSamples] = {}
        self.session_rows: list[tuple[int, Any]] = []
        self.bad_messages: dict[str, int] = {}
        self._decoders: dict[int, Any] = {}

    def accept(self, channel: Channel, schema: Schema | None) -> bool | None:
        topic = channel.topic
        if topic not in TOPICS:
            return False
        if schema is None and channel.schema_id != 0:
            return None
        want = TOPICS[topic].schema
        name, senc = (schema.name, schema.encoding) if schema else ("(none)", "(none)")
        if name != want or senc != "jsonschema" or channel.message_encoding != "json":
            raise LogError(
                f"channel {topic} has schema {name!r} (schema encoding {senc!r}, message "
                f"encoding {channel.message_encoding!r}) but log format v1 wants {want!r} "
                "(jsonschema, json): this is not a v1 log; give --mapping FILE saying where "
                "each signal is (a ROS 2 bag: examples/mappings/ros2_jointstate.toml)",
                self.path)
        fields = [(f, None) for f in TOPICS[topic].fields]
        self._decoders[channel.id] = decoder_for(self.factories, channel, schema, fields)
        return True

    def take(self, key: tuple[int, int], channel: Channel, group: MessageGroup) -> None:
        topic = channel.topic
        dec = self._decoders[channel.id]
        if topic == "/exo/session":
            rows, _bad = dec.parse(group)
            self.session_rows.extend(zip(group.times.tolist(), rows))
            return
        if int(group.times.max()) > _I64_MAX:
            dec.parse(group)  # invalid JSON is reported first
            raise LogError(f"{topic}: a log_time beyond year 2262 (corrupt stamp); "
                           "the file is corrupt", self.path)
        got = dec.decode(group)
        if got.bad:
            self.bad_messages[topic] = self.bad_messages.get(topic, 0) + got.bad
        acc = self.samples.get(topic)
        if acc is None:
            acc = self.samples[topic] = TopicSamples(topic)
        acc.add(key, group.times.astype(np.int64),
                {s[0]: v for s, v in got.values.items()},
                present={s[0] for s in got.present},
                non_numeric={s[0]: v for s, v in got.non_numeric.items()})

    def session(self) -> tuple[SessionInfo | None, int]:
        """The first session message's facts (None without one) and how many there were."""
        if not self.session_rows:
            return None, 0
        rows = sorted(self.session_rows, key=lambda r: r[0])
        try:
            info = SessionInfo.from_message(rows[0][1])
        except ConfigError as exc:
            raise LogError(f"{exc.message}; the session message is unreadable, fix the "
                           "logger's session record", self.path) from None
        return info, len(rows)


def _walk(path: Path, progress: Callable[[int, int], None] | None
          ) -> tuple[V1Topics, WalkResult]:
    sink = V1Topics(path)
    res = RecordWalker(path, sink, progress).run()
    return sink, res


def _file_problems(sink: V1Topics, res: WalkResult, probs: Problems) -> None:
    if res.skipped:
        listed = ", ".join(f"{t} ({n})" for t, n in sorted(res.skipped.items()))
        probs.add("unknown_topics", f"topics not of log format v1 ignored: {listed}")
    if res.unknown_ops:
        probs.add("records", f"{len(res.unknown_ops)} records of unknown type skipped, first "
                             f"at byte {res.unknown_ops[0]} (corrupt, or a newer MCAP?)")
    if res.orphans:
        listed = ", ".join(f"{c} ({n})" for c, n in sorted(res.orphans.items()))
        probs.add("orphans", f"messages on channel ids without a channel record ignored: "
                             f"{listed} (corrupt or incomplete file)")
    for topic, n in sorted(sink.bad_messages.items()):
        probs.add("nan", f"{topic}: {n} messages nested deeper than {MAX_JSON_DEPTH} levels "
                         "(not log format v1) read as bad samples (NaN)")


def read_log(path: str | Path, *, strict: bool = False,
             progress: Callable[[int, int], None] | None = None) -> SessionLog:
    """Read a v1 session log into aligned series on the controller's grid.

    Parameters
    ----------
    path
        The ``.mcap`` file; it is only read.
    strict
        Raise :class:`~exolog.errors.DataQualityError` on the first NaN,
        out-of-range, out-of-order, duplicate or truncation problem instead of warning.
    progress
        Called as ``progress(bytes_done, bytes_total)`` after each chunk.

    Returns
    -------
    SessionLog

    Raises
    ------
    LogError
        Not MCAP, empty, not a regular file, corrupt, truncated before any data, or
        a v1 topic with a foreign schema/encoding.
    LogContentError
        No ``/exo/joint`` messages.
    DataQualityError
        Under ``strict``, see above.
    """
    path = Path(path)
    sink, res = _walk(path, progress)
    probs = Problems(path)
    truncated = res.truncated_at is not None
    if truncated and "/exo/joint" not in sink.samples:
        raise LogError(f"truncated at byte {res.truncated_at} of {res.size}, before any "
                       "complete /exo/joint message (a cut inside a chunk's first zstd "
                       "block cannot be decoded); nothing to recover (power cut as logging "
                       "started?)", path)
    _file_problems(sink, res, probs)
    if "/exo/joint" not in sink.samples:
        present = sorted({*sink.samples, *res.skipped,
                          *(["/exo/session"] if sink.session_rows else [])})
        raise LogContentError("no /exo/joint topic: nothing to analyse; topics present: "
                              f"{', '.join(present) or 'none'}; log the joint state "
                              "(docs/LOGFORMAT.md), or give --mapping FILE for another "
                              "logger's file (a ROS 2 bag: examples/mappings/)", path)
    info, count = sink.session()
    if info is not None:  # facts no device has (a log read with --fact is checked later)
        check_session_facts(info, path)
    if count > 1:
        probs.add("session", f"/exo/session: {count} session messages, used the first")
    return align_topics(path, sink.samples, info, probs, strict=strict, session_count=count,
                        truncation=truncation_message(res, res.salvaged),
                        bytes_lost=res.bytes_lost, size_bytes=res.size,
                        unknown_topics=sorted(res.skipped))


def read_v1_topics(path: str | Path, progress: Callable[[int, int], None] | None = None
                   ) -> tuple[dict[str, tuple[np.ndarray, dict[str, np.ndarray]]],
                              SessionInfo | None, list[tuple[str, str]], WalkResult]:
    """A v1 log's raw samples per topic (sorted by time), for converting or re-reading.

    Returns ``(topics, session facts or None, problems, walk result)``; ``topics``
    maps each data topic to ``(log_time_ns, {field: values})``.
    """
    path = Path(path)
    sink, res = _walk(path, progress)
    probs = Problems(path)
    _file_problems(sink, res, probs)
    topics = {}
    for topic in TOPICS:
        if topic in sink.samples:
            t, cols, ooo, _back = sink.samples[topic].assemble()
            topics[topic] = (t, cols)
            if ooo:
                probs.add("out_of_order", f"{topic}: log_time goes backwards {ooo} times; "
                                          "sorted by time")
    info, _count = sink.session()
    return topics, info, probs.items, res
