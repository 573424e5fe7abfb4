"""The model a session is analysed with, and its signals with their gaps held.

Every analysis of one log (energy, identification, re-simulation, the report, the
batch's row) starts here: :func:`session_model` puts the log's facts (load,
geometry, ``theta0``, sample time) on the device's physics, and :func:`hold_gaps`
gives a signal as an actuator sees it, each gap held at its last value.
"""

from __future__ import annotations

import numpy as np

from ..dynamics.device import DeviceSettings
from ..dynamics.params import ModelParams, session_params
from ..dynamics.physics import DeviceParams
from ..io import SessionLog
from .resolve import Resolved, resolve_model

__all__ = ["hold_gaps", "session_facts", "session_model"]


def hold_gaps(x: np.ndarray, default: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """``x`` with each NaN held at the last finite value before it, and where.

    Before the first finite value, the first finite value is used; an all-NaN
    series becomes ``default``. This is what an actuator does with no new command;
    callers leave the held ticks out of their scores.
    """
    x = np.asarray(x, dtype=np.float64)
    bad = ~np.isfinite(x)
    if not bad.any():
        return x, bad
    if bad.all():
        return np.full_like(x, default), bad
    idx = np.where(~bad, np.arange(len(x)), 0)
    np.maximum.accumulate(idx, out=idx)
    first = int(np.argmax(~bad))
    idx[:first] = first
    return x[idx], bad


def session_facts(log: SessionLog) -> ModelParams:
    """The session's facts (load, geometry, ``theta0``, sample time) on default physics."""
    base = ModelParams(sample_time_s=log.sample_time_s)
    return session_params(log.info, base) if log.info is not None else base


def session_model(log: SessionLog, params: DeviceParams | None = None,
                  device: DeviceSettings | None = None) -> Resolved:
    """The model of ``log``: its facts, then the device's physics (see :mod:`.resolve`)."""
    return resolve_model(session_facts(log), params, device, where=str(log.path))
