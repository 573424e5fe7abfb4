"""Planned tasks and their operating time: ``exolog plan``.

A task file (TOML, schema ``schemas/exolog.Task.json``) names a load, a start
angle, a cycle of steps and how often it repeats::

    name = "5 kg lift"
    load_kg = 5.0
    start_deg = 20
    repetitions = 10            # or "until empty"
    cycle = ["lift to 70 deg in 1.5 s", "hold for 5 s",
             "lower to 20 deg in 1.5 s", "rest for 3 s"]

The step language follows PyBaMM's ``Experiment`` strings: one readable step a
string, a verb, a target and a duration.

========================================  =================================
``lift to A deg in T s``                  min-jerk move up to ``A``
``lower to A deg in T s``                 min-jerk move down to ``A``
``move to A deg in T s``                  either way
``hold for T s``                          keep the angle, under load
``rest for T s``                          keep the angle, arm at rest
========================================  =================================

Angles in ``deg`` (or ``°``) or ``rad``, inside the working range 20°–90°;
durations in ``ms``, ``s``, ``min`` or ``h``, each within its range. The cycle may
also repeat for a time (``duration = "2 h"``) and start once a period
(``period = "20 s"``), the device idle in between: :mod:`exolog.analysis.tasklang`.
The task starts full, or at ``battery_soc_start``, or where a session ended
(:mod:`exolog.analysis.planstate`).

Simulation
    The cycle is simulated once, after a 1 s rest at the start angle that fills
    the muscles from empty (reported apart as the start-up air), through the
    closed loop: the plant is the model (defaults, the task's load, the device's
    muscle gain, supply and motor limit, then ``--params``) integrated by RK4 at
    1 ms (10 substeps); the controller runs on the nominal model (muscle gains
    ``k_nom``, the default friction, no valve lag: what the device's controller
    is configured with) and reads the device's encoder through its α-β observer,
    as the simulator's device does. The device's valves hold a muscle command
    that moves by less than ``valve_deadband_bar`` (every law), and the ``suboptimal``
    law prices its actuators from the device (:mod:`exolog.dynamics.law`). The
    cycle ends where it started, so one cycle
    stands for every repetition: a 10-cycle task is one cycle times ten, plus the
    start-up air.
Energy
    The same formulas as ``exolog energy`` (muscle air from the true pressures and
    angle, the muscles' volume growing as they contract: :mod:`exolog.dynamics.air`;
    the motor from torque and speed, valves while driven, the board).
Battery
    The device's pack as a circuit (OCV curve, R0, RC pair, cut-off) under the
    cycle's battery power, tick by tick, repeated, until the terminal voltage under
    its peaks falls below the cut-off (:mod:`exolog.analysis.planstate`).
Motor heat and chatter
    The motor's RMS output torque over its thermal time constant, the cycle repeated
    from a cold start (:mod:`exolog.analysis.heat`): past the continuous rating the
    motor's heat ends the shift, a third limit beside the battery and the air. Each
    phase of the cycle is ``steady`` or ``chatter`` by the report's measure of the
    commands (:mod:`exolog.analysis.chatter`).
Uncertainty
    A params file's ``[uncertainty]`` table gives standard deviations by identification
    names. Each sample draws the parameters independently (normal, cut at their
    physical bounds; the file has no covariance), simulates the cycle, and the
    report gives the 10th, 50th and 90th percentiles. The samples run in threads
    (the closed-loop kernel is compiled and releases the GIL).
"""

from __future__ import annotations

import math
import os
import re
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, overload

import numpy as np

from ..dynamics.air import trajectory_air_ticks_NL
from .autonomy import Autonomy, autonomy, resolve_min_supply
from .chatter import phase_chatter
from .draws import percentiles
from ..dynamics.controllers import CONTROLLERS, controller_params, nominal_model
from ..dynamics.device import DeviceSettings, air_mass_kg, normal_litres
from .energy import EnergyTotals, motor_model_ticks
from .heat import MotorHeat, motor_heat
from ..errors import ConfigError, UsageError
from ..model.limits import DEVICE as DEVICE_RANGES, MODEL as MODEL_RANGES
from ..fileio import read_toml
from ..dynamics.params import ModelParams
from ..dynamics.physics import DeviceParams
from .resolve import Resolved, resolve_model
from ..dynamics.reference import Step, profile
from ..dynamics.simulate import SensorModel, Trajectory, closed_loop
from .tasklang import (UNITS_RE, check_sample_time, check_time, parse_schedule, parse_soc,
                       seconds)
from .planstate import StartState, battery_h_per_Ah, draw_starts, state_samples, task_state

WORKING_RANGE_DEG = (20.0, 90.0)
#: The heaviest load a task may state (the device's rating is far below).
MAX_LOAD_KG = 50.0
#: The most parameter samples a plan draws (each simulates a whole cycle).
MAX_SAMPLES = 100_000
WARMUP_S = 1.0
PLANT_SUBSTEPS = 10
#: The device's sensors in the loop: encoder and observer; pressure noise does not
#: reach the controller, so it is left out.
PLAN_SENSORS = SensorModel(pressure_noise_bar=0.0, pressure_bits=0)
#: Parameters an ``[uncertainty]`` table may name (identification names), with their lower bound.
UNCERTAIN = {
    "inertia_kgm2": 1e-6, "viscous_friction_Nms": 0.0, "coulomb_friction_Nm": 0.0,
    "muscle1_gain_N_per_bar": 0.0, "muscle2_gain_N_per_bar": 0.0, "motor_gain": 0.0,
    "gravity_moment_Nm": 0.0, "pressure_time_constant_s": 0.0,
    "torque_offset_Nm": -math.inf, "muscle_beta": 0.0, "muscle_contraction_per_rad": 0.0,
}
#: Upper bounds of the draws where the model has one (beta < 1).
UNCERTAIN_MAX = {"muscle_beta": 0.95}
TASK_KEYS = ("name", "load_kg", "start_deg", "theta0_deg", "repetitions", "cycle",
             "min_supply_bar", "tank_start_bar", "controller", "duration", "period",
             "battery_soc_start")
PERCENTILES = (10, 50, 90)

_NUM = r"([-+]?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?|[-+]?\.\d+(?:[eE][-+]?\d+)?)"
_DUR = _NUM + r"\s*" + UNITS_RE
_ANG = _NUM + r"\s*(deg|degree|degrees|°|rad)"
_MOVE_RE = re.compile(r"^(lift|lower|move)\s+to\s+" + _ANG + r"\s+(?:in|over)\s+" + _DUR + "$",
                      re.I)
_HOLD_RE = re.compile(r"^(hold|rest)\s+(?:for\s+)?" + _DUR + "$", re.I)
STEP_FORMS = ("'lift to A deg in T s'", "'lower to A deg in T s'", "'move to A deg in T s'",
              "'hold for T s'", "'rest for T s'")


# -- the task file -------------------------------------------------------------------
@dataclass(frozen=True)
class TaskStep:
    """One step of a task cycle, with the phase it belongs to."""

    text: str
    phase: str          # lift, lower, hold or rest
    duration_s: float
    angle_rad: float | None = None

    def reference_step(self) -> Step:
        if self.angle_rad is None:
            return Step("hold", self.duration_s)
        return Step("move", self.duration_s, self.angle_rad)


@dataclass
class Task:
    """A planned task: load, start angle, one cycle of steps, repetitions."""

    path: str
    name: str
    load_kg: float
    start_rad: float
    steps: list[TaskStep]
    repetitions: int | None          # None: until empty
    min_supply_bar: float | None = None
    tank_start_bar: float | None = None
    controller_settings: dict[str, dict] = field(default_factory=dict)
    #: Where the muscles switch (eq. 2): a fact of the device's set-up for this task.
    theta0_rad: float = ModelParams().theta0_rad
    #: ``duration = "2 h"`` (it set ``repetitions``) and ``period = "20 s"``.
    duration_s: float | None = None
    period_s: float | None = None
    #: The battery's state of charge at the start (``None``: full).
    battery_soc_start: float | None = None
    #: Where the task starts when not where the file says (``plan --from LOG``).
    start_state: StartState | None = None

    def start(self) -> StartState:
        """The device at the task's start: ``--from``'s state, else the file's."""
        if self.start_state is not None:
            return self.start_state
        return task_state(self.battery_soc_start, self.tank_start_bar)

    def session_facts(self) -> ModelParams:
        """The planned session's facts on default physics: its load and ``theta0``."""
        return ModelParams(load_kg=self.load_kg, theta0_rad=self.theta0_rad)

    @property
    def cycle_s(self) -> float:
        return sum(s.duration_s for s in self.steps)

    @property
    def idle_s(self) -> float:
        """The device's idle time after each cycle, up to the next period."""
        return 0.0 if self.period_s is None else max(self.period_s - self.cycle_s, 0.0)

    def to_dict(self) -> dict:
        return {"path": self.path, "name": self.name, "load_kg": self.load_kg,
                "start_deg": math.degrees(self.start_rad),
                "theta0_deg": math.degrees(self.theta0_rad),
                "cycle": [s.text for s in self.steps], "cycle_s": self.cycle_s,
                "repetitions": self.repetitions if self.repetitions is not None
                else "until empty", "duration_s": self.duration_s, "period_s": self.period_s,
                "idle_s": self.idle_s, "battery_soc_start": self.battery_soc_start,
                "tank_start_bar": self.tank_start_bar}


def parse_step(text: str, current_rad: float, where: str, path: Path) -> TaskStep:
    """One step string (see the module docstring) into a :class:`TaskStep`."""
    if not isinstance(text, str):
        raise ConfigError(f"{where} must be a string such as 'hold for 5 s', got {text!r}",
                          path)
    s = " ".join(text.strip().split())
    m = _MOVE_RE.match(s)
    if m:
        verb, a, aunit, t, tunit = m.groups()
        angle = float(a) if aunit.lower() == "rad" else math.radians(float(a))
        duration = seconds(float(t), tunit)
        deg = math.degrees(angle)
        lo, hi = WORKING_RANGE_DEG
        if not (lo - 1e-9 <= deg <= hi + 1e-9):
            raise ConfigError(f"{where} '{text}': {deg:g}° is outside the working range "
                              f"{lo:g}°–{hi:g}°; pick a target inside it", path)
        check_time(duration, "step_s", f"{where} '{text}'", path)
        verb = verb.lower()
        if verb == "move":
            verb = "lift" if angle > current_rad else "lower"
        elif verb == "lift" and angle <= current_rad + 1e-12:
            raise ConfigError(f"{where} '{text}': a lift must go up, but the arm is at "
                              f"{math.degrees(current_rad):g}°; write 'lower to' or "
                              "'move to'", path)
        elif verb == "lower" and angle >= current_rad - 1e-12:
            raise ConfigError(f"{where} '{text}': a lower must go down, but the arm is at "
                              f"{math.degrees(current_rad):g}°; write 'lift to' or "
                              "'move to'", path)
        return TaskStep(s, verb, duration, angle)
    m = _HOLD_RE.match(s)
    if m:
        verb, t, tunit = m.groups()
        duration = seconds(float(t), tunit)
        check_time(duration, "step_s", f"{where} '{text}'", path)
        return TaskStep(s, verb.lower(), duration)
    if re.search(r"(^|\s)-\d", s) and re.match(r"^(lift|lower|move|hold|rest)\b", s, re.I):
        raise ConfigError(f"{where} '{text}': a duration or angle is negative; durations "
                          "must be positive", path)
    raise ConfigError(f"{where} '{text}': unknown step; a step is one of "
                      f"{', '.join(STEP_FORMS)}", path)


@overload
def _number(doc: dict, key: str, path: Path, default: float) -> float: ...
@overload
def _number(doc: dict, key: str, path: Path, default: None = None) -> float | None: ...


def _number(doc: dict, key: str, path: Path, default: float | None = None) -> float | None:
    if key not in doc:
        return default
    v = doc[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        unit = key.rsplit("_", 1)[-1]
        raise ConfigError(f"{key} must be a number (in {unit}), got {v!r}; the unit is in "
                          "the key's name", path)
    return float(v)


def load_task(path: str | Path) -> Task:
    """Read and check a task file; every problem is one :class:`ConfigError` line."""
    path = Path(path)
    doc = read_toml(path, "task")
    for key in doc:
        if key not in TASK_KEYS:
            raise ConfigError(f"unknown key '{key}'; a task file has: {', '.join(TASK_KEYS)}",
                              path)
    load = _number(doc, "load_kg", path)
    if load is None:
        raise ConfigError("missing load_kg; set the load the arm carries, in kg "
                          "(load_kg = 0 for none)", path)
    if not (0 <= load <= MAX_LOAD_KG):
        raise ConfigError(f"load_kg must be from 0 to {MAX_LOAD_KG:g} kg, got {load:g}", path)
    theta0_deg = _number(doc, "theta0_deg", path, math.degrees(ModelParams().theta0_rad))
    if not (-90.0 <= theta0_deg <= 180.0):
        raise ConfigError(f"theta0_deg must be an angle from -90° to 180°, got {theta0_deg:g}",
                          path)
    start_deg = _number(doc, "start_deg", path, 20.0)
    lo, hi = WORKING_RANGE_DEG
    if not (lo <= start_deg <= hi):
        raise ConfigError(f"start_deg {start_deg:g}° is outside the working range "
                          f"{lo:g}°–{hi:g}°", path)
    cycle = doc.get("cycle")
    if not isinstance(cycle, list) or not cycle:
        raise ConfigError("cycle must be a list of steps such as "
                          "[\"lift to 70 deg in 1.5 s\", \"hold for 5 s\"]", path)
    current = math.radians(start_deg)
    steps = []
    for i, text in enumerate(cycle):
        st = parse_step(text, current, f"cycle[{i}]", path)
        if st.angle_rad is not None:
            current = st.angle_rad
        steps.append(st)
    if abs(current - math.radians(start_deg)) > 1e-9:
        raise ConfigError(f"the cycle ends at {math.degrees(current):g}° but starts at "
                          f"{start_deg:g}°; end it where it starts so that it can repeat",
                          path)
    schedule = parse_schedule(doc, sum(st.duration_s for st in steps), path)
    soc = parse_soc(doc, path)
    ms_raw = doc.get("min_supply_bar", "auto")
    if ms_raw == "auto":
        ms = None
    else:
        ms = _number(doc, "min_supply_bar", path)
        assert ms is not None  # the key is there (it is not "auto")
        if ms < 0:
            raise ConfigError(f"min_supply_bar must be >= 0 or \"auto\", got {ms:g}", path)
    tank = _number(doc, "tank_start_bar", path)
    if tank is not None and not DEVICE_RANGES["tank_start_pressure_bar"].holds(tank):
        raise ConfigError(f"tank_start_bar = {tank:g} is outside its physical range "
                          f"{DEVICE_RANGES['tank_start_pressure_bar']} (gauge)", path)
    if tank is not None and ms is not None and tank <= ms:
        raise ConfigError(f"tank_start_bar {tank:g} bar is below the minimum supply pressure "
                          f"min_supply_bar {ms:g} bar: no air is usable; raise tank_start_bar",
                          path)
    settings: dict[str, dict] = {}
    ctrl = doc.get("controller", {})
    if not isinstance(ctrl, dict):
        raise ConfigError("[controller] must hold one table per controller, e.g. "
                          "[controller.suboptimal]", path)
    for name, table in ctrl.items():
        if name not in CONTROLLERS or not isinstance(table, dict):
            raise ConfigError(f"[controller.{name}]: unknown controller; use one of "
                              f"{', '.join(CONTROLLERS)}", path)
        try:
            controller_params(name, table)
        except UsageError as exc:
            raise ConfigError(f"[controller.{name}]: {exc.message}", path) from None
        settings[name] = dict(table)
    name = doc.get("name", path.stem)
    return Task(path=str(path), name=str(name), load_kg=load, start_rad=math.radians(start_deg),
                theta0_rad=math.radians(theta0_deg),
                steps=steps, repetitions=schedule.repetitions, min_supply_bar=ms,
                tank_start_bar=tank, controller_settings=settings,
                duration_s=schedule.duration_s, period_s=schedule.period_s,
                battery_soc_start=soc)


def plan_uncertainty(params: DeviceParams | None) -> dict[str, float]:
    """Standard deviations of ``params`` that a plan samples (may be empty)."""
    if params is None:
        return {}
    out = {}
    for k, v in params.std.items():
        if k not in UNCERTAIN:
            raise ConfigError(f"[uncertainty] has unknown key '{k}'; it takes the standard "
                              f"deviations of {', '.join(UNCERTAIN)}", params.source)
        if not (math.isfinite(v) and v >= 0):
            raise ConfigError(f"[uncertainty] {k} must be a finite standard deviation >= 0, "
                              f"got {v!r}", params.source)
        if v > 0:
            out[k] = float(v)
    return out


# -- simulation ----------------------------------------------------------------------
@dataclass
class CycleResult:
    """One simulated cycle: energy by actuator and by phase, tracking, pressures."""

    totals: EnergyTotals
    phases: dict[str, EnergyTotals]
    tracking_rms_deg: float
    tracking_max_deg: float
    highest_pressure_bar: float
    startup_air_NL: float
    motor_losses_J: float
    #: The battery's power tick by tick over the cycle (the idle's rest at its rate),
    #: the duty the pack's circuit runs; and what it gives, hours to the cut-off per
    #: A·h from the task's start charge (:mod:`exolog.analysis.planstate`).
    duty_W: np.ndarray | None = field(default=None, repr=False, compare=False)
    battery_h_per_Ah: float | None = None
    #: The motor against its rating, the cycle repeated from cold.
    motor_heat: MotorHeat | None = None
    #: "steady" or "chatter" per phase (None: too short to judge).
    chatter: dict[str, str | None] = field(default_factory=dict)

    @property
    def motor_rms_torque_Nm(self) -> float:
        """The largest RMS output torque over the thermal time constant (repeated cycle)."""
        return self.motor_heat.rms_torque_Nm if self.motor_heat else math.nan

    def to_dict(self) -> dict:
        return {**self.totals.to_dict(),
                "phases": {k: v.to_dict() for k, v in self.phases.items()},
                "tracking_rms_deg": self.tracking_rms_deg,
                "tracking_max_deg": self.tracking_max_deg,
                "highest_pressure_bar": self.highest_pressure_bar,
                "startup_air_NL": self.startup_air_NL, "motor_losses_J": self.motor_losses_J,
                "motor_heat": self.motor_heat.to_dict() if self.motor_heat else None}


@dataclass
class _Setup:
    ref_th: np.ndarray
    ref_om: np.ndarray
    phase_of_tick: np.ndarray   # phase name index per tick; -1 warm-up
    first: int                  # first tick of the cycle
    #: The idle time of a period beyond the simulated idle: drawn at the rate of the
    #: simulated idle's last ticks, ``idle_rate_ticks`` of them.
    idle_extra_s: float = 0.0
    idle_rate_ticks: int = 0


PHASE_NAMES = ("lift", "hold", "lower", "rest")
#: The idle time of a period simulated tick by tick; beyond it the device is steady
#: (the arm held at the start angle), so the rest is drawn at the rate of its last
#: ``IDLE_RATE_S``.
IDLE_SIM_S = 20.0
IDLE_RATE_S = 5.0


def _setup(task: Task, ts: float) -> _Setup:
    idle_sim = min(task.idle_s, IDLE_SIM_S)
    steps = [Step("hold", WARMUP_S)] + [s.reference_step() for s in task.steps]
    kinds = [-1] + [PHASE_NAMES.index(s.phase) for s in task.steps]
    if idle_sim > 0:
        steps.append(Step("hold", idle_sim))
        kinds.append(PHASE_NAMES.index("rest"))
    th, om, idx = profile(task.start_rad, steps, ts)
    # the profile ends with one sample at the end angle; drop it so the cycle is
    # exactly its duration
    th, om, idx = th[:-1], om[:-1], idx[:-1]
    phase = np.array(kinds)[np.clip(idx, 0, None)]
    first = int(np.argmax(idx >= 1))
    extra = task.idle_s - idle_sim
    rate_ticks = min(int(round(IDLE_RATE_S / ts)), int(np.sum(idx == len(steps) - 1))) \
        if extra > 0 else 0
    return _Setup(np.ascontiguousarray(th), np.ascontiguousarray(om), phase, first,
                  extra, rate_ticks)


def _extended(t: EnergyTotals, tail: EnergyTotals, extra_s: float) -> EnergyTotals:
    """``t`` plus ``extra_s`` more at the rate of ``tail``."""
    k = extra_s / tail.duration_s
    return EnergyTotals(
        t.duration_s + extra_s, (t.air_NL[0] + k * tail.air_NL[0], t.air_NL[1] + k * tail.air_NL[1]),
        (t.exergy_J[0] + k * tail.exergy_J[0], t.exergy_J[1] + k * tail.exergy_J[1]),
        t.motor_electrical_J + k * tail.motor_electrical_J,
        t.motor_mechanical_J + k * tail.motor_mechanical_J,
        t.valves_electrical_J + k * tail.valves_electrical_J,
        t.electronics_electrical_J + k * tail.electronics_electrical_J)


def cycle_energy(tr: Trajectory, setup: _Setup, d: DeviceSettings) -> CycleResult:
    """Energy over the cycle part of a simulated run (the warm-up left out)."""
    p = tr.params
    assert p is not None  # closed_loop records the plant it simulated
    ts = p.sample_time_s
    a = setup.first
    air = trajectory_air_ticks_NL(tr, d)
    mt = motor_model_ticks(tr.motor_torque_Nm, tr.motor_work_J, ts, d)
    valves = d.valve_power_W * ts * (tr.u[:, :2] > 0.0).sum(axis=1)
    exergy_per_NL = d.exergy_J_per_kg * float(air_mass_kg(1.0, d)) / float(
        normal_litres(air_mass_kg(1.0, d), d))

    def tot(mask: np.ndarray | slice) -> EnergyTotals:
        aa = air[mask]
        nl = (float(aa[:, 0].sum()), float(aa[:, 1].sum()))
        k = len(aa)
        return EnergyTotals(k * ts, nl, (nl[0] * exergy_per_NL, nl[1] * exergy_per_NL),
                            float(mt.electrical_J[mask].sum()),
                            float(mt.mechanical_J[mask].sum()),
                            float(valves[mask].sum()), d.board_power_W * ts * k)

    cyc = slice(a, None)
    phases = {name: tot(setup.phase_of_tick == i) for i, name in enumerate(PHASE_NAMES)
              if np.any(setup.phase_of_tick == i)}
    totals = tot(cyc)
    duty = (mt.electrical_J[cyc] + valves[cyc]) / ts + d.board_power_W
    if setup.idle_extra_s > 0 and setup.idle_rate_ticks > 0:
        tail = tot(slice(len(air) - setup.idle_rate_ticks, None))
        totals = _extended(totals, tail, setup.idle_extra_s)
        phases["rest"] = _extended(phases["rest"], tail, setup.idle_extra_s)
        duty = np.concatenate([duty, np.full(int(round(setup.idle_extra_s / ts)),
                                             tail.battery_J / tail.duration_s)])
    err = np.degrees(tr.theta_rad[a:] - setup.ref_th[a:])
    return CycleResult(
        totals=totals, phases=phases,
        tracking_rms_deg=float(np.sqrt(np.mean(err**2))),
        tracking_max_deg=float(np.max(np.abs(err))),
        highest_pressure_bar=float(np.max(tr.p_bar[a:])),
        startup_air_NL=float(air[:a].sum()),
        motor_losses_J=float((mt.copper_J + mt.drive_J + mt.braking_J)[cyc].sum()),
        duty_W=np.ascontiguousarray(duty, dtype=np.float64),
        motor_heat=motor_heat(tr.motor_torque_Nm[a:], ts, d),
        chatter=phase_chatter(tr.u, setup.phase_of_tick, PHASE_NAMES, p))


def simulate_cycle(p: ModelParams, controller: str, setup: _Setup, d: DeviceSettings,
                   settings: dict | None = None,
                   controller_model: ModelParams | None = None) -> CycleResult:
    """Simulate warm-up and one cycle of plant ``p`` under ``controller``."""
    return cycle_energy(simulate_trajectory(p, controller, setup, d, settings,
                                            controller_model), setup, d)


def simulate_trajectory(p: ModelParams, controller: str, setup: _Setup, d: DeviceSettings,
                        settings: dict | None = None,
                        controller_model: ModelParams | None = None) -> Trajectory:
    """The closed loop of :func:`simulate_cycle`, warm-up included: the device's valves
    (their dead band) and prices (the ``suboptimal`` law's weights) in the loop."""
    return closed_loop(p, controller, setup.ref_th, setup.ref_om, settings=settings,
                       substeps=PLANT_SUBSTEPS, sensors=PLAN_SENSORS,
                       controller_model=controller_model or nominal_model(p), device=d)


def sample_params(p: ModelParams, stds: dict[str, float], n: int,
                  rng: np.random.Generator) -> list[ModelParams]:
    """``n`` independent normal draws around ``p``, cut at the physical bounds."""
    base = {"inertia_kgm2": p.J_kgm2, "gravity_moment_Nm": p.gravity_torque_max_Nm}
    draws = {}
    for name, std in stds.items():
        mean = base.get(name, getattr(p, name, None))
        assert mean is not None  # every uncertain name is a model parameter
        # Cut at the physical range too: a wide std must not draw an impossible device,
        # and an inertia under a tenth of the nominal one makes a stiff arm the
        # simulation cannot follow (it diverges; a std that wide says "unidentified").
        low, top = UNCERTAIN[name], UNCERTAIN_MAX.get(name, math.inf)
        if name in MODEL_RANGES:
            low, top = max(low, MODEL_RANGES[name].lo), min(top, MODEL_RANGES[name].hi)
        if name == "inertia_kgm2":
            low = max(low, 0.1 * float(mean))
        draws[name] = np.clip(rng.normal(float(mean), std, n), low, top)
    return [p.replace(**{k: float(v[i]) for k, v in draws.items()}) for i in range(n)]


# -- the report ----------------------------------------------------------------------
@dataclass
class ControllerPlan:
    """The task under one controller."""

    controller: str
    cycle: CycleResult
    autonomy: Autonomy
    task_cycles: int | None
    task_battery_J: float | None
    task_air_NL: float | None
    task_h: float | None
    samples: int = 0
    percentiles: dict[str, dict[str, float]] = field(default_factory=dict)
    #: Each parameter sample's cycle with its minimum supply (for the sizing).
    sample_cycles: list[tuple[CycleResult, float, str]] = field(default_factory=list,
                                                                repr=False)
    sizing: Any = None

    def to_dict(self) -> dict:
        return {"controller": self.controller, "energy_per_cycle": self.cycle.to_dict(),
                "autonomy": self.autonomy.to_dict(),
                "chatter": self.cycle.chatter,
                "motor_rms_torque_Nm": self.cycle.motor_rms_torque_Nm,
                "task": {"cycles": self.task_cycles, "battery_J": self.task_battery_J,
                         "air_NL": self.task_air_NL, "duration_h": self.task_h},
                "samples": self.samples, "percentiles": self.percentiles,
                **({"sizing": self.sizing.to_dict()} if self.sizing is not None else {})}


@dataclass
class PlanReport:
    """Everything ``exolog plan`` reports."""

    task: Task
    resolved: Resolved
    runs: list[ControllerPlan]
    uncertainty: dict[str, float]
    warnings: list[str]
    start: StartState | None = None
    device: DeviceSettings | None = None

    @property
    def params(self) -> ModelParams:
        """The model the task was simulated with (the task's load, the device's physics)."""
        return self.resolved.model

    def to_dict(self) -> dict:
        first = self.runs[0]
        return {"task": self.task.to_dict(),
                "controller": first.controller,
                "energy_per_cycle": first.cycle.to_dict(),
                "operating_h": first.autonomy.operating_h,
                "limiting": first.autonomy.limiting,
                "cycles": first.autonomy.cycles,
                "chatter": first.cycle.chatter,
                "motor_rms_torque_Nm": first.cycle.motor_rms_torque_Nm,
                "percentiles": first.percentiles,
                "controllers": {r.controller: r.to_dict() for r in self.runs},
                "uncertainty": self.uncertainty,
                "inertia_kgm2": self.params.J_kgm2,
                "warnings": self.warnings,
                **({"sizing": first.sizing.to_dict()} if first.sizing is not None else {}),
                **({"start": self.start.to_dict(self.device)} if self.start is not None
                   else {}),
                **self.resolved.to_dict()}


def _metrics(c: CycleResult, a: Autonomy) -> dict[str, float]:
    t = c.totals
    return {"muscle1_air_NL": t.air_NL[0], "muscle2_air_NL": t.air_NL[1],
            "motor_electrical_J": t.motor_electrical_J, "battery_J": t.battery_J,
            "tracking_rms_deg": c.tracking_rms_deg,
            "battery_h": a.battery_h,
            "air_h": a.air_h if a.air_h is not None else math.inf,
            "motor_rms_torque_Nm": c.motor_rms_torque_Nm,
            "operating_h": a.operating_h,
            "cycles": float(a.cycles) if a.cycles is not None else math.inf}


#: The limits :func:`autonomy` ranks besides the battery: (name, hours field, cycles
#: field) of :class:`Autonomy`; a field it does not have is no limit.
OTHER_LIMITS = (("air", "air_h", "cycles_air"),
                ("motor heat", "motor_heat_h", "cycles_motor_heat"))


def _circuit_battery(a: Autonomy, d: DeviceSettings, c: CycleResult) -> None:
    """``a`` with the battery of the pack's circuit: hours to the cut-off, not V·A·h."""
    assert c.battery_h_per_Ah is not None  # the caller checks
    a.battery_h = d.battery_capacity_Ah * c.battery_h_per_Ah
    a.battery_usable_J = a.battery_h * 3600.0 * a.battery_W
    a.cycles_battery = a.battery_usable_J / c.totals.battery_J if c.totals.battery_J > 0 \
        else math.inf
    cands, fits = {"battery": a.battery_h}, [a.cycles_battery]
    for name, hours, cycles in OTHER_LIMITS:
        if getattr(a, hours, None) is not None:
            cands[name] = getattr(a, hours)
        if getattr(a, cycles, None) is not None:
            fits.append(getattr(a, cycles))
    a.limiting = min(cands, key=lambda k: cands[k])
    a.operating_h = cands[a.limiting]
    if math.isinf(a.operating_h):
        a.limiting = "none"
    fit = min(fits)
    a.cycles = None if math.isinf(fit) else int(math.floor(fit))


def _project(d: DeviceSettings, task: Task, c: CycleResult,
             min_supply: float, src: str) -> Autonomy:
    cyc_s = c.totals.duration_s
    # a tank that leaks (a state from a log) loses air through every cycle
    cyc_NL = c.totals.air_total_NL + task.start().leak_NL_per_min * cyc_s / 60.0
    a = autonomy(d, c.totals.battery_J / cyc_s, cyc_NL / cyc_s,
                 min_supply, src, (cyc_s, c.totals.battery_J, cyc_NL),
                 heat=c.motor_heat)
    if c.battery_h_per_Ah is not None:
        _circuit_battery(a, d, c)
    # the start-up fill comes out of the tanks once, before the first cycle
    if a.cycles_air is not None and math.isfinite(a.cycles_air) and cyc_NL > 0:
        a.cycles_air = max(a.air_usable_NL - c.startup_air_NL, 0.0) / cyc_NL
        heat = math.inf if a.cycles_motor_heat is None else a.cycles_motor_heat
        assert a.cycles_battery is not None  # autonomy() sets it with the cycle
        a.cycles = int(math.floor(min(a.cycles_battery, a.cycles_air, heat)))
    return a


def _percentiles(plan: ControllerPlan, rows: list[dict[str, float]]) -> None:
    """``plan``'s samples and the percentiles of each metric over ``rows``."""
    plan.samples = len(rows)
    for key in rows[0]:
        vals = np.array([r[key] for r in rows], dtype=np.float64)
        pct = percentiles(vals, PERCENTILES)  # motor heat may never be reached: inf
        plan.percentiles[key] = {f"p{q}": float(v) for q, v in zip(PERCENTILES, pct)}


def run_plan(task: Task, params: DeviceParams | None = None,
             device: DeviceSettings | None = None, controller: str = "suboptimal",
             samples: int = 200, progress: Callable[[int, int], None] | None = None,
             seed: int = 0, shift_h: float | None = None) -> PlanReport:
    """Simulate a planned task and project its operating time (module docstring).

    Parameters
    ----------
    task : the task, from :func:`load_task`; its load is the session fact.
    params : the device's physics, with standard deviations for the interval.
    device : device settings (default: the default device).
    controller : ``suboptimal``, ``suboptimal-paper``, ``pdg`` or ``all``.
    samples : parameter samples for the percentiles (used with ``[uncertainty]``).
    progress : called as ``progress(done, total)`` over the samples.
    seed : random seed of the samples.
    shift_h : size the battery and the tanks to last this many hours at P10
        (:mod:`exolog.analysis.sizing`); ``None``: no sizing.
    """
    names = ["suboptimal", "suboptimal-paper", "pdg"] if controller == "all" else [controller]
    for nm in names:
        if nm not in CONTROLLERS:
            raise UsageError(f"unknown controller '{nm}'; choose one of: "
                             f"{', '.join(CONTROLLERS)}, all")
    if not (1 <= samples <= MAX_SAMPLES):
        raise UsageError(f"--samples must be a whole number from 1 to {MAX_SAMPLES}, "
                         f"got {samples}")
    d = device if device is not None else DeviceSettings()
    st = task.start()
    if st.tank_bar is not None:
        d = d.replace(tank_start_pressure_bar=st.tank_bar)
    pack = st.model(d)
    resolved = resolve_model(task.session_facts(), params, d, where=task.path)
    p = resolved.model
    stds = plan_uncertainty(params)
    check_sample_time(task.steps, p.sample_time_s, task.path)
    setup = _setup(task, p.sample_time_s)
    warnings: list[str] = list(resolved.warnings)
    runs = []
    n_s = samples if stds else 0
    total = n_s * len(names)
    done = 0
    rng = np.random.default_rng(seed)
    draws = sample_params(p, stds, n_s, rng) if n_s else []
    # the start's own spread (a state read from a log) is drawn with the parameters,
    # or alone on the nominal cycle when the parameters have none
    starts = draw_starts(st, pack, n_s or (samples if st.uncertain else 0),
                         np.random.default_rng(seed + 1))
    for nm in names:
        settings = task.controller_settings.get(nm)
        c = simulate_cycle(p, nm, setup, d, settings)
        assert c.duty_W is not None  # a simulated cycle keeps its ticks
        c.battery_h_per_Ah = battery_h_per_Ah(c.duty_W, p.sample_time_s, st.soc, pack)
        ms, src = resolve_min_supply(d, c.highest_pressure_bar, task.min_supply_bar)
        if ms >= d.tank_start_pressure_bar and task.start_state is not None:
            # a session may well end with its tank spent: no air left, not an error
            warnings.append(f"{st.source}: the tank ends at {d.tank_start_pressure_bar:.2f} "
                            f"bar, not above the {ms:.2f} bar the task needs under {nm}: "
                            "no air is left")
            ms = d.tank_start_pressure_bar - 1e-6
        if ms >= d.tank_start_pressure_bar:
            raise ConfigError(f"the tank pressure ({d.tank_start_pressure_bar:g} bar) is below "
                              f"the minimum supply pressure ({ms:g} bar, {src}) that the task "
                              f"needs under {nm}; raise the tank pressure", task.path)
        a = _project(d, task, c, ms, src)
        if c.tracking_max_deg > 5.0:
            warnings.append(f"{task.path}: under {nm} the arm misses the task by up to "
                            f"{c.tracking_max_deg:.1f}° (RMS {c.tracking_rms_deg:.1f}°); its "
                            "energy is for a task it does not do")
        fit = a.cycles
        if task.repetitions is None:
            reps = fit
        else:
            reps = task.repetitions
            if fit is not None and reps > fit:
                warnings.append(f"{task.path}: {reps} cycles asked under {nm}, but only {fit} "
                                f"fit: the {a.limiting} runs out first")
        plan = ControllerPlan(
            controller=nm, cycle=c, autonomy=a, task_cycles=reps,
            task_battery_J=None if reps is None else reps * c.totals.battery_J,
            task_air_NL=None if reps is None else reps * c.totals.air_total_NL
            + c.startup_air_NL,
            task_h=None if reps is None else reps * c.totals.duration_s / 3600.0)
        if n_s:
            ctrl_model = nominal_model(p)

            def one(q: ModelParams, start: Any, nm: str = nm, settings: Any = settings,
                    ctrl_model: Any = ctrl_model) -> tuple[CycleResult, float, str]:
                cr = simulate_cycle(q, nm, setup, d, settings, controller_model=ctrl_model)
                assert cr.duty_W is not None  # a simulated cycle keeps its ticks
                cr.battery_h_per_Ah = battery_h_per_Ah(cr.duty_W, q.sample_time_s, start.soc,
                                                       start.model(pack))
                cr.duty_W = None   # a sample keeps its answer, not its ticks
                ms_q, src_q = resolve_min_supply(d, cr.highest_pressure_bar,
                                                 task.min_supply_bar)
                return cr, min(ms_q, d.tank_start_pressure_bar - 1e-6), src_q

            rows = []
            workers = max(1, min(os.cpu_count() or 1, 8))
            with ThreadPoolExecutor(max_workers=workers) as pool:
                for out in pool.map(one, draws, starts, chunksize=16):
                    plan.sample_cycles.append(out)
                    rows.append(_metrics(out[0], _project(d, task, *out)))
                    done += 1
                    if progress is not None and (done % 50 == 0 or done == total):
                        progress(done, total)
            _percentiles(plan, rows)
        elif starts:
            plan.sample_cycles = [(cs, ms, src) for cs in
                                  state_samples(c, p.sample_time_s, starts, pack)]
            _percentiles(plan, [_metrics(cs, _project(d, task, cs, ms, src))
                                for cs, _, _ in plan.sample_cycles])
        runs.append(plan)
    if p.pressure_time_constant_s == 0.0:
        warnings.append("the model has no valve lag (pressure_time_constant_s = 0): every step "
                        "of the force command is drawn as air, an upper bound (4× the air of "
                        "a 30 ms lag on the lift task); pass --params with an identified lag")
    if not stds and params is not None:
        warnings.append(f"{params.source or 'the parameters'}: no [uncertainty] table; no "
                        "interval (one run at the given parameters)"
                        + ("; the interval is the start state's alone" if starts else ""))
    if shift_h is not None:
        from .sizing import size_for_shift

        for run in runs:
            run.sizing = size_for_shift(run, task, d, shift_h, _project)
            if run.sizing.note:
                warnings.append(f"{task.path}: under {run.controller}: {run.sizing.note}")
    warnings += list(st.notes)
    return PlanReport(task=task, resolved=resolved, runs=runs, uncertainty=stds,
                      warnings=warnings, start=st, device=d)


# -- text ----------------------------------------------------------------------------
def _h(x: float | None) -> str:
    if x is None:
        return "—"
    if math.isinf(x):
        return "unlimited"
    return f"{x:.2f} h"


def format_plan(r: PlanReport) -> str:
    """The report ``exolog plan`` prints."""
    t = r.task
    reps = t.repetitions if t.repetitions is not None else "until empty"
    every = f", one every {t.period_s:g} s" if t.period_s is not None else ""
    lines = [f"{t.path}: {t.name}, {t.load_kg:g} kg, cycle {t.cycle_s:g} s × {reps}{every}",
             "  " + " → ".join(s.text for s in t.steps),
             f"  model J = {r.params.J_kgm2:.4f} kg·m², ts = {r.params.sample_time_s * 1e3:g} ms"]
    st = r.start
    if st is not None and (st.source != "task file" or st.soc < 1.0 or st.tank_bar is not None):
        assert r.device is not None  # run_plan sets it
        tank = st.tank_bar if st.tank_bar is not None else r.device.tank_start_pressure_bar
        lines.append(f"  start ({st.source}): charge {100 * st.soc:.0f}"
                     f"{f' ± {100 * st.soc_std:.0f}' if st.soc_std else ''} %, tank "
                     f"{tank:.2f} bar, leak {st.leak_NL_per_min:.2f} NL/min")
    lines.append("")
    head = (f"{'per cycle':<18} {'M1 NL':>8} {'M2 NL':>8} {'motor J':>9} {'valves J':>9} "
            f"{'board J':>8} {'batt. J':>9} {'RMS °':>7} {'max °':>7}")
    lines += [head, "-" * len(head)]
    for run in r.runs:
        c = run.cycle.totals
        lines.append(f"{run.controller:<18} {c.air_NL[0]:8.3f} {c.air_NL[1]:8.3f} "
                     f"{c.motor_electrical_J:9.2f} {c.valves_electrical_J:9.2f} "
                     f"{c.electronics_electrical_J:8.2f} {c.battery_J:9.2f} "
                     f"{run.cycle.tracking_rms_deg:7.2f} {run.cycle.tracking_max_deg:7.2f}")
    lines.append("")
    head = (f"{'autonomy':<18} {'battery':>10} {'air':>10} {'motor heat':>10} "
            f"{'operating':>10} {'limit':>10} {'cycles':>8}")
    lines += [head, "-" * len(head)]
    for run in r.runs:
        a = run.autonomy
        lines.append(f"{run.controller:<18} {_h(a.battery_h):>10} {_h(a.air_h):>10} "
                     f"{_h(a.motor_heat_h):>10} {_h(a.operating_h):>10} {a.limiting:>10} "
                     f"{a.cycles if a.cycles is not None else '—':>8}")
    a0 = r.runs[0].autonomy
    lines.append(f"min supply {a0.min_supply_bar:.2f} bar ({a0.min_supply_source}); "
                 f"usable air {a0.air_usable_NL:.1f} NL, battery {a0.battery_usable_J / 3600:.1f} Wh")
    for run in r.runs:
        if run.task_cycles is not None:
            assert run.task_battery_J is not None  # set with the task's cycles
            lines.append(f"task under {run.controller}: {run.task_cycles} cycles, "
                         f"{run.task_h:.2f} h, {run.task_battery_J / 3600:.2f} Wh, "
                         f"{run.task_air_NL:.2f} NL (start-up fill "
                         f"{run.cycle.startup_air_NL:.3f} NL included)")
    lines.append("")
    head = f"{'motor, chatter':<18} {'RMS N·m':>8}  " + " ".join(
        f"{ph:>8}" for ph in PHASE_NAMES)
    lines += [head, "-" * len(head)]
    for run in r.runs:
        cr = run.cycle
        lines.append(f"{run.controller:<18} {cr.motor_rms_torque_Nm:8.2f}  " + " ".join(
            f"{cr.chatter.get(ph) or '—':>8}" for ph in PHASE_NAMES))
    d = r.resolved.device
    if d is not None:
        lines.append(f"motor RMS: the largest over its {d.motor_thermal_time_constant_s:g} s "
                     f"thermal time constant, the cycle repeated; rating "
                     f"{d.motor_continuous_torque_Nm:g} N·m continuous")
    for run in r.runs:
        z = run.sizing
        if z is not None and z.tank_count is not None and z.battery_capacity_Ah is not None:
            lines.append(f"to last {z.shift_h:g} h at P10 under {run.controller}: "
                         f"{z.battery_capacity_Ah:g} A·h battery, {z.tank_count} tank(s) "
                         f"(operating {_h(z.operating_h_p10)} at P10)")
    for run in r.runs:
        if not run.percentiles:
            continue
        drawn = (f"{run.samples} parameter samples "
                 f"({', '.join(f'{k} ± {v:g}' for k, v in r.uncertainty.items())})"
                 if r.uncertainty else f"{run.samples} draws of the start state")
        lines += ["", f"{run.controller}: {drawn}",
                  f"{'':<22} {'p10':>10} {'p50':>10} {'p90':>10}"]
        for key, q in run.percentiles.items():
            lines.append(f"{key:<22} {q['p10']:10.4g} {q['p50']:10.4g} {q['p90']:10.4g}")
    return "\n".join(lines)
