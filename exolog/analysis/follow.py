"""The time left of a session still being logged: ``exolog autonomy LOG --follow``.

Every ``interval_s`` the log is read again when it has grown. The reader keeps what
a file cut short holds (every whole record, the readable part of a partly written
last chunk), so a log the logger is still writing reads as one that stops at its
last flushed byte. Each reading gives one :class:`Update`: the time left at the
session's duty so far (:func:`time_left`: the ``remaining`` block of ``autonomy``,
P10/P50/P90; the full-charge projection when the log cannot tell the state).

The follow ends when the log is closed: its footer written (the file ends with the
MCAP magic and the reader finds no cut). A missing file, or one that is not MCAP at
all, is an error at once; any other reading error while the log is still open is a log caught
mid-write (no joint sample yet, a session too short to project) and is retried at
the next growth.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from ..dynamics.physics import DeviceParams
from ..errors import ExologError, LogError
from ..io import SessionLog, read_log
from ..io.opcode import MAGIC
from .autonomy import AutonomyReport, session_autonomy
from ..dynamics.device import DeviceSettings

#: The default time between two readings, s.
INTERVAL_S = 2.0


@dataclass
class Update:
    """One reading of a log being written: how long it is and how long is left."""

    log: str
    size_bytes: int
    duration_s: float
    closed: bool
    operating_h: dict[str, float]
    battery_h: dict[str, float] | None
    air_h: dict[str, float] | None
    limiting: str
    source: str
    warnings: list[str] = field(default_factory=list)
    context: dict = field(default_factory=dict, repr=False)

    def to_dict(self) -> dict:
        return {"log": self.log, "size_bytes": self.size_bytes, "duration_s": self.duration_s,
                "closed": self.closed, "operating_h": self.operating_h,
                "battery_h": self.battery_h, "air_h": self.air_h, "limiting": self.limiting,
                "source": self.source, "warnings": self.warnings, **self.context}


def time_left(report: AutonomyReport) -> tuple[dict, dict | None, dict | None, str, str]:
    """``(operating_h, battery_h, air_h, limiting, source)`` of an autonomy report.

    The ``remaining`` block (the time left from the session's end state) where the
    report has one; otherwise the full-charge projection, one number for P10-P90.
    """
    r = report.remaining
    if r is not None:
        return (r.operating_h.to_dict(), r.battery_h.to_dict(),
                r.air_h.to_dict() if r.air_h is not None else None, r.limiting, "remaining")
    a = report.result

    def flat(x: float | None) -> dict | None:
        return None if x is None else {"p10": x, "p50": x, "p90": x}

    op = flat(a.operating_h)
    assert op is not None  # the operating time is always a number
    return op, flat(a.battery_h), flat(a.air_h), a.limiting, "full charge"


def ends_with_footer(path: Path) -> bool:
    """Whether the file ends as a closed MCAP does (footer, then the magic)."""
    with open(path, "rb") as fh:
        size = os.fstat(fh.fileno()).st_size
        if size < 2 * len(MAGIC) + 9:
            return False
        fh.seek(size - len(MAGIC))
        return fh.read(len(MAGIC)) == MAGIC


def _not_mcap(path: Path) -> None:
    """Raise at once for a file that does not start as MCAP (no log being written)."""
    with open(path, "rb") as fh:
        head = fh.read(len(MAGIC))
    if len(head) == len(MAGIC) and head != MAGIC:
        raise LogError(f"does not start with the MCAP magic (found {head!r}); not an MCAP "
                       "log, give a .mcap file written by the logger", path)


def read_update(path: Path, params: DeviceParams | None = None,
                device: DeviceSettings | None = None,
                min_supply_bar: float | None = None,
                read: Callable[[Path], SessionLog] = read_log) -> Update:
    """One reading of ``path``: the time left so far (may raise while mid-write)."""
    size = path.stat().st_size
    closed = ends_with_footer(path)
    log = read(path)
    rep = session_autonomy(log, params=params, device=device, min_supply_bar=min_supply_bar)
    op, bat, air, limiting, source = time_left(rep)
    ctx = {k: v for k, v in rep.to_dict().items() if k in ("model", "device")}
    return Update(str(path), size, rep.duration_s, closed and not log.truncated, op, bat, air,
                  limiting, source, [*log.warnings, *rep.warnings], ctx)


def follow(path: str | Path, emit: Callable[[Update], None], *,
           params: DeviceParams | None = None, device: DeviceSettings | None = None,
           min_supply_bar: float | None = None, interval_s: float = INTERVAL_S,
           sleep: Callable[[float], None] = time.sleep,
           waiting: Callable[[str], None] | None = None,
           read: Callable[[Path], SessionLog] = read_log) -> Update | None:
    """Read ``path`` every ``interval_s`` while it grows; ``emit`` each :class:`Update`.

    Returns the last update, the closed log's. ``waiting(reason)`` is told why a
    reading gave nothing yet (a log caught mid-write); ``read`` opens the log
    (default :func:`~exolog.io.read_log`). A ``KeyboardInterrupt`` goes through to
    the caller, which ends its line.
    """
    if not (math.isfinite(interval_s) and 0.0 < interval_s <= 3600.0):
        raise ValueError(f"interval_s must be in (0, 3600], got {interval_s!r}")
    path = Path(path)
    if not path.is_file():   # a typo must not wait for ever
        raise LogError("cannot open the log: no such file; check the path (the logger "
                       "creates it when logging starts)", path)
    last_size: int | None = None
    while True:
        size = path.stat().st_size if path.exists() else None
        if size is not None and size != last_size:
            _not_mcap(path)
            last_size = size
            try:
                upd = read_update(path, params, device, min_supply_bar, read)
            except ExologError as exc:
                if ends_with_footer(path):   # a closed log that does not read: its error
                    raise
                if waiting is not None:
                    waiting(exc.message)
            else:
                emit(upd)
                if upd.closed:
                    return upd
        sleep(interval_s)
