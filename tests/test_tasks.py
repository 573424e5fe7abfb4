"""The task language (duration, period, ranges of times) and the sizing of `plan --shift-h`."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from exolog.analysis import plan as plan_mod
from exolog.dynamics.device import DeviceSettings, default_device_toml
from exolog.analysis.plan import load_task, run_plan
from exolog.analysis.sizing import BATTERY_STEP_AH
from exolog.cli import main
from exolog.dynamics.physics import DeviceParams, load_device_params
from exolog.dynamics.scenarios import HARDWARE_TRUTH
from exolog.errors import ConfigError

from conftest import REPO

#: A short cycle, cheap to simulate.
LIGHT = 'load_kg = 3\ntheta0_deg = 15\ncycle = ["lift to 60 deg in 1 s", "lower to 20 deg in 1 s"]\n'


@pytest.fixture(scope="module")
def truth(tmp_path_factory):
    """The simulated device's parameters, without and with an ``[uncertainty]`` table."""
    folder = tmp_path_factory.mktemp("tasks")
    exact = folder / "truth.toml"
    exact.write_text(DeviceParams.from_model(HARDWARE_TRUTH).to_toml())
    unc = folder / "unc.toml"
    unc.write_text(exact.read_text() + "\n[uncertainty]\ninertia_kgm2 = 0.03\n"
                   "muscle1_gain_N_per_bar = 20.0\npressure_time_constant_s = 0.004\n")
    return load_device_params(exact), load_device_params(unc)


def _task(tmp_path, extra: str = "", body: str = LIGHT):
    f = tmp_path / "task.toml"
    f.write_text(extra + "\n" + body)
    return f


# -- the language ----------------------------------------------------------------------
@pytest.mark.parametrize("extra,reps,duration_s,period_s", [
    ('duration = "2 h"', math.ceil(7200 / 2.0), 7200.0, None),
    ('duration = "7 s"', 4, 7.0, None),                 # the cycle that starts at 6 s ends
    ('duration = "90 min"\nperiod = "20 s"', 270, 5400.0, 20.0),
    ('period = "1500 ms"\nrepetitions = 3', None, None, None),   # shorter than the cycle
    ('period = "0.5 min"\nrepetitions = 3', 3, None, 30.0),
    ('duration = "1 hour"\nperiod = "2 s"', 1800, 3600.0, 2.0),  # back to back
])
def test_duration_and_period(tmp_path, extra, reps, duration_s, period_s):
    f = _task(tmp_path, extra)
    if reps is None:
        with pytest.raises(ConfigError, match="shorter than the cycle"):
            load_task(f)
        return
    t = load_task(f)
    assert (t.repetitions, t.duration_s, t.period_s) == (reps, duration_s, period_s)
    assert t.idle_s == pytest.approx(0.0 if period_s is None else period_s - 2.0)
    d = t.to_dict()
    assert d["duration_s"] == duration_s and d["period_s"] == period_s


def test_step_units_include_hours(tmp_path):
    t = load_task(_task(tmp_path, body='load_kg = 1\ncycle = ["lift to 60 deg in 500 ms", '
                        '"hold for 0.01 h", "lower to 20 deg in 0.02 min"]\n'))
    assert [s.duration_s for s in t.steps] == pytest.approx([0.5, 36.0, 1.2])


def test_a_step_of_1e20_s_is_a_task_file_error(tmp_path):
    """It used to overflow an allocation inside the simulation (an internal error, exit 1)."""
    f = _task(tmp_path, body='load_kg = 2\ncycle = ["lift to 70 deg in 1.5 s", '
              '"hold for 1e20 s", "lower to 20 deg in 1.5 s"]\n')
    res = subprocess.run([sys.executable, "-m", "exolog", "plan", str(f)], cwd=REPO,
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 6, res.stderr
    err = res.stderr.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in res.stderr
    assert str(f) in err and "cycle[1]" in err and "1e20" in err and "1 h" in err


@pytest.mark.parametrize("extra,body,needle", [
    ('duration = "2"', LIGHT, "with its unit"),
    ("duration = 7200", LIGHT, "with its unit"),
    ('duration = "2 fortnights"', LIGHT, "with its unit"),
    ('duration = "0 h"', LIGHT, "positive"),
    ('duration = "1e20 s"', LIGHT, "outside the range of a duration"),
    ('duration = "nan h"', LIGHT, "with its unit"),
    ('period = "1e20 s"', LIGHT, "outside the range of a period"),
    ('period = "-3 s"', LIGHT, "positive"),
    ('period = "1 s"', LIGHT, "shorter than the cycle"),
    ('duration = "2 h"\nrepetitions = 4', LIGHT, "not both"),
    ("repetitions = 100000000", LIGHT, "until empty"),
    ('duration = "999 h"\nperiod = "1 ms"', 'load_kg = 1\ncycle = ["rest for 1 ms"]\n',
     "more than"),
    ("", 'load_kg = 1\ncycle = ["rest for 59 min", "hold for 59 min"]\n', "range of a cycle"),
    ("", 'load_kg = 1\ncycle = ["rest for 2 h"]\n', "range of a step"),
    ("", 'load_kg = 1\ncycle = ["rest for 0.1 ms"]\n', "range of a step"),
    ("", 'load_kg = 1\ncycle = ["lift to 60 deg in 5 ms", "lower to 20 deg in 1 s"]\n',
     "shorter than the controller's sample time (10 ms)"),
    ("battery_soc_start = 1.5", LIGHT, "battery_soc_start"),
    ('battery_soc_start = "full"', LIGHT, "battery_soc_start"),
])
def test_bad_times_are_task_file_errors(runner, tmp_path, extra, body, needle):
    f = _task(tmp_path, extra, body)
    res = runner.invoke(main, ["plan", str(f)])
    assert res.exit_code == 6, (res.exit_code, res.stderr)
    assert isinstance(res.exception, SystemExit), res.exception
    err = res.stderr.strip()
    assert len(err.splitlines()) == 1 and needle in err and str(f) in err


def test_examples_with_duration_and_period_load():
    t = load_task(REPO / "examples" / "tasks" / "shift_2kg_every_20s.toml")
    assert t.period_s == 20.0 and t.duration_s == 8 * 3600.0
    assert t.repetitions == 8 * 3600 // 20


# -- a period's idle -----------------------------------------------------------------
def test_period_adds_the_idle_and_its_extrapolation_matches_a_full_simulation(
        tmp_path, truth, monkeypatch):
    exact, _ = truth
    back_to_back = run_plan(load_task(_task(tmp_path)), params=exact, samples=1).runs[0]
    t = load_task(_task(tmp_path, 'period = "32 s"\nrepetitions = 5'))
    extrapolated = run_plan(t, params=exact, samples=1).runs[0]
    monkeypatch.setattr(plan_mod, "IDLE_SIM_S", 1000.0)   # simulate the whole idle
    full = run_plan(t, params=exact, samples=1).runs[0]
    a, b, c = (r.cycle.totals for r in (back_to_back, extrapolated, full))
    assert (a.duration_s, b.duration_s, c.duration_s) == pytest.approx((2.0, 32.0, 32.0))
    # 30 s idle, 10 s of it drawn at the rate of the simulated idle's end
    assert b.battery_J == pytest.approx(c.battery_J, rel=0.01)
    assert b.air_total_NL == pytest.approx(c.air_total_NL, rel=0.03)
    # the board runs through the idle: 30 s more of its power, at least
    d = DeviceSettings()
    assert b.electronics_electrical_J == pytest.approx(a.electronics_electrical_J
                                                       + 30.0 * d.board_power_W)
    assert b.battery_J > a.battery_J + 30.0 * d.board_power_W - 1e-9
    assert extrapolated.task_h == pytest.approx(5 * 32.0 / 3600.0)
    assert set(extrapolated.cycle.phases) == {"lift", "lower", "rest"}


# -- sizing --------------------------------------------------------------------------
def _device_file(tmp_path, d: DeviceSettings):
    f = tmp_path / f"device_{d.battery_capacity_Ah:g}_{d.tank_count}.toml"
    f.write_text(default_device_toml(d))
    return f


#: A pack with a closed form: no resistance, OCV 20 V empty to 30 V full, linear; the
#: cut-off at 22 V is a state of charge of 0.2. At a power P it lasts
#: ``Q ∫ OCV ds / P`` from the start charge s0 down to 0.2:
#: ``Q (20 (s0 - 0.2) + 5 (s0² - 0.04)) / P`` hours.
LINEAR_PACK = dict(battery_ocv_curve=((0.0, 20.0), (1.0, 30.0)), battery_cutoff_V=22.0,
                   battery_internal_resistance_ohm=0.0, battery_polarisation_resistance_ohm=0.0)


def _linear_pack_h(capacity_Ah: float, s0: float, power_W: float) -> float:
    return capacity_Ah * (20.0 * (s0 - 0.2) + 5.0 * (s0 ** 2 - 0.04)) / power_W


def test_sizing_matches_the_closed_form_without_uncertainty(tmp_path, truth):
    exact, _ = truth
    d = DeviceSettings(**LINEAR_PACK)
    r = run_plan(load_task(_task(tmp_path)), params=exact, device=d, samples=1, shift_h=3.0)
    run = r.runs[0]
    z = run.sizing
    a = run.autonomy
    assert a.battery_h == pytest.approx(_linear_pack_h(d.battery_capacity_Ah, 1.0,
                                                       a.battery_W), rel=1e-6)
    need_Ah = 3.0 / _linear_pack_h(1.0, 1.0, a.battery_W)
    assert z.battery_capacity_Ah == pytest.approx(
        math.ceil(need_Ah / BATTERY_STEP_AH - 1e-9) * BATTERY_STEP_AH)
    # air_h = n V_tank (p_start - p_min) / p_atm / rate
    per_tank_NL = a.air_usable_NL / d.tank_count
    assert z.tank_count == math.ceil(3.0 * a.air_NL_per_h / per_tank_NL)
    assert z.operating_h_p10 >= 3.0
    assert r.to_dict()["sizing"]["battery_capacity_Ah"] == z.battery_capacity_Ah


def test_sized_stores_last_the_shift_and_one_size_smaller_does_not(runner, tmp_path, truth):
    """A second plan with the sizes: lasts at P10; a tank fewer or 0.1 A·h less: not."""
    _, unc = truth
    shift = 4.0
    task = _task(tmp_path, 'repetitions = "until empty"')
    res = runner.invoke(main, ["plan", str(task), "--params", unc.source, "--samples", "8",
                               "--shift-h", str(shift), "--json"])
    assert res.exit_code == 0, (res.stderr, res.exception)
    z = json.loads(res.stdout)["sizing"]
    cap, n = z["battery_capacity_Ah"], z["tank_count"]
    assert z["percentile"] == 10 and n >= 2 and cap > BATTERY_STEP_AH

    def p10(capacity: float, tanks: int) -> float:
        f = _device_file(tmp_path, DeviceSettings(battery_capacity_Ah=capacity,
                                                  tank_count=tanks))
        out = runner.invoke(main, ["plan", str(task), "--params", unc.source, "--device",
                                   str(f), "--samples", "8", "--json"])
        assert out.exit_code == 0, (out.stderr, out.exception)
        return json.loads(out.stdout)["percentiles"]["operating_h"]["p10"]

    assert p10(cap, n) >= shift
    assert p10(round(cap - BATTERY_STEP_AH, 10), n) < shift
    assert p10(cap, n - 1) < shift


# -- the start state and the plan's battery ------------------------------------------
def test_battery_soc_start_follows_the_curve(tmp_path, truth):
    exact, _ = truth
    d = DeviceSettings(**LINEAR_PACK)
    full = run_plan(load_task(_task(tmp_path)), params=exact, device=d, samples=1).runs[0]
    t = load_task(_task(tmp_path, "battery_soc_start = 0.6"))
    part = run_plan(t, params=exact, device=d, samples=1)
    a = part.runs[0].autonomy
    assert a.battery_h == pytest.approx(_linear_pack_h(d.battery_capacity_Ah, 0.6,
                                                       a.battery_W), rel=1e-6)
    assert a.battery_h / full.autonomy.battery_h == pytest.approx(9.6 / 20.8, rel=1e-6)
    start = part.to_dict()["start"]
    assert start["state_of_charge"] == {"value": 0.6, "std": 0.0}
    assert start["source"] == "task file" and start["battery_cutoff_V"] == 22.0
    # below the cut-off already: nothing left
    t0 = load_task(_task(tmp_path, "battery_soc_start = 0.1"))
    assert run_plan(t0, params=exact, device=d, samples=1).runs[0].autonomy.battery_h == 0


def test_a_start_charge_with_a_std_gives_the_interval_it_implies(tmp_path, truth):
    """On the linear pack, hours = Q (20 (s - 0.2) + 5 (s² - 0.04)) / P: a charge of
    0.6 ± 0.05 spreads P10-P90 by about 2 · 1.2816 · 0.05 · Q (20 + 10 · 0.6) / P."""
    import dataclasses

    from exolog.analysis.planstate import StartState

    exact, _ = truth
    d = DeviceSettings(**LINEAR_PACK)
    t = dataclasses.replace(load_task(_task(tmp_path)),
                            start_state=StartState(soc=0.6, soc_std=0.05, source="test"))
    r = run_plan(t, params=exact, device=d, samples=4000)
    run = r.runs[0]
    q = run.percentiles["battery_h"]
    per_soc = d.battery_capacity_Ah * 26.0 / run.autonomy.battery_W
    assert q["p90"] - q["p10"] == pytest.approx(2 * 1.2816 * 0.05 * per_soc, rel=0.05)
    assert q["p50"] == pytest.approx(run.autonomy.battery_h, rel=0.01)
    assert run.samples == 4000 and len(run.sample_cycles) == 4000


def test_plan_battery_is_the_circuit_stepped_to_its_cut_off(tmp_path, truth):
    """The plan's time to the cut-off against the circuit stepped sample by sample."""
    from exolog.dynamics.battery import BatteryModel, discharge

    exact, _ = truth
    # a small pack, so that stepping it to the cut-off is short; R0 and the RC pair on
    d = DeviceSettings(battery_capacity_Ah=0.02, battery_internal_resistance_ohm=0.3)
    t = load_task(_task(tmp_path, "battery_soc_start = 0.5"))
    r = run_plan(t, params=exact, device=d, samples=1)
    run = r.runs[0]
    from exolog.analysis.plan import _setup, simulate_cycle

    cyc = simulate_cycle(r.params, "suboptimal", _setup(t, r.params.sample_time_s), d)
    ts = r.params.sample_time_s
    reps = int(math.ceil(1.5 * run.autonomy.battery_h * 3600.0 / cyc.totals.duration_s))
    steps = discharge(BatteryModel.from_device(d), 0.5, ts, power_W=np.tile(cyc.duty_W, reps))
    k = steps.first_below(d.battery_cutoff_V)
    assert k is not None
    assert run.autonomy.battery_h == pytest.approx(k * ts / 3600.0, rel=0.02)


def test_sizing_says_when_no_store_is_enough(tmp_path, truth):
    exact, _ = truth
    r = run_plan(load_task(_task(tmp_path)), params=exact, samples=1, shift_h=900.0)
    z = r.runs[0].sizing
    assert z.tank_count is None and z.battery_capacity_Ah is None and "100 tanks" in z.note
    assert any("100 tanks" in w for w in r.warnings)


@pytest.mark.parametrize("value", ["0", "-2", "nan", "1e20"])
def test_bad_shift_is_a_usage_error(runner, value):
    res = runner.invoke(main, ["plan", str(REPO / "examples" / "tasks" / "lift_5kg.toml"),
                               "--shift-h", value])
    assert res.exit_code == 2 and "--shift-h" in res.stderr


def test_schema_lists_every_task_key_and_the_time_units():
    schema = json.loads((REPO / "schemas" / "exolog.Task.json").read_text())
    assert set(schema["properties"]) == set(plan_mod.TASK_KEYS)
    import re

    step = re.compile(schema["properties"]["cycle"]["items"]["pattern"])
    period = re.compile(schema["properties"]["period"]["pattern"])
    for text in ("hold for 0.5 h", "lift to 70 deg in 1.5 s", "rest for 200 ms"):
        assert step.match(text)
    assert period.match("20 s") and period.match("2 h") and not period.match("20")


@pytest.fixture(scope="module")
def part_used_log(tmp_path_factory):
    """A lift session whose pack is the device's circuit started at 60 %, its tank leaking.

    The bus voltage is the circuit's terminal voltage stepped under the logged motor
    current plus the board's and valves' draw: the truth of the end charge.
    """
    from exolog.dynamics.battery import BatteryModel, discharge
    from exolog.dynamics.scenarios import START_NS, simulate_scenario
    from exolog.io.writer import Stream, write_log

    d = DeviceSettings()
    sim = simulate_scenario("lift", seed=11, duration_s=60.0, leak_NL_per_min=0.5)
    streams = []
    for s in sim.streams:
        if s.topic == "/exo/power":
            t = np.asarray(s.log_time_ns)
            dt = float(np.median(np.diff(t))) / 1e9
            amps = np.asarray(s.fields["motor_current_A"]) + (d.board_power_W + 3.0) / 25.0
            steps = discharge(BatteryModel.from_device(d), 0.6, dt, current_A=amps)
            s = Stream(s.topic, s.log_time_ns, {**s.fields, "bus_voltage_V": steps.terminal_V})
            end_soc = float(steps.soc[-1] - amps[-1] * dt / 3600.0 / d.battery_capacity_Ah)
        streams.append(s)
    path = tmp_path_factory.mktemp("from") / "part_used.mcap"
    write_log(path, sim.info, streams, start_ns=START_NS)
    return path, end_soc


def test_plan_from_a_log_starts_at_its_end_state(runner, tmp_path, truth, part_used_log):
    from exolog.io import read_log

    log, end_soc = part_used_log
    exact, _ = truth
    task = _task(tmp_path, "battery_soc_start = 0.9")
    res = runner.invoke(main, ["plan", str(task), "--params", exact.source, "--from", str(log),
                               "--json"])
    assert res.exit_code == 0, (res.stderr, res.exception)
    out = json.loads(res.stdout)
    st = out["start"]
    assert st["source"] == str(log)
    assert st["state_of_charge"]["value"] == pytest.approx(end_soc, abs=0.05)
    assert "battery_soc_start replaced" in res.stderr
    tank = read_log(log).power_raw["tank_pressure_bar"]
    assert st["tank_pressure_bar"] == pytest.approx(float(tank[np.isfinite(tank)][-1]), abs=0.05)
    assert st["leak_NL_per_min"] == pytest.approx(0.5, rel=0.3)
    # against the same task stated in its file: the same charge and tank, no leak
    same = _task(tmp_path, f"battery_soc_start = {st['state_of_charge']['value']!r}\n"
                 f"tank_start_bar = {st['tank_pressure_bar']!r}")
    ref = run_plan(load_task(same), params=exact, samples=1).runs[0].autonomy
    a = out["controllers"]["suboptimal"]["autonomy"]
    assert a["air_usable_NL"] == pytest.approx(ref.air_usable_NL)
    rate = ref.air_NL_per_h / 60.0                     # NL/min of the muscles
    assert a["air_h"] == pytest.approx(ref.air_h * rate / (rate + st["leak_NL_per_min"]))
    dev = DeviceSettings()
    if (st["battery_internal_resistance_ohm"], st["battery_polarisation_resistance_ohm"],
            st["battery_polarisation_time_constant_s"]) == (
            dev.battery_internal_resistance_ohm, dev.battery_polarisation_resistance_ohm,
            dev.battery_polarisation_time_constant_s):   # the log did not move the priors
        assert a["battery_h"] == pytest.approx(ref.battery_h, rel=1e-6)
    assert a["battery_h"] < 0.7 * run_plan(load_task(_task(tmp_path)), params=exact,
                                           samples=1).runs[0].autonomy.battery_h
    # no [uncertainty]: the interval is the start state's (its charge's std, its R0's)
    q = out["percentiles"]["battery_h"]
    assert out["controllers"]["suboptimal"]["samples"] == 200
    assert q["p10"] < a["battery_h"] < q["p90"]
    assert "the interval is the start state's alone" in res.stderr


@pytest.mark.slow
def test_plan_from_a_drained_session_matches_the_simulated_time_to_cut_off(tmp_path, truth):
    """The drain scenario (motor-heavy, NMC pack from 60 %) simulated on to its cut-off:
    the plan of the same cycle, started from the log, gives the time left."""
    from exolog.dynamics.scenarios import HARDWARE_TRUTH, START_NS, simulate_scenario
    from exolog.io import read_log
    from exolog.io.writer import write_log
    from exolog.analysis.planstate import start_from_log

    exact, _ = truth
    d = DeviceSettings()
    sim = simulate_scenario("drain", seed=1, duration_s=60.0, device=d, battery_soc_start=0.6,
                            to_cutoff=True)
    log = tmp_path / "drain.mcap"
    write_log(log, sim.info, sim.streams, start_ns=START_NS)
    task = _task(tmp_path, body=(
        f"load_kg = 5\ntheta0_deg = {math.degrees(HARDWARE_TRUTH.theta0_rad)!r}\n"
        'cycle = ["move to 90 deg in 0.8 s", "hold for 0.3 s", "move to 20 deg in 0.8 s", '
        '"hold for 0.3 s"]\n[controller.pdg]\nmotor_share = 1.0\n'))
    t = start_from_log(load_task(task), read_log(log), d, exact)
    assert t.start().soc == pytest.approx(sim.truth["state_of_charge_end"], abs=0.05)
    a = run_plan(t, params=exact, device=d, controller="pdg", samples=1).runs[0].autonomy
    assert a.battery_h == pytest.approx(sim.truth["time_to_cutoff_s"] / 3600.0, rel=0.10)


def test_a_session_ending_with_its_tank_spent_leaves_no_air(tmp_path, truth):
    import dataclasses

    from exolog.analysis.planstate import StartState

    exact, _ = truth
    t = dataclasses.replace(load_task(_task(tmp_path)),
                            start_state=StartState(tank_bar=0.3, source="spent.mcap"))
    r = run_plan(t, params=exact, samples=1)
    a = r.runs[0].autonomy
    assert a.air_h == pytest.approx(0.0, abs=1e-6) and a.limiting == "air"
    assert any("no air is left" in w for w in r.warnings)
    # stated in a task file, the same tank is the file's mistake
    with pytest.raises(ConfigError, match="minimum supply"):
        run_plan(load_task(_task(tmp_path, "tank_start_bar = 0.3")), params=exact, samples=1)
