"""Writing log format v1: streams of samples to one MCAP file, whole or not at all.

Messages of all streams are interleaved in ``log_time`` order after the session
message; each channel carries its schema's bytes unchanged
(:func:`exolog.io.logformat.schema_bytes`). Stamps and sequence numbers are checked
before anything is written: a value an MCAP field cannot hold is a clean
:class:`~exolog.errors.LogError`, never a ``struct.error`` from the writer.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np
import orjson

from .._version import __version__
from ..errors import LogError, UsageError
from ..fileio import atomic_write
from .logformat import TOPICS, SessionInfo, schema_bytes

__all__ = ["Stream", "encode_rows", "check_stamps", "write_log", "COMPRESSIONS"]

#: Compressions :func:`write_log` offers.
COMPRESSIONS = ("zstd", "lz4", "none")
#: MCAP's log_time is a u64 of ns; exolog keeps stamps in int64 (up to 2262).
_MAX_NS = 2**63 - 1


@dataclass
class Stream:
    """Messages of one topic to write: stamps and one array per field."""

    topic: str
    log_time_ns: np.ndarray
    fields: dict[str, np.ndarray]


def encode_rows(fields: Mapping[str, np.ndarray], n: int) -> list[bytes]:
    """JSON bytes of ``n`` messages of float fields; NaN becomes ``null``.

    Built from ``repr`` (the shortest string that reads back to the same float)
    rather than one ``orjson.dumps`` a row, whose result keeps a 4 KiB buffer per
    message and made an hour's log take gigabytes while it was written.
    """
    names = list(fields)
    if n and not names:
        # zip() of no columns would give no rows, not n: a message needs a field
        raise UsageError(f"cannot encode {n} messages without a field")
    template = "{" + ",".join(f'"{k}":%s' for k in names) + "}"
    cols = []
    for k in names:
        col = np.asarray(fields[k], dtype=np.float64)
        if col.shape != (n,):
            raise UsageError(f"field {k} has shape {col.shape}, not the {n} messages' ({n},)")
        text = [repr(x) for x in col.tolist()]
        for i in np.flatnonzero(~np.isfinite(col)).tolist():
            text[i] = "null"
        cols.append(text)
    return [(template % row).encode() for row in zip(*cols)] if n else []


def check_stamps(topic: str, log_time_ns: Any, source: str | Path | None) -> np.ndarray:
    """``log_time_ns`` as int64, or a :class:`LogError` naming ``source`` if any stamp is
    before 1970 or beyond 2262 (what an MCAP writer cannot hold)."""
    t = np.asarray(log_time_ns)
    if t.dtype.kind == "f":
        bad = ~np.isfinite(t) | (t < 0) | (t > _MAX_NS)
    elif t.dtype.kind in "iu":
        bad = (t < 0) if t.dtype.kind == "i" else (t > np.uint64(_MAX_NS))
    else:
        raise UsageError(f"{topic}: log_time_ns must be numbers, not {t.dtype}")
    if np.any(bad):
        i = int(np.argmax(bad))
        raise LogError(f"{topic}: message {i} has log_time {t[i]!r} ns, outside 1970..2262; "
                       "its time is wrong (a relative time read as absolute?), set the "
                       "mapping's start_time", source)
    return t.astype(np.int64)


def write_log(
    path: str | Path,
    info: SessionInfo,
    streams: Iterable[Stream],
    start_ns: int,
    compression: str = "zstd",
    chunk_size: int = 1024 * 1024,
    use_chunking: bool = True,
    source: str | Path | None = None,
) -> Path:
    """Write a v1 session log, whole or not at all (temporary file, then rename).

    Messages of all streams are interleaved in ``log_time`` order; the session
    message comes first, at ``start_ns``. ``source`` names the input in errors.
    """
    from mcap.writer import CompressionType, Writer

    path = Path(path)
    streams = list(streams)
    for s in streams:
        if s.topic not in TOPICS or s.topic == "/exo/session":
            raise UsageError(f"cannot write topic {s.topic!r}: log format v1 has "
                             f"{', '.join(t for t in TOPICS if t != '/exo/session')}")
        if set(s.fields) - set(TOPICS[s.topic].fields):
            raise UsageError(f"{s.topic} has no field(s) "
                             f"{', '.join(sorted(set(s.fields) - set(TOPICS[s.topic].fields)))}")
        if len(s.log_time_ns) and not s.fields:
            raise UsageError(f"{s.topic}: {len(s.log_time_ns)} stamps but no field to write; "
                             "leave the topic out")
    times = [check_stamps(s.topic, s.log_time_ns, source) for s in streams]
    start_ns = int(check_stamps("/exo/session", np.array([start_ns]), source)[0])
    if compression not in COMPRESSIONS:
        raise UsageError(f"compression {compression!r}: choose {', '.join(COMPRESSIONS)}")
    comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
            "none": CompressionType.NONE}[compression]

    def write(fh: Any) -> None:
        w = Writer(fh, chunk_size=chunk_size, compression=comp, use_chunking=use_chunking)
        w.start(profile="", library=f"exolog {__version__}")
        channel_of: dict[str, int] = {}
        for topic in ["/exo/session", *[s.topic for s in streams]]:
            if topic in channel_of:
                continue
            schema_name = TOPICS[topic].schema
            sid = w.register_schema(schema_name, "jsonschema", schema_bytes(schema_name))
            channel_of[topic] = w.register_channel(topic, "json", sid)
        w.add_message(channel_of["/exo/session"], start_ns,
                      orjson.dumps(info.to_message()), start_ns, sequence=0)
        # Merge all streams by time; a stable sort keeps a tick's topics in order.
        rows = [encode_rows(s.fields, len(t)) for s, t in zip(streams, times)]
        all_t = np.concatenate(times) if times else np.zeros(0, np.int64)
        which = np.concatenate([np.full(len(t), i) for i, t in enumerate(times)]) \
            if times else np.zeros(0, np.int64)
        index = np.concatenate([np.arange(len(t)) for t in times]) \
            if times else np.zeros(0, np.int64)
        order = np.argsort(all_t, kind="stable")
        chan = [channel_of[s.topic] for s in streams]
        seq = [0] * len(streams)
        for o in order.tolist():
            i = int(which[o])
            t = int(all_t[o])
            seq[i] = (seq[i] + 1) & 0xFFFFFFFF  # MCAP's sequence is a u32 that wraps
            w.add_message(chan[i], t, rows[i][int(index[o])], t, sequence=seq[i])
        w.finish()

    return atomic_write(path, write)
