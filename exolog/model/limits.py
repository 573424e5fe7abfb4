"""Physical ranges of every number exolog takes from a file or a log.

A value outside its range is not a device anyone can build (a load of -5 kg, a
sample time of 1 ns, a muscle's lever arm of 1e300 m), and every result computed
from it would be nonsense or overflow. The ranges are wide on purpose: they reject
the impossible, not the unusual. Each reader turns a value outside its range into
its own error, naming the file, the key and the range: a parameters, device, task
or mapping file exit 6, a log's session facts exit 5, ``--fact`` exit 2.

Every range is stated once, in a row of the parameter table (:mod:`exolog.model.table`);
this module gathers them by the container that reads them.
"""

from __future__ import annotations

from .range import Range, first_outside, outside
from .table import ANGLE, ARM, LENGTH, MASS, SAMPLE_TIME, ranges as _ranges

__all__ = ["Range", "outside", "first_outside", "SESSION", "GEOMETRY", "MODEL", "DEVICE",
           "LENGTH_M", "ARM_M", "MASS_KG", "ANGLE_RAD", "SAMPLE_TIME_S", "TASK"]

LENGTH_M = Range(LENGTH.lo, LENGTH.hi, "m", LENGTH.lo_open, LENGTH.hi_open)
ARM_M = Range(ARM.lo, ARM.hi, "m", ARM.lo_open, ARM.hi_open)
MASS_KG = Range(MASS.lo, MASS.hi, "kg", MASS.lo_open, MASS.hi_open)
ANGLE_RAD = Range(ANGLE.lo, ANGLE.hi, "rad", ANGLE.lo_open, ANGLE.hi_open)
SAMPLE_TIME_S = Range(SAMPLE_TIME.lo, SAMPLE_TIME.hi, "s", SAMPLE_TIME.lo_open,
                      SAMPLE_TIME.hi_open)

# Built from the parameter table (exolog/model/table.py): a range is stated there, once.
#: Session facts (``/exo/session``, a mapping's ``[session]``, ``--fact``, a task).
SESSION: dict[str, Range] = _ranges("session")
#: The session's ``geometry``, by the log's keys.
GEOMETRY: dict[str, Range] = _ranges("geometry")
#: Fields of :class:`exolog.dynamics.params.ModelParams` (a parameters file's ``[model]``).
MODEL: dict[str, Range] = _ranges("model")
#: Settings of a device file (:class:`exolog.dynamics.device.DeviceSettings`).
DEVICE: dict[str, Range] = _ranges("device")

#: Times and counts of a task file (:mod:`exolog.analysis.tasklang`), not rows of the
#: parameter table (a task is no device's or model's parameter). A step, a cycle and a
#: period are run tick by tick (the closed loop, the battery's circuit), so each is
#: bounded by what that can hold (an hour at 10 ms is 360,000 ticks); a task's
#: duration is not, and may be longer (six weeks).
TASK: dict[str, Range] = {
    "step_s": Range(1e-3, 3600.0, "s"),
    "cycle_s": Range(1e-3, 3600.0, "s"),
    "period_s": Range(1e-3, 3600.0, "s"),
    "duration_s": Range(1e-3, 1000.0 * 3600.0, "s"),
    "repetitions": Range(1, 1e7),
    "battery_soc_start": Range(0.0, 1.0),
}
