"""exolog energy: air through the noise filter, motor measured and modelled, balance."""

from __future__ import annotations

import importlib
import json
import math

import numpy as np
import pytest

from exolog.cli import main
from exolog.dynamics.device import FIELDS, DeviceSettings, default_device_toml, load_device
import exolog.analysis.energy as energy
from exolog.analysis.energy import find_phases, motor_model_ticks, session_energy
from exolog.errors import ConfigError
from exolog.io import read_log
from exolog.io.writer import Stream, write_log
from exolog.dynamics.scenarios import START_NS, simulate_scenario

from conftest import REPO

SAMPLES = REPO / "sample_logs"
TRUTH = json.loads((SAMPLES / "truth.json").read_text())
#: The device the sample logs were simulated on (sample_logs/make_samples.py): muscles
#: of a constant volume.
SAMPLE_DEVICE = DeviceSettings()  # the samples' device (sample_logs/make_samples.py)


@pytest.fixture(scope="module")
def lift45(tmp_path_factory):
    """A 45 s simulated lift (sensor noise on) and its log."""
    sim = simulate_scenario("lift", seed=5, duration_s=45.0)
    path = tmp_path_factory.mktemp("energy") / "lift.mcap"
    write_log(path, sim.info, sim.streams, start_ns=START_NS)
    return sim, read_log(path)


@pytest.mark.parametrize("name", ["lift_5kg.mcap", "excitation.mcap", "joystick_2kg.mcap"])
def test_air_within_5_percent_of_truth_on_sample_logs(name):
    r = session_energy(read_log(SAMPLES / name), device=SAMPLE_DEVICE)
    truth = TRUTH[name]
    for i in (1, 2):
        true = truth[f"air_NL_muscle{i}"]
        got = r.totals.air_NL[i - 1]
        if true > 0.05:
            assert got == pytest.approx(true, rel=0.05), (i, got, true)
        else:
            assert got < 0.01  # M2 never active: the noise is not counted
        # the raw trace counts the noise as air: the filter matters
        if true > 0.05:
            assert r.air_filters[i - 1].raw_air_NL > 1.3 * true


def test_air_within_5_percent_on_fresh_simulation(lift45):
    sim, log = lift45
    r = session_energy(log)
    assert r.totals.air_NL[0] == pytest.approx(sim.truth["air_NL_muscle1"], rel=0.05)
    assert r.air_filters[0].time_constant_s == pytest.approx(0.03, abs=0.003)


def _constant_pressure_log(tmp_path, with_command: bool):
    n = 3000
    ts = 0.01
    rng = np.random.default_rng(1)
    t_ns = START_NS + 1_000_000 + (np.arange(n) * ts * 1e9).astype(np.int64)
    p1 = np.round((3.0 + rng.normal(0, 0.01, n)) / (10 / 4096)) * (10 / 4096)
    p2 = np.round((0.0 + rng.normal(0, 0.01, n)) / (10 / 4096)) * (10 / 4096)
    sim = simulate_scenario("lift", seed=1, duration_s=12.0)
    streams = [
        Stream("/exo/joint", t_ns, {"angle_rad": np.full(n, math.radians(45.0))}),
        Stream("/exo/muscles", t_ns, {"p1_bar": p1, "p2_bar": p2}),
    ]
    if with_command:
        streams.append(Stream("/exo/command", t_ns, {"u1_N": np.full(n, 1500.0),
                                                     "u2_N": np.zeros(n),
                                                     "u3_Nm": np.zeros(n)}))
    path = tmp_path / f"const_{with_command}.mcap"
    write_log(path, sim.info, streams, start_ns=START_NS)
    return read_log(path)


@pytest.mark.parametrize("with_command", [True, False])
def test_constant_pressure_draws_almost_nothing(tmp_path, with_command):
    log = _constant_pressure_log(tmp_path, with_command)
    r = session_energy(log)
    raw = r.air_filters[0].raw_air_NL
    assert raw > 3.0  # 30 s of 0.01 bar noise: several NL if summed raw
    assert r.totals.air_NL[0] < 0.02
    assert r.totals.air_NL[1] < 0.02
    if not with_command:
        assert any("no /exo/command" in w for w in r.warnings)


def test_motor_measured_and_modelled_agree_with_truth(lift45):
    sim, log = lift45
    r = session_energy(log)
    m = r.motor
    assert m.source == "measured"
    assert m.measured_J == pytest.approx(sim.truth["motor_electrical_J"], rel=0.01)
    assert m.modelled_J == pytest.approx(sim.truth["motor_electrical_J"], rel=0.03)
    assert m.difference_J == pytest.approx(m.measured_J - m.modelled_J)
    assert r.totals.valves_electrical_J == pytest.approx(sim.truth["valves_electrical_J"])
    assert r.totals.electronics_electrical_J == pytest.approx(
        sim.truth["electronics_electrical_J"])


def test_energy_balance_in_simulation(lift45):
    """Electrical into the motor = mechanical work + losses, on the simulator's truth."""
    sim, _ = lift45
    tr = sim.trajectory
    d = DeviceSettings()
    mt = motor_model_ticks(tr.motor_torque_Nm, tr.motor_work_J, 0.01, d)
    elec = mt.electrical_J.sum()
    assert elec == pytest.approx(sim.truth["motor_electrical_J"], rel=1e-9)
    assert mt.mechanical_J.sum() == pytest.approx(sim.truth["motor_mechanical_J"], rel=1e-12)
    losses = mt.copper_J.sum() + mt.drive_J.sum() + mt.braking_J.sum()
    assert elec == pytest.approx(mt.mechanical_J.sum() + losses, rel=1e-12, abs=1e-12)
    assert min(mt.copper_J.min(), mt.drive_J.min(), mt.braking_J.min()) >= 0.0
    # the drive's loss is (1 - eta) of what it draws while driving
    driving = mt.electrical_J > 0
    assert mt.drive_J[driving].sum() == pytest.approx(
        (1 - d.drive_efficiency) * elec, rel=1e-9)


def test_regeneration_returns_braking_energy():
    # Closed form, from the drive's equations written out here: I = tau / K_T,
    # shaft power I^2 R + tau omega; drawn at 1/eta while driving, returned at eta
    # while braking (with regeneration), nothing returned without it.
    tau, omega, ts = 2.0, 0.05, 0.01
    kt, r, eta = 2.9, 0.07, 0.9
    d = DeviceSettings(motor_regeneration=True, motor_torque_constant_Nm_per_A=kt,
                       motor_winding_resistance_ohm=r, drive_efficiency=eta)
    copper_W = (tau / kt) ** 2 * r
    driving_J = (copper_W + tau * omega) / eta * ts
    braking_J = eta * (copper_W - tau * omega) * ts
    assert braking_J < 0  # the test's case brakes: tau omega outweighs the copper
    work = np.array([tau * omega * ts, -tau * omega * ts])
    mt = motor_model_ticks(np.array([tau, tau]), work, ts, d)
    np.testing.assert_allclose(mt.electrical_J, [driving_J, braking_J], rtol=1e-12)
    plain = motor_model_ticks(np.array([tau, tau]), work, ts,
                              d.replace(motor_regeneration=False))
    np.testing.assert_allclose(plain.electrical_J, [driving_J, 0.0], rtol=1e-12, atol=0)
    # without regeneration the braking power is lost: what the shaft returned
    assert plain.braking_J[1] == pytest.approx(-(copper_W - tau * omega) * ts, rel=1e-12)


def test_phases_and_cycles_of_the_lift(lift45):
    _, log = lift45
    r = session_energy(log)
    kinds = [s.phase for s in r.segments]
    assert kinds[:5] == ["rest", "lift", "hold", "lower", "rest"]
    counts = {p.phase: p.count for p in r.phases}
    assert counts["lift"] == counts["lower"] == 4
    assert len(r.complete_cycles()) == 4
    for c in r.complete_cycles():
        assert c.totals.duration_s == pytest.approx(11.0, abs=0.3)
    # phases partition the session
    assert sum(p.totals.duration_s for p in r.phases) == pytest.approx(r.duration_s)
    assert sum(p.totals.battery_J for p in r.phases) == pytest.approx(r.totals.battery_J)
    lift = next(p for p in r.phases if p.phase == "lift")
    assert lift.totals.motor_electrical_J > 0.5 * r.totals.motor_electrical_J


def test_find_phases_on_a_clean_profile():
    from exolog.dynamics.reference import hold, move, profile
    th, _, _ = profile(math.radians(20), [hold(1), move(80, 2), hold(3), move(20, 2), hold(2)],
                       0.01)
    assert [s.phase for s in find_phases(th, 0.01)] == ["rest", "lift", "hold", "lower", "rest"]


def test_tank_pressure_checks_the_air(lift45):
    _, log = lift45
    r = session_energy(log)
    assert r.tank is not None and r.tank.swaps == 0
    assert r.tank.muscles_NL == pytest.approx(r.tank.tank_NL, rel=0.05)


def test_tank_swaps_are_taken_out(tmp_path):
    """A session that swaps tanks: the sudden rises are not counted as negative air."""
    d = DeviceSettings(tank_volume_L=0.05, tank_count=1)
    sim = simulate_scenario("lift", seed=2, duration_s=23.0, device=d)
    assert sim.truth["tank_swaps"] >= 1
    path = tmp_path / "swaps.mcap"
    write_log(path, sim.info, sim.streams, start_ns=START_NS)
    dev = tmp_path / "dev.toml"
    dev.write_text("tank_volume_L = 0.05\ntank_count = 1\n")
    r = session_energy(read_log(path), device=load_device(dev))
    assert r.tank.swaps == sim.truth["tank_swaps"]
    assert r.tank.tank_NL == pytest.approx(r.tank.muscles_NL, rel=0.1)


def test_missing_power_topic_models_the_motor(tmp_path, lift45):
    sim, _ = lift45
    path = tmp_path / "nopower.mcap"
    write_log(path, sim.info, [s for s in sim.streams if s.topic != "/exo/power"],
              start_ns=START_NS)
    r = session_energy(read_log(path))
    assert r.motor.source == "modelled" and r.motor.measured_J is None
    assert "measured motor energy" in r.ruled_out and "tank check" in r.ruled_out
    assert r.totals.air_NL[0] > 0


def test_energy_json_shape(runner, lift45, tmp_path):
    sim, _ = lift45
    path = tmp_path / "l.mcap"
    write_log(path, sim.info, sim.streams, start_ns=START_NS)
    res = runner.invoke(main, ["energy", str(path), "--json"])
    assert res.exit_code == 0, res.stderr
    d = json.loads(res.stdout)
    for k in ("duration_s", "actuators", "phases", "cycles", "control_effort"):
        assert k in d
    a = d["actuators"]
    assert set(a["muscle1"]) >= {"air_NL", "exergy_J"}
    assert set(a["motor"]) >= {"electrical_J", "mechanical_J", "source"}
    assert "electrical_J" in a["valves"] and "electrical_J" in a["electronics"]
    # exergy at 6 bar supply: R T ln(7.01325/1.01325) per kg, ~196 J per NL
    assert a["muscle1"]["exergy_J"] / a["muscle1"]["air_NL"] == pytest.approx(196.0, rel=0.01)
    text = runner.invoke(main, ["energy", str(path)])
    assert text.exit_code == 0 and "by phase" in text.stdout and "motor" in text.stdout


def test_device_file_round_trip_and_cli(runner, tmp_path):
    res = runner.invoke(main, ["device"])
    assert res.exit_code == 0
    f = tmp_path / "d.toml"
    f.write_text(res.stdout)
    assert load_device(f) == DeviceSettings()
    assert res.stdout == default_device_toml()
    for key in FIELDS:  # every setting (the file's path is not one)
        assert f"\n{key} = " in res.stdout


@pytest.mark.parametrize("text,needle", [
    ("tank_volume_mL = 4000\n", "tank_volume_L"),
    ("battery_capacity_mAh = 5000\n", "battery_capacity_Ah"),
    ('tank_volume_L = "4 L"\n', "write tank_volume_L = 4"),
    ("bogus_key = 1\n", "unknown key 'bogus_key'"),
    ("valve_power_W = -3\n", "valve_power_W"),
    ("[motor]\nx = 1\n", "no tables"),
    ("tank_start_pressure_bar = 5\nmin_supply_bar = 6\n", "min_supply_bar"),
])
def test_bad_device_file_is_one_line(runner, tmp_path, text, needle):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(ConfigError):
        load_device(f)
    res = runner.invoke(main, ["energy", str(SAMPLES / "fig3.mcap"), "--device", str(f)])
    assert res.exit_code == 6
    err = res.stderr.strip()
    assert len(err.splitlines()) == 1
    assert isinstance(res.exception, (SystemExit, type(None))), res.exception
    assert needle in err and str(f) in err


def test_equal_volumes_give_todays_constant_volume_air_exactly(lift45):
    from exolog.analysis.energy import air_per_tick_NL, pressure_estimate

    sim, log = lift45
    d = DeviceSettings(muscle_volume_at_max_contraction_L=0.25)
    r = session_energy(log, device=d)
    p = r.resolved.model
    for i, (ps, us) in enumerate((("p1_bar", "u1_N"), ("p2_bar", "u2_N"))):
        est, _ = pressure_estimate(log.signals[ps], log.signals[us], p)
        assert np.array_equal(r.ticks.air_NL[:, i], air_per_tick_NL(est, d))
    assert r.tank.volume_part_NL == pytest.approx(0.0, abs=1e-12)


def test_the_tank_check_finds_the_volume_growth(lift45):
    # The fresh simulation's muscles grow 1.6x (the default device), and so do the
    # bundled samples'; one simulated at a constant volume is told apart by its tank.
    sim, log = lift45
    r = session_energy(log)
    assert r.tank.volume_part_NL > 0.1 * r.tank.muscles_NL
    assert r.tank.implied_contracted_volume_L == pytest.approx(0.40, rel=0.1)
    assert r.to_dict()["tank_check"]["implied_volume_growth"] == pytest.approx(1.6, rel=0.1)
    s = session_energy(read_log(SAMPLES / "lift_5kg.mcap"))
    assert s.tank.implied_contracted_volume_L == pytest.approx(0.40, rel=0.1)
    assert not any("implies muscle_volume_at_max_contraction_L" in w for w in s.warnings)


@pytest.mark.parametrize("growth", [1.0, 2.5])
def test_the_tank_check_recovers_the_simulated_growth(tmp_path, growth):
    truth = DeviceSettings(muscle_volume_at_max_contraction_L=0.25 * growth)
    sim = simulate_scenario("lift", seed=9, duration_s=23.0, device=truth)
    write_log(tmp_path / "lift.mcap", sim.info, sim.streams, start_ns=START_NS)
    r = session_energy(read_log(tmp_path / "lift.mcap"))       # the default device: 1.6
    assert r.tank.implied_growth == pytest.approx(growth, abs=0.1 * growth)
    # the device's own growth is on the curve: more growth, more air
    nl = [a for _, a in r.tank.growth_curve]
    assert nl == sorted(nl) and nl[0] < nl[-1]


def test_energy_json_has_the_motor_heat_and_the_implied_growth(runner):
    res = runner.invoke(main, ["energy", str(SAMPLES / "lift_5kg.mcap"), "--json"])
    assert res.exit_code == 0 and res.exception is None, res.stderr
    d = json.loads(res.stdout)
    h = d["motor_heat"]
    assert h["continuous_torque_Nm"] == 9.0 and h["thermal_time_constant_s"] == 600.0
    assert not h["exceeds"] and h["time_to_limit_h"] is None and 0 < h["rms_torque_Nm"] < 9
    tc = d["tank_check"]
    assert tc["implied_volume_growth"] == pytest.approx(1.6, abs=0.1)  # simulated so
    assert d["device"]["muscle_volume_at_max_contraction_L"] is None     # "auto"


# Every public name the single energy module had, with the module that now holds it.
FORMER_NAMES = {
    "air": ["AirFilter", "pressure_estimate", "air_per_tick_NL", "angle_estimate",
            "CORRECTION_CUTOFF_HZ", "FALLBACK_CUTOFF_HZ", "FALLBACK_BAND_BAR",
            "ANGLE_CUTOFF_HZ", "ANGLE_PLAY_RAD"],
    "motor": ["MotorEnergy", "MotorTicks", "motor_model_ticks", "measured_motor_ticks",
              "SPEED_CUTOFF_HZ"],
    "phases": ["Segment", "find_phases", "find_cycles", "PHASES", "PHASE_SMOOTH_S",
               "PHASE_SPEED_RAD_S", "PHASE_MIN_MOVE_RAD", "PHASE_MIN_S"],
    "tank": ["TankCheck", "TankWindows", "tank_windows", "tank_check", "TANK_SWAP_BAR",
             "GROWTH_CURVE"],
    "session": ["EnergyTotals", "PhaseEnergy", "CycleEnergy", "TickEnergy", "EnergyReport",
                "session_energy"],
    "text": ["format_energy"],
}


@pytest.mark.parametrize("module", sorted(FORMER_NAMES))
def test_the_energy_package_keeps_every_former_name(module):
    home = importlib.import_module(f"exolog.analysis.energy.{module}")
    for name in FORMER_NAMES[module]:
        assert name in home.__all__ and name in energy.__all__, name
        assert getattr(energy, name) is getattr(home, name), name
    # one home each: no name is defined twice in the package
    assert len(energy.__all__) == len(set(energy.__all__))
