"""The one plant: closed forms, the valve's dead time, and every consumer in agreement."""

from __future__ import annotations

import math

import numpy as np
import pytest

from exolog.analysis.identify.sensitivity import segments_tangent_kernel
from exolog.analysis.plan import (
    PLAN_SENSORS, PLANT_SUBSTEPS, _Setup, cycle_energy, simulate_cycle,
)
from exolog.dynamics.device import DeviceSettings
from exolog.analysis.resim import resimulate
from exolog.analysis.session import session_model
from exolog.dynamics import plant
from exolog.dynamics.controllers import SUBOPTIMAL_ABSOLUTE, nominal_model
from exolog.dynamics.params import ModelParams
from exolog.dynamics.physics import DeviceParams
from exolog.dynamics.plant import (
    COULOMB_SMOOTH_RAD_S, delayed_commands, muscle_forces_N, step_discrete,
)
from exolog.dynamics.reference import hold, move, profile
from exolog.dynamics.scenarios import START_NS, simulate_scenario
from exolog.dynamics.simulate import closed_loop, open_loop, open_loop_segments
from exolog.io import read_log
from exolog.io.writer import Stream, write_log

#: A plant with everything the paper's model leaves out switched on.
RICH = dict(muscle_model="mckibben", muscle_beta=0.3, muscle_contraction_per_rad=0.12,
            muscle_precontraction=0.02, valve_dead_time_s=0.02, torque_offset_Nm=0.4,
            coulomb_friction_Nm=0.3, viscous_friction_Nms=0.05, muscle1_gain_N_per_bar=430.0,
            muscle2_gain_N_per_bar=480.0, theta0_rad=math.radians(15.0), load_kg=2.0)


def _run(p: ModelParams, substeps: int = 0, settings: dict | None = None):
    """A closed-loop run of plant ``p`` and the commands its controller gave."""
    th, om, _ = profile(math.radians(25), [hold(0.2), move(70, 1.0), hold(0.3), move(30, 1.0)],
                        p.sample_time_s)
    return closed_loop(p, "suboptimal", th, om, substeps=substeps,
                       controller_model=nominal_model(p), settings=settings)


# -- closed forms ----------------------------------------------------------------------
@pytest.mark.parametrize("theta_deg", [15.0, 30.0, 60.0, 90.0])
def test_mckibben_force_at_known_contraction(theta_deg):
    p = ModelParams(**RICH)
    theta = math.radians(theta_deg)
    F1, F2 = muscle_forces_N(theta, 2.0, 3.0, p)
    # Chou and Hannaford: F = k p ((1 - eps)^2 - beta)/(1 - beta), eps = eps0 + c * travel.
    eps1 = 0.02 + 0.12 * (theta - p.theta0_rad)
    eps2 = 0.02 + 0.12 * (p.theta0_rad - theta)
    assert F1 == pytest.approx(430.0 * 2.0 * ((1 - eps1) ** 2 - 0.3) / 0.7, rel=1e-12)
    assert F2 == pytest.approx(480.0 * 3.0 * ((1 - eps2) ** 2 - 0.3) / 0.7, rel=1e-12)
    # At theta0 only the precontraction acts; the linear model is k p everywhere.
    F1_0, _ = muscle_forces_N(p.theta0_rad, 1.0, 0.0, p)
    assert F1_0 == pytest.approx(430.0 * ((0.98**2 - 0.3) / 0.7))
    lin = p.replace(muscle_model="linear")
    assert muscle_forces_N(theta, 2.0, 3.0, lin) == pytest.approx((860.0, 1440.0))


def test_mckibben_force_never_pushes():
    # Past the contraction where (1 - eps)^2 = beta, the muscle has no force left.
    p = ModelParams(**{**RICH, "muscle_contraction_per_rad": 0.5})
    theta = np.linspace(p.theta0_rad, p.theta0_rad + 2.0, 50)
    F1, _ = muscle_forces_N(theta, np.full(50, 4.0), np.zeros(50), p)
    eps = 0.02 + 0.5 * (theta - p.theta0_rad)
    assert np.all(F1 >= 0.0)
    np.testing.assert_array_equal(F1[(1 - eps) ** 2 < 0.3], 0.0)
    assert np.all(np.diff(F1) <= 0.0)  # it pulls less the more it has shortened


def test_torque_offset_acts_like_friction_on_the_side_it_is_given():
    # J domega = ... - tau_0: a motor torque equal to the offset holds a weightless arm.
    p = ModelParams(gravity_m_s2=1e-12, torque_offset_Nm=0.7, viscous_friction_Nms=0.0)
    tr = open_loop(p, np.tile([0.0, 0.0, 0.7], (50, 1)), True, (1.0, 0.0), substeps=4)
    np.testing.assert_allclose(tr.omega_rad_s, 0.0, atol=1e-9)  # g = 1e-12 is left
    tr = open_loop(p, np.zeros((50, 3)), True, (1.0, 0.0), substeps=4)
    # Without it the arm accelerates backwards at tau_0 / J, exactly (constant torque).
    t = np.arange(50) * p.sample_time_s
    np.testing.assert_allclose(tr.omega_rad_s, -0.7 / p.J_kgm2 * t, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("substeps", [0, 10])
@pytest.mark.parametrize("dead_s, ticks", [(0.0, 0), (0.02, 2), (0.05, 5)])
def test_pressure_step_moves_exactly_the_dead_time_late(dead_s, ticks, substeps):
    p = ModelParams(valve_dead_time_s=dead_s, pressure_time_constant_s=0.03)
    n, k0 = 40, 10
    u = np.zeros((n, 3))
    u[k0:, 0] = 1000.0  # a step of 2 bar on M1 at tick k0
    tr = open_loop(p, u, False, (1.0, 0.0), substeps=substeps)
    moved = np.flatnonzero(tr.p_bar[:, 0] > 0.0)
    # The pressure at tick k is the state before tick k's command acts: the valve
    # starts filling during tick k0 + ticks, so the first change shows one tick later.
    assert moved[0] == k0 + ticks + 1
    assert np.all(tr.p_bar[:k0 + ticks + 1, 0] == 0.0)
    # The lag after the dead time is the same first-order response as without it.
    ref = open_loop(p.replace(valve_dead_time_s=0.0), u, False, (1.0, 0.0), substeps=substeps)
    np.testing.assert_allclose(tr.p_bar[k0 + ticks + 1:, 0], ref.p_bar[k0 + 1:n - ticks, 0],
                               rtol=1e-12)


def test_dead_time_reaches_the_closed_loop_and_the_open_loop_alike():
    # Driven by the commands a closed loop gave, the open loop retraces it exactly:
    # the same plant, the same delay line, the same RK4.
    p = ModelParams(**RICH, pressure_time_constant_s=0.03)
    # The near dead-beat law (exolog's before) feels a valve's delay most.
    tr = _run(p, substeps=10, settings=SUBOPTIMAL_ABSOLUTE)
    ol = open_loop(p, tr.u, False, (tr.theta_rad[0], tr.omega_rad_s[0]), substeps=10)
    np.testing.assert_array_equal(ol.theta_rad, tr.theta_rad)
    np.testing.assert_array_equal(ol.p_bar, tr.p_bar)
    # ... and restarted from its own states every 7 ticks (multiple shooting), too.
    states = np.column_stack([tr.theta_rad, tr.omega_rad_s, tr.p_bar])
    seg = open_loop_segments(p, tr.u, False, states, every=7, substeps=10)
    np.testing.assert_allclose(seg.theta_rad, tr.theta_rad, rtol=0, atol=1e-13)
    # Without the dead time the run is measurably different.
    other = _run(p.replace(valve_dead_time_s=0.0), substeps=10, settings=SUBOPTIMAL_ABSOLUTE)
    assert np.max(np.abs(other.theta_rad - tr.theta_rad)) > 1e-3


# -- five consumers, one plant -----------------------------------------------------------
def test_discrete_model_equals_euler_step_of_the_torque_balance():
    p = ModelParams(**RICH)
    pv = p.as_vector()
    rng = np.random.default_rng(3)
    for _ in range(200):
        th, om = rng.uniform(0.1, 1.6), rng.normal(0, 2)
        u = np.array([rng.uniform(0, 2000), rng.uniform(0, 2000), rng.normal(0, 10)])
        p1, p2 = u[0] / p.muscle_nominal_gain_N_per_bar, u[1] / p.muscle_nominal_gain_N_per_bar
        euler = plant.euler_step(pv, th, om, p1, p2, p.motor_gain * u[2], th)
        np.testing.assert_allclose(step_discrete(np.array([th, om]), u, p), euler, rtol=1e-12,
                                   atol=1e-12)


def test_five_consumers_give_one_trajectory(tmp_path):
    """Simulator, controller prediction, resim, DIDIM and plan on one plant and one input.

    Euler consumers (simulator, the controllers' f0 + f1 u, resim) run the rich
    plant; the RK4 consumers (DIDIM, plan) are held against the simulator's RK4 on
    the same inputs.
    """
    p = ModelParams(**RICH)
    nd = plant.dead_time_ticks(p)
    assert nd == 2
    tr = _run(p)                     # commands a controller really gave
    n = len(tr.u)
    x0 = (tr.theta_rad[0], tr.omega_rad_s[0])

    # 1. the simulator, driven open loop by those commands
    sim = open_loop(p, tr.u, False, x0)
    np.testing.assert_allclose(sim.theta_rad, tr.theta_rad, rtol=1e-13, atol=1e-13)

    # 2. the controllers' prediction f0(x) + f1(x) u, fed the commands as the valves
    #    pass them on (dead time) and as the actuators can deliver them
    u_valve = np.column_stack([delayed_commands(p, tr.u[:, 0], 0.0),
                               delayed_commands(p, tr.u[:, 1], 0.0),
                               np.clip(tr.u[:, 2], -p.motor_torque_max_Nm, p.motor_torque_max_Nm)])
    assert np.all(u_valve[:, :2] <= p.muscle_force_max_N) and np.all(u_valve[:, :2] >= 0)
    x = np.array(x0)
    pred = np.empty((n, 2))
    for k in range(n):
        pred[k] = x
        x = step_discrete(x, u_valve[k], p)
    np.testing.assert_allclose(pred[:, 0], sim.theta_rad, rtol=1e-11, atol=1e-12)
    np.testing.assert_allclose(pred[:, 1], sim.omega_rad_s, rtol=1e-11, atol=1e-11)

    # 3. resim, on a log of that run, with the rich plant as the device's physics:
    #    the muscles driven by their commands through the valve model
    ns = START_NS + np.arange(n, dtype=np.int64) * 10_000_000 + 1_000_000
    sess = simulate_scenario("lift", duration_s=1.0).info
    sess = type(sess)(**{**sess.__dict__, "load_kg": p.load_kg, "theta0_rad": p.theta0_rad})
    path = tmp_path / "rich.mcap"
    write_log(path, sess, [
        Stream("/exo/joint", ns, {"angle_rad": tr.theta_rad, "velocity_rad_s": tr.omega_rad_s}),
        Stream("/exo/command", ns, {"u1_N": tr.u[:, 0], "u2_N": tr.u[:, 1], "u3_Nm": tr.u[:, 2]}),
    ], start_ns=START_NS)
    log = read_log(path)
    physics = DeviceParams.from_model(p)
    model = session_model(log, physics).model
    for name in ("muscle_model", "muscle_beta", "valve_dead_time_s", "torque_offset_Nm"):
        assert getattr(model, name) == getattr(p, name)
    res = resimulate(log, physics, controller="suboptimal", segment_s=100.0)
    np.testing.assert_allclose(res.open_loop.trajectory.theta_rad, sim.theta_rad, rtol=1e-12,
                               atol=1e-12)

    # 4. DIDIM's per-segment RK4 (one step a tick, the pressure's lag solved exactly,
    #    so held here at none), against the simulator's RK4 with one substep
    q = p
    rk = _run(q, substeps=1)
    assert np.all(rk.theta_rad > q.theta0_rad)  # M1's gate stays open: no crossing
    pc = [delayed_commands(q, np.clip(rk.u[:, i] / q.muscle_nominal_gain_N_per_bar, 0,
                                      q.supply_pressure_bar), 0.0) for i in (0, 1)]
    th_out = np.empty((1, n))
    p_out = np.empty((1, n, 2))
    segments_tangent_kernel(q.as_vector(), np.array([0]), n - 1, np.array([[*x0, 0.0, 0.0]]),
                            np.empty((1, 4, 0)), np.ones(n), np.full(n, -1.0), pc[0], pc[1],
                            rk.u[:, 2].copy(), 1, COULOMB_SMOOTH_RAD_S,
                            np.empty(0, dtype=np.int64), np.empty(0), th_out, p_out,
                            np.empty((1, n, 0)), np.empty((1, n, 2, 0)))
    np.testing.assert_allclose(th_out[0], rk.theta_rad, rtol=1e-12, atol=1e-12)

    # 5. plan: its cycle is the simulator's closed loop of the same plant
    setup = _lift_setup(p)
    d = DeviceSettings()
    # (the law that uses the muscles on a 2 kg load: the default leaves it to the motor)
    law = SUBOPTIMAL_ABSOLUTE
    got = simulate_cycle(p, "suboptimal", setup, d, law)
    own = closed_loop(p, "suboptimal", setup.ref_th, setup.ref_om, substeps=PLANT_SUBSTEPS,
                      sensors=PLAN_SENSORS, controller_model=nominal_model(p), device=d,
                      settings=law)
    assert got == cycle_energy(own, setup, d)
    again = open_loop(p, own.u, False, (own.theta_rad[0], own.omega_rad_s[0]),
                      substeps=PLANT_SUBSTEPS)
    np.testing.assert_array_equal(again.theta_rad, own.theta_rad)
    assert got != simulate_cycle(p.replace(muscle_model="linear"), "suboptimal", setup, d, law)


def _lift_setup(p: ModelParams) -> _Setup:
    """Plan's set-up of a short lift task: 0.5 s of warm-up, then lift and hold."""
    th, om, _ = profile(math.radians(25), [hold(0.5), move(60, 1.0), hold(0.5)],
                        p.sample_time_s)
    first = int(round(0.5 / p.sample_time_s))
    phase = np.where(np.arange(len(th)) < first, -1, 0)
    return _Setup(np.ascontiguousarray(th), np.ascontiguousarray(om), phase, first)


def test_simulated_scenario_runs_the_given_plant():
    truth = ModelParams(**{**RICH, "load_kg": 5.0})
    sim = simulate_scenario("lift", seed=1, duration_s=3.0, truth=truth)
    assert sim.truth["params"]["muscle_model"] == "mckibben"
    assert sim.truth["params"]["valve_dead_time_s"] == 0.02
    tr = sim.trajectory
    # The logged commands, replayed open loop through the same plant, give its motion.
    again = open_loop(truth, tr.u, False, (tr.theta_rad[0], tr.omega_rad_s[0]), substeps=10)
    np.testing.assert_array_equal(again.theta_rad, tr.theta_rad)
