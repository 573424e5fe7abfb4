"""Outputs for other tools: any log to v1, aligned series to CSV/Parquet, resim as MCAP.

* :func:`convert_log` — any supported input (ROS 2 bag, TDMS, CSV, LVM, v1) to a v1
  log with :func:`exolog.io.writer.write_log`, so the rest of exolog and Foxglove
  read it. The raw stamps are kept (no alignment: the v1 reader aligns).
* :func:`export_log` — the aligned series (``t_s`` and every signal on the 10 ms
  grid, NaN at gaps) as CSV or Parquet, for pandas and spreadsheets.
* :func:`write_resim_mcap` — a copy of the session with the re-simulated angle,
  commands and energy rates as extra channels (JSON, schema ``exolog.ResimState``,
  scalar fields, ``log_time`` equal to the original joint samples), so Foxglove's
  Plot panel overlays measured and simulated.

Every output is written whole or not at all (temporary file, then rename).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ..errors import LogError, UsageError
from ..extras import require
from ..fileio import atomic_write
from .session import SessionLog
from .logformat import SIGNAL_NAMES, TOPICS, schema_bytes
from .logs import decode_log
from .mapping import ChannelMapping
from .opcode import MAGIC
from .writer import Stream, check_stamps, encode_rows, write_log

__all__ = ["ConvertResult", "ExportResult", "ResimWriteResult", "convert_log", "export_log",
           "export_frame", "write_resim_mcap", "RESIM_TOPICS", "RESIM_SCHEMA"]

#: Extra channels :func:`write_resim_mcap` adds.
RESIM_TOPICS = ("/exolog/resim/open_loop", "/exolog/resim/closed_loop")
RESIM_SCHEMA = "exolog.ResimState"
EXPORT_FORMATS = ("csv", "parquet")


@dataclass
class ConvertResult:
    """What :func:`convert_log` wrote."""

    source: Path
    output: Path
    messages: dict[str, int]
    warnings: list[str] = field(default_factory=list)


@dataclass
class ExportResult:
    """What :func:`export_log` wrote."""

    output: Path
    rows: int
    columns: list[str]
    warnings: list[str] = field(default_factory=list)


@dataclass
class ResimWriteResult:
    """What :func:`write_resim_mcap` wrote."""

    output: Path
    copied_messages: int
    extra_messages: dict[str, int]


def convert_log(source: str | Path, output: str | Path,
                mapping: ChannelMapping | str | Path | None = None,
                facts: dict[str, Any] | None = None, compression: str = "zstd",
                progress: Callable[[int, int], None] | None = None) -> ConvertResult:
    """Convert ``source`` (through ``mapping``) to a v1 log at ``output``.

    Raises
    ------
    UsageError
        ``output`` is the input file.
    """
    source, output = Path(source), Path(output)
    if output.exists() and output.resolve() == source.resolve():
        raise UsageError(f"-o {output} is the input; exolog never modifies an input log")
    dec = decode_log(source, mapping, facts, progress)
    streams, left_out = _decoded_streams(dec, source)
    stamped = [int(np.min(s.log_time_ns)) for s in streams if len(s.log_time_ns)]
    if not stamped:
        raise LogError("no mapped signal has samples; nothing to convert", source)
    start = min(stamped)
    assert dec.info is not None  # decode_log fills it from the log, mapping or defaults
    info = dec.info
    if not info.notes:
        from dataclasses import replace

        info = replace(info, notes=f"converted by exolog from {source.name}")
    write_log(output, info, streams, start_ns=start, compression=compression, source=source)
    return ConvertResult(source, output, {s.topic: len(s.log_time_ns) for s in streams},
                         dec.warnings + left_out)


def _decoded_streams(dec: Any, source: Path) -> tuple[list[Stream], list[str]]:
    """The streams of ``dec`` to write, and a warning for each topic left out.

    A topic none of whose messages decoded has stamps but no field: it is left out
    of the copy. Without ``/exo/joint`` the copy would not be a v1 log, so every
    joint message unreadable is a :class:`LogError`.
    """
    streams, left_out = [], []
    for topic, (times, cols) in dec.topics.items():
        if cols or not len(times):
            streams.append(Stream(topic, times, cols))
            continue
        if topic == "/exo/joint":
            raise LogError(f"none of the {len(times)} /exo/joint messages decodes; nothing to "
                           "convert (the log's joint messages are damaged)", source)
        left_out.append(f"{source}: {topic}: none of its {len(times)} messages decodes; "
                        "left out of the copy")
    return streams, left_out


def export_frame(log: SessionLog) -> Any:
    """The aligned series as a pandas DataFrame: ``t_s``, ``log_time_ns``, the signals."""
    import pandas as pd

    ts_ns = log.sample_time_s * 1e9
    cols: dict[str, Any] = {
        "t_s": log.t_s,
        "log_time_ns": log.start_ns + np.rint(np.arange(len(log.t_s)) * ts_ns).astype(np.int64),
    }
    for topic in TOPICS:
        for sig in SIGNAL_NAMES.get(topic, {}).values():
            if sig in log.signals:
                cols[sig] = log.signals[sig]
    return pd.DataFrame(cols)


def export_log(log: SessionLog, output: str | Path, to: str = "csv") -> ExportResult:
    """Write the aligned series of ``log`` to ``output`` as ``csv`` or ``parquet``.

    NaN (gaps, bad samples) are empty cells in CSV and nulls in Parquet.
    """
    if to not in EXPORT_FORMATS:
        raise UsageError(f"--to {to}: choose {' or '.join(EXPORT_FORMATS)}")
    output = Path(output)
    df = export_frame(log)
    if to == "csv":
        atomic_write(output, lambda fh: df.to_csv(fh, index=False, encoding="utf-8"))
    else:
        require("pyarrow", "parquet", "export --to parquet")  # pandas writes through it
        atomic_write(output, lambda fh: df.to_parquet(fh, index=False))
    return ExportResult(output, len(df), list(df.columns), list(log.warnings))


# --------------------------------------------------------------------------- resim → MCAP


def _resim_rows(log: SessionLog, tr: Any, offset: int) -> tuple[np.ndarray, list[bytes]]:
    """Stamps and JSON rows of one trajectory (starting at grid slot ``offset``)."""
    import orjson

    n = len(tr.theta_rad)
    slots = np.arange(offset, offset + n)
    ts = log.sample_time_s
    grid = log.start_ns + np.rint(slots * ts * 1e9).astype(np.int64)
    if log.joint_stamp_ns is not None:
        js = log.joint_stamp_ns[slots]
        stamps = np.where(js >= 0, js, grid)  # a gap has no original sample: its slot time
    else:
        stamps = grid
    cols = {
        "angle_rad": tr.theta_rad, "velocity_rad_s": tr.omega_rad_s,
        "p1_bar": tr.p_bar[:, 0], "p2_bar": tr.p_bar[:, 1],
        "u1_N": tr.u[:, 0], "u2_N": tr.u[:, 1], "u3_Nm": tr.u[:, 2],
        "motor_power_W": tr.motor_work_J / ts,
        "p1_rise_rate_bar_s": tr.pressure_rise_bar[:, 0] / ts,
        "p2_rise_rate_bar_s": tr.pressure_rise_bar[:, 1] / ts,
    }
    names = list(cols)
    arr = np.column_stack([np.asarray(cols[k], dtype=np.float64) for k in names])
    rows = []
    for r in arr.tolist():
        rows.append(orjson.dumps({k: (v if v == v and abs(v) != float("inf") else None)
                                  for k, v in zip(names, r)}))
    return stamps, rows


def write_resim_mcap(output: str | Path, log: SessionLog, result: Any,
                     mapping: ChannelMapping | str | Path | None = None,
                     facts: dict[str, Any] | None = None) -> ResimWriteResult:
    """A copy of ``log``'s file with the re-simulation of ``result`` as extra channels.

    An MCAP input (v1 or a ROS 2 bag) is copied message for message (schemas,
    channels, times and bytes unchanged, up to a truncation); any other input is
    written as its v1 conversion. ``result`` is a
    :class:`~exolog.analysis.resim.ResimResult` of ``log``.
    """
    from mcap.writer import CompressionType, Writer

    from .._version import __version__

    output = Path(output)
    src = Path(log.path)
    if output.exists() and output.resolve() == src.resolve():
        raise UsageError(f"-o {output} is the input; exolog never modifies an input log")
    extras: list[tuple[str, np.ndarray, list[bytes]]] = []
    if result.open_loop is not None:
        st, rows = _resim_rows(log, result.open_loop.trajectory, 0)
        extras.append((RESIM_TOPICS[0], st, rows))
    if result.closed_loop is not None:
        tr = result.closed_loop.trajectory
        st, rows = _resim_rows(log, tr, len(log.t_s) - len(tr.theta_rad))
        extras.append((RESIM_TOPICS[1], st, rows))
    is_mcap = False
    try:
        with open(src, "rb") as fh:
            is_mcap = fh.read(8) == MAGIC
    except OSError as exc:
        raise LogError(f"cannot read the log ({exc.strerror})", src) from None
    copied = 0

    def write(fh: Any) -> None:
        nonlocal copied
        w = Writer(fh, compression=CompressionType.ZSTD)
        w.start(profile="", library=f"exolog {__version__}")
        # The extra channels' messages are merged in by time with the copied ones.
        queue: list[tuple[int, int, int, bytes]] = []
        sid = w.register_schema(RESIM_SCHEMA, "jsonschema", schema_bytes(RESIM_SCHEMA))
        for k, (topic, stamps, rows) in enumerate(extras):
            cid = w.register_channel(topic, "json", sid)
            queue.extend((int(t), k, cid, r) for t, r in zip(stamps.tolist(), rows))
        queue.sort(key=lambda q: (q[0], q[1]))
        qi = 0

        def flush(until: int | None) -> None:
            nonlocal qi
            while qi < len(queue) and (until is None or queue[qi][0] <= until):
                t, _k, cid, data = queue[qi]
                w.add_message(cid, t, data, t, sequence=qi)
                qi += 1

        records = _copy_records(src, w) if is_mcap else _converted_records(src, w, mapping,
                                                                          facts)
        for t, cid, data, pub, seq in records:
            flush(t)
            w.add_message(cid, t, data, pub, sequence=seq)
            copied += 1
        flush(None)
        w.finish()

    atomic_write(output, write)
    return ResimWriteResult(output, copied, {t: len(r) for t, _s, r in extras})


def _converted_records(src: Path, w: Any, mapping: ChannelMapping | str | Path | None,
                       facts: dict[str, Any] | None) -> Any:
    """Yield ``(log_time, channel id, data, publish_time, sequence)`` of ``src``'s v1
    conversion, registering its channels in ``w`` (the session message is written first)."""
    import orjson

    dec = decode_log(src, mapping, facts)
    ch: dict[str, int] = {}
    for topic in ["/exo/session", *[t for t, (_times, cols) in dec.topics.items() if cols]]:
        name = TOPICS[topic].schema
        ch[topic] = w.register_channel(
            topic, "json", w.register_schema(name, "jsonschema", schema_bytes(name)))
    msgs: list[tuple[int, int, bytes]] = []
    for topic, (times, cols) in dec.topics.items():
        if not cols:
            continue  # no message of the topic decodes (the reader has warned)
        times = check_stamps(topic, times, src)
        for t, r in zip(times.tolist(), encode_rows(cols, len(times))):
            msgs.append((int(t), ch[topic], r))
    msgs.sort(key=lambda x: x[0])
    if dec.info is not None and msgs:
        w.add_message(ch["/exo/session"], msgs[0][0], orjson.dumps(dec.info.to_message()),
                      msgs[0][0])
    for t, cid, data in msgs:
        yield t, cid, data, t, 0


def _copy_records(src: Path, w: Any) -> Any:
    """Yield ``(log_time, new channel id, data, publish_time, sequence)`` of ``src``.

    Registers the source's schemas and channels in ``w`` as they appear; stops
    quietly at a truncation (what was readable is copied).
    """
    import struct

    from mcap.exceptions import McapError
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader

    schemas: dict[int, int] = {}
    channels: dict[int, int] = {}
    pending: dict[int, Channel] = {}
    with open(src, "rb") as fh:
        reader = StreamReader(fh, skip_magic=False)
        try:
            for rec in reader.records:
                if isinstance(rec, Schema):
                    if rec.id not in schemas:
                        schemas[rec.id] = w.register_schema(rec.name, rec.encoding, rec.data)
                elif isinstance(rec, Channel):
                    if rec.id not in channels:
                        if rec.schema_id and rec.schema_id not in schemas:
                            pending[rec.id] = rec
                            continue
                        channels[rec.id] = w.register_channel(
                            rec.topic, rec.message_encoding,
                            schemas.get(rec.schema_id, 0), dict(rec.metadata))
                elif isinstance(rec, Message):
                    if rec.channel_id not in channels and rec.channel_id in pending:
                        c = pending.pop(rec.channel_id)
                        channels[c.id] = w.register_channel(
                            c.topic, c.message_encoding, schemas.get(c.schema_id, 0),
                            dict(c.metadata))
                    if rec.channel_id in channels:
                        yield (rec.log_time, channels[rec.channel_id], rec.data,
                               rec.publish_time, rec.sequence)
        except (McapError, EOFError, ValueError, OSError, struct.error):
            return  # truncated or damaged tail: the readable part is copied
