"""Physical ranges of every number exolog takes from a file or a log.

A value outside its range is not a device anyone can build (a load of -5 kg, a
sample time of 1 ns, a muscle's lever arm of 1e300 m), and every result computed
from it would be nonsense or overflow. The ranges are wide on purpose: they reject
the impossible, not the unusual. Each reader turns a value outside its range into
its own error, naming the file, the key and the range: a parameters, device, task
or mapping file exit 6, a log's session facts exit 5, ``--fact`` exit 2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping


@dataclass(frozen=True)
class Range:
    """``lo <= x <= hi`` (``lo < x`` when ``lo_open``; ``x < hi`` when ``hi_open``)."""

    lo: float
    hi: float
    unit: str = ""
    lo_open: bool = False
    hi_open: bool = False

    def holds(self, x: Any) -> bool:
        """Whether ``x`` is a finite number inside the range."""
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
            return False
        low = x > self.lo if self.lo_open else x >= self.lo
        high = x < self.hi if self.hi_open else x <= self.hi
        return low and high

    def __str__(self) -> str:
        unit = f" {self.unit}" if self.unit else ""
        return (f"{'(' if self.lo_open else '['}{self.lo:g}, {self.hi:g}"
                f"{')' if self.hi_open else ']'}{unit}")


def outside(name: str, value: Any, rng: Range) -> str | None:
    """``"name = value is outside its physical range [lo, hi] unit"``, or None if it holds."""
    if rng.holds(value):
        return None
    return f"{name} = {value!r} is outside its physical range {rng}"


def first_outside(values: Mapping[str, Any], ranges: Mapping[str, Range],
                  prefix: str = "") -> str | None:
    """The message of the first of ``values`` outside its range (None values skipped)."""
    for name, rng in ranges.items():
        if name in values and values[name] is not None:
            msg = outside(prefix + name, values[name], rng)
            if msg:
                return msg
    return None


LENGTH_M = Range(0.0, 2.0, "m", lo_open=True)
ARM_M = Range(0.0, 0.5, "m", lo_open=True)
MASS_KG = Range(0.0, 50.0, "kg", lo_open=True)
ANGLE_RAD = Range(-math.pi, math.pi, "rad")
SAMPLE_TIME_S = Range(1e-4, 1.0, "s")

#: Session facts (``/exo/session``, a mapping's ``[session]``, ``--fact``, a task).
SESSION: dict[str, Range] = {
    "load_kg": Range(0.0, 50.0, "kg"),
    "theta0_rad": ANGLE_RAD,
    "sample_time_s": SAMPLE_TIME_S,
}
#: The session's ``geometry``.
GEOMETRY: dict[str, Range] = {
    "L1_m": ARM_M, "L2_m": ARM_M, "Lm_m": LENGTH_M, "l_m": LENGTH_M, "m_kg": MASS_KG,
}

#: Fields of :class:`exolog.dynamics.params.ModelParams` (a parameters file's ``[model]``).
MODEL: dict[str, Range] = {
    "sample_time_s": SAMPLE_TIME_S,
    "forearm_inertia_cm_kgm2": Range(0.0, 10.0, "kg·m²"),
    "forearm_mass_kg": MASS_KG,
    "forearm_com_m": LENGTH_M,
    "load_kg": SESSION["load_kg"],
    "load_arm_m": LENGTH_M,
    "muscle1_arm_m": ARM_M,
    "muscle2_arm_m": ARM_M,
    "theta0_rad": ANGLE_RAD,
    "viscous_friction_Nms": Range(0.0, 1e3, "N·m·s"),
    "coulomb_friction_Nm": Range(0.0, 1e3, "N·m"),
    "muscle1_gain_N_per_bar": Range(0.0, 1e5, "N/bar"),
    "muscle2_gain_N_per_bar": Range(0.0, 1e5, "N/bar"),
    "muscle_nominal_gain_N_per_bar": Range(0.0, 1e5, "N/bar", lo_open=True),
    "supply_pressure_bar": Range(0.0, 50.0, "bar", lo_open=True),
    "pressure_time_constant_s": Range(0.0, 10.0, "s"),
    "motor_gain": Range(0.0, 1e3),
    "motor_torque_max_Nm": Range(0.0, 1e4, "N·m", lo_open=True),
    "gravity_m_s2": Range(0.0, 100.0, "m/s²", lo_open=True),
    # A forearm's own inertia about the elbow is about 0.01-0.1 kg·m²; below 1e-4
    # (100 g at 3 cm) the joint is no arm, and its simulation diverges at any ts.
    "inertia_kgm2": Range(1e-4, 1e3, "kg·m²"),
    "gravity_moment_Nm": Range(-1e4, 1e4, "N·m"),
    "forearm_inertia_kgm2": Range(1e-4, 1e3, "kg·m²"),
    "forearm_gravity_moment_Nm": Range(-1e4, 1e4, "N·m"),
    "torque_offset_Nm": Range(-1e3, 1e3, "N·m"),
    "muscle_beta": Range(0.0, 1.0, hi_open=True),
    "muscle_contraction_per_rad": Range(0.0, 10.0, "1/rad"),
    "muscle_precontraction": Range(0.0, 1.0, hi_open=True),
    "valve_dead_time_s": Range(0.0, 1.0, "s"),
}

#: Settings of a device file (:class:`exolog.analysis.device.DeviceSettings`).
DEVICE: dict[str, Range] = {
    "muscle_volume_L": Range(0.0, 100.0, "L", lo_open=True),
    "tube_dead_volume_L": Range(0.0, 100.0, "L"),
    "muscle_nominal_gain_N_per_bar": MODEL["muscle_nominal_gain_N_per_bar"],
    "supply_pressure_bar": MODEL["supply_pressure_bar"],
    "muscle_max_pressure_bar": Range(0.0, 50.0, "bar", lo_open=True),
    "muscle_rest_length_m": LENGTH_M,
    "muscle_max_contraction": Range(0.0, 1.0, lo_open=True),
    # The McKibben force curve, when the device fixes it. A muscle that does not
    # shorten (c = 0) is no McKibben muscle; one that shortens by its whole length
    # per radian is none either.
    "muscle_beta": MODEL["muscle_beta"],
    "muscle_contraction_per_rad": Range(0.0, 1.0, "1/rad", lo_open=True),
    "muscle_precontraction": MODEL["muscle_precontraction"],
    "motor_torque_constant_Nm_per_A": Range(0.0, 1e3, "N·m/A", lo_open=True),
    "motor_winding_resistance_ohm": Range(0.0, 1e3, "Ω"),
    "motor_torque_max_Nm": MODEL["motor_torque_max_Nm"],
    "motor_continuous_torque_Nm": Range(0.0, 1e4, "N·m", lo_open=True),
    "drive_efficiency": Range(0.0, 1.0, lo_open=True),
    "valve_power_W": Range(0.0, 1e4, "W"),
    "board_power_W": Range(0.0, 1e4, "W"),
    "battery_voltage_V": Range(0.0, 1e3, "V", lo_open=True),
    "battery_capacity_Ah": Range(0.0, 1e3, "A·h", lo_open=True),
    "battery_usable_fraction": Range(0.0, 1.0, lo_open=True),
    "battery_internal_resistance_ohm": Range(0.0, 1e3, "Ω"),
    "battery_polarisation_resistance_ohm": Range(0.0, 1e3, "Ω"),
    "battery_polarisation_time_constant_s": Range(0.1, 1e5, "s"),
    "battery_cells_series": Range(1, 1000),
    "battery_cutoff_V": Range(0.0, 1e3, "V", lo_open=True),
    "tank_volume_L": Range(0.0, 1e3, "L", lo_open=True),
    "tank_count": Range(1, 100),
    "tank_start_pressure_bar": Range(0.0, 400.0, "bar", lo_open=True),
    "min_supply_bar": Range(0.0, 400.0, "bar"),
    "valve_margin_bar": Range(0.0, 50.0, "bar"),
    "p_atm_bar": Range(0.5, 1.5, "bar"),
    "air_temperature_K": Range(200.0, 400.0, "K"),
    "r_air_J_per_kgK": Range(200.0, 400.0, "J/(kg·K)"),
}

#: Times and counts of a task file (:mod:`exolog.analysis.tasklang`). A step, a
#: cycle and a period are run tick by tick (the closed loop, the battery's circuit),
#: so each is bounded by what that can hold (an hour at 10 ms is 360,000 ticks); a
#: task's duration is not, and may be longer (six weeks).
TASK: dict[str, Range] = {
    "step_s": Range(1e-3, 3600.0, "s"),
    "cycle_s": Range(1e-3, 3600.0, "s"),
    "period_s": Range(1e-3, 3600.0, "s"),
    "duration_s": Range(1e-3, 1000.0 * 3600.0, "s"),
    "repetitions": Range(1, 1e7),
    "battery_soc_start": Range(0.0, 1.0),
}
