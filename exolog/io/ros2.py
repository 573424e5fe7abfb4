"""ROS 2 bags (and other MCAP files of non-v1 topics) through a channel mapping.

Messages are found by exolog's own record walker (:class:`exolog.io.reader.RecordWalker`:
truncated files, CRCs, chunks in file order) and decoded by the first
:class:`~exolog.io.decoder.DecoderFactory` that knows the channel's encoding:

CDR (:class:`CdrDecoders`)
    mcap-ros2-support's decoder. Decoding every message with it runs at about 20k
    messages/s, too slow for an hour of 100 Hz topics, so it decodes *one* message
    per layout: a tracing reader records where each numeric leaf lies and a decode
    with those leaves replaced by sentinels says which leaf is which field. Every
    message of the same length whose other bytes (string and sequence lengths,
    joint names, frame id, padding) equal that message's has the same layout, and
    its values are read for all messages at once with numpy. The first and last
    message of each group are checked against the full decoder; any message of
    another layout (joints renamed or reordered, a longer frame id) is decoded by
    mcap-ros2-support message by message. See ``bench/bench_ros2.py``.
ROS-style JSON (:class:`RosJsonDecoders`)
    ``header.stamp.{sec,nanosec}``, ``name``/``position`` arrays, parsed with orjson
    one group at a time.

A mapped field that is not a number (a string, a nested message) is a mapping
error naming the entry and the field's type; a JointState array that is empty in
every message (``velocity: []``) is a signal the log does not have.
"""

from __future__ import annotations

import math
import re
import struct
from pathlib import Path
from typing import Any, Callable, Iterable, Literal, Sequence

import numpy as np
import orjson

from ..errors import ConfigError, LogContentError, LogError
from .align import truncation_message
from .decoded import DecodedLog, assemble_topics
from .decoder import DecodedGroup, FieldSpec, MissingField, decoder_for
from .mapping import ChannelMapping
from .reader import Channel, MessageGroup, RecordWalker, Schema
from .ros2_internals import layout_internals, package_version
from ..extras import require

__all__ = ["CdrDecoder", "CdrDecoders", "RosJsonDecoder", "RosJsonDecoders", "BagTopics",
           "read_bag"]

#: Layouts of one topic decoded by template before the rest go message by message.
_MAX_TEMPLATES = 8
_NS = 1_000_000_000
_SEC: FieldSpec = ("header.stamp.sec", None)
_NSEC: FieldSpec = ("header.stamp.nanosec", None)


# --------------------------------------------------------------------------- field paths


class NotNumeric(Exception):
    """A mapped leaf that is not a number; ``kind`` says what it is."""

    def __init__(self, kind: str) -> None:
        super().__init__(kind)
        self.kind = kind


class EmptyArray(Exception):
    """A joint's entry in an array that is empty in this message (JointState allows it)."""


def _kind(v: Any) -> str:
    if isinstance(v, str):
        return "text (a string)"
    if isinstance(v, (bytes, bytearray)):
        return "bytes"
    if isinstance(v, (list, tuple, np.ndarray)):
        return "an array (give an index, e.g. data[0], or joint = ...)"
    if isinstance(v, dict) or hasattr(v, "__slots__") or hasattr(v, "__dict__"):
        return "a message (give the path to a number inside it)"
    return type(v).__name__


def _number(v: Any) -> float:
    if isinstance(v, bool):
        return float(v)
    if isinstance(v, (int, float)):
        return float(v)
    if v is None:
        return math.nan
    raise NotNumeric(_kind(v))


_PART = re.compile(r"([^.\[\]]+)|\[(\d+)\]")


def _parts(path: str) -> list[str | int]:
    return [int(i) if i else k for k, i in _PART.findall(path)]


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
            raise MissingField(f"index {part} in {path!r}", [f"0..{n - 1}" if n else "(empty)"]) \
                from None
    if isinstance(obj, dict):
        if part in obj:
            return obj[part]
    elif part in _fields_of(obj):
        return getattr(obj, part)
    raise MissingField(f"field {part!r} (of {path!r})", _fields_of(obj))


def _leaf(msg: Any, parts: list[str | int], joint: str | None, path: str) -> Any:
    obj = msg
    if joint is not None:
        names = list(_get(msg, "name", "name"))
        try:
            idx = names.index(joint)
        except ValueError:
            raise MissingField(f"joint {joint!r}", [str(n) for n in names]) from None
        for p in parts:
            obj = _get(obj, p, path)
        try:
            return obj[idx]
        except IndexError:
            if hasattr(obj, "__len__") and len(obj) == 0:
                raise EmptyArray(path) from None  # JointState allows empty arrays
            return math.nan  # a malformed, shorter array: no value for this joint
    for p in parts:
        obj = _get(obj, p, path)
    return obj


# --------------------------------------------------------------------------- CDR


def _public_decoder(schema_name: str, schema_text: str) -> Callable[[bytes], Any]:
    """mcap-ros2-support's public decoder of one ROS 2 message definition."""
    decoder_module = require("mcap_ros2.decoder", "ros2", "reading ROS 2 bags")
    from mcap.records import Schema as McapSchema

    schema = McapSchema(id=1, name=schema_name, encoding="ros2msg",
                        data=schema_text.encode("utf-8"))
    decode = decoder_module.DecoderFactory().decoder_for("cdr", schema)
    if decode is None:  # pragma: no cover - the factory takes every cdr/ros2msg schema
        raise LogError(f"schema {schema_name!r}: mcap-ros2-support has no decoder for it")
    return decode


class _Template:
    """One message layout: its bytes, which of them are structure, and where each leaf is.

    A leaf of ``where`` that is None is an empty JointState array in this layout.
    """

    __slots__ = ("length", "smask", "sbytes", "where")

    def __init__(self, data: bytes, smask: np.ndarray,
                 where: dict[FieldSpec, tuple[int, int, np.dtype] | None]) -> None:
        self.length = len(data)
        self.smask = smask
        self.sbytes = np.frombuffer(data, np.uint8)[smask]
        self.where = where


class CdrDecoder:
    """Decodes one ROS 2 topic's messages with mcap-ros2-support (module docstring)."""

    def __init__(self, topic: str, schema_name: str, schema_text: str,
                 specs: Sequence[FieldSpec]) -> None:
        self.topic = topic
        self.schema_name = schema_name
        self.full_decode = _public_decoder(schema_name, schema_text)
        self.specs = list(specs)
        self.templates: list[_Template] = []
        internals, self.slow_reason = layout_internals()
        self.fast = internals is not None
        if internals is not None:
            msgdefs: dict[str, Any] = {"builtin_interfaces/Time": internals.time_definition,
                                       "builtin_interfaces/Duration": internals.time_definition}

            def keep(cur: str, short: str, msgdef: Any) -> None:
                msgdefs[cur] = msgdefs[short] = msgdef

            try:  # the public decoder parsed the schema: a failure here is the internals'
                internals.for_each_msgdef(schema_name, schema_text, keep)
            except Exception as exc:  # noqa: BLE001 - any change of internals
                self.fast = False
                self.slow_reason = (f"mcap-ros2-support {package_version()}'s message-"
                                    f"definition walker changed ({type(exc).__name__})")
            self._msgdefs = msgdefs
            self._read_complex = internals.read_complex_type
            self._tracer = _tracer_class(internals.cdr_reader)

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
            order: Literal["little", "big"] = "little" if little else "big"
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
            smsg = self.full_decode(bytes(buf))
            where: dict[FieldSpec, tuple[int, int, np.dtype] | None] = {}
            for spec in self.specs:
                try:
                    v = _leaf(smsg, _parts(spec[0]), spec[1], spec[0])
                except EmptyArray:
                    where[spec] = None
                    continue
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
    def slow(self, data: bytes) -> tuple[dict[FieldSpec, float], dict[FieldSpec, str]]:
        """Values of one message by the full decoder, and the specs it has no number for
        (``"empty"`` or what the leaf is)."""
        return _leaves(self.full_decode(data), self.specs)

    def decode(self, group: MessageGroup) -> DecodedGroup:
        """The columns of ``group`` (module docstring)."""
        n = len(group)
        got = DecodedGroup({s: np.full(n, np.nan) for s in self.specs})
        done = self._by_template(group, got) if self.fast else np.zeros(n, bool)
        _decode_rows(got, np.flatnonzero(~done).tolist(),
                     lambda i: self.slow(group.message(i)))
        got.present = {s for s in self.specs if got.empty.get(s, 0) < n}
        return got

    def _by_template(self, group: MessageGroup, got: DecodedGroup) -> np.ndarray:
        """Fill what the known layouts read; returns which messages are done."""
        n = len(group)
        done = np.zeros(n, bool)
        src, offs, lens = group.src, group.offs, group.lens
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
                for spec, loc in tpl.where.items():
                    if loc is None:
                        got.empty[spec] = got.empty.get(spec, 0) + len(hit)
                        continue
                    o, size, dt = loc
                    got.values[spec][hit] = np.ascontiguousarray(
                        rows[:, o:o + size]).view(dt).ravel().astype(np.float64)
                done[hit] = True
            todo = np.flatnonzero(~done)
            if not len(todo) or len(self.templates) >= _MAX_TEMPLATES:
                break
            new = self.template(group.message(int(todo[0])))
            if new is None:
                break  # that layout is read message by message
            self.templates.append(new)
        # Check the layout reading against the full decoder on this group's ends.
        fast_idx = np.flatnonzero(done)
        for i in sorted({int(fast_idx[0]), int(fast_idx[-1])}) if len(fast_idx) else ():
            ref, _odd = self.slow(group.message(i))
            for spec, v in ref.items():
                have = got.values[spec][i]
                if not (have == v or (math.isnan(have) and math.isnan(v))):
                    self.fast = False  # never again for this topic
                    got.empty.clear()
                    for a in got.values.values():
                        a[:] = np.nan
                    return np.zeros(n, bool)
        return done


def _leaves(msg: Any, specs: Sequence[FieldSpec]
            ) -> tuple[dict[FieldSpec, float], dict[FieldSpec, str]]:
    """The mapped numbers of a decoded message; specs without one say why."""
    vals: dict[FieldSpec, float] = {}
    odd: dict[FieldSpec, str] = {}
    for s in specs:
        try:
            vals[s] = _number(_leaf(msg, _parts(s[0]), s[1], s[0]))
        except EmptyArray:
            vals[s] = math.nan
            odd[s] = "empty"
        except NotNumeric as exc:
            vals[s] = math.nan
            odd[s] = exc.kind
    return vals, odd


def _decode_rows(got: DecodedGroup, indices: Iterable[int],
                 decode: Callable[[int], tuple[dict[FieldSpec, float], dict[FieldSpec, str]]]
                 ) -> None:
    """Fill ``got`` message by message: values, missing fields, empty and odd ones."""
    for i in indices:
        try:
            vals, odd = decode(i)
        except MissingField as miss:
            got.missing.append((i, miss))
            continue
        for spec, v in vals.items():
            got.values[spec][i] = v
        _count_odd(got, odd)


def _count_odd(got: DecodedGroup, odd: dict[FieldSpec, str]) -> None:
    for spec, why in odd.items():
        if why == "empty":
            got.empty[spec] = got.empty.get(spec, 0) + 1
        else:
            n, kind = got.non_numeric.get(spec, (0, why))
            got.non_numeric[spec] = (n + 1, kind)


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


class CdrDecoders:
    """:class:`~exolog.io.decoder.DecoderFactory` of ROS 2 CDR channels (ros2msg schemas)."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def decoder_for(self, channel: Channel, schema: Schema | None,
                    fields: Sequence[FieldSpec]) -> CdrDecoder | None:
        if channel.message_encoding != "cdr" or schema is None or schema.encoding != "ros2msg":
            return None
        try:
            return CdrDecoder(channel.topic, schema.name,
                              schema.data.decode("utf-8", "replace"), fields)
        except Exception as exc:  # noqa: BLE001 - the decoder's parse errors vary
            raise LogError(f"topic {channel.topic}: schema {schema.name!r} does not parse as "
                           f"a ROS 2 message definition ({exc})", self.path) from None


class RosJsonDecoder:
    """Decodes ROS-style JSON messages (``header.stamp``, ``name``/``position`` arrays)."""

    def __init__(self, path: Path, topic: str, specs: Sequence[FieldSpec]) -> None:
        self.path, self.topic = path, topic
        self.specs = list(specs)
        self._parsed = [(s, _parts(s[0])) for s in self.specs]

    def decode(self, group: MessageGroup) -> DecodedGroup:
        try:
            rows = orjson.loads(group.joined)
        except orjson.JSONDecodeError:
            raise LogError(f"topic {self.topic}: messages are not valid JSON (or nested "
                           "deeper than 1024 levels); the file is corrupt", self.path) \
                from None
        n = len(rows)
        got = DecodedGroup({s: np.full(n, np.nan) for s in self.specs})
        _decode_rows(got, range(n), lambda i: self._row(rows[i]))
        got.present = {s for s in self.specs if got.empty.get(s, 0) < n}
        return got

    def _row(self, d: Any) -> tuple[dict[FieldSpec, float], dict[FieldSpec, str]]:
        stamp = {}
        if any(s in (_SEC, _NSEC) for s in self.specs):
            try:
                st = d["header"]["stamp"]
                stamp = {_SEC: st["sec"], _NSEC: st.get("nanosec", st.get("nsec"))}
            except (KeyError, TypeError):
                raise MissingField("header.stamp {sec, nanosec}",
                                   _fields_of(d) if isinstance(d, dict) else []) from None
        vals, odd = _leaves(d, [s for s in self.specs if s not in stamp])
        for s, v in stamp.items():
            try:
                vals[s] = _number(v)
            except NotNumeric as exc:
                vals[s], odd[s] = math.nan, exc.kind
        return vals, odd


class RosJsonDecoders:
    """:class:`~exolog.io.decoder.DecoderFactory` of JSON channels in ROS style."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def decoder_for(self, channel: Channel, schema: Schema | None,
                    fields: Sequence[FieldSpec]) -> RosJsonDecoder | None:
        if channel.message_encoding != "json":
            return None
        return RosJsonDecoder(self.path, channel.topic, fields)


# --------------------------------------------------------------------------- the bag


class BagTopics:
    """A :class:`~exolog.io.reader.ChannelSink` keeping the wanted topics' raw groups."""

    def __init__(self, wanted: set[str]) -> None:
        self.wanted = wanted
        self.groups: dict[str, list[tuple[tuple[int, int], Channel, MessageGroup]]] = {}

    def accept(self, channel: Channel, schema: Schema | None) -> bool | None:
        if schema is None and channel.schema_id != 0:
            return None
        return channel.topic in self.wanted

    def take(self, key: tuple[int, int], channel: Channel, group: MessageGroup) -> None:
        self.groups.setdefault(channel.topic, []).append((key, channel, group))


def _specs(m: ChannelMapping, sigs: list[str]) -> tuple[list[FieldSpec], bool]:
    """The leaves to read for the signals ``sigs`` of one topic, and whether the header
    stamp is among them."""
    uses_header = any((m.signals[s].time or m.time) == "header" for s in sigs)
    specs: list[FieldSpec] = list(dict.fromkeys(
        (m.signals[s].field or "data", m.signals[s].joint) for s in sigs))
    if uses_header:
        specs += [_SEC, _NSEC]
    return specs, uses_header


def _decoder(path: Path, topic: str, pieces: list[tuple[tuple[int, int], Channel, MessageGroup]],
             schemas: dict[int, Schema], specs: list[FieldSpec]) -> Any:
    """The decoder of a topic's channels (all of one encoding)."""
    ch = pieces[0][1]
    kind = (ch.message_encoding, schemas.get(ch.schema_id))
    for _k, c, _g in pieces[1:]:
        other = (c.message_encoding, schemas.get(c.schema_id))
        if other[0] != kind[0] or (other[1] and kind[1] and
                                   (other[1].name, other[1].encoding)
                                   != (kind[1].name, kind[1].encoding)):
            raise LogError(f"topic {topic} has channels of different encodings; "
                           "exolog reads one encoding a topic", path)
    schema = kind[1]
    dec = decoder_for([CdrDecoders(path), RosJsonDecoders(path)], ch, schema, specs)
    if dec is None:
        senc = schema.encoding if schema else ""
        what = f"message encoding {ch.message_encoding!r}" + (
            f" (schema encoding {senc!r})" if senc else "")
        raise LogError(f"topic {topic} has {what}, which exolog cannot decode; it decodes "
                       "cdr (ROS 2, ros2msg schemas) and json; re-record or convert that "
                       "topic", path)
    return dec


def _decode_topic(path: Path, m: ChannelMapping, topic: str,
                  pieces: list[tuple[tuple[int, int], Channel, MessageGroup]],
                  schemas: dict[int, Schema], problems: list[tuple[str, str]],
                  per_signal: dict[str, tuple[np.ndarray, np.ndarray]]) -> None:
    """Decode one mapped topic into ``per_signal``."""
    sigs = [s for s, src in m.signals.items() if src.topic == topic]
    specs, uses_header = _specs(m, sigs)
    dec = _decoder(path, topic, pieces, schemas, specs)
    times = np.concatenate([g.times for _k, _c, g in pieces])
    if len(times) and int(times.max()) > 2**63 - 1:
        raise LogError(f"{topic}: a log_time beyond year 2262 (corrupt stamp)", path)
    log_ns = times.astype(np.int64)
    n = len(times)
    out = {s: np.empty(n) for s in specs}
    missing: list[tuple[int, MissingField]] = []
    empty: dict[FieldSpec, int] = {}
    start = 0
    if isinstance(dec, CdrDecoder) and not dec.fast and dec.slow_reason:
        problems.append(("decoder", f"{topic}: {dec.slow_reason}, which exolog's fast CDR "
                                    "path reads; the topic is decoded message by message "
                                    "(about 20k messages/s); install "
                                    "'mcap-ros2-support>=0.5,<0.7' for the fast path"))
    for _k, _c, g in pieces:
        got = dec.decode(g)
        for fs in specs:
            out[fs][start:start + len(g)] = got.values[fs]
        missing.extend((start + i, miss) for i, miss in got.missing)
        for fs, c in got.empty.items():
            empty[fs] = empty.get(fs, 0) + c
        _refuse_non_numeric(m, sigs, topic, got)
        start += len(g)
    _report_missing(path, m, sigs, topic, pieces, missing, n, problems)
    if uses_header:
        hdr = np.rint(out[_SEC]).astype(np.int64) * _NS + np.rint(
            np.nan_to_num(out[_NSEC])).astype(np.int64)
    for s in sigs:
        src = m.signals[s]
        spec = (src.field or "data", src.joint)
        if empty.get(spec, 0) == n:
            problems.append(("field", f"signals.{s}: {src.where} is empty in every message "
                                      "(not logged); the log has no " + s))
            continue
        t = hdr if (src.time or m.time) == "header" else log_ns
        per_signal[s] = (t, src.convert(out[spec]))


def _refuse_non_numeric(m: ChannelMapping, sigs: list[str], topic: str,
                        got: DecodedGroup) -> None:
    for spec, (_n, kind) in got.non_numeric.items():
        sig = next((s for s in sigs if (m.signals[s].field or "data", m.signals[s].joint)
                    == spec), None)
        entry = f"signals.{sig}" if sig else f"the time ({spec[0]})"
        raise ConfigError(f"{entry}: {spec[0]} of topic {topic} is {kind}, not a number; "
                          "map a numeric field", m.path)


def _report_missing(path: Path, m: ChannelMapping, sigs: list[str], topic: str,
                    pieces: list[tuple[tuple[int, int], Channel, MessageGroup]],
                    missing: list[tuple[int, MissingField]], n: int,
                    problems: list[tuple[str, str]]) -> None:
    if not missing:
        return
    if len(missing) == n or missing[0][0] == 0:
        miss = missing[0][1]
        sig = next((x for x in sigs if m.signals[x].joint
                    and repr(m.signals[x].joint) in miss.what), sigs[0])
        ch = pieces[0][1]
        raise LogContentError(
            f"{m.name}: signals.{sig}: {miss.what} is not in topic {topic} (channel "
            f"{ch.id}); the message has: {', '.join(miss.has) or 'nothing'}; fix the "
            "mapping", path)
    problems.append(("field", f"{topic}: {len(missing)} messages lack a mapped field or "
                              f"joint ({missing[0][1].what}); those samples are NaN"))


def read_bag(path: Path, m: ChannelMapping,
             progress: Callable[[int, int], None] | None = None) -> DecodedLog:
    """A ROS 2 bag (or any MCAP file) through mapping ``m`` (module docstring)."""
    wanted = set(m.topics())
    sink = BagTopics(wanted)
    res = RecordWalker(path, sink, progress).run()
    problems: list[tuple[str, str]] = []
    have = res.counts
    listing = ", ".join(f"{t} ({n})" for t, n in sorted(have.items())) or "none"
    for t in m.topics():
        if t not in have:
            sigs = [s for s, src in m.signals.items() if src.topic == t]
            raise LogContentError(f"{m.name}: signals.{sigs[0]}: topic {t} is not in the log; "
                                  f"the log has: {listing}; fix the mapping", path)
    ignored = sorted(t for t in have if t not in wanted)
    if ignored:
        problems.append(("unknown_topics", "topics the mapping does not use: "
                         + ", ".join(f"{t} ({have[t]})" for t in ignored)))
    per_signal: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for topic in m.topics():
        pieces = sorted(sink.groups.get(topic, []), key=lambda p: p[0])
        if pieces:
            _decode_topic(path, m, topic, pieces, res.schemas, problems, per_signal)
    topics = assemble_topics(path, per_signal, m, problems)
    return DecodedLog(path, m, None, topics, problems, truncation_message(res),
                      res.bytes_lost, res.size, ignored)
