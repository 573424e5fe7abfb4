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
``joystick``    Tracking a joystick (eq. 1) pushed by a simulated user, 2 kg.
``axis``        A motor-only axis at 1 kHz, horizontal (no gravity): a torque offset,
                Coulomb and viscous friction, no muscles (no ``/exo/muscles``); random
                moves under PD control with random torque steps added to the motor.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .controllers import (SUBOPTIMAL_ABSOLUTE, JoystickParams, joystick_reference,
                          nominal_model)
from ..analysis.air import trajectory_air_mass_kg
from ..analysis.device import DeviceSettings, motor_electrical_power_W, normal_litres
from ..errors import UsageError
from ..io.logformat import Geometry, SessionInfo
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
# of the Coulomb friction (issue 10's real axis).
AXIS_TRUTH = HARDWARE_TRUTH.replace(
    sample_time_s=0.001, load_kg=0.5, gravity_moment_Nm=0.0, muscle1_gain_N_per_bar=0.0,
    muscle2_gain_N_per_bar=0.0, pressure_time_constant_s=0.0, viscous_friction_Nms=0.05,
    coulomb_friction_Nm=0.2, torque_offset_Nm=0.03)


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
        Scenario("joystick", "tracking a joystick pushed by a user (eq. 1), 2 kg",
                 HARDWARE_TRUTH.replace(load_kg=2.0), "suboptimal", _joystick_reference,
                 default_duration_s=40.0),
        Scenario("axis", "motor-only horizontal axis at 1 kHz: offset, Coulomb and viscous "
                 "friction, no muscles", AXIS_TRUTH, "pdg", _excitation_reference,
                 settings={"motor_share": 1.0}, default_duration_s=30.0,
                 excitation=_motor_excitation, muscles=False),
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


def _power_topic(tr: Trajectory, d: DeviceSettings, log_ns: np.ndarray,
                 valve_driven: np.ndarray, leak_NL_per_min: float = 0.0
                 ) -> tuple[Stream, dict[str, float]]:
    """10 Hz power samples: bus voltage with sag, drive current, tank pressure.

    ``leak_NL_per_min`` is a leak upstream of the muscles (a fitting, the regulator):
    it empties the tank and shows in nothing but the tank pressure.
    """
    p = tr.params
    ts = p.sample_time_s
    every = max(1, int(round(0.1 / ts)))
    tau = tr.motor_torque_Nm
    omega_mean = tr.motor_work_J / np.where(np.abs(tau) > 0, tau, np.inf) / ts
    p_motor = motor_electrical_power_W(tau, omega_mean, d)
    p_valves = d.valve_power_W * valve_driven.sum(axis=1)
    p_total = p_motor + p_valves + d.board_power_W
    # Battery: open-circuit voltage falls with charge drawn; the bus sags by R_int I.
    capacity_C = d.battery_capacity_Ah * 3600.0
    v_full = d.battery_voltage_V * 1.05
    v_empty = d.battery_voltage_V * 0.92
    n = len(tau)
    charge = np.zeros(n)
    v_bus = np.empty(n)
    q = 0.0
    for k in range(n):  # voltage depends on the current it drives: a short recursion
        soc = 1.0 - q / capacity_C
        v_oc = v_empty + (v_full - v_empty) * soc
        r = d.battery_internal_resistance_ohm
        i_bus = (v_oc - math.sqrt(max(v_oc**2 - 4 * r * p_total[k], 0.0))) / (2 * r)
        v_bus[k] = v_oc - r * i_bus
        q += i_bus * ts
        charge[k] = q
    i_motor = p_motor / v_bus
    mass = trajectory_air_mass_kg(tr, d)   # the muscles' volume growth included
    leak_kg = leak_NL_per_min / 60.0 * ts / normal_litres(1.0, d)
    used = np.cumsum(mass.sum(axis=1) + leak_kg)
    tank_V = d.tank_count * d.tank_volume_L * 1e-3
    drop_bar = used * d.r_air_J_per_kgK * d.air_temperature_K / tank_V / 1e5
    # The operator swaps in full tanks when the supply nears the regulator's setting
    # (supply + 0.5 bar), so a long session never runs the tanks below it.
    usable_bar = d.tank_start_pressure_bar - (p.supply_pressure_bar + 0.5)
    p_tank = d.tank_start_pressure_bar - np.mod(drop_bar, usable_bar)
    swaps = int(drop_bar[-1] // usable_bar) if n else 0
    idx = np.arange(every - 1, n, every)
    i_avg = np.add.reduceat(i_motor, idx - (every - 1)) / every if len(idx) else np.zeros(0)
    stream = Stream("/exo/power", log_ns[idx], {
        "bus_voltage_V": np.round(v_bus[idx], 3),
        "motor_current_A": np.round(i_avg[:len(idx)], 4),
        "tank_pressure_bar": np.round(p_tank[idx], 3),
    })
    truth = {
        "air_NL_muscle1": float(normal_litres(mass[:, 0].sum(), d)),
        "air_NL_muscle2": float(normal_litres(mass[:, 1].sum(), d)),
        "motor_mechanical_J": float(tr.motor_work_J.sum()),
        "motor_electrical_J": float((p_motor * ts).sum()),
        "valves_electrical_J": float((p_valves * ts).sum()),
        "electronics_electrical_J": float(d.board_power_W * n * ts),
        "battery_charge_Ah": float(charge[-1] / 3600.0) if n else 0.0,
        "tank_swaps": swaps,
    }
    if leak_NL_per_min > 0:
        truth["leak_NL_per_min"] = float(leak_NL_per_min)
    return stream, truth


def simulate_scenario(name: str, seed: int = 0, duration_s: float | None = None,
                      controller: str | None = None,
                      device: DeviceSettings = DeviceSettings(),
                      sensors: SensorModel = SensorModel(),
                      truth: ModelParams | None = None, *,
                      plant: dict[str, Any] | None = None, leak_NL_per_min: float = 0.0,
                      device_id: str = "exo-sim-1",
                      start_ns: int = START_NS) -> SimulatedSession:
    """Simulate scenario ``name`` and build the streams of its log.

    ``truth`` replaces the scenario's plant (e.g. McKibben muscles, a valve dead
    time or a torque offset); its session facts (load, theta0, sample time) are
    then the session's. ``plant`` changes fields of that plant (a worn muscle's
    gain, for instance); the controller still runs on the nominal model.
    ``leak_NL_per_min`` adds a leak upstream of the muscles, seen only in the tank
    pressure. ``device_id`` and ``start_ns`` (the session's UTC start, ns) go into
    the log.
    """
    if name not in SCENARIOS:
        raise UsageError(f"unknown scenario '{name}'; choose one of: {', '.join(SCENARIOS)}")
    if not (math.isfinite(leak_NL_per_min) and leak_NL_per_min >= 0):
        raise UsageError(f"leak_NL_per_min must be a number >= 0, got {leak_NL_per_min!r}")
    sc = SCENARIOS[name]
    p = sc.truth if truth is None else truth
    if plant:
        p = p.replace(**plant)
    rng = np.random.default_rng(seed)
    ref = sc.reference(p, rng, duration_s if duration_s is not None else sc.default_duration_s)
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
        notes=f"simulated by exolog: scenario {name}, seed {seed}",
    )
    valve_driven = tr.u[:, :2] > 0.0
    power, energy_truth = _power_topic(tr, device, log_ns, valve_driven, leak_NL_per_min)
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
    day and grows by ``leak_growth_NL_per_min_per_day``.
    """

    device_id: str
    muscle1_gain_loss_per_day: float = 0.0
    leak_NL_per_min: float = 0.0
    leak_growth_NL_per_min_per_day: float = 0.0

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
                compression: str = "zstd") -> list[dict[str, Any]]:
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
            stamp = dt.datetime.fromtimestamp(t_ns / 1e9, tz=dt.timezone.utc)
            path = folder / f"{dev.device_id}_{stamp:%Y-%m-%dT%H%M}.mcap"
            write_scenario(path, scenario, seed=seed + 1000 * d_i + i, duration_s=duration_s,
                           compression=compression, plant=plant, leak_NL_per_min=leak,
                           device_id=dev.device_id, start_ns=t_ns)
            truths.append({"file": str(path), "device_id": dev.device_id, "day": day_exact,
                           "start_ns": t_ns, **plant, "leak_NL_per_min": leak})
    return truths
