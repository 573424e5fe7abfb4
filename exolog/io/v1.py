"""Reading log format v1: the channels, their JSON, the session record.

:func:`read_log` walks the file with :class:`~exolog.io.reader.RecordWalker`,
decodes each v1 topic's groups with :class:`V1JsonDecoder` and hands the samples to
:func:`exolog.io.align.align_topics`.

Decoding
--------
A group of messages that are all flat ``{"k1": num, ...}`` objects with one key order
is decoded by one pass in C (:func:`_keys` on the first message, then
:func:`_values`; any JSON whitespace, as ``json.dumps`` writes by default, is
skipped) into one ``keys x n`` float array, each number read as Python's
``float()`` reads its text. Anything else (strings, booleans, nesting, NaN tokens,
differing keys) goes through the general path: one ``orjson`` call on the joined
``[m1,m2,...]`` (stdlib ``json`` for NaN/Infinity tokens), one float array per
field. Both paths give the same numbers. A message nested deeper than
:data:`MAX_JSON_DEPTH` is a bad sample (counted, all its fields NaN), never a crash.
About 30x faster than ``mcap``'s ``make_reader(f).iter_messages()`` + ``json.loads``;
see ``bench/bench_ingest.py``.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Sequence, cast

import numpy as np
import orjson

from .._native import F64A, I64, I64A, U8A, native
from ..errors import ConfigError, LogContentError, LogError
from .align import Problems, TopicSamples, align_topics, truncation_message
from .decoder import DecodedGroup, FieldSpec, decoder_for
from .logformat import TOPICS, SessionInfo, check_session_facts, iso_utc
from .session import SessionLog
from .reader import Channel, MessageGroup, RecordWalker, Schema, WalkResult

if TYPE_CHECKING:
    from typing_extensions import Buffer

__all__ = ["MAX_JSON_DEPTH", "V1JsonDecoder", "V1JsonDecoders", "V1Topics", "read_log",
           "read_v1_topics"]

#: JSON nesting a message may have (v1 messages are flat; the session has 3 levels).
MAX_JSON_DEPTH = 64
_I64_MAX = 2**63 - 1


# --------------------------------------------------------------------------- fast path

#: A number token longer than this is left to the general path (json.loads): a flat
#: message's numbers are at most 24 bytes; a 300-digit integer the general path reads
#: as a non-number (beyond 1.7e308).
MAX_NUMBER_BYTES = 100
#: JSON whitespace and a value the fast path takes (``null`` or a number's characters).
_WS = rb"[ \t\n\r]*"
_VALUE = rb"(null|[-0-9][-+.eE0-9]*)"
#: A key of the first message, its value, and a comma (or the closing brace, the end).
_FIRST_KEY = re.compile(rb'"([^"\\]*)"' + _WS + rb":" + _WS + _VALUE + _WS
                        + rb"(?:(,)" + _WS + rb"|\}" + _WS + rb"\Z)")
_OPEN = re.compile(_WS + rb"\{" + _WS)
#: Bytes the message pattern matches outside its keys: never the separator.
_SYNTAX = frozenset(b' \t\n\r{}":,-+.eE0123456789nul')
#: Value tokens, comma-separated, each ``null`` or a JSON number.
_NUMBER = rb"(?:null|-?(?:0|[1-9][0-9]*)(?:\.[0-9]+)?(?:[eE][-+]?[0-9]+)?)"
_NUMBERS = re.compile(_NUMBER + rb"(?:," + _NUMBER + rb")*")
#: Tokens whose value is not float(text): null, and -0, an integer (json.loads: 0).
_SPECIAL = {b"null": math.nan, b"-0": 0.0}


@native("exo_json_keys", I64, [U8A, I64, I64, I64A, I64A, I64])
def _keys(src: np.ndarray, pos: int, end: int, kpos: np.ndarray, klen: np.ndarray,
          cap: int) -> int:
    """Keys of the flat message ``src[pos:end]``: their offsets and lengths in ``src``.

    The form is ``{"k1": v1, ...}``: JSON whitespace between tokens, no escapes in
    keys, each value ``null`` or a run of ``-+.eE0-9`` starting with ``-`` or a
    digit (:func:`_values` checks it is a JSON number). Returns how many keys (at
    most ``cap``, written to ``kpos``/``klen``), 0 if the message is not of that form.
    """
    # numpy's stubs give ndarray the buffer protocol on Python 3.12 and later only.
    buf = cast("Buffer", src)
    o = _OPEN.match(buf, pos, end)
    if o is None:
        return 0
    nk, pos = 0, o.end()
    while True:
        kv = _FIRST_KEY.match(buf, pos, end)
        if kv is None or nk >= cap:
            return 0
        kpos[nk], klen[nk] = kv.start(1), kv.end(1) - kv.start(1)
        nk += 1
        if kv.group(3) is None:  # the closing brace, then only whitespace
            return nk
        pos = kv.end()


def _message_pattern(sep: int | None, keys: list[bytes]) -> re.Pattern[bytes]:
    """One message with exactly ``keys`` in order, each value captured; after the
    byte ``sep`` and up to the next ``sep`` or the end (None: the whole string)."""
    pairs = (rb'"' + re.escape(k) + rb'"' + _WS + rb":" + _WS + _VALUE + _WS for k in keys)
    s = b"" if sep is None else re.escape(bytes([sep]))
    follow = rb"\Z" if sep is None else rb"(?=" + s + rb"|\Z)"
    return re.compile(s + _OPEN.pattern + (rb"," + _WS).join(pairs) + rb"\}" + _WS + follow)


def _tokens(src: np.ndarray, offs: np.ndarray, lens: np.ndarray, keys: list[bytes]
            ) -> list[bytes] | None:
    """The value tokens of every message, message by message (None: one does not
    have exactly ``keys``).

    The messages are joined with a separator byte that no key holds and that the
    pattern matches only as its first byte, a match running up to the next
    separator: as many matches as separators as messages are the messages one by
    one. (Keys holding every other byte: one match per message.)
    """
    n = len(offs)
    # Slices of bytes are the quickest to join: the chunk's own bytes when src is them.
    whole = src.base if type(src.base) is bytes and len(src.base) == src.size else \
        src.tobytes()
    parts = [whole[o:o + m] for o, m in zip(offs.tolist(), lens.tolist())]
    sep = next((b for b in range(256) if b not in _SYNTAX and all(b not in k for k in keys)),
               None)
    if sep is None:
        pattern = _message_pattern(None, keys)
        found = [pattern.match(m) for m in parts]
        if not all(found):
            return None
        rows: list[Any] = [m.groups() for m in found if m is not None]  # all are (checked above)
    else:
        s = bytes([sep])
        body = s + s.join(parts)
        rows = _message_pattern(sep, keys).findall(body)
        if len(rows) != n or body.count(sep) != n:
            return None
        if len(keys) == 1:
            return rows
    return [v for row in rows for v in row]


@native("exo_json_values", I64, [U8A, I64A, I64A, I64, I64A, I64A, I64, F64A])
def _values(src: np.ndarray, offs: np.ndarray, lens: np.ndarray, n: int, kpos: np.ndarray,
            klen: np.ndarray, nk: int, out: np.ndarray) -> int:
    """The values of ``n`` flat, numeric messages with the ``nk`` keys of :func:`_keys`.

    Message ``i`` is ``src[offs[i]:offs[i] + lens[i]]``; it must have exactly the
    keys at ``kpos``/``klen`` (in ``src``) in that order, each value ``null`` or a
    JSON number of at most :data:`MAX_NUMBER_BYTES` bytes. Key ``k``'s value goes to
    ``out[k * n + i]`` as Python reads it: ``null`` is NaN, an integer is
    ``float(int(text))`` (so ``-0`` is 0.0, as ``json.loads`` reads it), any other
    number ``float(text)`` (correctly rounded; beyond the float range ±inf).
    Returns 1, or 0 if a message is not of that form (``out`` then is undefined).
    """
    keys = [bytes(src[p:p + m]) for p, m in zip(kpos[:nk].tolist(), klen[:nk].tolist())]
    flat = _tokens(src, offs[:n], lens[:n], keys)
    if flat is None or not flat:
        return int(n == 0)
    joined = b",".join(flat)
    if _NUMBERS.fullmatch(joined) is None or max(map(len, flat)) > MAX_NUMBER_BYTES:
        return 0
    special = _SPECIAL
    vals = np.array([special[t] if t in special else float(t) for t in flat], np.float64)
    out[:nk * n] = vals.reshape(n, nk).T.ravel()
    return 1


def _flat_values(src: np.ndarray, offs: np.ndarray, lens: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Key offsets and lengths (of the first message) and the values (keys x messages)
    of a group of flat, numeric messages with one key order, or None."""
    n = len(offs)
    if n == 0:
        return None
    cap = int(lens[0]) // 4 + 1
    kpos, klen = np.empty(cap, np.int64), np.empty(cap, np.int64)
    nk = _keys(src, int(offs[0]), int(offs[0] + lens[0]), kpos, klen, cap)
    if nk == 0:
        return None
    out = np.empty((nk, n), np.float64)
    offs = np.ascontiguousarray(offs, np.int64)
    lens = np.ascontiguousarray(lens, np.int64)
    if not _values(src, offs, lens, n, kpos, klen, nk, out.reshape(-1)):
        return None
    return kpos[:nk], klen[:nk], out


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
        got = _flat_values(group.src, group.offs, group.lens)
        if got is None:
            return None
        kpos, klen, vals = got
        nk = len(kpos)
        src = group.src
        try:
            keys = [bytes(src[p:p + n]).decode("utf-8")
                    for p, n in zip(kpos.tolist(), klen.tolist())]
        except UnicodeDecodeError:
            return None
        if len(set(keys)) != nk:
            return None
        wanted = {s[0] for s in self.fields}
        # Each field its own array (not a view of ``vals``): alignment releases a
        # topic's pieces field by field, which frees memory only if they share nothing.
        return {k: vals[j].copy() for j, k in enumerate(keys) if k in wanted}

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
        acc.add(key, group.times.view(np.int64),  # checked above: below 2**63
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
