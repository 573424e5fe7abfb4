"""Log format v1 (SPEC §4): topics, schemas, session facts, and the writer.

A session is one MCAP file, message encoding ``json``, schema encoding
``jsonschema``; each schema is the file of the same name under ``schemas/`` and its
bytes are embedded unchanged in every log exolog writes. A message's time is its
MCAP ``log_time`` (ns since the Unix epoch).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np
import orjson

from .. import __version__
from ..errors import ConfigError, ExologError, UsageError
from ..fileio import atomic_write
from ..dynamics.params import ModelParams

FORMAT_VERSION = 1


@dataclass(frozen=True)
class Topic:
    """One topic of log format v1."""

    name: str
    schema: str
    fields: tuple[str, ...]
    rate_hz: float
    required_fields: tuple[str, ...]


#: The topics of log format v1, in the order of SPEC §4's table.
TOPICS: dict[str, Topic] = {
    t.name: t
    for t in (
        Topic("/exo/session", "exolog.SessionInfo", (), 0.0, ()),
        Topic("/exo/joint", "exolog.JointState", ("angle_rad", "velocity_rad_s"), 100.0,
              ("angle_rad",)),
        Topic("/exo/muscles", "exolog.MusclePressure", ("p1_bar", "p2_bar"), 100.0,
              ("p1_bar", "p2_bar")),
        Topic("/exo/command", "exolog.ActuatorCommand", ("u1_N", "u2_N", "u3_Nm"), 100.0,
              ("u1_N", "u2_N", "u3_Nm")),
        Topic("/exo/reference", "exolog.Reference",
              ("angle_rad", "velocity_rad_s", "joystick_rad"), 100.0,
              ("angle_rad", "velocity_rad_s", "joystick_rad")),
        Topic("/exo/power", "exolog.PowerState",
              ("bus_voltage_V", "motor_current_A", "tank_pressure_bar"), 10.0,
              ("bus_voltage_V", "motor_current_A", "tank_pressure_bar")),
    )
}

#: Name of each topic's fields in aligned series (the reference's fields get a prefix
#: because the joint has an ``angle_rad`` too).
SIGNAL_NAMES: dict[str, dict[str, str]] = {
    "/exo/joint": {"angle_rad": "angle_rad", "velocity_rad_s": "velocity_rad_s"},
    "/exo/muscles": {"p1_bar": "p1_bar", "p2_bar": "p2_bar"},
    "/exo/command": {"u1_N": "u1_N", "u2_N": "u2_N", "u3_Nm": "u3_Nm"},
    "/exo/reference": {"angle_rad": "ref_angle_rad", "velocity_rad_s": "ref_velocity_rad_s",
                       "joystick_rad": "joystick_rad"},
    "/exo/power": {"bus_voltage_V": "bus_voltage_V", "motor_current_A": "motor_current_A",
                   "tank_pressure_bar": "tank_pressure_bar"},
}


def _schema_dir() -> Path:
    """Where the schemas are: inside the installed package, or ``schemas/`` of a checkout."""
    packaged = Path(str(resources.files("exolog"))) / "schemas"
    if packaged.is_dir():
        return packaged
    return Path(__file__).resolve().parents[2] / "schemas"


@lru_cache(maxsize=None)
def schema_bytes(name: str) -> bytes:
    """The bytes of schema ``name`` (for example ``exolog.JointState``) as shipped."""
    path = _schema_dir() / f"{name}.json"
    try:
        return path.read_bytes()
    except OSError:
        raise ExologError(f"schema file {path} is missing; reinstall exolog") from None


@dataclass(frozen=True)
class Geometry:
    """Lengths and masses of the arm (SPEC §4 ``geometry``)."""

    L1_m: float = 0.0532
    L2_m: float = 0.0532
    Lm_m: float = 0.35
    l_m: float = 0.18
    m_kg: float = 0.2


def _fact(value: Any) -> float:
    """A numeric session fact; JSON's null (how NaN is written) is NaN."""
    return math.nan if value is None else float(value)


@dataclass(frozen=True)
class SessionInfo:
    """The ``/exo/session`` message: facts about the session, written once, first."""

    device_id: str = "sim-0"
    controller: str = "suboptimal"
    controller_params: Mapping[str, Any] = field(default_factory=dict)
    load_kg: float = 5.0
    theta0_rad: float = math.radians(20.0)
    sample_time_s: float = 0.01
    geometry: Geometry = field(default_factory=Geometry)
    notes: str = ""

    def to_message(self) -> dict[str, Any]:
        d = asdict(self)
        d["controller_params"] = dict(self.controller_params)
        return {"format_version": FORMAT_VERSION, **d}

    @classmethod
    def from_message(cls, msg: Mapping[str, Any], where: str = "/exo/session") -> "SessionInfo":
        """Build from a decoded message; a missing or mistyped field is named."""
        if not isinstance(msg, Mapping):
            raise ConfigError(f"{where}: the session message is not a JSON object")
        try:
            geo = msg.get("geometry") or {}
            geometry = Geometry(**{k: _fact(geo[k]) for k in Geometry.__dataclass_fields__
                                   if k in geo})
            return cls(
                device_id=str(msg.get("device_id", "")),
                controller=str(msg.get("controller", "")),
                controller_params=dict(msg.get("controller_params") or {}),
                # JSON writes NaN and infinities as null: read back as NaN, refused
                # later as outside the fact's physical range (not as an unreadable log).
                load_kg=_fact(msg["load_kg"]),
                theta0_rad=_fact(msg["theta0_rad"]),
                sample_time_s=_fact(msg["sample_time_s"]),
                geometry=geometry,
                notes=str(msg.get("notes", "")),
            )
        except KeyError as exc:
            raise ConfigError(f"{where}: the session message lacks field {exc}") from None
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"{where}: the session message has a wrong value ({exc})") from None

    def out_of_range(self) -> tuple[str, str] | None:
        """``(key, message)`` of the first fact outside its physical range, or None.

        The key is a top-level field or ``geometry.NAME``; see :mod:`exolog.ranges`.
        """
        from ..ranges import GEOMETRY, SESSION, outside

        for key, rng in SESSION.items():
            msg = outside(key, getattr(self, key), rng)
            if msg:
                return key, msg
        for key, rng in GEOMETRY.items():
            msg = outside(f"geometry.{key}", getattr(self.geometry, key), rng)
            if msg:
                return f"geometry.{key}", msg
        return None

    def model_params(self, base: ModelParams | None = None) -> ModelParams:
        """Model parameters with this session's load, geometry, ``theta0`` and ``ts``."""
        g = self.geometry
        return (base or ModelParams()).replace(
            load_kg=self.load_kg, theta0_rad=self.theta0_rad, sample_time_s=self.sample_time_s,
            muscle1_arm_m=g.L1_m, muscle2_arm_m=g.L2_m, load_arm_m=g.Lm_m,
            forearm_com_m=g.l_m, forearm_mass_kg=g.m_kg,
        )


@dataclass
class Stream:
    """Messages of one topic to write: stamps and one array per field."""

    topic: str
    log_time_ns: np.ndarray
    fields: dict[str, np.ndarray]


def _encode_rows(fields: Mapping[str, np.ndarray], n: int) -> list[bytes]:
    """JSON bytes of ``n`` messages of float fields; NaN becomes ``null``.

    Built from ``repr`` (the shortest string that reads back to the same float)
    rather than one ``orjson.dumps`` a row, whose result keeps a 4 KiB buffer per
    message and made an hour's log take gigabytes while it was written.
    """
    names = list(fields)
    template = "{" + ",".join(f'"{k}":%s' for k in names) + "}"
    cols = []
    for k in names:
        col = np.asarray(fields[k], dtype=np.float64)
        text = [repr(x) for x in col.tolist()]
        for i in np.flatnonzero(~np.isfinite(col)).tolist():
            text[i] = "null"
        cols.append(text)
    return [(template % row).encode() for row in zip(*cols)] if n else []


def write_log(
    path: str | Path,
    info: SessionInfo,
    streams: Iterable[Stream],
    start_ns: int,
    compression: str = "zstd",
    chunk_size: int = 1024 * 1024,
    use_chunking: bool = True,
) -> Path:
    """Write a v1 session log, whole or not at all (temporary file, then rename).

    Messages of all streams are interleaved in ``log_time`` order; the session
    message comes first, at ``start_ns``.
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
        times = [np.asarray(s.log_time_ns, dtype=np.int64) for s in streams]
        rows = [_encode_rows(s.fields, len(t)) for s, t in zip(streams, times)]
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
            seq[i] += 1
            w.add_message(chan[i], t, rows[i][int(index[o])], t, sequence=seq[i])
        w.finish()

    return atomic_write(path, write)
