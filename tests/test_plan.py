"""exolog plan: task files, agreement with `energy` on a simulated log, percentiles."""

from __future__ import annotations

import json
import math

import pytest

from exolog.cli import main
from exolog.dynamics.device import DeviceSettings
from exolog.dynamics.controllers import SUBOPTIMAL_ABSOLUTE
from exolog.analysis.energy import session_energy
from exolog.errors import ConfigError
from exolog.io import read_log
from exolog.io.writer import write_log
from exolog.dynamics.physics import DeviceParams, load_device_params
from exolog.analysis.plan import load_task, run_plan
from exolog.dynamics.scenarios import HARDWARE_TRUTH, START_NS, simulate_scenario

from conftest import REPO

LIFT_TASK = REPO / "examples" / "tasks" / "lift_5kg.toml"


@pytest.fixture(scope="module")
def truth_params(tmp_path_factory):
    """The simulated device's true parameters as a params file (as if identified)."""
    path = tmp_path_factory.mktemp("plan") / "truth.toml"
    path.write_text(DeviceParams.from_model(HARDWARE_TRUTH).to_toml())
    return path


def test_example_tasks_load():
    for f in sorted((REPO / "examples" / "tasks").glob("*.toml")):
        t = load_task(f)
        assert t.steps and t.cycle_s > 0
    t = load_task(LIFT_TASK)
    assert [s.phase for s in t.steps] == ["lift", "hold", "lower", "rest"]
    assert t.cycle_s == pytest.approx(11.0) and t.repetitions == 10


def test_plan_agrees_with_energy_on_a_simulated_log(truth_params, tmp_path):
    sim = simulate_scenario("lift", seed=7, duration_s=45.0)
    path = tmp_path / "lift.mcap"
    write_log(path, sim.info, sim.streams, start_ns=START_NS)
    e = session_energy(read_log(path))
    cycles = e.complete_cycles()
    assert len(cycles) == 4
    k = len(cycles)
    log_air = sum(c.totals.air_NL[0] for c in cycles) / k
    log_motor = sum(c.totals.motor_electrical_J for c in cycles) / k
    log_valves = sum(c.totals.valves_electrical_J for c in cycles) / k
    log_batt = sum(c.totals.battery_J for c in cycles) / k
    # The plan runs the law the simulated device ran, without the valves' dead band.
    task = load_task(LIFT_TASK)
    assert sim.info.controller_params == {}   # read as exolog's law before
    task.controller_settings["suboptimal"] = dict(SUBOPTIMAL_ABSOLUTE)
    r = run_plan(task, params=load_device_params(truth_params), samples=1,
                 device=DeviceSettings(valve_deadband_bar=0.0))
    c = r.runs[0].cycle.totals
    assert c.duration_s == pytest.approx(11.0)
    assert c.air_NL[0] == pytest.approx(log_air, rel=0.10)
    assert c.motor_electrical_J == pytest.approx(log_motor, rel=0.10)
    assert c.valves_electrical_J == pytest.approx(log_valves, rel=0.05)
    assert c.battery_J == pytest.approx(log_batt, rel=0.03)
    assert r.runs[0].cycle.tracking_max_deg < 2.0
    # 10 cycles is ten times one cycle, plus the start-up fill
    run = r.runs[0]
    assert run.task_air_NL == pytest.approx(10 * c.air_total_NL + run.cycle.startup_air_NL)


def test_uncertainty_gives_ordered_percentiles(truth_params, tmp_path):
    p = tmp_path / "unc.toml"
    p.write_text(truth_params.read_text() + "\n[uncertainty]\ninertia_kgm2 = 0.03\n"
                 "muscle1_gain_N_per_bar = 20.0\npressure_time_constant_s = 0.004\n")
    r = run_plan(load_task(LIFT_TASK), params=load_device_params(p), samples=24)
    q = r.runs[0].percentiles
    assert r.runs[0].samples == 24
    for key in ("muscle1_air_NL", "motor_electrical_J", "operating_h", "cycles"):
        assert q[key]["p10"] <= q[key]["p50"] <= q[key]["p90"]
    assert q["muscle1_air_NL"]["p90"] > q["muscle1_air_NL"]["p10"]


def test_compare_all_controllers(runner, truth_params):
    res = runner.invoke(main, ["plan", str(LIFT_TASK), "--params", str(truth_params),
                               "--controller", "all", "--json"])
    assert res.exit_code == 0, res.stderr
    d = json.loads(res.stdout)
    assert set(d["controllers"]) == {"suboptimal", "suboptimal-paper", "pdg"}
    for c in d["controllers"].values():
        e = c["energy_per_cycle"]
        assert {"muscle1", "muscle2", "motor", "valves", "electronics"} <= set(e)
        assert "tracking_rms_deg" in e and "operating_h" in c["autonomy"]
    # the paper's law does not hold 5 kg at 10 ms (DESIGN.md §1): said, not hidden
    assert d["controllers"]["suboptimal-paper"]["energy_per_cycle"]["tracking_max_deg"] > 5
    assert "suboptimal-paper" in res.stderr and "misses the task" in res.stderr
    text = runner.invoke(main, ["plan", str(LIFT_TASK), "--params", str(truth_params),
                                "--controller", "all"])
    assert text.exit_code == 0 and "pdg" in text.stdout and "autonomy" in text.stdout


def test_until_empty(tmp_path, truth_params):
    t = tmp_path / "t.toml"
    t.write_text('load_kg = 5\nrepetitions = "until empty"\ncycle = ["lift to 70 deg in '
                 '1.5 s", "hold for 5 s", "lower to 20 deg in 1.5 s", "rest for 3 s"]\n')
    r = run_plan(load_task(t), params=load_device_params(truth_params), samples=1)
    run = r.runs[0]
    assert run.task_cycles == run.autonomy.cycles > 0
    a = run.autonomy
    assert a.operating_h == min(a.battery_h, a.air_h)
    # the cycles that fit, by hand
    c = run.cycle.totals
    assert a.cycles == math.floor(min(a.battery_usable_J / c.battery_J,
                                      (a.air_usable_NL - run.cycle.startup_air_NL)
                                      / c.air_total_NL))
    assert run.task_air_NL <= a.air_usable_NL


GOOD = ['"lift to 70 deg in 1.5 s"', '"hold for 5 s"', '"lower to 20 deg in 1.5 s"',
        '"rest for 3 s"']


def _task(tmp_path, cycle=None, extra=""):
    f = tmp_path / "task.toml"
    steps = ", ".join(cycle or GOOD)
    f.write_text(f"load_kg = 5\n{extra}\ncycle = [{steps}]\n")
    return f


@pytest.mark.parametrize("cycle,extra,needle", [
    (['"jump to 70 deg in 1 s"', '"rest for 2 s"'], "", "unknown step"),
    (['"lift to 120 deg in 1.5 s"', '"lower to 20 deg in 1 s"'], "", "working range"),
    (['"lift to 10 deg in 1.5 s"'], "", "working range"),
    (['"lift to 70 deg in 1.5 s"', '"hold for -5 s"', '"lower to 20 deg in 1 s"'], "",
     "positive"),
    (['"lift to 70 deg in 0 s"', '"lower to 20 deg in 1 s"'], "", "positive"),
    (None, "tank_start_bar = 3\nmin_supply_bar = 5", "below the minimum supply"),
    (None, "weight_kg = 3", "unknown key 'weight_kg'"),
    (None, "repetitions = -2", "repetitions"),
    (['"lift to 70 deg in 1.5 s"'], "", "end it where it starts"),
    (['"lower to 70 deg in 1.5 s"', '"lower to 20 deg in 1 s"'], "", "must go down"),
])
def test_bad_task_file_is_one_line(runner, tmp_path, cycle, extra, needle):
    f = _task(tmp_path, cycle, extra)
    with pytest.raises(ConfigError):
        load_task(f)
    res = runner.invoke(main, ["plan", str(f)])
    assert res.exit_code == 6, (res.exit_code, res.stderr)
    err = res.stderr.strip()
    assert len(err.splitlines()) == 1
    assert isinstance(res.exception, (SystemExit, type(None))), res.exception
    assert needle in err and str(f) in err


def test_auto_min_supply_above_tank_is_refused(runner, tmp_path):
    f = _task(tmp_path, None, "tank_start_bar = 0.2")
    res = runner.invoke(main, ["plan", str(f)])
    assert res.exit_code == 6 and "minimum supply pressure" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


def test_bad_uncertainty_key(runner, tmp_path, truth_params):
    p = tmp_path / "p.toml"
    p.write_text(truth_params.read_text() + "\n[uncertainty]\nmass_kg = 1.0\n")
    res = runner.invoke(main, ["plan", str(LIFT_TASK), "--params", str(p)])
    assert res.exit_code == 6 and "mass_kg" in res.stderr


def test_each_controller_has_chatter_per_phase_and_its_motor_rms(runner):
    res = runner.invoke(main, ["plan", str(LIFT_TASK), "--controller", "all", "--json"])
    assert res.exit_code == 0 and res.exception is None, res.stderr
    doc = json.loads(res.stdout)
    for name, c in doc["controllers"].items():
        assert set(c["chatter"]) == {"lift", "hold", "lower", "rest"}, name
        assert set(c["chatter"].values()) <= {"steady", "chatter"}
        assert 0.0 <= c["motor_rms_torque_Nm"] < 28.0
        assert c["motor_rms_torque_Nm"] == c["energy_per_cycle"]["motor_heat"]["rms_torque_Nm"]
    # PD+G holds a 5 kg load with the motor steadily; it is no limit cycle
    assert set(doc["controllers"]["pdg"]["chatter"].values()) == {"steady"}
    first = doc["controllers"][doc["controller"]]
    assert doc["chatter"] == first["chatter"]
    assert doc["motor_rms_torque_Nm"] == first["motor_rms_torque_Nm"]


def test_the_motor_heat_ends_the_shift_when_the_rating_is_low():
    from exolog.dynamics.device import DeviceSettings

    d = DeviceSettings(motor_continuous_torque_Nm=1.0, motor_thermal_time_constant_s=60.0,
                       battery_capacity_Ah=50.0)
    r = run_plan(load_task(LIFT_TASK), device=d, controller="pdg", samples=1)
    c, a = r.runs[0].cycle, r.runs[0].autonomy
    assert c.motor_heat.exceeds and c.motor_rms_torque_Nm > 1.0
    assert a.limiting == "motor heat"
    assert a.operating_h == pytest.approx(c.motor_heat.time_to_limit_h)
    assert a.operating_h < min(a.battery_h, a.air_h)
    assert a.cycles == math.floor(a.operating_h * 3600.0 / c.totals.duration_s)


def test_equal_muscle_volumes_give_the_kernels_constant_volume_air():
    import numpy as np

    from exolog.dynamics.air import trajectory_air_ticks_NL
    from exolog.dynamics.device import DeviceSettings, air_mass_kg, normal_litres
    from exolog.analysis.plan import _setup
    from exolog.dynamics.controllers import nominal_model
    from exolog.dynamics.simulate import closed_loop

    task = load_task(LIFT_TASK)
    p = task.session_facts().replace(pressure_time_constant_s=0.03)
    setup = _setup(task, p.sample_time_s)
    tr = closed_loop(p, "pdg", setup.ref_th, setup.ref_om, substeps=10,
                     controller_model=nominal_model(p))
    const = DeviceSettings(muscle_volume_at_max_contraction_L=0.25)
    old = np.asarray(normal_litres(air_mass_kg(tr.pressure_rise_bar, const), const))
    assert np.array_equal(trajectory_air_ticks_NL(tr, const), old)
    # the default muscles grow: the lift draws more while M1 shortens under pressure
    grown = trajectory_air_ticks_NL(tr, DeviceSettings())
    assert grown[:, 0].sum() > 1.1 * old[:, 0].sum()
