"""Ingest: a v1 session log (MCAP, SPEC §4) → aligned time series and a quality report.

Reading
-------
The file is mapped once, read-only, and its top-level records are walked in file
order (8-byte magic ``\\x89MCAP0\\r\\n``, then ``opcode:u8, length:u64 LE, body``). Each
Chunk is decompressed (zstd, lz4 or none) and checked against its CRC; a compiled
scanner (:func:`_scan_messages`, numba via :func:`exolog._jit.njit`) records channel,
log_time and JSON offset/length of each message record into arrays, handing each
other record (schema, channel, unknown) to Python and resuming after it. Messages
are grouped per channel (:func:`_group`); a channel's messages of one chunk that are
all flat ``{"k1":num,...}`` objects with one key order have their keys stripped by a
compiled pass (:func:`_values`) and their values decoded by one ``orjson`` call into
one ``n x keys`` float array; anything else (strings, booleans, nesting, NaN tokens,
whitespace, differing keys) goes through the general path: one ``orjson`` call on
the joined ``[m1,m2,...]`` (stdlib ``json`` for NaN/Infinity tokens), one float array
per field. The summary section, footer and indexes are not needed: files without
them (a logger that died) read the same. About 27x faster than ``mcap``'s
``make_reader(f).iter_messages()`` + ``json.loads`` (an hour of log in 0.55 s once
numba's code is loaded); see ``bench/bench_ingest.py``.

Robustness
----------
A file cut short (power cut while logging) keeps every record before the cut and
the whole records of a partly written last chunk that can be decompressed
incrementally; :attr:`SessionLog.truncated` and a warning say so. Corruption
(CRC mismatch, undecodable chunk, a record running past its chunk, absurd sizes) is
a :class:`~exolog.errors.LogError` naming the byte offset; a declared size is never
allocated before it has been checked.

Alignment
---------
Everything is put on the controller's grid ``t_k = t0 + k*ts``, ``k = 0 .. n-1``:
``ts`` is the session's ``sample_time_s`` (without ``/exo/session``: the median
interval of the ``/exo/joint`` stamps, rounded to 0.1 ms), ``t0`` is the first
``/exo/joint`` ``log_time`` and the grid ends at the last ``/exo/joint`` stamp.

* 100 Hz topics: stamps are sorted first (``out_of_order`` counts how often
  ``log_time`` decreases in file order, chunks taken in order of their start time);
  each sample goes to the nearest slot ``round((t - t0)/ts)`` (jitter below
  ``ts/2`` is absorbed; the largest is reported); of two samples in one slot the
  first is kept and the other counted as a duplicate; a slot without a sample stays
  NaN and counts as a gap. Gaps are never filled.
* ``/exo/power`` (10 Hz) is kept on its own time base in
  :attr:`SessionLog.power_raw`, and put on the grid by linear interpolation
  between consecutive power samples at most :data:`POWER_MAX_INTERP_S` (2.5 power
  periods) apart; farther apart, or outside the power samples, the slot is NaN.
* Out-of-range values (table :data:`LIMITS`) and non-finite values become NaN;
  saturated values are kept. Every NaN is ``False`` in :attr:`SessionLog.valid`.

Each data-quality problem gives one warning line (file, topic/field, count, first
time in s from ``t0``); with ``strict=True`` the first of NaN, out of range,
out-of-order, duplicates or truncation raises :class:`~exolog.errors.DataQualityError`
instead.
"""

from __future__ import annotations

import json
import math
import mmap
import struct
import zlib
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np
import orjson

from .._jit import njit
from ..errors import ConfigError, DataQualityError, LogContentError, LogError, UsageError
from .logformat import SIGNAL_NAMES, TOPICS, SessionInfo

__all__ = [
    "LIMITS", "POWER_MAX_INTERP_S", "ANALYSIS_NEEDS", "TopicQuality", "SessionLog",
    "read_log", "session_from_topics", "describe_log", "describe_session", "format_info",
]

MAGIC = b"\x89MCAP0\r\n"
_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK = 1, 2, 3, 4, 5, 6
_OP_CHUNK_INDEX = 0x08
_OP_DATA_END = 0x0F
_KNOWN_OPS = frozenset(range(0x01, 0x10))

#: A chunk may not claim more than this uncompressed (a corrupt header must not
#: make us allocate gigabytes); the logger writes 1 MiB chunks.
MAX_CHUNK_BYTES = 256 * 1024 * 1024
#: ... nor more than this ratio to its compressed size (+ 1 MiB).
MAX_CHUNK_RATIO = 1000

#: Power samples farther apart than this (2.5 periods at 10 Hz) are not interpolated.
POWER_MAX_INTERP_S = 0.25
#: A topic that starts later / ends earlier than the grid by more than this is reported.
_COVERAGE_TOL_S = 0.25
#: Top-level (unchunked) messages are decoded in batches of this many.
_BATCH = 65536

_VACUUM_BAR = -1.01325  # gauge pressure of a perfect vacuum
#: Value limits per aligned signal: ``(lowest possible, highest possible, saturation)``.
#: Outside [lowest, highest] a value is impossible → NaN and counted as out of range;
#: at or beyond ``saturation`` (sensor full scale) it is kept and counted as saturated.
#: Non-finite values (±Infinity) are out of range for every signal.
LIMITS: dict[str, tuple[float, float, float | None]] = {
    "angle_rad": (-math.pi, math.pi, None),
    "ref_angle_rad": (-math.pi, math.pi, None),
    "joystick_rad": (-math.pi, math.pi, None),
    "p1_bar": (_VACUUM_BAR, math.inf, 10.0),  # 10 bar full scale = tank pressure
    "p2_bar": (_VACUUM_BAR, math.inf, 10.0),
    "tank_pressure_bar": (_VACUUM_BAR, 12.0, None),
    "bus_voltage_V": (0.0, 60.0, None),
}

#: The topics each analysis needs: a tuple of alternatives, each a tuple of topics
#: that must all be present.
ANALYSIS_NEEDS: dict[str, tuple[tuple[str, ...], ...]] = {
    "closed-loop resim": (("/exo/reference", "/exo/session"),),
    "open-loop resim": (("/exo/command",), ("/exo/muscles",)),
    "identification": (("/exo/muscles", "/exo/command"),),
    "measured motor energy": (("/exo/power",),),
    "air consumption": (("/exo/muscles",),),
    "tank check": (("/exo/power",),),
}

_TOPIC_OF_SIGNAL = {sig: topic for topic, m in SIGNAL_NAMES.items() for sig in m.values()}
# Problems that --strict turns into DataQualityError (gaps and saturation are reported only).
_STRICT_KINDS = frozenset({"nan", "out_of_range", "out_of_order", "duplicates", "truncated"})

_REC = struct.Struct("<BQ")
_REC_MSG = struct.Struct("<BQHIQ")  # opcode, length, channel_id, sequence, log_time
_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
_CHUNK_HEAD = struct.Struct("<QQQII")  # start, end, uncompressed size, crc, len(compression)
_I64_MAX = 2**63 - 1


@dataclass
class TopicQuality:
    """Data quality of one topic.

    Times are in s from ``t0`` (the first ``/exo/joint`` stamp). Gaps count grid
    slots with no sample between the topic's first and last sample (for
    ``/exo/power``: slots that could not be interpolated); ``longest_gap_s`` is the
    longest run of missing slots times ``ts``.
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
    fields: list[str] = field(default_factory=list)
    nan: dict[str, int] = field(default_factory=dict)
    out_of_range: dict[str, int] = field(default_factory=dict)
    saturated: dict[str, int] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (no NaN) copy."""
        return {
            "count": self.count, "rate_hz": _num(self.rate_hz), "first_s": _num(self.first_s),
            "last_s": _num(self.last_s), "duration_s": _num(self.duration_s),
            "gaps": {"slots": self.gap_slots, "runs": self.gap_runs,
                     "longest_s": _num(self.longest_gap_s)},
            "duplicates": self.duplicates, "out_of_order": self.out_of_order,
            "outside_grid": self.outside_grid,
            "max_jitter_ms": None if self.max_jitter_s is None else _num(self.max_jitter_s * 1e3),
            "fields": list(self.fields), "nan": dict(self.nan),
            "out_of_range": dict(self.out_of_range), "saturated": dict(self.saturated),
        }


@dataclass
class SessionLog:
    """A session log on the controller's grid (see the module docstring).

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
    valid: dict[str, np.ndarray]
    power_raw: dict[str, np.ndarray] | None
    topics: dict[str, TopicQuality]
    missing_topics: list[str]
    ruled_out: dict[str, str]
    warnings: list[str]
    truncated: bool = False
    bytes_lost: int = 0
    size_bytes: int = 0
    unknown_topics: list[str] = field(default_factory=list)
    #: The ``/exo/joint`` stamp (ns) kept in each grid slot, -1 where the slot is a gap;
    #: writers of derived channels use it so their samples share the original times.
    joint_stamp_ns: np.ndarray | None = None

    @property
    def duration_s(self) -> float:
        """Grid span: last minus first ``/exo/joint`` slot, in s."""
        return float(self.t_s[-1]) if len(self.t_s) else 0.0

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


def _num(x: float | None) -> float | None:
    """A float for JSON: NaN/inf become None."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


# --------------------------------------------------------------------------- walking

#: Statuses of :func:`_scan_messages`.
_ST_END, _ST_STOP, _ST_OTHER = 0, 1, 2
#: Bytes of a message record before its data: opcode, length, channel, sequence, log_time.
_MSG_HEAD = 31


@njit
def _u64(a: np.ndarray, p: int) -> np.uint64:
    """Little-endian u64 at ``a[p:p+8]``."""
    v = np.uint64(0)
    for i in range(7, -1, -1):
        v = (v << np.uint64(8)) | np.uint64(a[p + i])
    return v


@njit
def _scan_messages(a: np.ndarray, pos: int, n: int, cids: np.ndarray, lts: np.ndarray,
                   offs: np.ndarray, lens: np.ndarray) -> tuple[int, int, int]:
    """Scan a decompressed chunk ``a`` (uint8) from ``pos`` while its records are messages.

    Message ``n, n+1, ...`` goes to ``cids`` (channel id), ``lts`` (log_time, u64),
    ``offs``/``lens`` (its JSON's offset in ``a`` and length); the arrays must hold
    ``len(a) // 31 + 1`` entries. Returns ``(position, messages so far, status)``:
    ``_ST_END`` (scanned to the end), ``_ST_STOP`` (the record at ``position`` runs past
    the end, or is a message too short for its header) or ``_ST_OTHER`` (a whole record
    that is not a message starts at ``position``: the caller handles it and resumes).
    """
    end = a.shape[0]
    while pos < end:
        if end - pos < 9:
            return pos, n, _ST_STOP
        ln = _u64(a, pos + 1)
        if ln > np.uint64(end - pos - 9):
            return pos, n, _ST_STOP
        if a[pos] != 5:
            return pos, n, _ST_OTHER
        if ln < np.uint64(_MSG_HEAD - 9):
            return pos, n, _ST_STOP
        nxt = pos + 9 + np.int64(ln)
        cids[n] = np.int64(a[pos + 9]) | (np.int64(a[pos + 10]) << 8)
        lts[n] = _u64(a, pos + 15)
        offs[n] = pos + _MSG_HEAD
        lens[n] = nxt - pos - _MSG_HEAD
        n += 1
        pos = nxt
    return pos, n, _ST_END


@njit
def _group(n: int, cids: np.ndarray, table: np.ndarray
           ) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:
    """Group messages ``0..n-1`` by channel id.

    ``table`` is an int64 scratch array of 65536 entries, all -1 (left so). Returns
    ``(groups, channel id per group (in order of first message), group bounds in perm
    (groups + 1), perm (message indices, grouped, in file order within a group))``.
    """
    ng = 0
    uniq = np.empty(min(n, 65536), np.int64)
    grp = np.empty(n, np.int64)
    for i in range(n):
        c = cids[i]
        g = table[c]
        if g < 0:
            g = ng
            table[c] = g
            uniq[ng] = c
            ng += 1
        grp[i] = g
    count = np.zeros(ng, np.int64)
    for i in range(n):
        count[grp[i]] += 1
    pstart = np.empty(ng + 1, np.int64)
    fill = np.empty(ng, np.int64)
    k = 0
    for g in range(ng):
        pstart[g] = k
        fill[g] = k
        k += count[g]
    pstart[ng] = k
    perm = np.empty(n, np.int64)
    for i in range(n):
        g = grp[i]
        perm[fill[g]] = i
        fill[g] += 1
    for g in range(ng):
        table[uniq[g]] = -1
    return ng, uniq[:ng], pstart, perm


@njit
def _join(src: np.ndarray, offs: np.ndarray, lens: np.ndarray) -> np.ndarray:
    """The JSON array ``[m1,m2,...]`` of messages ``src[offs[i]:offs[i] + lens[i]]``."""
    n = offs.shape[0]
    total = 1 + n
    for i in range(n):
        total += lens[i]
    buf = np.empty(total, np.uint8)
    buf[0] = 91  # '['
    w = 1
    for i in range(n):
        if i:
            buf[w] = 44  # ','
            w += 1
        o = offs[i]
        ln = lens[i]
        buf[w:w + ln] = src[o:o + ln]
        w += ln
    buf[w] = 93  # ']'
    return buf


@njit
def _values(src: np.ndarray, offs: np.ndarray, lens: np.ndarray
            ) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:
    """The values of flat, numeric messages as one JSON array ``[v11,v12,..,v21,..]``.

    Succeeds only if every message is exactly ``{"k1":v1,"k2":v2,...}`` (no
    whitespace, no escapes in keys) with the keys of the first message in the same
    order, and every value is ``null`` or a token of ``-+.eE0-9`` starting with ``-``
    or a digit (orjson then checks it is a JSON number). Returns ``(number of keys
    (0: not that form), key offsets and lengths in src (of the first message),
    JSON buffer)``.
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
        if e - p < 2 or src[p] != 123:  # '{'
            return fail
        p += 1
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
            if src[p] != 58:  # ':'
                return fail
            p += 1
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
            if p >= e:
                return fail
            if src[p] == 44:
                p += 1
                continue
            if src[p] == 125 and p + 1 == e:  # '}' ends the message
                break
            return fail
        if k != nk:
            return fail
    if nk == 0:
        return fail
    out[w - 1] = 93  # ']' replaces the last ','
    return nk, kpos[:nk], klen[:nk], out[:w]

def _scan(buf: Any, pos: int, end: int, per: dict[int, tuple[list, list]],
          on_meta: Callable[[int, Any, int, int], None], limit: int) -> tuple[int, str]:
    """Scan top-level records from ``pos``, collecting message stamps and JSON per channel.

    Returns ``(position, status)``: ``"end"`` (all scanned), ``"incomplete"`` (the
    record at ``position`` runs past ``end``), ``"short"`` (a message record too
    short to hold its header), ``"other"`` (a record that is not a schema, channel
    or message starts at ``position``) or ``"more"`` (``limit`` messages collected,
    resume at ``position``).
    """
    full = _REC_MSG.unpack_from
    hdr = _REC.unpack_from
    n = 0
    while pos < end:
        try:
            op, ln, cid, _seq, lt = full(buf, pos)
        except struct.error:  # fewer than 23 bytes left: a short record or a cut
            if end - pos < 9:
                return pos, "incomplete"
            op, ln = hdr(buf, pos)
        nxt = pos + 9 + ln
        if nxt > end:
            return pos, "incomplete"
        if op == 5:
            if ln < 22:
                return pos, "short"
            try:
                tl, pl = per[cid]
            except KeyError:
                tl, pl = per[cid] = ([], [])
            tl.append(lt)
            pl.append(buf[pos + 31:nxt])
            n += 1
            if n >= limit:
                return nxt, "more"
        elif op == 3 or op == 4:
            on_meta(op, buf, pos + 9, nxt)
        else:
            return pos, "other"
        pos = nxt
    return pos, "end"



def _string(buf: Any, pos: int, end: int) -> tuple[str, int]:
    (n,) = _U32.unpack_from(buf, pos)
    stop = pos + 4 + n
    if stop > end:
        raise ValueError("string runs past its record")
    return bytes(buf[pos + 4:stop]).decode("utf-8"), stop


class _Group:
    """The messages of one channel from one chunk (or batch of top-level records).

    Message ``i`` is ``src[offs[i]:offs[i] + lens[i]]`` (``src`` a uint8 array) with
    log_time ``times[i]`` (u64).
    """

    __slots__ = ("_joined", "cid", "lens", "offs", "src", "times")

    def __init__(self, cid: int, times: np.ndarray, src: np.ndarray, offs: np.ndarray,
                 lens: np.ndarray, joined: Any = None) -> None:
        self.cid, self.times, self.src, self.offs, self.lens = cid, times, src, offs, lens
        self._joined = joined

    @property
    def joined(self) -> Any:
        """Their JSON as one array ``[m1,m2,...]`` (bytes-like)."""
        if self._joined is None:
            self._joined = memoryview(_join(self.src, self.offs, self.lens))
        return self._joined

    def message(self, i: int) -> bytes:
        o = int(self.offs[i])
        return bytes(self.src[o:o + int(self.lens[i])])


@dataclass
class _Acc:
    """Pieces of one topic as decoded, before sorting and alignment."""

    topic: str
    pieces: list[tuple[tuple[int, int], np.ndarray, dict[str, np.ndarray]]] = \
        field(default_factory=list)
    seen: set[str] = field(default_factory=set)
    non_numeric: dict[str, tuple[int, Any]] = field(default_factory=dict)


class _Reader:
    """One pass over one file; builds the per-topic accumulators."""

    def __init__(self, path: Path, progress: Callable[[int, int], None] | None) -> None:
        self.path = path
        self.progress = progress
        self.schemas: dict[int, tuple[str, str]] = {}
        self.schema_data: dict[int, bytes] = {}
        self.channels: dict[int, tuple[str, str, int]] = {}
        self.checked: dict[int, str | None] = {}
        self.accs: dict[str, _Acc] = {}
        self.session_rows: list[tuple[int, Any]] = []
        self.unknown: dict[str, int] = {}
        self.pending: list[tuple[tuple[int, int], _Group]] = []
        self.table = np.full(65536, -1, np.int64)  # scratch of _group
        self.orphans: dict[int, int] = {}
        self.size = 0
        self.truncated_at: int | None = None
        self.salvaged = 0
        self.salvage_note = ""
        self.saw_data_end = False
        self.chunks_read: set[int] = set()
        self.chunks_indexed: set[int] = set()
        self.unknown_ops: list[int] = []

    # -- errors
    def _err(self, msg: str) -> LogError:
        return LogError(msg, self.path)

    # -- schema / channel records
    def _on_meta(self, op: int, buf: Any, pos: int, end: int) -> None:
        try:
            if op == _OP_SCHEMA:
                (sid,) = _U16.unpack_from(buf, pos)
                name, p = _string(buf, pos + 2, end)
                enc, p = _string(buf, p, end)
                (n,) = _U32.unpack_from(buf, p)
                self.schemas.setdefault(sid, (name, enc))
                # The schema text itself: a v1 log does not need it, a ROS 2 bag's
                # decoder does (exolog.io.sources reads bags with this walker).
                self.schema_data.setdefault(sid, bytes(buf[p + 4:min(p + 4 + n, end)]))
            else:
                cid, sid = struct.unpack_from("<HH", buf, pos)
                topic, p = _string(buf, pos + 4, end)
                enc, p = _string(buf, p, end)
                self.channels.setdefault(cid, (topic, enc, sid))
        except (struct.error, ValueError, UnicodeDecodeError) as exc:
            kind = "schema" if op == _OP_SCHEMA else "channel"
            raise self._err(f"{kind} record at byte {pos - 9} is unreadable ({exc}); "
                            "the file is corrupt") from None

    def _resolve(self, cid: int) -> str | None | bool:
        """Topic of channel ``cid``; None if not a v1 topic; False if not yet known."""
        if cid in self.checked:
            return self.checked[cid]
        ch = self.channels.get(cid)
        if ch is None:
            return False
        topic, enc, sid = ch
        if topic not in TOPICS:
            self.checked[cid] = None
            return None
        want = TOPICS[topic].schema
        if sid not in self.schemas and sid != 0:
            return False
        name, senc = self.schemas.get(sid, ("(none)", "(none)"))
        if name != want or senc != "jsonschema" or enc != "json":
            raise self._err(
                f"channel {topic} has schema {name!r} (schema encoding {senc!r}, message "
                f"encoding {enc!r}) but log format v1 wants {want!r} (jsonschema, json); "
                "this log was not written by a v1 logger; convert it to format v1 (SPEC §4)")
        self.checked[cid] = topic
        return topic

    # -- messages
    def _flush(self, per: dict[int, tuple[list, list]], key: tuple[int, int]) -> None:
        """Hand on top-level messages collected by :func:`_scan` (as :class:`_Group`)."""
        for cid, (tl, pl) in per.items():
            joined = b"[" + b",".join(pl) + b"]"
            lens = np.fromiter(map(len, pl), np.int64, len(pl))
            offs = np.empty(len(pl), np.int64)
            offs[0] = 1
            np.cumsum(lens[:-1] + 1, out=offs[1:])
            offs[1:] += 1
            self._dispatch(key, _Group(cid, np.array(tl, dtype=np.uint64),
                                       np.frombuffer(joined, np.uint8), offs, lens, joined))
        per.clear()

    def _dispatch(self, key: tuple[int, int], grp: _Group) -> None:
        topic = self._resolve(grp.cid)
        if topic is False:
            self.pending.append((key, grp))
        elif topic is None:
            name = self.channels[grp.cid][0]
            self.unknown[name] = self.unknown.get(name, 0) + len(grp.times)
        else:
            self._decode(topic, key, grp)

    def _parse(self, topic: str, grp: _Group) -> list[Any]:
        try:
            return orjson.loads(grp.joined)
        except orjson.JSONDecodeError:
            pass
        joined = bytes(grp.joined)
        try:
            return json.loads(joined)  # accepts NaN / Infinity tokens
        except (ValueError, UnicodeDecodeError):
            pass
        for i, t in enumerate(grp.times.tolist()):
            try:
                json.loads(grp.message(i))
            except (ValueError, UnicodeDecodeError) as exc:
                raise self._err(
                    f"{topic}: message at log_time {t} ns ({_iso(t)}) is not valid JSON "
                    f"({exc}); the file is corrupt, re-export it from the logger") from None
        raise self._err(f"{topic}: messages are not valid JSON; the file is corrupt")

    def _decode(self, topic: str, key: tuple[int, int], grp: _Group) -> None:
        if topic == "/exo/session":
            self.session_rows.extend(zip(grp.times.tolist(), self._parse(topic, grp)))
            return
        if int(grp.times.max()) > _I64_MAX:
            self._parse(topic, grp)  # invalid JSON is reported first, as before
            raise self._err(f"{topic}: a log_time beyond year 2262 (corrupt stamp); "
                            "the file is corrupt")
        times = grp.times.astype(np.int64)
        acc = self.accs.get(topic)
        if acc is None:
            acc = self.accs[topic] = _Acc(topic)
        cols = self._fast_columns(topic, grp)
        if cols is not None:
            acc.seen.update(f for f in cols if f not in acc.seen)
            n = len(times)
            for f in TOPICS[topic].fields:
                if f not in cols:
                    cols[f] = np.full(n, np.nan)
            acc.pieces.append((key, times, {f: cols[f] for f in TOPICS[topic].fields}))
            return
        rows = self._parse(topic, grp)
        cols = {}
        for f in TOPICS[topic].fields:
            try:
                vals = [d.get(f) for d in rows]
            except AttributeError:
                t = next(t for t, d in zip(times.tolist(), rows) if not isinstance(d, dict))
                raise self._err(f"{topic}: message at log_time {t} ns ({_iso(t)}) is not a "
                                "JSON object; the file is corrupt or not format v1") from None
            if f not in acc.seen and (f in rows[0] or any(f in d for d in rows)):
                acc.seen.add(f)
            cols[f] = self._floats(acc, f, vals)
        acc.pieces.append((key, times, cols))

    @staticmethod
    def _fast_columns(topic: str, grp: _Group) -> dict[str, np.ndarray] | None:
        """The v1 fields of a group of flat, numeric messages with one key order.

        Decodes only the values (one ``orjson`` call on ``[v,v,...]``, see
        :func:`_values`), so no dict per message; returns None for anything else,
        which the general path (:meth:`_parse`) then reads.
        """
        nk, kpos, klen, vals = _values(grp.src, grp.offs, grp.lens)
        if nk == 0:
            return None
        src = grp.src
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
        arr = arr.reshape(len(grp.lens), nk)
        wanted = TOPICS[topic].fields
        return {k: arr[:, j] for j, k in enumerate(keys) if k in wanted}

    @staticmethod
    def _floats(acc: _Acc, f: str, vals: list[Any]) -> np.ndarray:
        """Float array; None (JSON null) → NaN; other non-numbers → NaN, counted."""
        if set(map(type, vals)) <= {float, int, type(None)}:
            try:
                return np.array(vals, dtype=np.float64)
            except OverflowError:
                pass
        bad = [v for v in vals if v is not None and (type(v) not in (float, int)
                                                     or abs(v) > 1.7e308)]
        n, example = acc.non_numeric.get(f, (0, bad[0] if bad else None))
        acc.non_numeric[f] = (n + len(bad), example)
        return np.array([v if type(v) is float or (type(v) is int and abs(v) <= 1.7e308)
                         else None for v in vals], dtype=np.float64)

    # -- chunks
    def _decompress(self, comp: str, data: bytes, usize: int, at: int, partial: bool) -> bytes:
        if comp == "":
            return data
        if comp == "zstd":
            import zstandard

            if partial:
                reader = zstandard.ZstdDecompressor().stream_reader(data)
                return reader.read(usize)
            try:
                fcs = zstandard.frame_content_size(data)
            except zstandard.ZstdError as exc:
                raise self._err(f"chunk at byte {at}: zstd data is corrupt ({exc}); "
                                "the file is damaged") from None
            if fcs not in (-1, usize):
                raise self._err(f"chunk at byte {at}: zstd frame holds {fcs} bytes but the "
                                f"chunk header says {usize} (corrupt file)")
            return zstandard.ZstdDecompressor().decompress(data, max_output_size=usize)
        if comp == "lz4":
            import lz4.frame

            dec = lz4.frame.LZ4FrameDecompressor()
            out = dec.decompress(data, max_length=usize)
            if not partial and not dec.eof:
                raise self._err(f"chunk at byte {at}: lz4 data does not end where the chunk "
                                f"header says ({usize} bytes); the file is corrupt")
            return out
        raise self._err(f"chunk at byte {at} uses compression {comp!r}; exolog reads zstd, "
                        "lz4 or none; recompress with `mcap convert`")

    def _inflate(self, buf: Any, pos: int, end: int, partial: bool
                 ) -> tuple[int, bytes] | None:
        """Check and decompress the chunk record at ``pos`` (body up to ``end``).

        Returns ``(message_start_time, records)``; with ``partial`` (a chunk cut by
        EOF at ``end``) whatever decompresses, or None.
        """
        body = pos + 9
        try:
            start_ns, _end_ns, usize, crc, clen = _CHUNK_HEAD.unpack_from(buf, body)
            p = body + 32
            if clen > 64 or p + clen + 8 > end:
                raise ValueError("compression name runs past the record")
            comp = bytes(buf[p:p + clen]).decode("ascii")
            (rlen,) = _U64.unpack_from(buf, p + clen)
            p += clen + 8
        except (struct.error, ValueError, UnicodeDecodeError) as exc:
            if partial:
                return None
            raise self._err(f"chunk at byte {pos} has an unreadable header ({exc}); "
                            "the file is corrupt") from None
        if not partial and p + rlen != end:
            raise self._err(f"chunk at byte {pos}: its data length ({rlen}) disagrees with "
                            "its record length (corrupt file)")
        if comp == "" and usize != rlen and not partial:
            raise self._err(f"chunk at byte {pos} is uncompressed but its sizes disagree "
                            f"({usize} vs {rlen}); the file is corrupt")
        if usize > MAX_CHUNK_BYTES or usize > MAX_CHUNK_RATIO * rlen + 2**20:
            if partial:
                return None
            raise self._err(f"chunk at byte {pos} claims {usize} bytes uncompressed from "
                            f"{rlen} compressed, which is absurd (corrupt header); "
                            "the file is damaged, recover it from the logger")
        data = bytes(buf[p:min(p + rlen, end)])
        try:
            out = self._decompress(comp, data, usize, pos, partial)
        except LogError:
            if partial:
                return None
            raise
        except Exception as exc:  # zstandard/lz4 raise their own error types
            if partial:
                return None
            raise self._err(f"chunk at byte {pos} does not decompress ({comp}: {exc}); "
                            "the file is corrupt") from None
        if not partial:
            if len(out) != usize:
                raise self._err(f"chunk at byte {pos} decompresses to {len(out)} bytes, its "
                                f"header says {usize} (corrupt file)")
            if crc and zlib.crc32(out) != crc:
                raise self._err(f"chunk at byte {pos} fails its CRC check (corrupt file); "
                                "the file is damaged, copy it again from the logger")
        return start_ns, out

    def _chunk(self, inflated: tuple[int, bytes] | None, pos: int, partial: bool) -> int:
        """Scan a decompressed chunk (from :meth:`_inflate`), decode its messages.

        Returns the number of messages found.
        """
        if inflated is None:
            return 0
        start_ns, out = inflated
        a = np.frombuffer(out, np.uint8)
        cap = len(out) // _MSG_HEAD + 1
        cids = np.empty(cap, np.int64)
        lts = np.empty(cap, np.uint64)
        offs = np.empty(cap, np.int64)
        lens = np.empty(cap, np.int64)
        stop = n = 0
        while True:
            stop, n, status = _scan_messages(a, stop, n, cids, lts, offs, lens)
            if status != _ST_OTHER:
                break
            op, ln = _REC.unpack_from(out, stop)  # a whole record: checked by the scan
            if op == _OP_SCHEMA or op == _OP_CHANNEL:
                self._on_meta(op, out, stop + 9, stop + 9 + ln)
            stop += 9 + ln
        if stop != len(out) and not partial:
            raise self._err(f"record at byte {stop} inside chunk at byte {pos} runs past the "
                            "chunk's end (corrupt file); the file is damaged")
        if n:
            ng, uniq, pstart, perm = _group(n, cids, self.table)
            key = (start_ns, pos)
            for g in range(ng):
                sel = perm[int(pstart[g]):int(pstart[g + 1])]
                self._dispatch(key, _Group(int(uniq[g]), lts[sel], a, offs[sel], lens[sel]))
        return n

    # -- the walk
    def run(self) -> None:
        path = self.path
        try:
            fh = open(path, "rb")
        except OSError as exc:
            raise LogError(f"cannot open the log ({exc.strerror}); check the path", path) \
                from None
        with fh:
            size = self.size = Path(path).stat().st_size
            if size == 0:
                raise self._err("the file is empty (0 bytes), not an MCAP log; "
                                "the logger wrote nothing")
            mm = mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ)
            try:
                self._walk(mm, size)
            finally:
                mm.close()

    def _walk(self, mm: mmap.mmap, size: int) -> None:
        if size < len(MAGIC):
            raise self._err(f"only {size} bytes, shorter than the MCAP magic; "
                            "not an MCAP log (truncated at its very start?)")
        if mm[:8] != MAGIC:
            raise self._err(f"does not start with the MCAP magic (found {mm[:8]!r}); "
                            "not an MCAP log, give a .mcap file written by the logger")
        if size < 17:
            raise self._err(f"truncated at byte {size} of {size}, inside the MCAP header; "
                            "nothing to recover (power cut as logging started?)")
        if mm[8] != _OP_HEADER:
            raise self._err(f"the first record (byte 8) has opcode {mm[8]:#04x}, not an "
                            "MCAP header; the file is corrupt")
        pos = 8
        per: dict[int, tuple[list, list]] = {}
        while True:
            if self.progress is not None:
                self.progress(pos, size)
            start = pos
            pos, status = _scan(mm, pos, size, per, self._on_meta, _BATCH)
            if per:
                self._flush(per, (0, start))
            if status == "more":
                continue
            if status == "end":  # EOF on a record boundary, no footer
                if not self.saw_data_end:
                    self.truncated_at = pos
                break
            if status == "short":
                raise self._err(f"message record at byte {pos} is too short to hold its "
                                "header (corrupt file)")
            if status == "incomplete":
                if not self.saw_data_end:
                    self.truncated_at = pos
                    if size - pos >= 9 and mm[pos] == _OP_CHUNK:
                        self.salvaged = self._chunk(self._inflate(mm, pos, size, True),
                                                    pos, partial=True)
                break
            op, ln = _REC.unpack_from(mm, pos)
            nxt = pos + 9 + ln
            if op == _OP_CHUNK:
                self._chunk(self._inflate(mm, pos, nxt, False), pos, partial=False)
                self.chunks_read.add(pos)
            elif op == _OP_CHUNK_INDEX and ln >= 24:
                self.chunks_indexed.add(_U64.unpack_from(mm, pos + 9 + 16)[0])
            elif op == _OP_DATA_END:
                self.saw_data_end = True
            elif op == _OP_FOOTER:
                break
            elif op not in _KNOWN_OPS and op < 0x80:  # 0x80.. are private records
                self.unknown_ops.append(pos)
            pos = nxt
        if self.progress is not None:
            self.progress(size, size)
        for key, grp in self.pending:
            topic = self._resolve(grp.cid)
            if topic is False:
                self.orphans[grp.cid] = self.orphans.get(grp.cid, 0) + len(grp.times)
            elif topic is None:
                name = self.channels[grp.cid][0]
                self.unknown[name] = self.unknown.get(name, 0) + len(grp.times)
            else:
                self._decode(topic, key, grp)
        self.pending.clear()
        for cid in self.channels:  # a v1 topic with a wrong schema is wrong even if empty
            self._resolve(cid)
        lost = sorted(self.chunks_indexed - self.chunks_read)
        if lost and self.truncated_at is None:
            raise self._err(f"the summary lists a chunk at byte {lost[0]} that is not there "
                            f"({len(lost)} chunk(s) unreadable: corrupt record header); "
                            "the file is damaged")


def _iso(t_ns: int) -> str:
    return datetime.fromtimestamp(t_ns / 1e9, tz=timezone.utc).isoformat(
        timespec="milliseconds").replace("+00:00", "Z")


# --------------------------------------------------------------------------- alignment


def _runs(missing: np.ndarray) -> tuple[int, int, int, int]:
    """(missing count, number of runs, longest run, index where the first starts)."""
    if not missing.any():
        return 0, 0, 0, -1
    d = np.diff(np.concatenate(([0], missing.view(np.int8), [0])))
    starts = np.flatnonzero(d == 1)
    lengths = np.flatnonzero(d == -1) - starts
    return int(missing.sum()), len(starts), int(lengths.max()), int(starts[0])


class _Problems:
    """Warning lines with their kind, in the order found."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.items: list[tuple[str, str]] = []

    def add(self, kind: str, message: str) -> None:
        self.items.append((kind, message))

    def lines(self) -> list[str]:
        return [f"{self.path}: {m}" for _, m in self.items]

    def raise_strict(self) -> None:
        for kind, m in self.items:
            if kind in _STRICT_KINDS:
                raise DataQualityError(m, self.path)


def _assemble(acc: _Acc) -> tuple[np.ndarray, dict[str, np.ndarray], int, int]:
    """Concatenate pieces (chunks in start-time order) and sort by time.

    Returns sorted times, sorted fields, the out-of-order count and the first stamp
    that went backwards (in file order).
    """
    pieces = sorted(acc.pieces, key=lambda p: p[0])
    times = np.concatenate([p[1] for p in pieces])
    cols = {f: np.concatenate([p[2][f] for p in pieces]) for f in acc.seen}
    back = np.flatnonzero(np.diff(times) < 0)
    ooo = len(back)
    first_back = int(times[back[0] + 1]) if ooo else 0
    if ooo:
        order = np.argsort(times, kind="stable")
        times = times[order]
        cols = {f: v[order] for f, v in cols.items()}
    return times, cols, ooo, first_back


def _check_values(topic: str, fields: dict[str, np.ndarray], rel_s: np.ndarray,
                  q: TopicQuality, probs: _Problems, acc: _Acc) -> None:
    """Count NaN, out of range and saturation per field; out-of-range → NaN in place."""
    for f in TOPICS[topic].fields:
        if f not in fields:
            continue
        v = fields[f]
        sig = SIGNAL_NAMES[topic][f]
        nan = np.isnan(v)
        q.nan[f] = int(nan.sum())
        if q.nan[f]:
            first = rel_s[np.argmax(nan)]
            extra = ""
            if f in acc.non_numeric and acc.non_numeric[f][0]:
                n_bad, ex = acc.non_numeric[f]
                extra = f" ({n_bad} of them non-numeric, e.g. {ex!r})"
            probs.add("nan", f"{topic} {f}: {q.nan[f]} NaN samples{extra}, first at "
                             f"{first:.2f} s; marked as gaps")
        lo, hi, sat = LIMITS.get(sig, (-math.inf, math.inf, None))
        with np.errstate(invalid="ignore"):
            bad = ~nan & ((v < lo) | (v > hi) | np.isinf(v))
        q.out_of_range[f] = int(bad.sum())
        if q.out_of_range[f]:
            first = rel_s[np.argmax(bad)]
            rng = f"[{lo:.5g}, {hi:.5g}]" if math.isfinite(lo) or math.isfinite(hi) \
                else "(finite values)"
            probs.add("out_of_range",
                      f"{topic} {f}: {q.out_of_range[f]} samples out of range {rng} "
                      f"(e.g. {v[np.argmax(bad)]:.6g}), first at {first:.2f} s; set to NaN")
            v[bad] = np.nan
        if sat is not None:
            with np.errstate(invalid="ignore"):
                s = v >= sat
            q.saturated[f] = int(s.sum())
            if q.saturated[f]:
                probs.add("saturated",
                          f"{topic} {f}: {q.saturated[f]} samples at sensor full scale "
                          f"(>= {sat:g}), first at {rel_s[np.argmax(s)]:.2f} s; kept, "
                          "the true value may be higher")


def _slot_stats(topic: str, times: np.ndarray, base_ns: int, period_ns: float,
                q: TopicQuality, probs: _Problems, t0: int) -> tuple[np.ndarray, np.ndarray]:
    """Slot index of each sample on the grid ``base + k*period``; duplicates dropped.

    Returns (slot of kept samples, index of kept samples into ``times``); fills
    jitter and duplicate counts.
    """
    idx = np.rint((times - base_ns) / period_ns).astype(np.int64)
    jitter = np.abs((times - base_ns) - idx * period_ns)
    q.max_jitter_s = float(jitter.max()) / 1e9 if len(jitter) else None
    keep = np.ones(len(idx), dtype=bool)
    keep[1:] = idx[1:] != idx[:-1]
    q.duplicates = int(len(idx) - keep.sum())
    if q.duplicates:
        first = (times[np.argmin(keep)] - t0) / 1e9
        probs.add("duplicates", f"{topic}: {q.duplicates} duplicate samples (two in one "
                                f"{period_ns / 1e6:g} ms slot), first at {first:.2f} s; "
                                "kept the first of each")
    kept = np.flatnonzero(keep)
    return idx[kept], kept


def _gap_report(topic: str, missing: np.ndarray, offset: int, ts: float,
                q: TopicQuality, probs: _Problems) -> None:
    n, runs, longest, at = _runs(missing)
    q.gap_slots, q.gap_runs, q.longest_gap_s = n, runs, longest * ts
    if n:
        probs.add("gaps", f"{topic}: {n} missing samples in {runs} gap(s), first at "
                          f"{(offset + at) * ts:.2f} s, longest {longest * ts:.2f} s; "
                          "left as gaps (NaN), not filled")


def _coverage(topic: str, first_s: float, last_s: float, end_s: float,
              probs: _Problems) -> None:
    if first_s > _COVERAGE_TOL_S or last_s < end_s - _COVERAGE_TOL_S:
        probs.add("coverage", f"{topic}: covers only {first_s:.2f}..{last_s:.2f} s of the "
                              f"0..{end_s:.2f} s session; NaN outside")


def read_log(path: str | Path, *, strict: bool = False,
             progress: Callable[[int, int], None] | None = None) -> SessionLog:
    """Read a v1 session log into aligned series on the controller's grid.

    Parameters
    ----------
    path
        The ``.mcap`` file; it is only read.
    strict
        Raise :class:`DataQualityError` on the first NaN, out-of-range,
        out-of-order, duplicate or truncation problem instead of warning.
    progress
        Called as ``progress(bytes_done, bytes_total)`` after each chunk.

    Returns
    -------
    SessionLog

    Raises
    ------
    LogError
        Not MCAP, empty, corrupt, truncated before any data, or a v1 topic with a
        foreign schema/encoding.
    LogContentError
        No ``/exo/joint`` messages.
    DataQualityError
        Under ``strict``, see above.
    """
    path = Path(path)
    rd = _Reader(path, progress)
    rd.run()
    probs = _Problems(path)

    # -- file-level facts
    truncated = rd.truncated_at is not None
    bytes_lost = rd.size - rd.truncated_at if truncated else 0
    if truncated and "/exo/joint" not in rd.accs:
        raise LogError(f"truncated at byte {rd.truncated_at} of {rd.size}, before any "
                       "/exo/joint message; nothing to recover (power cut as logging "
                       "started?)", path)
    if rd.unknown:
        listed = ", ".join(f"{t} ({n})" for t, n in sorted(rd.unknown.items()))
        probs.add("unknown_topics", f"topics not of log format v1 ignored: {listed}")
    if rd.unknown_ops:
        probs.add("records", f"{len(rd.unknown_ops)} records of unknown type skipped, first "
                             f"at byte {rd.unknown_ops[0]} (corrupt, or a newer MCAP?)")
    if rd.orphans:
        listed = ", ".join(f"{c} ({n})" for c, n in sorted(rd.orphans.items()))
        probs.add("orphans", f"messages on channel ids without a channel record ignored: "
                             f"{listed} (corrupt or incomplete file)")

    if "/exo/joint" not in rd.accs:
        present = sorted({*rd.accs, *rd.unknown, *(["/exo/session"] if rd.session_rows
                                                  else [])})
        raise LogContentError("no /exo/joint topic: nothing to analyse; topics present: "
                              f"{', '.join(present) or 'none'}; log the joint state "
                              "(SPEC §4), or give --mapping FILE for another logger's "
                              "file (a ROS 2 bag: examples/mappings/)", path)

    # -- session
    info: SessionInfo | None = None
    if rd.session_rows:
        rows = sorted(rd.session_rows, key=lambda r: r[0])
        try:
            info = SessionInfo.from_message(rows[0][1])
        except ConfigError as exc:
            raise LogError(f"{exc.message}; the session message is unreadable, fix the "
                           "logger's session record", path) from None
        check_session_facts(info, path)
        if len(rows) > 1:
            probs.add("session", f"/exo/session: {len(rows)} session messages, used the "
                                 "first")
    truncation = None
    if truncated:
        note = (f" (including {rd.salvaged} messages from the partly written last chunk)"
                if rd.salvaged else "")
        truncation = (f"truncated at byte {rd.truncated_at} of {rd.size} (power cut "
                      "while logging?); recovered {end_s} s" + note + ", the rest "
                      "is lost")
    return _align(path, rd.accs, info, probs, strict=strict, session_count=len(rd.session_rows),
                  truncation=truncation, bytes_lost=bytes_lost, size_bytes=rd.size,
                  unknown_topics=sorted(rd.unknown))


def session_from_topics(
    path: str | Path,
    info: SessionInfo | None,
    topics: dict[str, tuple[np.ndarray, dict[str, np.ndarray]]],
    *,
    strict: bool = False,
    problems: list[tuple[str, str]] | tuple[tuple[str, str], ...] = (),
    truncation: str | None = None,
    bytes_lost: int = 0,
    size_bytes: int = 0,
    unknown_topics: list[str] | tuple[str, ...] = (),
) -> SessionLog:
    """Build a :class:`SessionLog` from already-decoded per-topic arrays.

    The readers of other loggers' files (ROS 2 bags, TDMS, CSV; see
    :mod:`exolog.io.sources`) call this so that their data go through exactly the
    alignment and quality checks of :func:`read_log`.

    Parameters
    ----------
    path
        The source file (named in warnings and errors).
    info
        The session facts; None behaves as a log without ``/exo/session`` (sample
        time from the joint stamps, defaults apply).
    topics
        Per v1 topic (keys of :data:`~exolog.io.logformat.TOPICS`, not ``/exo/session``):
        ``(log_time_ns, {v1 field: values})``, stamps int64 in file order (they are
        sorted here and the reversals counted), values float (NaN = no value).
    strict
        As in :func:`read_log`.
    problems
        File-level problems found while decoding, ``(kind, message)``; kinds
        ``"truncated"`` (which ``strict`` makes an error) or any other (warning only).
    truncation
        A truncation message, or None; ``{end_s}`` in it is replaced by the recovered
        duration in s.
    bytes_lost, size_bytes, unknown_topics
        Copied into the result.

    Returns
    -------
    SessionLog
    """
    path = Path(path)
    probs = _Problems(path)
    for kind, message in problems:
        probs.add(kind, message)
    accs: dict[str, _Acc] = {}
    for topic, (times, cols) in topics.items():
        if topic not in TOPICS or topic == "/exo/session":
            raise ValueError(f"{topic!r} is not a data topic of log format v1")
        bad = set(cols) - set(TOPICS[topic].fields)
        if bad:
            raise ValueError(f"{topic} has no field(s) {', '.join(sorted(bad))}")
        t = np.asarray(times, dtype=np.int64)
        if not len(t):
            continue
        n = len(t)
        full = {f: (np.array(cols[f], dtype=np.float64) if f in cols else np.full(n, np.nan))
                for f in TOPICS[topic].fields}
        accs[topic] = _Acc(topic, pieces=[((0, 0), t, full)], seen=set(cols))
    if "/exo/joint" not in accs:
        raise LogContentError("no joint angle samples (/exo/joint): nothing to analyse; "
                              "map angle_rad to the elbow's angle", path)
    if info is not None and not (info.sample_time_s > 0 and math.isfinite(info.sample_time_s)):
        raise ConfigError(f"sample_time_s = {info.sample_time_s} is not a positive time; "
                          "fix the session facts", path)
    return _align(path, accs, info, probs, strict=strict,
                  session_count=0 if info is None else 1, truncation=truncation,
                  bytes_lost=bytes_lost, size_bytes=size_bytes,
                  unknown_topics=list(unknown_topics))


def check_session_facts(info: SessionInfo, path: Path, facts: Mapping[str, Any] | None = None,
                        mapping_session: Mapping[str, Any] | None = None,
                        mapping_path: Path | None = None) -> None:
    """Refuse session facts no device can have, blaming where each came from.

    A fact given with ``--fact`` is a command-line error (exit 2), one from a
    mapping's ``[session]`` a mapping-file error (exit 6), one recorded in the log a
    log-content error (exit 5). See :mod:`exolog.ranges`.
    """
    bad = info.out_of_range()
    if bad is None:
        return
    key, msg = bad

    def names(src: Mapping[str, Any] | None) -> bool:
        if not src:
            return False
        if key.startswith("geometry."):
            return key.split(".", 1)[1] in (src.get("geometry") or {})
        return key in src or (key == "theta0_rad" and "theta0_deg" in src)

    if names(facts):
        raise UsageError(f"--fact {msg}")
    if names(mapping_session):
        raise ConfigError(f"[session] {msg}", mapping_path)
    raise DataQualityError(f"/exo/session: {msg}; no device has that: fix the logger's "
                           "session record, or override it with --fact", path)


def _align(path: Path, accs: dict[str, "_Acc"], info: SessionInfo | None, probs: _Problems,
           *, strict: bool, session_count: int, truncation: str | None, bytes_lost: int,
           size_bytes: int, unknown_topics: list[str]) -> SessionLog:
    """The grid, alignment and quality checks shared by every reader (module docstring)."""
    joint = accs["/exo/joint"]
    truncated = truncation is not None

    # -- the grid from /exo/joint
    jt, jcols, j_ooo, j_back = _assemble(joint)
    t0 = int(jt[0])
    jd = np.diff(jt)
    jd = jd[jd > 0]
    med_dt = float(np.median(jd)) / 1e9 if len(jd) else math.nan
    if info is not None:
        ts = info.sample_time_s
    else:
        if not math.isfinite(med_dt):
            raise LogContentError("no /exo/session and a single /exo/joint stamp: the "
                                  "sample time is unknown; log more than one sample", path)
        ts = round(med_dt, 4)
        if ts <= 0:
            raise LogContentError(f"no /exo/session and /exo/joint stamps only "
                                  f"{med_dt * 1e3:.3f} ms apart: sample time unknown", path)
        probs.add("session", f"no /exo/session: session facts unknown (defaults apply); "
                             f"sample time {ts:g} s taken from the /exo/joint stamps")
    ts_ns = ts * 1e9
    n = int(round((int(jt[-1]) - t0) / ts_ns)) + 1
    if n > 20 * len(jt) + 10000:
        raise LogError(f"/exo/joint stamps span {(int(jt[-1]) - t0) / 1e9:.6g} s for only "
                       f"{len(jt)} samples (a bogus log_time?); the file is corrupt", path)
    if math.isfinite(med_dt) and abs(med_dt - ts) > 0.25 * ts:
        probs.add("rate", f"/exo/joint stamps are {med_dt * 1e3:.2f} ms apart (median) but "
                          f"sample_time_s is {ts * 1e3:.2f} ms; check the session record")
    t_s = np.arange(n, dtype=np.float64) * ts
    end_s = float(t_s[-1])
    if truncation is not None:
        probs.items.insert(0, ("truncated", truncation.replace("{end_s}", f"{end_s:.1f}")))

    signals: dict[str, np.ndarray] = {}
    valid: dict[str, np.ndarray] = {}
    topics: dict[str, TopicQuality] = {}
    power_raw: dict[str, np.ndarray] | None = None
    joint_stamp_ns: np.ndarray | None = None
    if session_count:
        topics["/exo/session"] = TopicQuality("/exo/session", count=session_count)

    for topic in TOPICS:
        acc = accs.get(topic)
        if acc is None:
            continue
        if acc is joint:
            times, cols, ooo, back = jt, jcols, j_ooo, j_back
        else:
            times, cols, ooo, back = _assemble(acc)
        q = topics[topic] = TopicQuality(topic, count=len(times), fields=sorted(
            acc.seen, key=TOPICS[topic].fields.index))
        q.out_of_order = ooo
        if ooo:
            probs.add("out_of_order", f"{topic}: log_time goes backwards {ooo} times, first "
                                      f"at {(back - t0) / 1e9:.2f} s; sorted by time")
        d = np.diff(times)
        d = d[d > 0]
        if len(d):
            q.rate_hz = 1e9 / float(np.median(d))
        rel_s = (times - t0) / 1e9
        q.first_s, q.last_s = float(rel_s[0]), float(rel_s[-1])
        q.duration_s = q.last_s - q.first_s
        for f in TOPICS[topic].required_fields:
            if f not in acc.seen:
                probs.add("field", f"{topic}: field {f} is absent from every message; "
                                   f"{SIGNAL_NAMES[topic][f]} is not available")
        _check_values(topic, cols, rel_s, q, probs, acc)

        if topic == "/exo/power":
            period_ns = 1e9 / TOPICS[topic].rate_hz
            _slot, kept = _slot_stats(topic, times, int(times[0]), period_ns, q, probs, t0)
            tp = rel_s[kept]
            power_raw = {"t_s": tp, **{f: cols[f][kept] for f in cols}}
            # Interpolate between consecutive samples at most POWER_MAX_INTERP_S apart.
            j = np.searchsorted(tp, t_s, side="right") - 1
            inside = (j >= 0) & (t_s <= tp[-1])
            jj = np.clip(j, 0, max(len(tp) - 2, 0))
            if len(tp) > 1:
                ta, tb = tp[jj], tp[jj + 1]
                dt = tb - ta
                ok = inside & (dt <= POWER_MAX_INTERP_S + 1e-9)
                w = np.where(ok, (t_s - ta) / np.where(dt > 0, dt, 1.0), 0.0)
                at_last = inside & (j == len(tp) - 1)  # exactly on the last sample
                ok |= at_last
            else:
                at_last = inside & (j == 0)
                ok = at_last
            for f, v in cols.items():
                vk = v[kept]
                out = np.full(n, np.nan)
                if len(tp) > 1:
                    va, vb = vk[jj], vk[jj + 1]
                    out[ok] = (va + w * (vb - va))[ok]
                out[at_last] = vk[-1]
                sig = SIGNAL_NAMES[topic][f]
                signals[sig] = out
                valid[sig] = np.isfinite(out)
            first_slot = int(np.searchsorted(t_s, tp[0] - 1e-9))
            last_slot = int(np.searchsorted(t_s, tp[-1] + 1e-9)) - 1
            if last_slot >= first_slot:
                _gap_report(topic, ~ok[first_slot:last_slot + 1], first_slot, ts, q, probs)
            q.outside_grid = int(np.count_nonzero((tp < -ts / 2) | (tp > end_s + ts / 2)))
            _coverage(topic, float(tp[0]), float(tp[-1]), end_s, probs)
            continue

        slot, kept = _slot_stats(topic, times, t0, ts_ns, q, probs, t0)
        on_grid = (slot >= 0) & (slot < n)
        q.outside_grid = int(len(slot) - on_grid.sum())
        slot, kept = slot[on_grid], kept[on_grid]
        if acc is joint:
            joint_stamp_ns = np.full(n, -1, np.int64)
            joint_stamp_ns[slot] = times[kept]
        for f, v in cols.items():
            out = np.full(n, np.nan)
            out[slot] = v[kept]
            sig = SIGNAL_NAMES[topic][f]
            signals[sig] = out
            valid[sig] = np.isfinite(out)
        if len(slot):
            present = np.zeros(int(slot[-1]) - int(slot[0]) + 1, dtype=bool)
            present[slot - slot[0]] = True
            _gap_report(topic, ~present, int(slot[0]), ts, q, probs)
            _coverage(topic, float(slot[0]) * ts, float(slot[-1]) * ts, end_s, probs)

    missing = [t for t in TOPICS if t not in topics]
    ruled_out: dict[str, str] = {}
    for analysis, alternatives in ANALYSIS_NEEDS.items():
        if any(all(t in topics for t in alt) for alt in alternatives):
            continue
        lacks = sorted({t for alt in alternatives for t in alt if t not in topics})
        ruled_out[analysis] = f"no {' and no '.join(lacks)}"
    if missing:
        detail = "; ".join(f"{a} ({r})" for a, r in ruled_out.items())
        probs.add("missing", f"topics missing: {', '.join(missing)}"
                             + (f"; ruled out: {detail}" if detail else ""))

    if strict:
        probs.raise_strict()
    return SessionLog(
        path=path, info=info, start_ns=t0, sample_time_s=ts, t_s=t_s, signals=signals,
        valid=valid, power_raw=power_raw, topics=topics, missing_topics=missing,
        ruled_out=ruled_out, warnings=probs.lines(), truncated=truncated,
        bytes_lost=bytes_lost, size_bytes=size_bytes, unknown_topics=unknown_topics,
        joint_stamp_ns=joint_stamp_ns,
    )


# --------------------------------------------------------------------------- describe


#: Suffixes of files that are never v1 logs: they need a channel mapping.
_FOREIGN_SUFFIXES = (".tdms", ".csv", ".tsv", ".lvm", ".txt")


def describe_log(path: str | Path, strict: bool = False, mapping: str | Path | None = None,
                 facts: dict[str, Any] | None = None) -> dict[str, Any]:
    """What ``exolog info LOG [--json]`` shows, as a JSON-serialisable dict.

    Keys: ``file``, ``size_bytes``, ``start_time_utc``, ``start_ns``, ``duration_s``,
    ``sample_time_s``, ``samples``, ``session`` (all fields, or None), ``topics``
    (per topic: :meth:`TopicQuality.to_dict`), ``truncated``, ``bytes_lost``,
    ``missing_topics``, ``ruled_out``, ``unknown_topics``, ``warnings``.
    With ``mapping`` (a channel mapping file, :mod:`exolog.io.mapping`) or ``facts``
    the log is read through :func:`exolog.io.sources.open_log`.
    """
    if mapping is None and not facts and Path(path).suffix.lower() not in _FOREIGN_SUFFIXES:
        log = read_log(path, strict=strict)
    else:
        from .sources import open_log  # sources builds on this module

        log = open_log(path, mapping=mapping, facts=facts, strict=strict)
    return describe_session(log)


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
        "start_time_utc": _iso(log.start_ns),
        "start_ns": log.start_ns,
        "duration_s": _num(log.duration_s),
        "sample_time_s": _num(log.sample_time_s),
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
