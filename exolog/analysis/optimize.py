"""The ``suboptimal`` law's settings that make a task last longest: ``plan --optimize``.

The search is over the three actuator weights, the position gain and the weight on
the rise of the muscles' commands (:class:`~exolog.dynamics.controllers.SuboptimalParams`),
in log space, by SciPy's differential evolution (a global search: the operating time
is not smooth in the weights, a lift's air jumps where a muscle's gate or the
valve's dead band switches). Each candidate runs the task's cycle through the same
closed loop as ``exolog plan`` and is scored by its operating time, subject to:

* tracking RMS <= E and the largest error <= 3 E (``--max-error-deg E``);
* the motor within its thermal rating (:func:`motor_heat_ok`);
* commands within the device's limits (the motor's command within ``tau_max``);
* no chatter in hold and rest (:func:`phase_chatter`, the report's measure).

A candidate that breaks a constraint scores below every one that meets them, by how
far it misses, so the search is led back to the feasible set. The candidates of one
generation run in threads over the machine's cores (the closed loop is compiled and
releases the GIL). The winner is then re-run through :func:`run_plan` with the task's
parameter samples, so its operating time is the plan's own (p10, p50, p90).
"""

from __future__ import annotations

import math
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from ..dynamics.controllers import controller_params
from ..dynamics.params import ModelParams
from ..dynamics.simulate import Trajectory
from ..errors import UsageError
from .autonomy import resolve_min_supply
from .device import DeviceSettings

#: The report's chatter measure: a tick-to-tick RMS change of a command above this
#: share of the actuator's full scale while the reference is still (report.data).
CHATTER_SHARE = 0.005
STILL_RAD_S = 0.005
CHATTER_MIN_S = 0.5
#: The settings searched: name, lower and upper bound (log10 space for all).
SPACE = (("r_muscle1", 0.03, 30.0), ("r_muscle2", 0.03, 30.0), ("r_motor", 0.03, 30.0),
         ("position_gain_1_s", 0.5, 20.0), ("r_muscle_rise", 1e-3, 30.0))
DEFAULT_MAX_ERROR_DEG = 1.0


# -- what a closed loop did (swappable measures) -----------------------------------------
def _still_stretches(still: np.ndarray, ts: float) -> np.ndarray:
    out = np.zeros_like(still)
    edges = np.flatnonzero(np.diff(np.concatenate(([0], still.astype(np.int8), [0]))))
    for a, b in zip(edges[::2], edges[1::2]):
        if (b - a) * ts >= CHATTER_MIN_S:
            out[a:b] = True
    return out


def phase_chatter(u: np.ndarray, ref_om: np.ndarray, phase: np.ndarray, ts: float,
                  full_scale: tuple[float, float, float],
                  phases: dict[str, int]) -> dict[str, str]:
    """``"steady"`` or ``"chatter"`` per phase kind, by the report's measure.

    ``u`` the commands (n, 3), ``ref_om`` the reference speed, ``phase`` the phase
    index of each tick, ``phases`` name -> index. A phase where the reference is
    never still for 0.5 s (a lift, a lower) is judged on all its ticks.
    """
    still = _still_stretches(np.abs(ref_om) < STILL_RAD_S, ts)
    out = {}
    for name, idx in phases.items():
        m = phase == idx
        if not m.any():
            continue
        ms = m & still
        use = ms if ms.sum() >= 10 else m
        pair = use[1:] & use[:-1]
        if pair.sum() < 2:
            out[name] = "steady"
            continue
        du = np.diff(u, axis=0)[pair]
        rms = np.sqrt(np.mean(du**2, axis=0))
        out[name] = "chatter" if np.any(rms / np.asarray(full_scale) > CHATTER_SHARE) \
            else "steady"
    return out


def motor_rms_torque_Nm(tr: Trajectory, first: int) -> float:
    """RMS of the motor's applied torque over the cycle (warm-up left out)."""
    return float(np.sqrt(np.mean(tr.motor_torque_Nm[first:] ** 2)))


def motor_heat_ok(rms_Nm: float, d: DeviceSettings) -> bool:
    """The motor within its thermal rating: RMS torque <= its continuous torque."""
    return rms_Nm <= d.motor_continuous_torque_Nm


# -- one candidate -------------------------------------------------------------------
@dataclass
class Evaluation:
    """One setting of the law on the task's cycle."""

    settings: dict[str, float]
    operating_h: float
    limiting: str
    tracking_rms_deg: float
    tracking_max_deg: float
    motor_rms_torque_Nm: float
    chatter: dict[str, str]
    motor_saturated: bool
    air_NL_per_cycle: float
    feasible: bool = False
    violation: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        return {"settings": self.settings, "operating_h": self.operating_h,
                "limiting": self.limiting, "tracking_rms_deg": self.tracking_rms_deg,
                "tracking_max_deg": self.tracking_max_deg,
                "motor_rms_torque_Nm": self.motor_rms_torque_Nm, "chatter": self.chatter,
                "air_NL_per_cycle": self.air_NL_per_cycle, "feasible": self.feasible}


def evaluate(task: Any, p: ModelParams, d: DeviceSettings, settings: dict,
             max_error_deg: float, setup: Any = None, controller: str = "suboptimal"
             ) -> Evaluation:
    """Simulate the task's cycle under ``settings`` and check the constraints."""
    from .plan import PHASE_NAMES, _project, _setup, cycle_energy, simulate_trajectory

    setup = setup if setup is not None else _setup(task, p.sample_time_s)
    tr = simulate_trajectory(p, controller, setup, d, settings)
    c = cycle_energy(tr, setup, d)
    ms, src = resolve_min_supply(d, c.highest_pressure_bar, task.min_supply_bar)
    ms = min(ms, d.tank_start_pressure_bar - 1e-6)
    a = _project(d, task, c, ms, src)
    first = setup.first
    fs = (p.muscle_force_max_N, p.muscle_force_max_N, p.motor_torque_max_Nm)
    chatter = phase_chatter(tr.u[first:], setup.ref_om[first:], setup.phase_of_tick[first:],
                            p.sample_time_s, fs,
                            {n: i for i, n in enumerate(PHASE_NAMES)})
    rms = motor_rms_torque_Nm(tr, first)
    sat = bool(np.any(np.abs(tr.u[first:, 2]) > p.motor_torque_max_Nm * (1 + 1e-9)))
    ev = Evaluation(dict(settings), float(a.operating_h), a.limiting, c.tracking_rms_deg,
                    c.tracking_max_deg, rms, chatter, sat, c.totals.air_total_NL)
    ev.violation = _violation(ev, d, max_error_deg)
    ev.feasible = ev.violation == 0.0
    return ev


def _violation(ev: Evaluation, d: DeviceSettings, e: float) -> float:
    """How far ``ev`` misses the constraints (0: it meets them), in shares of each limit."""
    v = 0.0
    if not math.isfinite(ev.tracking_rms_deg):
        return math.inf
    v += max(0.0, ev.tracking_rms_deg / e - 1.0)
    v += max(0.0, ev.tracking_max_deg / (3.0 * e) - 1.0)
    v += max(0.0, ev.motor_rms_torque_Nm / d.motor_continuous_torque_Nm - 1.0)
    v += 0.5 * sum(1 for ph in ("hold", "rest") if ev.chatter.get(ph) == "chatter")
    v += 0.5 if ev.motor_saturated else 0.0
    return v
