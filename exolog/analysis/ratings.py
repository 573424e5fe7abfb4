"""Where a session passed its device's datasheet ratings.

The device file's ratings (:class:`exolog.dynamics.device.DeviceSettings`) against
what the session did: the motor's RMS torque over its thermal time constant
(:func:`exolog.analysis.energy.motor.session_motor_heat`, the same as the energy's,
the session repeated from cold) against the continuous rating, the
motor command at its limit, each muscle's pressure above its rating and its
contraction beyond its largest. Each finding is one warning; a session within its
ratings gives none.
"""

from __future__ import annotations

import numpy as np

from ..dynamics.device import DeviceSettings
from ..dynamics.params import ModelParams
from ..io import SessionLog
from .energy.motor import session_motor_heat

__all__ = ["rating_warnings"]


def rating_warnings(log: SessionLog, p: ModelParams, d: DeviceSettings) -> list[str]:
    """Where the session passed a datasheet limit of the device file, one warning each."""
    out = []
    ts = log.sample_time_s
    h = session_motor_heat(log, p, d)  # the energy's own: a gap holds the last command
    if h is not None:
        if h.exceeds:
            when = (f"reaches it after {h.time_to_limit_s / 60:.1f} min"
                    + ("" if h.time_to_limit_s <= log.t_s[-1] - log.t_s[0] + ts
                       else " if the session repeats"))
            out.append(f"{log.path}: motor RMS torque {h.rms_torque_Nm:.1f} N·m over its "
                       f"{h.time_constant_s:g} s thermal time constant exceeds the continuous "
                       f"rating {d.motor_continuous_torque_Nm:g} N·m: the drive overheats "
                       f"(it {when})")
        sat = int(np.count_nonzero(np.abs(log.signals["u3_Nm"]) >= p.motor_torque_max_Nm))
        if sat:
            out.append(f"{log.path}: motor command at its {p.motor_torque_max_Nm:g} N·m limit "
                       f"for {sat * ts:.2f} s")
    for name in ("p1_bar", "p2_bar"):
        if log.has(name):
            over = int(np.count_nonzero(log.signals[name] > d.muscle_max_pressure_bar))
            if over:
                out.append(f"{log.path}: {name} above the muscle's {d.muscle_max_pressure_bar:g} "
                           f"bar rating for {over * ts:.2f} s")
    if log.has("angle_rad"):
        for i, arm in enumerate(p.muscle_arms_m, start=1):
            c = d.muscle_contraction(log.signals["angle_rad"], arm, i, p.joint_geometry)
            over = int(np.count_nonzero(c > d.muscle_max_contraction))
            if over:
                out.append(f"{log.path}: muscle {i} contracted beyond "
                           f"{100 * d.muscle_max_contraction:g} % of its "
                           f"{d.muscle_rest_length_m:g} m rest length (up to "
                           f"{100 * float(np.nanmax(c)):.0f} %) for {over * ts:.2f} s")
    return out
