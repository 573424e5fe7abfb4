"""Channel mapping files: where each exolog signal lives in another logger's file.

A mapping is a TOML file (schema ``schemas/exolog.Mapping.json``; examples in
``examples/mappings/``)::

    format = "mcap"            # mcap (ROS 2 CDR or JSON messages), tdms, csv or lvm
    time = "header"            # mcap: log_time | header; tdms: waveform | a channel;
                               # csv/lvm: the time column
    [session]                  # facts the log does not hold
    load_kg = 2.0
    theta0_deg = 15.0
    sample_time_s = 0.01
    [signals.angle_rad]
    topic = "/joint_states"
    joint = "elbow"            # JointState: the joint's name ...
    field = "position"         # ... and position / velocity / effort
    unit = "rad"
    [signals.p1_bar]
    topic = "/muscle1/pressure"
    field = "data"
    unit = "kPa"

Each signal is one of the aligned names of :data:`exolog.io.logformat.SIGNAL_NAMES`
(``angle_rad``, ``p1_bar``, ``u3_Nm``, ``ref_angle_rad``, ``tank_pressure_bar``,
...). A value is converted as ``to_unit(raw * scale + offset)``; ``unit`` is one of
:data:`UNITS` for the signal's dimension, ``"counts"`` (``scale`` then carries the
unit) or ``"mA"`` with ``range = [at 4 mA, at 20 mA]`` for a current-loop sensor.
``wrap = true`` on ``angle_rad`` says the encoder wraps (``[-pi, pi)`` or
``[0, 2 pi)``): the angle is unwrapped into a continuous one (jumps of about a turn
are unwrapped without it too; ``wrap = false`` keeps them).
Log format v1 itself is the built-in mapping :data:`V1`.
"""

from __future__ import annotations

import math
import os
import stat
from dataclasses import dataclass, field, replace
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..errors import ConfigError, LogContentError, UsageError
from ..fileio import read_toml
from .logformat import JOINT_KEYS, SIGNAL_NAMES, Geometry, JointRecord, SessionInfo, joint_record

__all__ = ["FORMATS", "UNITS", "SIGNALS", "MAX_MAPPING_BYTES", "MAX_ARRAY_ITEMS",
           "SignalSource", "ChannelMapping", "V1", "load_mapping", "parse_facts",
           "session_info", "times_ns"]

#: Input formats a mapping can describe.
FORMATS = ("mcap", "tdms", "csv", "lvm")

#: Each aligned signal and its v1 topic and field.
SIGNALS: dict[str, tuple[str, str]] = {
    sig: (topic, f) for topic, m in SIGNAL_NAMES.items() for f, sig in m.items()
}

_ATM_BAR = 1.01325
#: Units per dimension: name → factor to the signal's unit (offset-free).
UNITS: dict[str, dict[str, float]] = {
    "angle": {"rad": 1.0, "deg": math.pi / 180.0, "mrad": 1e-3, "rev": 2.0 * math.pi},
    "angular_velocity": {"rad/s": 1.0, "deg/s": math.pi / 180.0, "rpm": 2.0 * math.pi / 60.0},
    "pressure": {"bar": 1.0, "mbar": 1e-3, "kPa": 1e-2, "Pa": 1e-5, "MPa": 10.0,
                 "psi": 0.0689475729},
    "force": {"N": 1.0, "kN": 1e3, "lbf": 4.4482216153},
    "torque": {"Nm": 1.0, "mNm": 1e-3, "Ncm": 1e-2},
    "voltage": {"V": 1.0, "mV": 1e-3},
    "current": {"A": 1.0, "mA": 1e-3},
}
_SUFFIX_DIM = (("_rad_s", "angular_velocity"), ("_rad", "angle"), ("_bar", "pressure"),
               ("_Nm", "torque"), ("_N", "force"), ("_V", "voltage"), ("_A", "current"))
# Spellings loggers put in unit rows and TDMS properties.
_ALIASES = {"°": "deg", "degree": "deg", "degrees": "deg", "radian": "rad", "radians": "rad",
            "°/s": "deg/s", "deg/sec": "deg/s", "rad/sec": "rad/s", "n·m": "Nm", "n.m": "Nm",
            "nm": "Nm", "n m": "Nm", "kpa": "kPa", "pa": "Pa", "mpa": "MPa", "ma": "mA",
            "psig": "psi", "barg": "bar", "count": "counts", "cnt": "counts", "-": "counts"}

_TIME_UNITS = {"s": 1e9, "ms": 1e6, "us": 1e3, "ns": 1.0}
#: A mapping file larger than this is refused before it is parsed (real ones are ~1 kB).
MAX_MAPPING_BYTES = 1024 * 1024
#: Longest array a mapping may hold (``range`` has 2, controller settings a few).
MAX_ARRAY_ITEMS = 256
#: Latest time a log may carry: int64 nanoseconds since 1970 end in 2262.
_MAX_NS = 2**63 - 1


def dimension(signal: str) -> str:
    """The physical dimension of aligned signal ``signal`` (from its unit suffix)."""
    for suffix, dim in _SUFFIX_DIM:
        if signal.endswith(suffix):
            return dim
    raise ValueError(f"no dimension for {signal!r}")


def normalise_unit(unit: str) -> str:
    """A unit as written by a logger (``"°"``, ``"KPA"``, ``"N·m"``) in :data:`UNITS` spelling."""
    u = unit.strip()
    if u in _ALIASES:
        return _ALIASES[u]
    low = u.lower()
    if low in _ALIASES:
        return _ALIASES[low]
    for table in UNITS.values():
        for name in table:
            if name.lower() == low:
                return name
    return u


@dataclass(frozen=True)
class SignalSource:
    """Where one exolog signal is in the source file and how to convert it.

    ``topic``/``field``/``joint`` (MCAP), ``group``/``channel`` (TDMS) or ``column``
    (CSV, LVM) locate it; ``field`` is a path such as ``data``, ``data[2]`` or
    ``pressure.fluid_pressure``. ``time`` overrides the mapping's time source.
    """

    signal: str
    topic: str | None = None
    field: str | None = None
    joint: str | None = None
    group: str | None = None
    channel: str | None = None
    column: str | None = None
    unit: str | None = None
    scale: float = 1.0
    offset: float = 0.0
    range: tuple[float, float] | None = None
    absolute: bool = False
    time: str | None = None
    #: The joint angle wraps (``[-pi, pi)`` or ``[0, 2 pi)``): True unwraps it, False
    #: never, None when jumps of about a turn are seen (:func:`exolog.io.align.wrap_jumps`).
    wrap: bool | None = None

    @property
    def v1(self) -> tuple[str, str]:
        """The v1 ``(topic, field)`` this signal fills."""
        return SIGNALS[self.signal]

    @property
    def where(self) -> str:
        """Human description of the place, for messages."""
        if self.topic is not None:
            j = f" joint {self.joint!r}" if self.joint else ""
            return f"topic {self.topic}{j} field {self.field or '(message)'}"
        if self.channel is not None:
            return f"TDMS group {self.group!r} channel {self.channel!r}"
        return f"column {self.column!r}"

    def convert(self, raw: np.ndarray, unit: str | None = None) -> np.ndarray:
        """``raw`` in the signal's unit; ``unit`` (from the file) applies when none is mapped."""
        v = np.asarray(raw, dtype=np.float64) * self.scale + self.offset
        u = self.unit if self.unit is not None else unit
        dim = dimension(self.signal)
        if u is None or u == "counts":
            out = v
        else:
            u = normalise_unit(u)
            if u == "mA" and self.range is not None:
                lo, hi = self.range
                out = lo + (v - 4.0) * (hi - lo) / 16.0
            elif u in UNITS[dim]:
                out = v * UNITS[dim][u]
            elif u == "counts":
                out = v
            else:
                raise ConfigError(f"signals.{self.signal}: unit {u!r} is not a unit of "
                                  f"{dim.replace('_', ' ')} ({', '.join(UNITS[dim])}, counts)")
        if self.absolute:
            out = out - _ATM_BAR
        return out


@dataclass(frozen=True)
class ChannelMapping:
    """A parsed mapping file (see the module docstring)."""

    format: str
    signals: dict[str, SignalSource]
    time: str = "log_time"
    time_unit: str = "s"
    time_group: str | None = None
    start_time_ns: int | None = None
    session: dict[str, Any] = field(default_factory=dict)
    delimiter: str | None = None
    decimal: str = "."
    unit_row: bool = False
    skip_rows: int = 0
    session_topic: str | None = None
    path: Path | None = None

    @property
    def name(self) -> str:
        return str(self.path) if self.path is not None else "the built-in v1 mapping"

    def topics(self) -> list[str]:
        """Source topics the mapping reads (MCAP), in first-use order."""
        return list(dict.fromkeys(s.topic for s in self.signals.values() if s.topic))


#: Log format v1 as a mapping: every signal from its own topic, JSON, ``log_time``.
V1 = ChannelMapping(
    format="mcap",
    signals={sig: SignalSource(sig, topic=topic, field=f) for sig, (topic, f) in SIGNALS.items()},
    session_topic="/exo/session",
)

_TOP_KEYS = {"format", "time", "time_unit", "time_group", "start_time", "session", "signals",
             "delimiter", "decimal", "unit_row", "skip_rows", "description"}
_SIGNAL_KEYS = {"topic", "field", "joint", "group", "channel", "column", "unit", "scale",
                "offset", "range", "absolute", "time", "wrap"}
_SESSION_KEYS = {"device_id", "controller", "controller_params", "load_kg", "theta0_rad",
                 "theta0_deg", "sample_time_s", "geometry", "notes"}


def _unknown(where: str, keys: Any, allowed: set[str], path: Path) -> None:
    bad = sorted(set(keys) - allowed)
    if bad:
        raise ConfigError(f"{where}: unknown key {bad[0]!r}; allowed: {', '.join(sorted(allowed))}",
                          path)


def _check_size(path: Path) -> None:
    """Refuse what is not a small regular file before parsing it."""
    try:
        st = os.stat(path)
    except OSError:
        return  # read_toml names the problem
    if not stat.S_ISREG(st.st_mode) and not stat.S_ISDIR(st.st_mode):
        raise ConfigError("is not a regular file (a device or FIFO); give a mapping file",
                          path)
    if st.st_size > MAX_MAPPING_BYTES:
        raise ConfigError(f"{st.st_size} bytes, larger than a mapping file can be "
                          f"({MAX_MAPPING_BYTES // 1024} kB); give the mapping, not data",
                          path)


def _check_arrays(doc: Any, path: Path) -> None:
    """Refuse arrays longer than :data:`MAX_ARRAY_ITEMS` (iteratively, no recursion)."""
    stack: list[tuple[str, Any]] = [("", doc)]
    while stack:
        where, obj = stack.pop()
        if isinstance(obj, dict):
            stack.extend((f"{where}.{k}" if where else str(k), v) for k, v in obj.items())
        elif isinstance(obj, list):
            if len(obj) > MAX_ARRAY_ITEMS:
                raise ConfigError(f"{where}: an array of {len(obj)} items, more than a "
                                  f"mapping holds ({MAX_ARRAY_ITEMS}); give the mapping, "
                                  "not data", path)
            stack.extend((f"{where}[{i}]", v) for i, v in enumerate(obj))


def times_ns(tv: np.ndarray, m: "ChannelMapping", problems: list[tuple[str, str]],
             name: str, path: Path | None = None,
             start_default_ns: int | None = None) -> np.ndarray:
    """A time channel or column in ``m``'s time unit → int64 ns since the Unix epoch.

    Relative times start at the mapping's ``start_time``, else ``start_default_ns``
    (a file's own timestamp), each with a note. A time outside 1970..2262 is a
    :class:`~exolog.errors.LogContentError` naming ``name`` and the first bad row.
    """
    if np.issubdtype(tv.dtype, np.datetime64):
        return _in_range(tv.astype("datetime64[ns]").astype(np.int64), name, path)
    if m.time_unit == "datetime" or tv.dtype == object:
        import pandas as pd  # lazy: pandas, datetime columns only

        try:
            ts = pd.to_datetime(pd.Series(tv), utc=True)
        except (ValueError, TypeError, OverflowError) as exc:
            raise LogContentError(f"time {name!r}: not times ({exc})", path) from None
        return _in_range(ts.astype("int64").to_numpy(), name, path)
    with np.errstate(over="ignore", invalid="ignore"):
        rel = np.asarray(tv, dtype=np.float64) * _TIME_UNITS[m.time_unit]
    start = m.start_time_ns
    if start is None:
        if start_default_ns is not None:
            start = start_default_ns
            problems.append(("time", f"time {name!r} is relative and the mapping gives no "
                                     f"start_time; it starts at the file's own time "
                                     f"({_iso(start)}); set start_time to fix it"))
        else:
            start = 0
            problems.append(("time", f"time {name!r} is relative and no start_time is given; "
                                     "times count from the Unix epoch"))
    given = np.isfinite(np.asarray(tv, dtype=np.float64))  # NaN: a row without a time
    with np.errstate(invalid="ignore", over="ignore"):
        rel = np.where(given, rel, np.nan)
        absolute = start + rel
        ok = ~given | ((absolute >= 0) & (absolute <= _MAX_NS - 1024))
    if not ok.all():
        i = int(np.argmin(ok))
        raise LogContentError(f"time {name!r}, row {i + 1}: {tv[i]!r} {m.time_unit} is "
                              "outside 1970..2262 (garbage in the time column, or the wrong "
                              "time_unit/start_time in the mapping)", path)
    out = np.full(len(rel), np.iinfo(np.int64).min, np.int64)
    fin = np.isfinite(rel)
    out[fin] = start + np.rint(rel[fin]).astype(np.int64)
    return out


def _in_range(ns: np.ndarray, name: str, path: Path | None) -> np.ndarray:
    bad = ns < 0
    if bad.any():
        i = int(np.argmax(bad))
        raise LogContentError(f"time {name!r}, row {i + 1}: before 1970 (a relative time "
                              "read as absolute?); set start_time in the mapping", path)
    return ns


def _iso(t_ns: int) -> str:
    return datetime.fromtimestamp(t_ns / 1e9, tz=timezone.utc).isoformat(
        timespec="seconds").replace("+00:00", "Z")


def parse_time(text: str, where: str, path: Path | None) -> int:
    """ISO 8601 time (UTC unless it says otherwise) → ns since the Unix epoch."""
    try:
        dt = datetime.fromisoformat(str(text).replace("Z", "+00:00"))
    except ValueError:
        raise ConfigError(f"{where}: {text!r} is not an ISO 8601 time "
                          "(e.g. 2024-05-01T10:00:00Z)", path) from None
    if dt.tzinfo is None:
        dt = dt.replace(tzinfo=timezone.utc)
    return int(round(dt.timestamp() * 1e6)) * 1000


def _signal_source(name: str, spec: Any, fmt: str, path: Path) -> SignalSource:
    """One ``[signals.NAME]`` table, checked."""
    if name not in SIGNALS:
        raise ConfigError(f"signals.{name}: not an exolog signal; signals are "
                          f"{', '.join(SIGNALS)}", path)
    if not isinstance(spec, dict):
        raise ConfigError(f"signals.{name}: a table (topic/field, group/channel or column)",
                          path)
    _unknown(f"signals.{name}", spec, _SIGNAL_KEYS, path)
    kw: dict[str, Any] = {}
    for k in ("topic", "field", "joint", "group", "channel", "column", "unit", "time"):
        if k in spec:
            if not isinstance(spec[k], str):
                raise ConfigError(f"signals.{name}.{k}: a string, not {spec[k]!r}", path)
            kw[k] = spec[k]
    for k in ("scale", "offset"):
        if k in spec:
            if isinstance(spec[k], bool) or not isinstance(spec[k], (int, float)):
                raise ConfigError(f"signals.{name}.{k}: a number, not {spec[k]!r}", path)
            kw[k] = float(spec[k])
    if "range" in spec:
        r = spec["range"]
        if not (isinstance(r, list) and len(r) == 2
                and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in r)):
            raise ConfigError(f"signals.{name}.range: [value at 4 mA, value at 20 mA]",
                              path)
        kw["range"] = (float(r[0]), float(r[1]))
    if "absolute" in spec:
        if not isinstance(spec["absolute"], bool) or dimension(name) != "pressure":
            raise ConfigError(f"signals.{name}.absolute: true or false, pressures only",
                              path)
        kw["absolute"] = spec["absolute"]
    if "wrap" in spec:
        if not isinstance(spec["wrap"], bool) or name != "angle_rad":
            raise ConfigError(f"signals.{name}.wrap: true or false, angle_rad only", path)
        kw["wrap"] = spec["wrap"]
    src = SignalSource(name, **kw)
    need = {"mcap": ("topic",), "tdms": ("channel",), "csv": ("column",),
            "lvm": ("column",)}[fmt]
    if any(getattr(src, k) is None for k in need):
        raise ConfigError(f"signals.{name}: a {fmt} mapping needs {' and '.join(need)}",
                          path)
    if fmt == "mcap" and src.field is None and src.joint is not None:
        raise ConfigError(f"signals.{name}: with joint = ..., give field = \"position\", "
                          "\"velocity\" or \"effort\"", path)
    if src.unit is not None:
        u = normalise_unit(src.unit)
        dim = dimension(name)
        if u not in UNITS[dim] and u != "counts":
            raise ConfigError(f"signals.{name}.unit = {src.unit!r}: not a unit of "
                              f"{dim.replace('_', ' ')}; use one of "
                              f"{', '.join(UNITS[dim])} or counts (with scale)", path)
        if u == "mA" and dim != "current" and src.range is None:
            raise ConfigError(f"signals.{name}: unit mA on a {dim} signal is a current-loop "
                              "sensor; give range = [value at 4 mA, value at 20 mA]", path)
        src = replace(src, unit=u)
    return src


def load_mapping(path: str | Path) -> ChannelMapping:
    """Read and check a mapping file.

    Raises
    ------
    ConfigError
        Unreadable TOML, an unknown key, signal, format or unit, a value of the
        wrong type, or a signal without a place to read it from.
    """
    path = Path(path)
    _check_size(path)
    doc = read_toml(path, "mapping")
    _check_arrays(doc, path)
    _unknown("mapping", doc, _TOP_KEYS, path)
    fmt = doc.get("format")
    if fmt not in FORMATS:
        raise ConfigError(f"format = {fmt!r}: choose one of {', '.join(FORMATS)}", path)
    default_time = {"mcap": "log_time", "tdms": "waveform", "csv": "", "lvm": "X_Value"}[fmt]
    time = doc.get("time", default_time)
    if not isinstance(time, str):
        raise ConfigError("time: a string (log_time, header, waveform or a column/channel)",
                          path)
    if fmt == "mcap" and time not in ("log_time", "header"):
        raise ConfigError(f"time = {time!r}: an MCAP time is 'log_time' or 'header' "
                          "(the message's header.stamp)", path)
    if fmt == "csv" and not time:
        raise ConfigError("time: name the CSV column holding the time (e.g. time = \"t_s\")",
                          path)
    time_unit = doc.get("time_unit", "s")
    if time_unit not in (*_TIME_UNITS, "datetime"):
        raise ConfigError(f"time_unit = {time_unit!r}: choose s, ms, us, ns or datetime", path)
    start = doc.get("start_time")
    start_ns = None
    if start is not None:
        if isinstance(start, datetime):
            start = start.isoformat()
        start_ns = parse_time(start, "start_time", path)
    sigs_doc = doc.get("signals")
    if not isinstance(sigs_doc, dict) or not sigs_doc:
        raise ConfigError("no [signals.NAME] tables: map at least angle_rad", path)
    signals: dict[str, SignalSource] = {}
    for name, spec in sigs_doc.items():
        signals[name] = _signal_source(name, spec, fmt, path)
    if "angle_rad" not in signals:
        raise ConfigError("signals: angle_rad is not mapped; every analysis needs the "
                          "elbow's angle", path)
    session = doc.get("session", {})
    if not isinstance(session, dict):
        raise ConfigError("session: a table of session facts", path)
    _unknown("session", session, _SESSION_KEYS, path)
    sep = doc.get("delimiter")
    if sep is not None and (not isinstance(sep, str) or not sep):
        raise ConfigError("delimiter: a string such as \",\", \";\" or \"\\t\"", path)
    for k, typ in (("decimal", str), ("unit_row", bool), ("skip_rows", int),
                   ("time_group", str)):
        if k in doc and not isinstance(doc[k], typ):
            raise ConfigError(f"{k}: a {typ.__name__}, not {doc[k]!r}", path)
    return ChannelMapping(
        format=fmt, signals=signals, time=time, time_unit=time_unit,
        time_group=doc.get("time_group"), start_time_ns=start_ns, session=dict(session),
        delimiter=sep, decimal=doc.get("decimal", "."), unit_row=doc.get("unit_row", False),
        skip_rows=doc.get("skip_rows", 0), path=path,
    )


def parse_facts(items: tuple[str, ...] | list[str]) -> dict[str, Any]:
    """``NAME=VALUE`` strings (``--fact``) → session facts; ``geometry.L1_m=0.05`` nests."""
    out: dict[str, Any] = {}
    for item in items:
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise UsageError(f"--fact {item!r} is not NAME=VALUE (e.g. load_kg=2)")
        key = name.split(".", 1)
        if key[0] not in _SESSION_KEYS or (len(key) == 2 and key[0] != "geometry"):
            raise UsageError(f"--fact {name}: not a session fact; facts are "
                             f"{', '.join(sorted(_SESSION_KEYS - {'controller_params'}))}")
        if key[0] in ("device_id", "controller", "notes") or name == "geometry.joint_geometry":
            val: Any = value
        else:
            try:
                val = float(value)
            except ValueError:
                raise UsageError(f"--fact {name}={value}: not a number") from None
        if len(key) == 2:
            if key[1] not in (*Geometry.__dataclass_fields__, *JOINT_KEYS):
                raise UsageError(f"--fact {name}: geometry has no {key[1]!r}; its keys are "
                                 f"{', '.join((*Geometry.__dataclass_fields__, *JOINT_KEYS))}")
            out.setdefault("geometry", {})[key[1]] = val
        else:
            out[key[0]] = val
    return out


#: Start of the warning that names the session facts exolog's defaults stand in for
#: (identification reads it: a defaulted geometry's gravity moment is no fact).
DEFAULTED_FACTS = "session facts not in the log, the mapping or --fact: "


def defaulted_facts(warnings: list[str]) -> set[str]:
    """The session facts a log's warnings say were defaulted (``geometry``, ...)."""
    out: set[str] = set()
    for w in warnings:
        i = w.find(DEFAULTED_FACTS)
        if i >= 0:
            out |= {k.strip() for k in w[i + len(DEFAULTED_FACTS):].split(";")[0].split(",")}
    return out


def _joint_facts(base: JointRecord | None, geo: Mapping[str, Any]) -> JointRecord | None:
    """A pulley joint's record from facts given (over the log's own, if any)."""
    given = {k: geo[k] for k in JOINT_KEYS if geo.get(k) is not None}
    if not given:
        return None
    old = {} if base is None else {k: getattr(base, k) for k in JOINT_KEYS}
    return joint_record({**old, **given})


def session_info(facts: Mapping[str, Any], base: SessionInfo | None = None,
                 ts_from_stamps_s: float | None = None, where: str = "mapping",
                 path: Path | None = None) -> tuple[SessionInfo, list[str]]:
    """Session facts (mapping ``[session]`` then command line) over ``base`` (or defaults).

    Returns the :class:`SessionInfo` and warnings naming the facts that fell back to
    exolog's defaults (they change every model-based result).
    """
    info = base if base is not None else SessionInfo(device_id="", controller="", notes="")
    warnings: list[str] = []
    kw: dict[str, Any] = {}
    try:
        for k in ("device_id", "controller", "notes"):
            if k in facts:
                kw[k] = str(facts[k])
        for k in ("load_kg", "sample_time_s", "theta0_rad"):
            if k in facts:
                kw[k] = float(facts[k])
        if "theta0_deg" in facts:
            kw["theta0_rad"] = math.radians(float(facts["theta0_deg"]))
        if "controller_params" in facts:
            if not isinstance(facts["controller_params"], dict):
                raise TypeError("controller_params is not a table")
            kw["controller_params"] = dict(facts["controller_params"])
        if "geometry" in facts:
            geo = facts["geometry"]
            bad = set(geo) - set(Geometry.__dataclass_fields__) - set(JOINT_KEYS)
            if bad:
                raise ConfigError(f"{where}: session.geometry has no {sorted(bad)[0]!r}; keys "
                                  f"are {', '.join(Geometry.__dataclass_fields__)}", path)
            kw["geometry"] = replace(info.geometry, **{k: float(v) for k, v in geo.items()
                                                       if k not in JOINT_KEYS})
            joint = _joint_facts(info.joint, geo)
            if joint is not None:
                kw["joint"] = joint
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{where}: a session fact has a wrong value ({exc})", path) from None
    if base is None:
        missing = [k for k in ("load_kg", "theta0_rad", "geometry")
                   if k not in kw]
        if missing:
            d = info
            said = {"load_kg": f"load {d.load_kg:g} kg",
                    "theta0_rad": f"theta0 {math.degrees(d.theta0_rad):g}°",
                    "geometry": "the paper's geometry"}
            warnings.append(f"{DEFAULTED_FACTS}"
                            f"{', '.join(missing)}; exolog's defaults apply "
                            f"({', '.join(said[k] for k in missing)})")
        if "sample_time_s" not in kw:
            if ts_from_stamps_s is None:
                raise ConfigError(f"{where}: sample_time_s unknown; give it in [session] "
                                  "or --fact sample_time_s=0.01", path)
            kw["sample_time_s"] = ts_from_stamps_s
            warnings.append(f"sample time {ts_from_stamps_s:g} s taken from the joint "
                            "stamps (give session.sample_time_s to fix it)")
    # Facts outside their physical range are refused by the caller, which knows where
    # each came from (logformat.check_session_facts: --fact, mapping or log).
    return replace(info, **kw), warnings
