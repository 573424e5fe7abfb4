"""Named simulation scenarios that write v1 session logs with realistic sensors.

The simulated device is the paper's arm with the default device (`exolog device`); its plant
runs continuously (RK4 at 1 ms, ten steps a tick) while the controller samples at
``ts``, so an identification on these logs meets the same kind of model mismatch
as on a real device. Sensors: a 2000-pulse encoder decoded x4, pressure noise of
0.01 bar through a 12-bit converter, stamp jitter, and at 10 Hz a power topic with
the bus voltage sagging under load, the drive's current and the tank pressure
falling with the air the muscles draw.

Scenarios
---------
``fig3``        The paper's Fig. 3 task at its simulation settings (``ts = 0.05 s``,
                instant muscles): 20° → 70°, hold 5 s, back to 20°.
``lift``        A repeated 5 kg lift on the 10 ms hardware: 20° → 70° in 1.5 s, hold
                5 s, lower in 1.5 s, rest 3 s.
``excitation``  An identification run: 0.2 kg, ``theta0`` at 50° inside the range,
                random moves across it and random force steps added to both
                muscles' commands, so that both muscles work.
``weak``        A weakly excited identification run: unloaded, ``theta0`` at 45°,
                force steps of at most 0.06 bar worth on both muscles.
``joystick``    Tracking a joystick (eq. 1) pushed by a simulated user, 2 kg.
``drain``       Motor-heavy: the motor alone lifts 5 kg 20° → 90° in 0.8 s and back,
                over and over (2.2 s a cycle, drive peaks of about 3.5 A); with
                ``to_cutoff`` the run goes on past the log until the battery's cut-off,
                the truth of the time left.
``axis``        A motor-only axis at 1 kHz, horizontal (no gravity): a torque offset,
                Coulomb and viscous friction, no muscles (no ``/exo/muscles``); random
                moves under PD control with random torque steps added to the motor.
``pulley``      The excitation run on a pulley joint: the muscles pull over pulleys of
                30 and 35 mm radius at every angle (no theta0 gate), the random force
                steps on both making them co-contract; the log's geometry records it.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .controllers import (SUBOPTIMAL_ABSOLUTE, JoystickParams, joystick_reference,
                          nominal_model)
from .air import trajectory_air_mass_kg
from .device import DeviceSettings, motor_electrical_power_W, normal_litres
from ..errors import UsageError
from ..io.logformat import Geometry, JointRecord, SessionInfo
from ..io.writer import Stream, write_log
from .params import ModelParams
from .reference import hold, move, profile
from .simulate import SensorModel, Trajectory, closed_loop

#: Start of every simulated session: 2026-01-05 09:00:00 UTC, so logs are reproducible.
START_NS = 1_767_603_600_000_000_000
PLANT_SUBSTEPS = 10
JITTER_STD_S = 0.0003
JITTER_MAX_S = 0.002


@dataclass(frozen=True)
class Scenario:
    """A named scenario: the true plant, the controller and the reference."""

    name: str
    description: str
    truth: ModelParams
    controller: str
    reference: Callable[[ModelParams, np.random.Generator, float | None], tuple]
    settings: dict = field(default_factory=dict)
    default_duration_s: float | None = None
    excitation: Callable[[ModelParams, np.random.Generator, int], np.ndarray] | None = None
    #: Whether the session has muscles (False: no /exo/muscles topic, zero commands).
    muscles: bool = True


# True plant of the simulated hardware: the paper's arm, muscles a little off their
# nominal gain (wear), a 30 ms valve lag, more joint friction than the paper's, and
# theta0 below the 20° rest so that M1 works over the whole range (an arm resting
# exactly at theta0 would switch its muscle on and off).
HARDWARE_TRUTH = ModelParams(
    muscle1_gain_N_per_bar=470.0, muscle2_gain_N_per_bar=520.0,
    pressure_time_constant_s=0.03, viscous_friction_Nms=0.05, coulomb_friction_Nm=0.0,
    theta0_rad=math.radians(15.0),
)


def _fig3_reference(p: ModelParams, rng: np.random.Generator, duration_s: float | None):
    steps = [hold(1.0), move(70, 2.0), hold(5.0), move(20, 2.0), hold(2.0)]
    th, om, _ = profile(math.radians(20), steps, p.sample_time_s)
    return th, om


def _lift_reference(p: ModelParams, rng: np.random.Generator, duration_s: float | None):
    cycle = [move(70, 1.5), hold(5.0), move(20, 1.5), hold(3.0)]
    reps = max(1, int(round(((duration_s or 45.0) - 1.0) / 11.0)))
    th, om, _ = profile(math.radians(20), [hold(1.0)] + cycle * reps, p.sample_time_s)
    return th, om


def _drain_reference(p: ModelParams, rng: np.random.Generator, duration_s: float | None):
    cycle = [move(90, 0.8), hold(0.3), move(20, 0.8), hold(0.3)]
    reps = max(1, int(round(((duration_s or 120.0) - 1.0) / 2.2)))
    # one cycle, repeated (a profile of thousands of steps is slow to build)
    th, om, _ = profile(math.radians(20), [hold(1.0)] + cycle, p.sample_time_s)
    head = int(round(1.0 / p.sample_time_s))
    return (np.concatenate([th[:head], np.tile(th[head:-1], reps), th[-1:]]),
            np.concatenate([om[:head], np.tile(om[head:-1], reps), om[-1:]]))


def _excitation_reference(p: ModelParams, rng: np.random.Generator,
                          duration_s: float | None):
    total = duration_s or 60.0
    steps = [hold(0.5)]
    t = 0.5
    while t < total - 0.5:
        target = rng.uniform(25.0, 85.0)
        dur = rng.uniform(0.35, 1.0)
        steps.append(move(target, dur))
        steps.append(hold(rng.uniform(0.05, 0.4)))
        t += dur + steps[-1].duration_s
    th, om, _ = profile(math.radians(50), steps, p.sample_time_s)
    n = int(round(total / p.sample_time_s)) + 1
    return th[:n], om[:n]


def _muscle_excitation(p: ModelParams, rng: np.random.Generator, n: int) -> np.ndarray:
    """Random force steps on both muscles (0 to 0.6 bar worth, held 0.15–0.6 s).

    Added to the controller's output as an identification experiment does, so that
    both muscles work hard and independently of the motion; the motor's feedback
    takes up the extra torque.
    """
    u = np.zeros((n, 3))
    for i in range(2):
        k = 0
        while k < n:
            length = int(rng.uniform(0.15, 0.6) / p.sample_time_s)
            u[k:k + length, i] = rng.uniform(0.0, 0.6) * p.muscle_nominal_gain_N_per_bar
            k += length
    return u


def _weak_muscle_excitation(p: ModelParams, rng: np.random.Generator, n: int) -> np.ndarray:
    """Random force steps on both muscles at low pressure (0 to 0.06 bar worth, against
    0.01 bar of sensor noise)."""
    return _muscle_excitation(p, rng, n) * 0.1


def _motor_excitation(p: ModelParams, rng: np.random.Generator, n: int) -> np.ndarray:
    """Random torque steps on the motor (±1.5 N·m, held 0.05–0.3 s), none on the muscles."""
    u = np.zeros((n, 3))
    k = 0
    while k < n:
        length = max(1, int(rng.uniform(0.05, 0.3) / p.sample_time_s))
        u[k:k + length, 2] = rng.uniform(-1.5, 1.5)
        k += length
    return u


# A horizontal motor-driven axis at 1 kHz: no muscles, no gravity, an offset of 15 %
# of the Coulomb friction (a real linear axis of that kind, docs/real-logs.md).
AXIS_TRUTH = HARDWARE_TRUTH.replace(
    sample_time_s=0.001, load_kg=0.5, gravity_moment_Nm=0.0, muscle1_gain_N_per_bar=0.0,
    muscle2_gain_N_per_bar=0.0, pressure_time_constant_s=0.0, viscous_friction_Nms=0.05,
    coulomb_friction_Nm=0.2, torque_offset_Nm=0.03)


# An antagonistic pair over pulleys (unequal radii, so that a mix-up of the two shows),
# otherwise the excitation run's plant.
PULLEY_TRUTH = HARDWARE_TRUTH.replace(
    load_kg=0.2, theta0_rad=math.radians(50.0), joint_geometry="pulley",
    muscle1_pulley_radius_m=0.030, muscle2_pulley_radius_m=0.035)


def _joystick_reference(p: ModelParams, rng: np.random.Generator, duration_s: float | None):
    n = int(round((duration_s or 40.0) / p.sample_time_s)) + 1
    jp = JoystickParams()
    # A user pushes and releases the joystick in bouts of a second or two.
    push = np.zeros(n)
    k = int(1.0 / p.sample_time_s)
    sign = 1.0
    while k < n:
        length = int(rng.uniform(0.8, 2.0) / p.sample_time_s)
        push[k:k + length] = sign * rng.uniform(0.3, 0.6)
        k += length + int(rng.uniform(0.5, 1.5) / p.sample_time_s)
        sign = -sign
    kernel = np.ones(15) / 15.0
    joystick = np.convolve(push, kernel, mode="same")
    th, om = joystick_reference(joystick, math.radians(20), p.sample_time_s, jp)
    return th, om, joystick


SCENARIOS: dict[str, Scenario] = {
    s.name: s for s in (
        Scenario("fig3", "the paper's Fig. 3 task at ts = 0.05 s (paper parameters)",
                 ModelParams.paper(), "suboptimal", _fig3_reference),
        Scenario("lift", "repeated 5 kg lift 20°→70° in 1.5 s, hold 5 s, lower, rest 3 s",
                 HARDWARE_TRUTH, "suboptimal", _lift_reference, default_duration_s=45.0),
        Scenario("excitation", "identification run, 0.2 kg, theta0 = 50°, both muscles excited",
                 HARDWARE_TRUTH.replace(load_kg=0.2, theta0_rad=math.radians(50.0)),
                 "suboptimal", _excitation_reference,
                 default_duration_s=60.0, excitation=_muscle_excitation),
        Scenario("weak", "weakly excited identification run: unloaded, theta0 = 45°, both "
                 "muscles at low pressure", HARDWARE_TRUTH.replace(
                     load_kg=0.0, theta0_rad=math.radians(45.0)),
                 "suboptimal", _excitation_reference, default_duration_s=60.0,
                 excitation=_weak_muscle_excitation),
        Scenario("joystick", "tracking a joystick pushed by a user (eq. 1), 2 kg",
                 HARDWARE_TRUTH.replace(load_kg=2.0), "suboptimal", _joystick_reference,
                 default_duration_s=40.0),
        Scenario("drain", "motor-heavy: 5 kg lifted by the motor alone, 20°→90° in 0.8 s and "
                 "back, again and again (with after_log_s or to_cutoff: to the battery's "
                 "cut-off)", HARDWARE_TRUTH, "pdg", _drain_reference,
                 settings={"motor_share": 1.0}, default_duration_s=120.0),
        Scenario("axis", "motor-only horizontal axis at 1 kHz: offset, Coulomb and viscous "
                 "friction, no muscles", AXIS_TRUTH, "pdg", _excitation_reference,
                 settings={"motor_share": 1.0}, default_duration_s=30.0,
                 excitation=_motor_excitation, muscles=False),
        Scenario("pulley", "identification run on a pulley joint (radii 30 and 35 mm, both "
                 "muscles always acting), 0.2 kg, both muscles excited", PULLEY_TRUTH,
                 "suboptimal", _excitation_reference, default_duration_s=60.0,
                 excitation=_muscle_excitation),
    )
}


@dataclass
class SimulatedSession:
    """A simulated session: what is written to the log and what was true."""

    info: SessionInfo
    streams: list[Stream]
    trajectory: Trajectory
    truth: dict[str, Any]
    #: UTC start of the session (ns): where its log's session message is stamped.
    start_ns: int = START_NS


#: The power topic's sensors: bus voltage and drive current noise (one std) and the
#: tank's pressure sensor noise; each 10 Hz sample is the mean over its period.
BUS_NOISE_V = 0.005
CURRENT_NOISE_A = 0.002
TANK_NOISE_BAR = 0.003


@dataclass
class PowerTruth:
    """The battery and the tank tick by tick over a whole simulated run."""

    v_bus: np.ndarray
    i_bus: np.ndarray
    soc: np.ndarray
    p_motor: np.ndarray
    p_valves: np.ndarray
    p_tank: np.ndarray
    air_kg: np.ndarray
    swaps: int


def _battery_and_tank(tr: Trajectory, d: DeviceSettings, valve_driven: np.ndarray,
                      leak_NL_per_min: float, soc_start: float,
                      tank_start_bar: float | None) -> PowerTruth:
    """The pack (OCV curve, R0 + RC pair) under the run's power, and the tank's pressure.

    The pack is stepped tick by tick (:func:`exolog.dynamics.battery.discharge`): the
    drive, the valves and the board draw a power, so the current grows as the
    voltage falls. The tank loses the muscles' air and ``leak_NL_per_min``. From the
    device's full tanks the operator swaps in full ones when the supply nears the
    regulator's setting; a run that starts from a stated ``tank_start_bar`` has no
    swaps and its tank just empties (to 0 gauge at most).
    """
    from .battery import BatteryModel, discharge

    p = tr.params
    assert p is not None  # the closed loop records its parameters
    ts = p.sample_time_s
    tau = tr.motor_torque_Nm
    omega_mean = tr.motor_work_J / np.where(np.abs(tau) > 0, tau, np.inf) / ts
    p_motor = motor_electrical_power_W(tau, omega_mean, d)
    p_valves = d.valve_power_W * valve_driven.sum(axis=1)
    pack = discharge(BatteryModel.from_device(d), soc_start, ts,
                     power_W=p_motor + p_valves + d.board_power_W)
    mass = trajectory_air_mass_kg(tr, d)   # the muscles' volume growth included
    leak_kg = leak_NL_per_min / 60.0 * ts / normal_litres(1.0, d)
    used = np.cumsum(mass.sum(axis=1) + leak_kg)
    tank_V = d.tank_count * d.tank_volume_L * 1e-3
    drop_bar = used * d.r_air_J_per_kgK * d.air_temperature_K / tank_V / 1e5
    n = len(tau)
    if tank_start_bar is None:
        usable_bar = d.tank_start_pressure_bar - (p.supply_pressure_bar + 0.5)
        p_tank = d.tank_start_pressure_bar - np.mod(drop_bar, usable_bar)
        swaps = int(drop_bar[-1] // usable_bar) if n else 0
    else:
        p_tank = np.maximum(tank_start_bar - drop_bar, 0.0)
        swaps = 0
    return PowerTruth(pack.terminal_V, pack.current_A, pack.soc, p_motor, p_valves, p_tank,
                      mass, swaps)


def _power_topic(tr: Trajectory, d: DeviceSettings, log_ns: np.ndarray, pt: PowerTruth,
                 rng: np.random.Generator) -> tuple[Stream, dict[str, float]]:
    """10 Hz power samples of the logged ticks: bus voltage, drive current, tank pressure.

    Voltage and current are each the mean over the sample's period (the converter
    averages), with a little noise; the tank pressure is sampled.
    """
    p = tr.params
    assert p is not None  # the closed loop records its parameters
    ts = p.sample_time_s
    n = len(log_ns)
    every = max(1, int(round(0.1 / ts)))
    i_motor = pt.p_motor[:n] / pt.v_bus[:n]
    idx = np.arange(every - 1, n, every)
    starts = idx - (every - 1)
    end = int(idx[-1]) + 1 if len(idx) else 0   # the last sample's period ends at its tick
    mean = (lambda x: np.add.reduceat(x[:end], starts) / every) if len(idx) else (
        lambda x: np.zeros(0))
    m = len(idx)
    stream = Stream("/exo/power", log_ns[idx], {
        "bus_voltage_V": np.round(mean(pt.v_bus) + rng.normal(0.0, BUS_NOISE_V, m), 3),
        "motor_current_A": np.round(mean(i_motor) + rng.normal(0.0, CURRENT_NOISE_A, m), 4),
        "tank_pressure_bar": np.round(pt.p_tank[idx] + rng.normal(0.0, TANK_NOISE_BAR, m), 3),
    })
    mass = pt.air_kg[:n]
    truth = {
        "air_NL_muscle1": float(normal_litres(mass[:, 0].sum(), d)),
        "air_NL_muscle2": float(normal_litres(mass[:, 1].sum(), d)),
        "motor_mechanical_J": float(tr.motor_work_J[:n].sum()),
        "motor_electrical_J": float((pt.p_motor[:n] * ts).sum()),
        "valves_electrical_J": float((pt.p_valves[:n] * ts).sum()),
        "electronics_electrical_J": float(d.board_power_W * n * ts),
        "battery_charge_Ah": float((pt.i_bus[:n] * ts).sum() / 3600.0),
        "tank_swaps": pt.swaps,
    }
    return stream, truth


def _joint_record(p: ModelParams) -> JointRecord | None:
    """What a pulley joint's logger records of it (a lever's record is the paper's)."""
    if p.joint_geometry == "lever":
        return None
    return JointRecord(p.joint_geometry, p.muscle1_pulley_radius_m, p.muscle2_pulley_radius_m)


def _after_log(pt: PowerTruth, n: int, ts: float, d: DeviceSettings, min_supply_bar: float
               ) -> dict[str, Any]:
    """What the run past the log's end shows: the time to the cut-off and to the minimum supply."""
    cut = np.flatnonzero(pt.v_bus[n:] < d.battery_cutoff_V)
    low = np.flatnonzero(pt.p_tank[n:] <= min_supply_bar)
    return {"state_of_charge_start": float(pt.soc[0]),
            "state_of_charge_end": float(pt.soc[n - 1]) if n else float(pt.soc[0]),
            "tank_pressure_end_bar": float(pt.p_tank[n - 1]) if n else math.nan,
            "time_to_cutoff_s": float(cut[0] * ts) if len(cut) else None,
            "time_to_min_supply_s": float(low[0] * ts) if len(low) else None,
            "min_supply_bar": float(min_supply_bar),
            "simulated_after_log_s": float((len(pt.v_bus) - n) * ts),
            "soc_after_run": float(pt.soc[-1])}


def simulate_scenario(name: str, seed: int = 0, duration_s: float | None = None,
                      controller: str | None = None,
                      device: DeviceSettings = DeviceSettings(),
                      sensors: SensorModel = SensorModel(),
                      truth: ModelParams | None = None, *,
                      plant: dict[str, Any] | None = None, leak_NL_per_min: float = 0.0,
                      device_id: str = "exo-sim-1",
                      start_ns: int = START_NS, battery_soc_start: float = 1.0,
                      tank_start_bar: float | None = None, after_log_s: float = 0.0,
                      to_cutoff: bool = False) -> SimulatedSession:
    """Simulate scenario ``name`` and build the streams of its log.

    ``truth`` replaces the scenario's plant (e.g. McKibben muscles, a valve dead
    time or a torque offset); its session facts (load, theta0, sample time) are
    then the session's. ``plant`` changes fields of that plant (a worn muscle's
    gain, for instance); the controller still runs on the nominal model.
    ``leak_NL_per_min`` adds a leak upstream of the muscles, seen only in the tank
    pressure. ``device_id`` and ``start_ns`` (the session's UTC start, ns) go into
    the log.

    The pack starts at ``battery_soc_start`` (0..1) and the tank at ``tank_start_bar``
    (default: the device's full tanks, swapped when low). ``after_log_s`` runs the
    same duty that much longer than the log holds, for the truth of what is left:
    the time from the log's end to the battery's cut-off and to the minimum supply
    (the device's, else the logged muscles' highest pressure plus the valve margin);
    ``to_cutoff`` doubles it until the battery reaches its cut-off.
    """
    if name not in SCENARIOS:
        raise UsageError(f"unknown scenario '{name}'; choose one of: {', '.join(SCENARIOS)}")
    if not (math.isfinite(leak_NL_per_min) and leak_NL_per_min >= 0):
        raise UsageError(f"leak_NL_per_min must be a number >= 0, got {leak_NL_per_min!r}")
    if not (math.isfinite(battery_soc_start) and 0.0 <= battery_soc_start <= 1.0):
        raise UsageError(f"battery_soc_start must be within 0..1, got {battery_soc_start!r}")
    if not (math.isfinite(after_log_s) and after_log_s >= 0):
        raise UsageError(f"after_log_s must be a number >= 0, got {after_log_s!r}")
    sc = SCENARIOS[name]
    p = sc.truth if truth is None else truth
    if plant:
        p = p.replace(**plant)
    dur = duration_s if duration_s is not None else sc.default_duration_s
    n_log = None
    if after_log_s > 0 or to_cutoff:
        n_log = len(sc.reference(p, np.random.default_rng(seed), dur)[0])
        if to_cutoff and after_log_s <= 0:
            after_log_s = max(600.0, n_log * p.sample_time_s)
    while True:
        sim = _simulate(sc, p, seed, dur, n_log, after_log_s, controller, device, sensors,
                        leak_NL_per_min, device_id, start_ns, battery_soc_start,
                        tank_start_bar)
        tr = sim.truth
        if not to_cutoff or tr["time_to_cutoff_s"] is not None or after_log_s > 48 * 3600.0:
            return sim
        # long enough to empty the pack at the rate the run drew it (the cut-off comes first)
        assert n_log is not None  # set whenever the run goes on after the log
        used = tr["state_of_charge_start"] - tr["soc_after_run"]
        run_s = n_log * p.sample_time_s + after_log_s
        after_log_s = max(2.0 * after_log_s, 1.1 * run_s * tr["state_of_charge_start"]
                          / used if used > 0 else 0.0)


def _simulate(sc: Scenario, p: ModelParams, seed: int, dur: float | None, n_log: int | None,
              after_log_s: float, controller: str | None, device: DeviceSettings,
              sensors: SensorModel, leak_NL_per_min: float, device_id: str, start_ns: int,
              battery_soc_start: float, tank_start_bar: float | None) -> SimulatedSession:
    """One run of :func:`simulate_scenario`: ``n_log`` ticks logged of a longer run."""
    name = sc.name
    rng = np.random.default_rng(seed)
    total = dur if n_log is None else n_log * p.sample_time_s + after_log_s
    ref = sc.reference(p, rng, total)
    th_ref, om_ref = ref[0], ref[1]
    jp = JoystickParams()
    joystick = ref[2] if len(ref) > 2 else (
        jp.rest_angle_rad + om_ref / (jp.speed_per_torque_rad_s_per_Nm * jp.stiffness_Nm_per_rad))
    ctrl = controller or sc.controller
    settings = sc.settings if ctrl == sc.controller else {}
    run_settings = settings
    if ctrl == "suboptimal" and not settings:
        # The simulated device's firmware runs exolog's law as it was before its weights
        # followed the resources (the identification experiments, the bundled logs); its
        # session records no settings, as then, which exolog reads as that law.
        run_settings = dict(SUBOPTIMAL_ABSOLUTE)
    # The controller runs on the nominal model: it does not know the muscles' wear.
    nominal = nominal_model(p)
    n = len(th_ref)
    excitation = sc.excitation(p, rng, n) if sc.excitation else None
    tr = closed_loop(p, ctrl, th_ref, om_ref, settings=run_settings, substeps=PLANT_SUBSTEPS,
                     sensors=sensors, seed=int(rng.integers(2**31)), controller_model=nominal,
                     input_excitation=excitation)
    ts = p.sample_time_s
    valve_driven = tr.u[:, :2] > 0.0
    pt = _battery_and_tank(tr, device, valve_driven, leak_NL_per_min, battery_soc_start,
                           tank_start_bar)
    if n_log is not None:   # the log holds the first n_log ticks of the run
        n = n_log
        th_ref, om_ref, joystick = th_ref[:n], om_ref[:n], joystick[:n]
        tr = _head(tr, n)
    # Stamp jitter scales down with a faster logger (a 1 kHz axis keeps its slots).
    jstd, jmax = min(JITTER_STD_S, 0.03 * ts), min(JITTER_MAX_S, 0.2 * ts)
    jitter = np.clip(rng.normal(0.0, jstd, n), -jmax, jmax)
    # The session message comes first, at start_ns; the first sample 1 ms later. A
    # logger faster than 10 ms starts its whole grid there, so that the first two
    # samples do not share a slot.
    shift = 0 if ts >= 0.01 else 1_000_000
    log_ns = start_ns + shift + np.round((np.arange(n) * ts + jitter) * 1e9).astype(np.int64)
    log_ns[0] = start_ns + 1_000_000
    info = SessionInfo(
        device_id=device_id, controller=ctrl,
        controller_params=dict(settings), load_kg=p.load_kg, theta0_rad=p.theta0_rad,
        sample_time_s=ts,
        geometry=Geometry(L1_m=p.muscle1_arm_m, L2_m=p.muscle2_arm_m, Lm_m=p.load_arm_m,
                          l_m=p.forearm_com_m, m_kg=p.forearm_mass_kg),
        notes=f"simulated by exolog: scenario {name}, seed {seed}", joint=_joint_record(p),
    )
    power, energy_truth = _power_topic(tr, device, log_ns, pt, rng)
    if leak_NL_per_min > 0:
        energy_truth["leak_NL_per_min"] = float(leak_NL_per_min)
    est_high = float(np.max(tr.p_bar)) if sc.muscles and len(tr.p_bar) else 0.0
    ms = device.min_supply_bar if device.min_supply_bar is not None else \
        est_high + device.valve_margin_bar
    energy_truth.update(_after_log(pt, n, ts, device, ms))
    # the closed loop ran with sensors: it records what they measured
    assert tr.theta_meas_rad is not None and tr.omega_meas_rad_s is not None
    assert tr.p_meas_bar is not None
    streams = [
        Stream("/exo/joint", log_ns, {"angle_rad": tr.theta_meas_rad,
                                      "velocity_rad_s": np.round(tr.omega_meas_rad_s, 6)}),
        *([Stream("/exo/muscles", log_ns, {"p1_bar": np.round(tr.p_meas_bar[:, 0], 6),
                                           "p2_bar": np.round(tr.p_meas_bar[:, 1], 6)})]
          if sc.muscles else []),
        Stream("/exo/command", log_ns, {"u1_N": np.round(tr.u[:, 0], 4),
                                        "u2_N": np.round(tr.u[:, 1], 4),
                                        "u3_Nm": np.round(tr.u[:, 2], 5)}),
        Stream("/exo/reference", log_ns, {"angle_rad": np.round(th_ref, 7),
                                          "velocity_rad_s": np.round(om_ref, 7),
                                          "joystick_rad": np.round(joystick, 7)}),
        power,
    ]
    truth = {"scenario": name, "seed": seed, "controller": ctrl,
             "duration_s": round(n * ts, 6), "params": asdict(p),
             "inertia_kgm2": p.J_kgm2, "gravity_moment_Nm": p.gravity_torque_max_Nm,
             **energy_truth}
    return SimulatedSession(info, streams, tr, truth, start_ns=int(start_ns))


def _head(tr: Trajectory, n: int) -> Trajectory:
    """The first ``n`` ticks of a run."""
    cut: dict[str, Any] = {}
    for f in ("t_s", "theta_rad", "omega_rad_s", "p_bar", "u", "motor_work_J",
              "pressure_rise_bar", "theta_meas_rad", "omega_meas_rad_s", "p_meas_bar"):
        v = getattr(tr, f)
        cut[f] = None if v is None else v[:n]
    return Trajectory(**cut, params=tr.params, controller=tr.controller, extra=tr.extra)


def write_scenario(path: str | Path, name: str, seed: int = 0,
                   duration_s: float | None = None, controller: str | None = None,
                   compression: str = "zstd", truth: ModelParams | None = None,
                   **changes: Any) -> SimulatedSession:
    """Simulate ``name`` and write it as a v1 log at ``path`` (whole, or not at all).

    ``changes`` go to :func:`simulate_scenario` (``plant``, ``leak_NL_per_min``,
    ``device_id``, ``start_ns``).
    """
    sim = simulate_scenario(name, seed=seed, duration_s=duration_s, controller=controller,
                            truth=truth, **changes)
    write_log(path, sim.info, sim.streams, start_ns=sim.start_ns, compression=compression)
    return sim


# -- fleets: many devices over many days, with wear and leaks ------------------------------
DAY_NS = 86_400_000_000_000


@dataclass(frozen=True)
class FleetDevice:
    """A simulated device of a fleet: how its muscle 1 wears and its leak grows.

    ``muscle1_gain_loss_per_day`` is the fraction of the first day's gain lost each
    day (0.012: 12 % over 10 days); the leak is ``leak_NL_per_min`` on the first
    day and grows by ``leak_growth_NL_per_min_per_day``; the pack's series resistance
    grows by ``battery_resistance_growth_ohm_per_day`` from the device file's (a pack
    ages).
    """

    device_id: str
    muscle1_gain_loss_per_day: float = 0.0
    leak_NL_per_min: float = 0.0
    leak_growth_NL_per_min_per_day: float = 0.0
    battery_resistance_growth_ohm_per_day: float = 0.0

    def truth_on(self, day: float, base: ModelParams) -> tuple[dict[str, float], float]:
        """``(plant changes, leak NL/min)`` of this device ``day`` days after the first."""
        gain = base.muscle1_gain_N_per_bar * (1.0 - self.muscle1_gain_loss_per_day * day)
        if gain <= 0:
            raise UsageError(f"{self.device_id}: muscle 1 has no gain left on day {day:g}")
        leak = self.leak_NL_per_min + self.leak_growth_NL_per_min_per_day * day
        return {"muscle1_gain_N_per_bar": gain}, max(leak, 0.0)


def write_fleet(out_dir: str | Path, devices: list[FleetDevice], sessions_per_device: int,
                days: float, scenario: str = "lift", duration_s: float | None = 60.0,
                seed: int = 0, start_ns: int = START_NS,
                compression: str = "zstd",
                device: DeviceSettings = DeviceSettings()) -> list[dict[str, Any]]:
    """Write ``sessions_per_device`` sessions of each device, spread over ``days`` days.

    Session ``i`` of a device starts on day ``floor(i * days / (M - 1))`` after
    ``start_ns``'s date, at a time of day between 08:00 and 17:00 UTC (reproducible
    from ``seed``); the wear and the leak follow the time since that first midnight,
    in days (``day``). It is written to
    ``out_dir/DEVICE/DEVICE_YYYY-MM-DDTHHMM.mcap``. Returns each session's truth
    (``file``, ``day``, ``device_id``, ``muscle1_gain_N_per_bar``, ``leak_NL_per_min``).
    """
    import datetime as dt

    if sessions_per_device < 1 or not days >= 0:
        raise UsageError("a fleet needs at least one session a device and days >= 0")
    out = Path(out_dir)
    base = SCENARIOS[scenario].truth if scenario in SCENARIOS else None
    if base is None:
        raise UsageError(f"unknown scenario '{scenario}'; choose one of: {', '.join(SCENARIOS)}")
    rng = np.random.default_rng(seed)
    charge_rng = np.random.default_rng([seed, 7])
    truths = []
    for d_i, dev in enumerate(devices):
        folder = out / dev.device_id
        folder.mkdir(parents=True, exist_ok=True)
        for i in range(sessions_per_device):
            day = i * days / (sessions_per_device - 1) if sessions_per_device > 1 else 0.0
            # the calendar day of session i, at a working hour (fractional days are
            # kept for the truth: the wear is a function of time, not of the date)
            hour_s = float(rng.uniform(8.0, 17.0)) * 3600.0
            midnight = start_ns - start_ns % DAY_NS
            t_ns = midnight + int(round(math.floor(day) * DAY_NS + hour_s * 1e9))
            day_exact = (t_ns - midnight) / DAY_NS
            plant, leak = dev.truth_on(day_exact, base)
            r0 = device.battery_internal_resistance_ohm \
                + dev.battery_resistance_growth_ohm_per_day * day_exact
            soc = float(charge_rng.uniform(0.55, 1.0))
            stamp = dt.datetime.fromtimestamp(t_ns / 1e9, tz=dt.timezone.utc)
            path = folder / f"{dev.device_id}_{stamp:%Y-%m-%dT%H%M}.mcap"
            write_scenario(path, scenario, seed=seed + 1000 * d_i + i, duration_s=duration_s,
                           compression=compression, plant=plant, leak_NL_per_min=leak,
                           device_id=dev.device_id, start_ns=t_ns,
                           device=device.replace(battery_internal_resistance_ohm=r0),
                           battery_soc_start=soc)
            truths.append({"file": str(path), "device_id": dev.device_id, "day": day_exact,
                           "start_ns": t_ns, **plant, "leak_NL_per_min": leak,
                           "battery_internal_resistance_ohm": r0, "battery_soc_start": soc})
    return truths
