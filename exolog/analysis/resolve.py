"""One resolution of (session, parameters, device) into the model an analysis runs.

Every command and every report section asks :func:`resolve_model` for its model,
so a parameters file from one session gives the right numbers on another:

1. the defaults of :class:`~exolog.dynamics.params.ModelParams`;
2. the device physics of a :class:`~exolog.dynamics.physics.DeviceParams`;
3. the device file's settings that the model shares (the joint's geometry where the
   file states it, nominal muscle gain, supply pressure, motor torque limit, and the
   McKibben shape where the file fixes it, ``c`` derived from the session's lever arms
   or pulley radii for ``"geometry"``); where the parameters say otherwise, the
   device file wins and a warning names both values, as where the log recorded
   another joint geometry;
4. the session's own facts (load, ``theta0``, sample time, geometry), from its log
   or, for a planned task, from the task. A parameters file never overrides them.

:func:`recorded_controller` reads the controller settings a device's firmware
recorded, in whatever words it used.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Mapping

from ..dynamics.controllers import (CONTROLLER_PARAMS, CONTROLLERS, SUBOPTIMAL_ABSOLUTE,
                                   controller_params)
from ..dynamics.params import ModelParams
from ..dynamics.physics import DeviceParams
from ..errors import ConfigError, UsageError
from ..dynamics.device import DeviceSettings

__all__ = ["Resolved", "resolve_model", "model_dict", "recorded_controller",
           "RecordedController"]


@dataclass(frozen=True)
class Resolved:
    """The model an analysis runs with, the device it assumed, and what was overridden."""

    model: ModelParams
    device: DeviceSettings | None
    warnings: tuple[str, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        """``{"model": ..., "device": ...}`` as every JSON result carries them."""
        out: dict[str, Any] = {"model": model_dict(self.model)}
        if self.device is not None:
            out["device"] = self.device.to_dict()
        return out


def model_dict(p: ModelParams) -> dict[str, Any]:
    """Every field of ``p`` with the session's totals filled in (JSON-ready)."""
    d = dataclasses.asdict(p)
    d["inertia_kgm2"] = p.J_kgm2
    d["gravity_moment_Nm"] = p.gravity_torque_max_Nm
    d["forearm_inertia_kgm2"] = p.forearm_own_inertia_kgm2
    return d


def resolve_model(facts: ModelParams, params: DeviceParams | None = None,
                  device: DeviceSettings | None = None, where: str = "the session",
                  device_source: str | None = None) -> Resolved:
    """The model of one session (or task) with the device's physics.

    Parameters
    ----------
    facts : the session's facts on default physics, e.g. from
        :meth:`exolog.io.logformat.SessionInfo.model_params` or a task's load.
    params : the device's identified or stated physics.
    device : the device file's settings.
    where : names the session in warnings (its log path, or the task file).
    device_source : names the device file in warnings.
    """
    warnings: list[str] = []
    p = facts
    if params is not None:
        p = params.apply(p)
        warnings += params.fact_warnings(facts, where)
    if device is not None:
        source = device_source or device.source or ""
        p = _with_joint(p, device, source, where, warnings)
        shape, notes = device.muscle_shape(*p.muscle_arms_m, joint_geometry=p.joint_geometry)
        shared = {**device.model_changes(), **shape}
        warnings += notes
        warnings += list(device.notes)  # an old key read from the device file
        if params is not None:
            for name, value in shared.items():
                stated = params.values.get(name)
                if name in shape and p.muscle_model == "linear":
                    continue  # the linear force has no shape: nothing to disagree on
                if stated is not None and not math.isclose(stated, value, rel_tol=1e-9):
                    warnings.append(
                        f"{params.source}: {name} = {stated:g}, but the device file "
                        f"{source} says {value:g}; the device file's value is used"
                        .replace("file  says", "file says"))
        try:
            p = p.replace(**shared)
        except ConfigError as exc:
            raise ConfigError(exc.message, source or None) from None
    return Resolved(model=p, device=device, warnings=tuple(warnings))


def _joint_text(kind: str, r1: float, r2: float) -> str:
    return "lever" if kind == "lever" else f"pulley (radii {r1:g} and {r2:g} m)"


def _with_joint(p: ModelParams, device: DeviceSettings, source: str, where: str,
                warnings: list[str]) -> ModelParams:
    """``p`` with the joint geometry the device file states (it wins over the log's).

    A log records a joint only when it is a pulley (a lever's record is the paper's
    default), so the warning is for a recorded pulley the file contradicts.
    """
    joint = device.joint_changes()
    if not joint:
        return p
    try:
        q = p.replace(**joint)
    except ConfigError as exc:
        raise ConfigError(exc.message, source or None) from None
    was = _joint_text(p.joint_geometry, *p.muscle_arms_m)
    now = _joint_text(q.joint_geometry, *q.muscle_arms_m)
    if p.joint_geometry == "pulley" and was != now:
        warnings.append(f"{where}: the session records a {was} joint, but the device file "
                        f"{source} says {now}; the device file's is used"
                        .replace("file  says", "file says"))
    return q


# -- recorded controller settings ---------------------------------------------------------
@dataclass(frozen=True)
class RecordedController:
    """A session's controller as exolog will run it, and what it made of the record."""

    name: str
    settings: dict[str, Any]
    recorded: dict[str, Any]
    warnings: tuple[str, ...] = ()


def _diag(value: Any, n: int) -> list[float] | None:
    """The diagonal of a list (or a square list of lists) of ``n`` numbers, or None."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return [float(value)] * n
    if not isinstance(value, (list, tuple)) or len(value) != n:
        return None
    if all(isinstance(v, (list, tuple)) and len(v) == n for v in value):
        value = [value[i][i] for i in range(n)]
    out = []
    for v in value:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            return None
        out.append(float(v))
    return out


def _paper_words(raw: Mapping[str, Any]) -> tuple[dict[str, float], list[str]]:
    """The paper's diagonal ``Q``, ``R`` and ``H`` lists as exolog's setting names."""
    out: dict[str, float] = {}
    used = []
    for key, names in (("Q", ("q_angle", "q_velocity")), ("H", ("h_angle", "h_velocity")),
                       ("R", ("r_muscle1", "r_muscle2", "r_motor"))):
        if key in raw:
            d = _diag(raw[key], len(names))
            if d is not None and all(v >= 0 for v in d):
                out.update(zip(names, d))
                used.append(key)
    if "Q" in used and "H" not in used:
        out.update(h_angle=out["q_angle"], h_velocity=out["q_velocity"])  # H = Q (eq. 19)
    return out, used


def recorded_controller(name: str, raw: Mapping[str, Any] | None,
                        where: str = "the log") -> RecordedController:
    """The settings exolog runs for the controller ``name`` a session recorded.

    Settings in exolog's own names are used as recorded. For the paper's law the
    paper's diagonal ``Q``, ``R`` (and ``H``) lists are read too. Anything else is
    kept as recorded (in :attr:`RecordedController.recorded`) and exolog's defaults
    stand in, with one warning. This never fails on a log's content.
    """
    raw = dict(raw or {})
    if name not in CONTROLLERS:
        raise UsageError(f"unknown controller '{name}'; choose one of: {', '.join(CONTROLLERS)}")
    own = {f.name for f in dataclasses.fields(CONTROLLER_PARAMS[name])}
    settings = {k: v for k, v in raw.items() if k in own}
    foreign = [k for k in raw if k not in own]
    used: list[str] = []
    if name == "suboptimal-paper" and foreign:
        words, used = _paper_words(raw)
        settings.update({k: v for k, v in words.items() if k not in settings})
    rejected = []
    for k in list(settings):
        try:
            controller_params(name, {k: settings[k]})
        except UsageError:
            rejected.append(k)
            del settings[k]
    if settings:  # the combination too (a setting may constrain another)
        try:
            controller_params(name, settings)
        except UsageError:
            rejected += list(settings)
            settings = {}
    if name == "suboptimal" and "weights" not in raw:
        # A session that does not say how its weights were read ran exolog's law before
        # they followed the resources: its defaults then.
        settings = {**SUBOPTIMAL_ABSOLUTE, **settings}
    warnings = []
    left = [k for k in foreign if k not in used] + rejected
    if left:
        what = ("the paper's Q, R, H were read; " if used else "")
        warnings.append(
            f"{where}: /exo/session controller_params {', '.join(sorted(left))} "
            f"{'is' if len(left) == 1 else 'are'} not settings exolog can use for '{name}'; "
            f"{what}kept as recorded, exolog's defaults used instead")
    return RecordedController(name=name, settings=settings, recorded=raw,
                              warnings=tuple(warnings))
