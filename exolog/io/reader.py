"""The MCAP record walker every MCAP reader of exolog shares (v1 logs and ROS 2 bags).

Built like foxglove/mcap's ``stream_reader.py`` — records are walked in file order
(8-byte magic, then ``opcode:u8, length:u64 LE, body``; :class:`~exolog.io.opcode.Opcode`)
— but made for speed and for files a logger left behind:

* The file is mapped once, read-only; nothing needs the summary section, footer or
  indexes, so a file without them (a logger that died) reads the same.
* Each Chunk is decompressed (zstd, lz4 or none) and checked against its CRC; a
  scanner (:func:`scan_messages`, a C loop of :mod:`exolog._native`) records
  channel, log_time, offset and length of every message record into arrays,
  handing each other record back to Python and resuming after it.
  Messages are grouped per channel (:func:`group_by_channel`) into
  :class:`MessageGroup` objects, which a :class:`ChannelSink` takes.
* A file cut short keeps every record before the cut and the whole records of a
  partly written last chunk that can be decompressed incrementally. A zstd chunk is
  streamed block by block; a cut inside a compressed zstd block loses that block
  (its sequences are read backwards from the block's end, so no prefix of it
  decodes), never the whole chunks before it.
* Corruption (CRC mismatch, undecodable chunk, a record running past its chunk,
  absurd sizes) is a :class:`~exolog.errors.LogError` naming the byte offset; a
  declared size is never allocated before it has been checked.

What the messages mean is not this module's business: the sink decides which
channels it takes (and may refuse a wrong schema), and decoders
(:mod:`exolog.io.decoder`) turn a group's bytes into numbers.
"""

from __future__ import annotations

import mmap
import os
import stat
import struct
import zlib
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Protocol, cast

import numpy as np

from .._native import I64, I64A, U8A, U64A, kernel_threads, native
from ..errors import LogError
from .opcode import KNOWN_OPCODES, MAGIC, PRIVATE_OPCODE_START, Opcode

if TYPE_CHECKING:
    from typing_extensions import Buffer

__all__ = ["MAX_CHUNK_BYTES", "MAX_CHUNK_RATIO", "Schema", "Channel", "MessageGroup",
           "ChannelSink", "WalkResult", "RecordWalker", "open_regular", "scan_messages",
           "group_by_channel"]

#: A chunk may not claim more than this uncompressed (a corrupt header must not
#: make us allocate gigabytes); the logger writes 1 MiB chunks.
MAX_CHUNK_BYTES = 256 * 1024 * 1024
#: ... nor more than this ratio to its compressed size (+ 1 MiB).
MAX_CHUNK_RATIO = 1000
#: Top-level (unchunked) messages are handed on in batches of this many.
_BATCH = 65536

_REC = struct.Struct("<BQ")
_REC_MSG = struct.Struct("<BQHIQ")  # opcode, length, channel_id, sequence, log_time
_MSG_BODY = struct.Struct("<HIQ")  # channel_id, sequence, log_time
_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
_CHUNK_HEAD = struct.Struct("<QQQII")  # start, end, uncompressed size, crc, len(compression)

#: Statuses of :func:`scan_messages`.
_ST_END, _ST_STOP, _ST_OTHER = 0, 1, 2
#: Bytes of a message record before its data: opcode, length, channel, sequence, log_time.
_MSG_HEAD = 31


# --------------------------------------------------------------------------- records


@dataclass(frozen=True)
class Schema:
    """A Schema record: ``data`` is the schema text (a ROS 2 decoder needs it)."""

    id: int
    name: str
    encoding: str
    data: bytes


@dataclass(frozen=True)
class Channel:
    """A Channel record."""

    id: int
    topic: str
    message_encoding: str
    schema_id: int


class MessageGroup:
    """The messages of one channel from one chunk (or one batch of top-level records).

    Message ``i`` is ``src[offs[i]:offs[i] + lens[i]]`` (``src`` a uint8 array) with
    log_time ``times[i]`` (uint64), in file order.
    """

    __slots__ = ("_joined", "cid", "lens", "offs", "src", "times")

    def __init__(self, cid: int, times: np.ndarray, src: np.ndarray, offs: np.ndarray,
                 lens: np.ndarray, joined: Any = None) -> None:
        self.cid, self.times, self.src, self.offs, self.lens = cid, times, src, offs, lens
        self._joined = joined

    def __len__(self) -> int:
        return len(self.lens)

    @property
    def joined(self) -> Any:
        """Their bytes as one JSON array ``[m1,m2,...]`` (bytes-like)."""
        if self._joined is None:
            # numpy's stubs give ndarray the buffer protocol on Python >= 3.12 only.
            self._joined = memoryview(cast("Buffer", join_messages(self.src, self.offs,
                                                                   self.lens)))
        return self._joined

    def message(self, i: int) -> bytes:
        """The bytes of message ``i``."""
        o = int(self.offs[i])
        return bytes(self.src[o:o + int(self.lens[i])])


def join_messages(src: np.ndarray, offs: np.ndarray, lens: np.ndarray) -> np.ndarray:
    """``[m1,m2,...]`` of the messages ``src[offs[i]:offs[i] + lens[i]]`` (uint8).

    One numpy gather: each output byte's source index is its message's offset plus
    its place in the message; the separators are written over the gaps left for
    them. (A numba loop did the same but cost seconds of compilation.)
    """
    n = len(offs)
    if n == 0:
        return np.frombuffer(b"[]", np.uint8).copy()
    lens = lens.astype(np.int64, copy=False)
    # Output start of message i: 1 ("[") + its predecessors' bytes + one "," each.
    starts = np.empty(n, np.int64)
    starts[0] = 1
    np.cumsum(lens[:-1] + 1, out=starts[1:])
    starts[1:] += 1
    out = np.empty(int(starts[-1] + lens[-1]) + 1, np.uint8)
    pos = _positions(starts, lens)
    out[pos] = src[pos + np.repeat(offs.astype(np.int64) - starts, lens)]
    out[0] = 91  # '['
    out[starts[1:] - 1] = 44  # ','
    out[-1] = 93  # ']'
    return out


def _positions(starts: np.ndarray, lens: np.ndarray) -> np.ndarray:
    """Output positions of every message byte: ``starts[i] + 0 .. lens[i]-1``, in order."""
    before = np.concatenate(([0], np.cumsum(lens)[:-1]))  # bytes of the earlier messages
    return np.repeat(starts - before, lens) + np.arange(int(lens.sum()), dtype=np.int64)


class ChannelSink(Protocol):
    """What a reader does with the records :class:`RecordWalker` finds."""

    def accept(self, channel: Channel, schema: Schema | None) -> bool | None:
        """Whether to take ``channel``'s messages; None: not before its schema is seen.

        May raise :class:`~exolog.errors.LogError` (a known topic with a wrong schema).
        """

    def take(self, key: tuple[int, int], channel: Channel, group: MessageGroup) -> None:
        """Messages of an accepted channel; ``key`` orders pieces (chunk start, byte)."""


@dataclass
class WalkResult:
    """File-level facts of one walk."""

    size: int
    schemas: dict[int, Schema]
    channels: dict[int, Channel]
    #: Messages per topic of every channel that could be resolved (taken or not).
    counts: dict[str, int] = field(default_factory=dict)
    #: ... of those the sink did not take.
    skipped: dict[str, int] = field(default_factory=dict)
    #: Messages per channel id that never got a channel (or its schema) record.
    orphans: dict[int, int] = field(default_factory=dict)
    #: Where the file stops short of a complete log (None: it does not).
    truncated_at: int | None = None
    #: Messages recovered from a partly written last chunk.
    salvaged: int = 0
    #: Byte offsets of records of unknown type.
    unknown_ops: list[int] = field(default_factory=list)

    @property
    def bytes_lost(self) -> int:
        return self.size - self.truncated_at if self.truncated_at is not None else 0


# --------------------------------------------------------------------------- kernels


@native("exo_scan_messages", I64, [U8A, I64, I64, I64, I64A, U64A, I64A, I64A, I64A])
def _scan(a: np.ndarray, size: int, pos: int, n: int, cids: np.ndarray, lts: np.ndarray,
          offs: np.ndarray, lens: np.ndarray, state: np.ndarray) -> int:
    """:func:`scan_messages` on ``a[:size]``, its position and count in ``state``.

    The Python tier walks with ``struct``, about 0.5 µs a record.
    """
    rec = _REC.unpack_from
    body = _MSG_BODY.unpack_from
    buf = cast("Buffer", a)  # numpy's stubs: ndarray is a Buffer on Python >= 3.12 only
    c, t, o, ln_ = [], [], [], []
    status = _ST_END
    while pos < size:
        if size - pos < 9:
            status = _ST_STOP
            break
        op, ln = rec(buf, pos)
        if ln > size - pos - 9:
            status = _ST_STOP
            break
        if op != 5:  # Opcode.MESSAGE
            status = _ST_OTHER
            break
        if ln < _MSG_HEAD - 9:
            status = _ST_STOP
            break
        cid, _seq, lt = body(buf, pos + 9)
        nxt = pos + 9 + ln
        c.append(cid)
        t.append(lt)
        o.append(pos + _MSG_HEAD)
        ln_.append(ln - (_MSG_HEAD - 9))
        pos = nxt
    m = n + len(c)
    cids[n:m] = c
    lts[n:m] = t
    offs[n:m] = o
    lens[n:m] = ln_
    state[0], state[1] = pos, m
    return status


def scan_messages(a: np.ndarray, pos: int, n: int, cids: np.ndarray, lts: np.ndarray,
                  offs: np.ndarray, lens: np.ndarray) -> tuple[int, int, int]:
    """Scan a decompressed chunk ``a`` (uint8) from ``pos`` while its records are messages.

    Message ``n, n+1, ...`` goes to ``cids`` (channel id, int64), ``lts`` (log_time,
    uint64), ``offs``/``lens`` (its data's offset in ``a`` and length, int64); the
    arrays must hold ``len(a) // 31 + 1`` entries. Returns ``(position, messages so
    far, status)``: end (scanned to the end), stop (the record at ``position`` runs
    past the end, or is a message too short for its header) or other (a whole record
    that is not a message starts at ``position``: the caller handles it and
    resumes). The loop is C (:func:`_scan`).
    """
    state = np.empty(2, np.int64)
    status = _scan(a, a.shape[0], pos, n, cids, lts, offs, lens, state)
    return int(state[0]), int(state[1]), int(status)


def group_by_channel(cids: np.ndarray) -> list[tuple[int, np.ndarray]]:
    """``(channel id, indices of its messages in file order)`` in order of first message."""
    if not len(cids):
        return []
    order = np.argsort(cids.astype(np.uint16), kind="stable")  # ids are u16: radix sort
    sc = cids[order]
    cut = np.flatnonzero(np.diff(sc)) + 1
    bounds = np.concatenate(([0], cut, [len(sc)]))
    groups = [(int(sc[a]), order[a:b]) for a, b in zip(bounds[:-1], bounds[1:])]
    groups.sort(key=lambda g: int(g[1][0]))
    return groups


# --------------------------------------------------------------------------- files


def open_regular(path: Path, what: str = "log") -> Any:
    """Open ``path`` for reading if it is a regular file (never a device or FIFO).

    A FIFO is opened without blocking (``O_NONBLOCK``) so checking it cannot hang.
    """
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise LogError(f"cannot open the {what}: no such file; check the path", path) \
            from None
    except OSError as exc:
        raise LogError(f"cannot open the {what} ({exc.strerror}); check the path", path) \
            from None
    if stat.S_ISDIR(st.st_mode):
        raise LogError(f"is a folder, not a {what} file; give the file", path)
    if not stat.S_ISREG(st.st_mode):
        raise LogError(f"is not a regular file (a device, FIFO or socket); exolog reads "
                       f"{what}s from files, copy it to a file first", path)
    try:
        return open(path, "rb")
    except OSError as exc:
        raise LogError(f"cannot open the {what} ({exc.strerror}); check the path", path) \
            from None


def _string(buf: Any, pos: int, end: int) -> tuple[str, int]:
    (n,) = _U32.unpack_from(buf, pos)
    stop = pos + 4 + n
    if stop > end:
        raise ValueError("string runs past its record")
    return bytes(buf[pos + 4:stop]).decode("utf-8"), stop


def _scan_top(buf: Any, pos: int, end: int, per: dict[int, tuple[list, list]],
              on_meta: Callable[[int, Any, int, int], None], limit: int) -> tuple[int, str]:
    """Scan top-level records from ``pos``, collecting message stamps and bytes per channel.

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
        if op == Opcode.MESSAGE:
            if ln < _MSG_HEAD - 9:
                return pos, "short"
            try:
                tl, pl = per[cid]
            except KeyError:
                tl, pl = per[cid] = ([], [])
            tl.append(lt)
            pl.append(buf[pos + _MSG_HEAD:nxt])
            n += 1
            if n >= limit:
                return nxt, "more"
        elif op == Opcode.SCHEMA or op == Opcode.CHANNEL:
            on_meta(op, buf, pos + 9, nxt)
        else:
            return pos, "other"
        pos = nxt
    return pos, "end"


# --------------------------------------------------------------------------- chunks


@dataclass(frozen=True)
class _ChunkHead:
    start_ns: int
    usize: int
    crc: int
    compression: str
    data_at: int
    data_len: int


class _Chunks:
    """Checks and decompresses Chunk records (errors name the file and byte)."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def _err(self, msg: str) -> LogError:
        return LogError(msg, self.path)

    def head(self, buf: Any, pos: int, end: int, partial: bool) -> _ChunkHead | None:
        """The chunk header at ``pos`` (record body up to ``end``); None if cut and unreadable."""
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
        return _ChunkHead(start_ns, usize, crc, comp, p, rlen)

    def inflate(self, buf: Any, pos: int, end: int, partial: bool
                ) -> tuple[int, bytes] | None:
        """``(message_start_time, records)`` of the chunk at ``pos``.

        With ``partial`` (a chunk cut by the end of the file at ``end``): whatever
        decompresses, or None.
        """
        h = self.head(buf, pos, end, partial)
        if h is None:
            return None
        data = bytes(buf[h.data_at:min(h.data_at + h.data_len, end)])
        try:
            if partial:
                out = self._partial(h.compression, data, h.usize)
            else:
                out = self._whole(h.compression, data, h.usize, pos)
        except LogError:
            if partial:
                return None
            raise
        except Exception as exc:  # zstandard/lz4 raise their own error types
            if partial:
                return None
            raise self._err(f"chunk at byte {pos} does not decompress ({h.compression}: "
                            f"{exc}); the file is corrupt") from None
        if not partial:
            if len(out) != h.usize:
                raise self._err(f"chunk at byte {pos} decompresses to {len(out)} bytes, its "
                                f"header says {h.usize} (corrupt file)")
            if h.crc and zlib.crc32(out) != h.crc:
                raise self._err(f"chunk at byte {pos} fails its CRC check (corrupt file); "
                                "the file is damaged, copy it again from the logger")
        return h.start_ns, out

    def _whole(self, comp: str, data: bytes, usize: int, at: int) -> bytes:
        if comp == "":
            return data
        if comp == "zstd":
            import zstandard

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
            if not dec.eof:
                raise self._err(f"chunk at byte {at}: lz4 data does not end where the chunk "
                                f"header says ({usize} bytes); the file is corrupt")
            return out
        raise self._err(f"chunk at byte {at} uses compression {comp!r}; exolog reads zstd, "
                        "lz4 or none; recompress with `mcap convert`")

    @staticmethod
    def _partial(comp: str, data: bytes, usize: int) -> bytes:
        """What a cut chunk's data decompress to, block by block, up to the cut."""
        if comp == "":
            return data[:usize]
        if comp == "zstd":
            import zstandard

            dobj = zstandard.ZstdDecompressor().decompressobj()
            out = bytearray()
            step = 4096
            for i in range(0, len(data), step):  # feed in pieces: keep every whole block
                try:
                    out += dobj.decompress(data[i:i + step])
                except zstandard.ZstdError:
                    break
                if len(out) >= usize:
                    break
            return bytes(out[:usize])
        if comp == "lz4":
            import lz4.frame

            return lz4.frame.LZ4FrameDecompressor().decompress(data, max_length=usize)
        return b""


class _ReadAhead:
    """Whole chunks decompressed one ahead, on a second thread, while the walk scans.

    Decompressing and checking a chunk (zstd or lz4, then its CRC) is a quarter of
    reading a v1 log, and both release the GIL; scanning and decoding the chunk
    before it is the rest. So when the walk takes chunk ``k`` it starts chunk
    ``k + 1`` on a worker thread: the next Chunk record after ``k``'s end, past the
    Message Index records that follow it. The walk still takes every record in file
    order; a chunk it reaches that was not started (the first, one after other
    records) is decompressed on the walk's thread, as before. An error of a started chunk
    is raised when the walk reaches it, the same error at the same place. With one
    kernel thread (a batch's session, :func:`exolog._native.kernel_threads`)
    nothing runs ahead. One decompressed chunk more is held (the logger's are 1 MiB).
    """

    #: Records looked at after a chunk for the next one (Message Indexes: one a channel).
    _LOOK = 256

    def __init__(self, chunks: _Chunks, mm: mmap.mmap, size: int) -> None:
        self._chunks, self._mm, self._size = chunks, mm, size
        self._pool = ThreadPoolExecutor(1) if kernel_threads(2) > 1 else None
        self._next: tuple[int, Future] | None = None

    def inflate(self, pos: int, end: int) -> tuple[int, bytes] | None:
        """The whole chunk at ``pos`` (record end ``end``), then the next one started."""
        ahead, self._next = self._next, None
        if ahead is not None and ahead[0] == pos:
            got = ahead[1].result()
        else:
            self._drop(ahead)
            got = self._chunks.inflate(self._mm, pos, end, False)
        self._start_after(end)
        return got

    def _start_after(self, pos: int) -> None:
        if self._pool is None:
            return
        mm, size = self._mm, self._size
        for _ in range(self._LOOK):
            if pos + 9 > size:
                return
            op, ln = _REC.unpack_from(mm, pos)
            nxt = pos + 9 + ln
            if nxt > size:  # a cut chunk: the walk salvages it
                return
            if op == Opcode.CHUNK:
                self._next = (pos, self._pool.submit(self._chunks.inflate, mm, pos, nxt,
                                                     False))
                return
            if op != Opcode.MESSAGE_INDEX:
                return
            pos = nxt

    @staticmethod
    def _drop(ahead: tuple[int, Future] | None) -> None:
        """Wait for a started chunk the walk will not take (its error too: not its place)."""
        if ahead is not None:
            ahead[1].exception()

    def close(self) -> None:
        """Wait for the worker (it reads the map, which is closed next) and stop it."""
        ahead, self._next = self._next, None
        self._drop(ahead)
        if self._pool is not None:
            self._pool.shutdown(wait=True)


# --------------------------------------------------------------------------- the walk

#: The mapped file's pages behind the walk are given back every this many bytes.
_RELEASE_BYTES = 16 * 1024 * 1024


def _release(mm: mmap.mmap, done: int, pos: int) -> int:
    """Drop the mapping's pages in ``[done, pos)`` (whole pages) once that is worth it.

    Every record is copied out of the map before it is decoded, so nothing refers to
    those pages again; without this they would count in the process's memory until
    the walk ends (the whole file: 300 MB for an 8 h log). Returns the new ``done``.
    """
    upto = pos - pos % mmap.PAGESIZE
    if upto - done < _RELEASE_BYTES or not hasattr(mmap, "MADV_DONTNEED"):
        return done
    mm.madvise(mmap.MADV_DONTNEED, done, upto - done)
    return upto


class RecordWalker:
    """One pass over one MCAP file, handing message groups to a :class:`ChannelSink`."""

    def __init__(self, path: Path, sink: ChannelSink,
                 progress: Callable[[int, int], None] | None = None) -> None:
        self.path = Path(path)
        self.sink = sink
        self.progress = progress
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self._resolved: dict[int, bool] = {}
        self._pending: list[tuple[tuple[int, int], MessageGroup]] = []
        self._chunks = _Chunks(self.path)
        self._ahead: _ReadAhead  # set by run(), for the file it maps
        self._chunks_read: set[int] = set()
        self._chunks_indexed: set[int] = set()
        self._saw_data_end = False
        self.result = WalkResult(0, self.schemas, self.channels)

    def _err(self, msg: str) -> LogError:
        return LogError(msg, self.path)

    # -- schema / channel records
    def _on_meta(self, op: int, buf: Any, pos: int, end: int) -> None:
        try:
            if op == Opcode.SCHEMA:
                (sid,) = _U16.unpack_from(buf, pos)
                name, p = _string(buf, pos + 2, end)
                enc, p = _string(buf, p, end)
                (n,) = _U32.unpack_from(buf, p)
                if sid not in self.schemas:
                    data = bytes(buf[p + 4:min(p + 4 + n, end)])
                    self.schemas[sid] = Schema(sid, name, enc, data)
            else:
                cid, sid = struct.unpack_from("<HH", buf, pos)
                topic, p = _string(buf, pos + 4, end)
                enc, p = _string(buf, p, end)
                self.channels.setdefault(cid, Channel(cid, topic, enc, sid))
        except (struct.error, ValueError, UnicodeDecodeError) as exc:
            kind = "schema" if op == Opcode.SCHEMA else "channel"
            raise self._err(f"{kind} record at byte {pos - 9} is unreadable ({exc}); "
                            "the file is corrupt") from None

    def _resolve(self, cid: int) -> bool | None:
        """Whether the sink takes channel ``cid``; None while that is not yet known."""
        if cid in self._resolved:
            return self._resolved[cid]
        ch = self.channels.get(cid)
        if ch is None:
            return None
        schema = self.schemas.get(ch.schema_id)
        ok = self.sink.accept(ch, schema)
        if ok is None:
            return None
        self._resolved[cid] = ok
        return ok

    def _dispatch(self, key: tuple[int, int], grp: MessageGroup, final: bool = False) -> None:
        ok = self._resolve(grp.cid)
        res = self.result
        if ok is None:
            if final:
                res.orphans[grp.cid] = res.orphans.get(grp.cid, 0) + len(grp)
            else:
                self._pending.append((key, grp))
            return
        topic = self.channels[grp.cid].topic
        res.counts[topic] = res.counts.get(topic, 0) + len(grp)
        if ok:
            self.sink.take(key, self.channels[grp.cid], grp)
        else:
            res.skipped[topic] = res.skipped.get(topic, 0) + len(grp)

    def _flush(self, per: dict[int, tuple[list, list]], key: tuple[int, int]) -> None:
        """Hand on top-level messages collected by :func:`_scan_top`."""
        for cid, (tl, pl) in per.items():
            joined = b"[" + b",".join(pl) + b"]"
            lens = np.fromiter(map(len, pl), np.int64, len(pl))
            offs = np.empty(len(pl), np.int64)
            offs[0] = 1
            np.cumsum(lens[:-1] + 1, out=offs[1:])
            offs[1:] += 1
            self._dispatch(key, MessageGroup(cid, np.array(tl, dtype=np.uint64),
                                             np.frombuffer(joined, np.uint8), offs, lens,
                                             joined))
        per.clear()

    def _chunk(self, inflated: tuple[int, bytes] | None, pos: int, partial: bool) -> int:
        """Scan a decompressed chunk, hand on its messages; returns how many."""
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
            stop, n, status = scan_messages(a, stop, n, cids, lts, offs, lens)
            if status != _ST_OTHER:
                break
            op, ln = _REC.unpack_from(out, stop)  # a whole record: checked by the scan
            if op == Opcode.SCHEMA or op == Opcode.CHANNEL:
                self._on_meta(op, out, stop + 9, stop + 9 + ln)
            stop += 9 + ln
        if stop != len(out) and not partial:
            raise self._err(f"record at byte {stop} inside chunk at byte {pos} runs past the "
                            "chunk's end (corrupt file); the file is damaged")
        key = (start_ns, pos)
        for cid, sel in group_by_channel(cids[:n]):
            self._dispatch(key, MessageGroup(cid, lts[sel], a, offs[sel], lens[sel]))
        return n

    def run(self) -> WalkResult:
        """Walk the file; returns its :class:`WalkResult` (the sink has the messages)."""
        with open_regular(self.path) as fh:
            size = self.result.size = os.fstat(fh.fileno()).st_size
            if size == 0:
                raise self._err("the file is empty (0 bytes), not an MCAP log; "
                                "the logger wrote nothing")
            mm = mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ)
            try:
                self._check_start(mm, size)
                self._ahead = _ReadAhead(self._chunks, mm, size)
                try:
                    self._walk(mm, size)
                finally:
                    self._ahead.close()
            finally:
                mm.close()
        self._finish()
        return self.result

    def _check_start(self, mm: mmap.mmap, size: int) -> None:
        if size < len(MAGIC):
            raise self._err(f"only {size} bytes, shorter than the MCAP magic; "
                            "not an MCAP log (truncated at its very start?)")
        if mm[:8] != MAGIC:
            raise self._err(f"does not start with the MCAP magic (found {mm[:8]!r}); "
                            "not an MCAP log, give a .mcap file written by the logger")
        if size < 17:
            raise self._err(f"truncated at byte {size} of {size}, inside the MCAP header; "
                            "nothing to recover (power cut as logging started?)")
        if mm[8] != Opcode.HEADER:
            raise self._err(f"the first record (byte 8) has opcode {mm[8]:#04x}, not an "
                            "MCAP header; the file is corrupt")

    def _walk(self, mm: mmap.mmap, size: int) -> None:
        res = self.result
        pos = 8
        released = 0
        per: dict[int, tuple[list, list]] = {}
        while True:
            if self.progress is not None:
                self.progress(pos, size)
            start = pos
            pos, status = _scan_top(mm, pos, size, per, self._on_meta, _BATCH)
            if per:
                self._flush(per, (0, start))
            if status == "more":
                continue
            if status == "end":  # EOF on a record boundary, no footer
                if not self._saw_data_end:
                    res.truncated_at = pos
                break
            if status == "short":
                raise self._err(f"message record at byte {pos} is too short to hold its "
                                "header (corrupt file)")
            if status == "incomplete":
                if not self._saw_data_end:
                    res.truncated_at = pos
                    if size - pos >= 9 and mm[pos] == Opcode.CHUNK:
                        res.salvaged = self._chunk(
                            self._chunks.inflate(mm, pos, size, True), pos, partial=True)
                break
            if not self._other_record(mm, pos):
                break
            pos += 9 + _REC.unpack_from(mm, pos)[1]
            released = _release(mm, released, pos)
        if self.progress is not None:
            self.progress(size, size)

    def _other_record(self, mm: mmap.mmap, pos: int) -> bool:
        """Handle a whole top-level record that is not a message; False at the footer."""
        op, ln = _REC.unpack_from(mm, pos)
        nxt = pos + 9 + ln
        if op == Opcode.CHUNK:
            self._chunk(self._ahead.inflate(pos, nxt), pos, partial=False)
            self._chunks_read.add(pos)
        elif op == Opcode.CHUNK_INDEX and ln >= 24:
            self._chunks_indexed.add(_U64.unpack_from(mm, pos + 9 + 16)[0])
        elif op == Opcode.DATA_END:
            self._saw_data_end = True
        elif op == Opcode.FOOTER:
            return False
        elif op not in KNOWN_OPCODES and op < PRIVATE_OPCODE_START:
            self.result.unknown_ops.append(pos)
        return True

    def _finish(self) -> None:
        pending, self._pending = self._pending, []
        for key, grp in pending:
            self._dispatch(key, grp, final=True)
        for cid in self.channels:  # a known topic with a wrong schema is wrong even if empty
            self._resolve(cid)
        lost = sorted(self._chunks_indexed - self._chunks_read)
        if lost and self.result.truncated_at is None:
            raise self._err(f"the summary lists a chunk at byte {lost[0]} that is not there "
                            f"({len(lost)} chunk(s) unreadable: corrupt record header); "
                            "the file is damaged")
