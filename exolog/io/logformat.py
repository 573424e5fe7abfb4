"""Log format v1: topics, schemas and session facts (the writer is :mod:`exolog.io.writer`).

A session is one MCAP file, message encoding ``json``, schema encoding
``jsonschema``; each schema is the file of the same name under ``schemas/`` and its
bytes are embedded unchanged in every log exolog writes. A message's time is its
MCAP ``log_time`` (ns since the Unix epoch).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from datetime import datetime, timezone
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

from ..errors import ConfigError, DataQualityError, ExologError, UsageError
from ..model import BY_NAME

FORMAT_VERSION = 1


@dataclass(frozen=True)
class Topic:
    """One topic of log format v1."""

    name: str
    schema: str
    fields: tuple[str, ...]
    rate_hz: float
    required_fields: tuple[str, ...]


#: The topics of log format v1, in the order of the README's table.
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
    """Lengths and masses of the arm (the session's ``geometry``)."""

    L1_m: float = 0.0532
    L2_m: float = 0.0532
    Lm_m: float = 0.35
    l_m: float = 0.18
    m_kg: float = 0.2


#: The geometry keys of a pulley joint's record (:class:`JointRecord`).
JOINT_KEYS = ("joint_geometry", "R1_m", "R2_m")


@dataclass(frozen=True)
class JointRecord:
    """A pulley joint's logger's record, optional keys of the session's ``geometry``.

    ``joint_geometry = "pulley"`` and the radii ``R1_m``, ``R2_m`` the muscles pull
    over. A lever session has none (the paper's joint): its message is unchanged.
    """

    joint_geometry: str = "pulley"
    R1_m: float | None = None
    R2_m: float | None = None

    def model_changes(self) -> dict[str, Any]:
        """The joint it records, by the model parameters' names."""
        out: dict[str, Any] = {"joint_geometry": self.joint_geometry}
        if self.R1_m is not None:
            out["muscle1_pulley_radius_m"] = self.R1_m
        if self.R2_m is not None:
            out["muscle2_pulley_radius_m"] = self.R2_m
        return out


def joint_record(geo: Mapping[str, Any]) -> JointRecord | None:
    """The :class:`JointRecord` in a geometry object, or None (a lever's)."""
    if not any(geo.get(k) is not None for k in JOINT_KEYS):
        return None
    kind = geo.get("joint_geometry", "lever")
    if not isinstance(kind, str):
        raise TypeError(f"geometry.joint_geometry must be text, got {kind!r}")
    return JointRecord(kind, *(None if geo.get(k) is None else float(geo[k])
                               for k in ("R1_m", "R2_m")))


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
    #: A pulley joint's record, inside ``geometry`` in the message; None: the lever.
    joint: JointRecord | None = None

    def to_message(self) -> dict[str, Any]:
        d = asdict(self)
        d["controller_params"] = dict(self.controller_params)
        joint = d.pop("joint")
        if joint is not None:
            d["geometry"].update({k: v for k, v in joint.items() if v is not None})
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
                joint=joint_record(geo),
            )
        except KeyError as exc:
            raise ConfigError(f"{where}: the session message lacks field {exc}") from None
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"{where}: the session message has a wrong value ({exc})") from None

    def out_of_range(self) -> tuple[str, str] | None:
        """``(key, message)`` of the first fact outside its physical range, or None.

        The key is a top-level field or ``geometry.NAME``; see :mod:`exolog.model.limits`.
        """
        from ..model.limits import GEOMETRY, SESSION, outside

        for key, rng in SESSION.items():
            msg = outside(key, getattr(self, key), rng)
            if msg:
                return key, msg
        for key, rng in GEOMETRY.items():
            msg = outside(f"geometry.{key}", getattr(self.geometry, key), rng)
            if msg:
                return f"geometry.{key}", msg
        return self._joint_out_of_range()

    def _joint_out_of_range(self) -> tuple[str, str] | None:
        from ..model.limits import MODEL, outside

        j = self.joint
        if j is None:
            return None
        geometries = BY_NAME["joint_geometry"].choices or ()
        if j.joint_geometry not in geometries:
            return ("geometry.joint_geometry", f"geometry.joint_geometry = {j.joint_geometry!r} "
                    f"is no joint exolog models; it is one of {', '.join(geometries)}")
        for key, name in (("R1_m", "muscle1_pulley_radius_m"), ("R2_m", "muscle2_pulley_radius_m")):
            value = getattr(j, key)
            msg = None if value is None else outside(f"geometry.{key}", value, MODEL[name])
            if msg:
                return f"geometry.{key}", msg
        if j.joint_geometry == "pulley" and (j.R1_m is None or j.R2_m is None):
            return ("geometry.joint_geometry", "geometry.joint_geometry = 'pulley' without the "
                    "pulleys' radii R1_m and R2_m (m)")
        return None


def check_session_facts(info: SessionInfo, path: Path | str,
                        facts: Mapping[str, Any] | None = None,
                        mapping_session: Mapping[str, Any] | None = None,
                        mapping_path: Path | None = None) -> None:
    """Refuse session facts no device can have, blaming where each came from.

    A fact given with ``--fact`` is a command-line error (exit 2), one from a
    mapping's ``[session]`` a mapping-file error (exit 6), one recorded in the log a
    log-content error (exit 5). See :mod:`exolog.model.limits`.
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


def iso_utc(t_ns: int) -> str:
    """ns since the Unix epoch as ISO 8601 UTC with milliseconds (``...T10:00:00.000Z``)."""
    return datetime.fromtimestamp(t_ns / 1e9, tz=timezone.utc).isoformat(
        timespec="milliseconds").replace("+00:00", "Z")
