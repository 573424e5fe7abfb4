"""Names, units, bounds and tuning constants shared by the identification stages."""

from __future__ import annotations

import math
import os

from ...model import fit_table

#: Parameters by the names exolog prints and writes, in the order of the internal vectors.
#: The first eight enter the inverse model linearly (one IDIM column each).
PARAM_NAMES: tuple[str, ...] = (
    "inertia_kgm2", "viscous_friction_Nms", "coulomb_friction_Nm",
    "muscle1_gain_N_per_bar", "muscle2_gain_N_per_bar", "motor_gain",
    "gravity_moment_Nm", "torque_offset_Nm", "pressure_time_constant_s",
    "muscle_beta", "muscle_contraction_per_rad", "muscle_precontraction",
    "valve_dead_time_s",
)
LINEAR_NAMES: tuple[str, ...] = PARAM_NAMES[:8]
N_LINEAR = len(LINEAR_NAMES)
IDX = {n: i for i, n in enumerate(PARAM_NAMES)}
#: Units, and (below) the fit bounds and scales, from the parameter table (exolog.model).
UNITS, _LOWER, _UPPER, _TYPICAL = fit_table(PARAM_NAMES)
#: Parameters whose default is fixed, to set the scale.
SCALE_PARAMS = ("motor_gain", "gravity_moment_Nm")
#: Parameters fitted by DIDIM only (IDIM uses the measured pressures).
DIDIM_ONLY = ("pressure_time_constant_s",)
#: Shape of the McKibben force (nonlinear in the model; free in the ``mckibben`` model).
SHAPE_NAMES = ("muscle_beta", "muscle_contraction_per_rad", "muscle_precontraction")
#: Shape parameters freed by default. The precontraction is not among them: the force
#: ``k p ((1 - eps0 - c x)^2 - beta)/(1 - beta)`` is a quadratic in the travel ``x``,
#: whose three coefficients fix three of ``k, beta, c, eps0`` and not the fourth
#: (any ``eps0`` is matched by another ``c, beta, k``). So ``eps0`` is held at the
#: device file's (or the parameters file's) value and ``k`` is the gain at that
#: ``eps0``'s zero contraction; with ``beta`` and ``c`` both fixed it is freed
#: instead (:func:`exolog.analysis.identify.core.default_shape_free`).
SHAPE_FREE_DEFAULT = ("muscle_beta", "muscle_contraction_per_rad")
#: Parameters that need the muscles, and the one that needs the motor.
MUSCLE_PARAMS = ("muscle1_gain_N_per_bar", "muscle2_gain_N_per_bar",
                 "pressure_time_constant_s", "valve_dead_time_s") + SHAPE_NAMES
MOTOR_PARAMS = ("motor_gain",)
#: Device limits ``--fixed`` may set besides the parameters (never fitted).
LIMIT_NAMES = ("motor_torque_max_Nm", "supply_pressure_bar")
METHODS = ("idim", "didim", "both")
MUSCLE_MODEL_CHOICES = ("auto", "linear", "mckibben")

IDIM_CUTOFF_HZ = 10.0
#: The IDIM cut-off follows the motion: IDIM_BANDWIDTH_FACTOR times the frequency
#: below which 90 % of the speed's power lies, within [IDIM_CUTOFF_MIN_HZ, IDIM_CUTOFF_HZ].
IDIM_CUTOFF_MIN_HZ = 3.0
IDIM_BANDWIDTH_FACTOR = 5.0
GATE_CUTOFF_HZ = 20.0
SEGMENT_S = 0.4
#: Dropped at each end of a run of valid samples (filter transients, a gap's
#: neighbourhood), in seconds, and at least this many ticks.
EDGE_S = 0.3
EDGE_TICKS_MIN = 30
#: No fixed duration is required: what the data support is read from the parameters'
#: std and the condition number. Below this many seconds of usable samples a run is
#: "short", and each parameter it leaves poorly determined (relative std above
#: SHORT_RUN_REL_STD) is named in a warning.
SHORT_RUN_S = 5.0
SHORT_RUN_REL_STD = 0.1
MIN_MOTION_RAD = math.radians(2.0)
MIN_PRESSURE_BAR = 0.05
#: A muscle or a direction of motion must be seen this long to identify its parameter.
MIN_ACTIVE_S = 1.0
#: Coulomb friction needs motion both ways: this long each way at least (a few filter
#: periods); past it the estimate's std says whether the run pinned it down.
MIN_DIRECTION_S = 0.25
MIN_SPEED_RAD_S = 0.1
SIGN_SMOOTH_RAD_S = 0.01
#: IDIM's sign width is at most this fraction of the motion's RMS speed: 0.01 rad/s is
#: a hundredth of an elbow's speed, but a linear axis moving at 0.1 m/s would see its
#: Coulomb friction smeared over every reversal (EMPS: viscous 9 % low, Coulomb 9 % high).
SIGN_SMOOTH_SPEED_FRACTION = 0.01
#: The IDIM cut-off's bounds were set on 10 ms logs; a faster log's encoder noise is
#: spread over a wider band, so the same acceleration noise allows a cut-off higher by
#: (10 ms / ts)^(1/5) (the noise of a twice-differentiated, low-passed white noise
#: grows as ts fc^5).
CUTOFF_REFERENCE_TS_S = 0.01
#: Block length of the jackknife (IDIM rows, DIDIM segments).
JACK_BLOCK_S = 0.8
#: DIDIM fits at most this many segments (20 min of 0.4 s), spread evenly over the logs.
MAX_DIDIM_SEGMENTS = 3000
IDIM_BLOCK_S = 0.1
RK4_STEPS_PER_TICK = 1
#: Longest valve dead time searched, in ticks.
MAX_DEAD_TICKS = 8
THREADS = max(1, min(4, os.cpu_count() or 1))
#: Threads a whole-log job of prepare or IDIM is split into (filters, stores, Gram
#: sums): each thread holds its own buffers, so two, whatever the cores.
SPLIT_THREADS = 2

# Coulomb friction and the offset are left unbounded below (the table's fit bounds):
# with a true value of 0 a bound at 0 would bias them upwards, and b and J with them; a
# negative estimate is reported as it is. A name absent from LOWER is bounded at 0,
# from UPPER not bounded above.
LOWER = _LOWER
UPPER = _UPPER
TYPICAL = _TYPICAL


def edge_ticks(ts: float) -> int:
    """Ticks dropped at each end of a run: :data:`EDGE_S`, at least :data:`EDGE_TICKS_MIN`."""
    return max(EDGE_TICKS_MIN, int(round(EDGE_S / ts)))
