"""The battery model, its reading from a log, the tank's leak and the time left.

Truth: the circuit stepped sample by sample, closed forms, and the simulator's
battery and tank run past the log's end (to the cut-off, to the minimum supply).
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from exolog.analysis.autonomy import session_autonomy
from exolog.dynamics.battery import BatteryModel, chemistry_curve, discharge, time_to_cutoff
from exolog.analysis.battery import identify_battery
from exolog.dynamics.device import DeviceSettings, default_device_toml, load_device
from exolog.analysis.energy.session import session_energy
from exolog.analysis.tank import (AIR_ESTIMATE_REL_STD, LEAK_SIGNIFICANCE, leak_text,
                                  session_tank_state, tank_state)
from exolog.dynamics.scenarios import simulate_scenario
from exolog.io import read_log
from exolog.io.writer import write_log

from conftest import REPO


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "exolog", *args], capture_output=True,
                          text=True, cwd=REPO, timeout=120)


def _device(runner, *args: str):
    from exolog.cli import main

    return runner.invoke(main, ["device", *args])


# -- the device file ----------------------------------------------------------------------
@pytest.mark.parametrize("text, needle", [
    ("battery_ocv_curve = [[0, 20], [0.5, 19], [1, 25]]", "voltages are not ascending"),
    ("battery_ocv_curve = [[0.5, 20], [0.2, 22], [1, 25]]", "states of charge are not ascending"),
    ("battery_ocv_curve = [[0, 20], [1.5, 25]]", "outside 0..1"),
    ("battery_cutoff_V = 30.0", "not below the pack's full voltage 29.4 V"),
    ("battery_ocv_curve = [[0, 20], [1, 25]]\nbattery_cutoff_V = 25.5", "not below"),
    ('battery_chemistry = "nicd"', "battery_chemistry must be one of"),
    ("battery_cells_series = 7.5", "whole number"),
    ('battery_ocv_curve = "linear"', "battery_ocv_curve must be a list"),
])
def test_bad_battery_settings_are_exit_6_naming_file_and_key(tmp_path, runner, text, needle):
    f = tmp_path / "dev.toml"
    f.write_text(text + "\n")
    r = _device(runner, str(f))
    assert r.exit_code == 6, r.output
    assert str(f) in r.stderr and needle in r.stderr
    key = text.split("=")[0].strip() if "cutoff" not in text else "battery_cutoff_V"
    assert key in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_a_bad_curve_is_exit_6_from_the_command_line_too(tmp_path):
    f = tmp_path / "dev.toml"
    f.write_text("battery_ocv_curve = [[0, 20], [0.5, 19], [1, 25]]\n")
    r = _run("device", str(f))
    assert r.returncode == 6 and "battery_ocv_curve" in r.stderr and str(f) in r.stderr
    assert "Traceback" not in r.stderr


def test_device_file_prints_and_reads_back_the_battery(tmp_path):
    text = default_device_toml()
    assert 'battery_chemistry = "nmc"' in text and "battery_cells_series = 7" in text
    assert 'battery_ocv_curve = "chemistry"' in text and "[1.0, 29.4]" in text
    f = tmp_path / "lfp.toml"
    f.write_text('battery_chemistry = "lfp"\nbattery_cells_series = 8\n'
                 "battery_cutoff_V = 21.5\n")
    d = load_device(f)
    assert d.ocv_curve == chemistry_curve("lfp", 8) and d.ocv_curve[-1][1] == pytest.approx(28.8)
    g = tmp_path / "table.toml"
    g.write_text("battery_ocv_curve = [[0.0, 20.0], [0.5, 24.0], [1.0, 26.0]]\n")
    d2 = load_device(g)
    assert d2.battery_ocv_curve == ((0.0, 20.0), (0.5, 24.0), (1.0, 26.0))
    again = tmp_path / "again.toml"
    again.write_text(default_device_toml(d2))
    assert load_device(again).battery_ocv_curve == d2.battery_ocv_curve
    out = json.loads(_device(CliRunner(), str(g), "--json").stdout)["device"]
    assert out["battery_ocv_curve"] == [[0.0, 20.0], [0.5, 24.0], [1.0, 26.0]]


# -- the forecast against the circuit stepped --------------------------------------------------
def _linear(**kw) -> BatteryModel:
    base = dict(soc=(0.0, 1.0), ocv_V=(20.0, 28.0), capacity_Ah=1.0, r0_ohm=0.1, r1_ohm=0.0,
                tau1_s=10.0, cutoff_V=22.0, ocv_std_V=0.07)
    base.update(kw)
    return BatteryModel(**base)


def test_time_to_cutoff_closed_form_for_a_current_duty():
    # OCV 20 + 8 s, peaks of 4 A through 0.1 ohm: cut when 20 + 8 s - 0.4 = 22 -> s = 0.3
    m = _linear()
    duty = np.r_[np.full(10, 4.0), np.full(30, 0.5)]      # mean 1.375 A
    t = time_to_cutoff(m, 0.8, 0.1, current_A=duty)
    assert t == pytest.approx(3600.0 * 1.0 * (0.8 - 0.3) / 1.375, rel=1e-3)
    assert time_to_cutoff(m, 0.25, 0.1, current_A=duty) == 0.0


@pytest.mark.parametrize("soc0, kind", [(0.6, "power"), (0.95, "power"), (0.5, "current")])
def test_time_to_cutoff_matches_the_stepped_circuit(soc0, kind):
    m = BatteryModel.from_device(DeviceSettings(battery_capacity_Ah=0.3))
    duty = np.r_[np.full(15, 90.0), np.full(35, 12.0)]
    if kind == "current":
        duty = duty / 25.0
    kw = {"power_W" if kind == "power" else "current_A": duty}
    est = time_to_cutoff(m, soc0, 0.1, **kw)
    run = discharge(m, soc0, 0.1, **{k: np.tile(v, 2000) for k, v in kw.items()})
    k = run.first_below(m.cutoff_V)
    assert k is not None
    assert est == pytest.approx(k * 0.1, rel=0.02)


def test_identify_reads_r0_the_rc_pair_and_the_charge_of_a_known_circuit():
    truth = _linear(r0_ohm=0.15, r1_ohm=0.06, tau1_s=20.0, soc=(0.0, 0.5, 1.0),
                    ocv_V=(20.0, 25.0, 28.0))
    rng = np.random.default_rng(1)
    # current steps every 0.5-5 s between 0.2 and 4 A, 10 min at 10 Hz
    cur = np.concatenate([np.full(rng.integers(5, 50), rng.uniform(0.2, 4.0))
                          for _ in range(400)])[:6000]
    run = discharge(truth, 0.7, 0.1, current_A=cur)
    # the logged voltage is after each period's current: the next sample's state
    v = run.terminal_V + rng.normal(0.0, 0.005, len(cur))
    t = np.arange(len(cur)) * 0.1
    prior = truth.replace(r0_ohm=0.05, r1_ohm=0.01, tau1_s=60.0)
    fit = identify_battery(t, v, cur, prior)
    assert fit.r0_ohm.source == "identified" and fit.r1_ohm.source == "identified"
    assert fit.r0_ohm.value == pytest.approx(0.15, rel=0.05)
    assert abs(fit.r0_ohm.value - 0.15) < 4 * fit.r0_ohm.std + 0.003
    assert fit.r1_ohm.value == pytest.approx(0.06, rel=0.3)
    assert fit.soc_start.value == pytest.approx(0.7, abs=0.02)
    assert fit.soc_end.value == pytest.approx(run.soc[-1], abs=0.02)


def test_a_steady_current_keeps_the_prior_and_says_so():
    m = _linear()
    cur = np.full(3000, 1.0)
    run = discharge(m, 0.6, 0.1, current_A=cur)
    fit = identify_battery(np.arange(3000) * 0.1, run.terminal_V, cur,
                           m.replace(r0_ohm=0.2))
    assert fit.r0_ohm.source == "prior" and fit.r0_ohm.value == 0.2
    assert any("hardly varies" in n for n in fit.notes)


def test_leak_from_a_tank_that_drops_more_than_the_muscles_draw():
    d = DeviceSettings()
    t = np.arange(0.0, 300.0, 0.1)
    muscles = 3.0 / 60.0 * t                          # 3 NL/min
    leak = 0.5 / 60.0 * t
    nv = d.tank_count * d.tank_volume_L / d.p_atm_bar
    p = 6.5 - (muscles + leak) / nv + np.random.default_rng(0).normal(0, 0.003, len(t))
    st = tank_state(t, p, muscles, d)
    assert st.leak_NL_per_min.value == pytest.approx(0.5, abs=0.05)
    assert st.end_bar.value == pytest.approx(6.5 - (3.5 * 300 / 60) / nv, abs=0.005)


def _swapped_tank(d: DeviceSettings, leak: float, noise_bar: float, seed: int = 0):
    """A tank drawn at 3 NL/min plus ``leak`` and swapped for a full one at 3.5 bar."""
    t = np.arange(0.0, 600.0, 0.1)
    nv = d.tank_count * d.tank_volume_L / d.p_atm_bar
    muscles = 3.0 / 60.0 * t
    drop = (muscles + leak / 60.0 * t) / nv
    p = 10.0 - np.mod(drop, 6.5)          # swapped at 3.5 bar
    p += np.random.default_rng(seed).normal(0, noise_bar, len(t))
    return t, p, muscles, 10.0 - np.mod(drop[-1], 6.5)


def test_the_leak_is_read_over_every_tank_a_session_swaps_in():
    d = DeviceSettings(tank_volume_L=0.5, tank_count=1)
    t, p, muscles, end = _swapped_tank(d, 0.4, 0.0)
    st = tank_state(t, p, muscles, d)
    assert st is not None and any("swapped" in n for n in st.notes)
    # noise-free: the line is exact over the stretches, the swaps' rises take no part
    assert st.leak_NL_per_min.value == pytest.approx(0.4, abs=1e-9)
    assert st.end_bar.value == pytest.approx(end, abs=1e-6)
    assert st.muscles_NL_per_min == pytest.approx(3.0, rel=1e-9)
    # the muscles' air model's share of the std, and the samples' (none here)
    assert st.leak_NL_per_min.std == pytest.approx(AIR_ESTIMATE_REL_STD * 3.0, rel=1e-6)
    # with the sensor's noise, every stretch read gives a sharper leak than the last alone
    t, p, muscles, _ = _swapped_tank(d, 0.4, 0.01, seed=1)
    st = tank_state(t, p, muscles, d)
    last = t >= t[np.flatnonzero(np.diff(p) > 1.0)[-1] + 1]
    alone = tank_state(t[last], p[last], muscles[last], d)
    assert alone is not None and len(alone.notes) == 0
    assert st.leak_samples_std_NL_per_min < 0.6 * alone.leak_samples_std_NL_per_min
    assert abs(st.leak_NL_per_min.value - 0.4) < 4 * st.leak_samples_std_NL_per_min


def test_the_leak_is_one_estimate_for_the_time_left_the_fleet_and_the_report(tmp_path):
    from exolog.app.batch.row import energy_columns
    from exolog.report.data import _autonomy

    sim = simulate_scenario("lift", seed=4, duration_s=25.0, leak_NL_per_min=0.8)
    path = tmp_path / "leak.mcap"
    write_log(path, sim.info, sim.streams, start_ns=sim.start_ns)
    log = read_log(path)
    aut = session_autonomy(log)
    leak = aut.remaining.leak_NL_per_min
    row = energy_columns(aut.energy, aut, log)
    assert (row["leak_NL_per_min"], row["leak_NL_per_min_std"]) == (leak.value, leak.std)
    assert _autonomy(aut).leak_NL_per_min == leak.value
    assert abs(leak.value - 0.8) < 3 * leak.std


def _leak_z(tmp_path: Path, seed: int, duration_s: float, d: DeviceSettings) -> tuple[float, int]:
    sim = simulate_scenario("lift", seed=seed, duration_s=duration_s, device=d,
                            leak_NL_per_min=0.5)
    path = tmp_path / f"leak_{seed}_{duration_s:g}.mcap"
    write_log(path, sim.info, sim.streams, start_ns=sim.start_ns)
    log = read_log(path)
    en = session_energy(log, device=d)
    st = session_tank_state(log, en.ticks.air_NL.sum(axis=1), d)
    assert st is not None
    path.unlink()
    return (st.leak_NL_per_min.value - 0.5) / st.leak_NL_per_min.std, sim.truth["tank_swaps"]


@pytest.mark.slow
@pytest.mark.parametrize("duration_s, tank_L, seeds", [(34.0, 4.0, 30), (120.0, 0.5, 15)],
                         ids=["one tank", "four swaps"])
def test_leak_std_covers_the_truth_with_and_without_swaps(tmp_path, duration_s, tank_L, seeds):
    d = DeviceSettings(tank_volume_L=tank_L, tank_count=2 if tank_L == 4.0 else 1)
    zs, swaps = zip(*(_leak_z(tmp_path, s, duration_s, d) for s in range(seeds)))
    assert min(swaps) == max(swaps) == (0 if tank_L == 4.0 else 4)
    z = np.asarray(zs)
    # 3 std hold 99.7 % of normal errors; and a std inflated to be safe would pass
    # that, so the errors' RMS in units of std must not be far below 1 either.
    assert np.mean(np.abs(z) <= 3) >= 0.99, sorted(np.round(np.abs(z), 2))
    assert 0.5 <= float(np.sqrt(np.mean(z ** 2))) <= 1.6, z
    # unbiased: the mean error is within what the seeds' scatter allows
    assert abs(float(np.mean(z))) < 3 / math.sqrt(seeds), z


# -- against the simulator's truth ------------------------------------------------------------
def _drain(tmp_path: Path, d: DeviceSettings, soc: float, seed: int = 0,
           duration_s: float = 90.0) -> tuple[dict, object]:
    sim = simulate_scenario("drain", seed=seed, duration_s=duration_s, device=d,
                            battery_soc_start=soc, to_cutoff=True)
    path = tmp_path / f"drain_{soc}.mcap"
    write_log(path, sim.info, sim.streams, start_ns=sim.start_ns)
    return sim.truth, session_autonomy(read_log(path), device=d)


def _check_battery(truth: dict, rep, soc_tol: float = 0.05, rel: float = 0.10) -> None:
    r = rep.remaining
    true_h = truth["time_to_cutoff_s"] / 3600.0
    assert r.battery_source == "log"
    assert r.battery_h.p50 == pytest.approx(true_h, rel=rel)
    assert r.battery_h.p10 <= true_h <= r.battery_h.p90
    assert r.state_of_charge_end.value == pytest.approx(truth["state_of_charge_end"],
                                                        abs=soc_tol)


@pytest.mark.parametrize("soc", [0.6, pytest.param(0.95, marks=pytest.mark.slow)])
def test_time_left_of_a_small_nmc_pack_matches_the_simulated_cutoff(tmp_path, soc):
    d = DeviceSettings(battery_capacity_Ah=0.12)    # small: the run to cut-off stays short
    truth, rep = _drain(tmp_path, d, soc)
    _check_battery(truth, rep)
    assert rep.remaining.limiting == "battery"


@pytest.mark.slow
@pytest.mark.parametrize("soc", [0.6, 0.95])
def test_time_left_of_the_default_nmc_pack_matches_the_simulated_cutoff(tmp_path, soc):
    truth, rep = _drain(tmp_path, DeviceSettings(), soc, duration_s=300.0)
    _check_battery(truth, rep)


def test_a_flat_lfp_pack_at_half_charge_has_an_honest_interval(tmp_path):
    d = DeviceSettings(battery_capacity_Ah=0.12, battery_chemistry="lfp",
                       battery_cells_series=8)
    truth, rep = _drain(tmp_path, d, 0.5)
    r = rep.remaining
    true_h = truth["time_to_cutoff_s"] / 3600.0
    assert r.battery_h.p10 <= true_h <= r.battery_h.p90
    # as wide as the plateau implies: the voltage reads the charge to several per cent
    assert r.state_of_charge_end.std > 0.05
    assert (r.battery_h.p90 - r.battery_h.p10) / r.battery_h.p50 > 0.2
    assert any("flat" in w for w in rep.warnings)


@pytest.mark.slow
def test_the_same_duty_on_nmc_reads_the_charge_far_more_sharply(tmp_path):
    lfp = DeviceSettings(battery_capacity_Ah=0.12, battery_chemistry="lfp",
                         battery_cells_series=8)
    _, a = _drain(tmp_path, lfp, 0.6, duration_s=40.0)
    _, b = _drain(tmp_path, DeviceSettings(battery_capacity_Ah=0.12), 0.6, duration_s=40.0)
    assert b.remaining.state_of_charge_end.std < 0.5 * a.remaining.state_of_charge_end.std


def test_air_left_of_a_leaking_tank(tmp_path):
    d = DeviceSettings(min_supply_bar=4.5)
    sim = simulate_scenario("lift", seed=2, duration_s=90.0, device=d, tank_start_bar=6.5,
                            leak_NL_per_min=0.5, after_log_s=300.0)
    path = tmp_path / "leak.mcap"
    write_log(path, sim.info, sim.streams, start_ns=sim.start_ns)
    r = session_autonomy(read_log(path), device=d).remaining
    true_h = sim.truth["time_to_min_supply_s"] / 3600.0
    assert r.air_h.p50 == pytest.approx(true_h, rel=0.10)
    assert r.leak_NL_per_min.value == pytest.approx(0.5, rel=0.30)
    assert r.tank_pressure_bar == pytest.approx(sim.truth["tank_pressure_end_bar"], abs=0.02)
    assert r.limiting == "air"


def test_a_log_without_power_gets_the_full_charge_projection(tmp_path, runner):
    from exolog.cli import main

    sim = simulate_scenario("lift", seed=1, duration_s=25.0)
    path = tmp_path / "nopower.mcap"
    write_log(path, sim.info, [s for s in sim.streams if s.topic != "/exo/power"],
              start_ns=sim.start_ns)
    res = runner.invoke(main, ["autonomy", str(path), "--json"])
    assert res.exit_code == 0 and res.exception is None, res.output
    doc = json.loads(res.stdout)
    rem = doc["remaining"]
    assert rem["battery_source"] == "full charge" and rem["state_of_charge"] is None
    assert rem["battery_h"]["p50"] == pytest.approx(doc["battery_h"])
    assert "no /exo/power" in res.stderr
    for key in ("battery_internal_resistance_ohm", "tank_pressure_bar", "leak_NL_per_min",
                "battery_h", "air_h", "operating_h", "limiting"):
        assert key in rem
    assert math.isfinite(doc["operating_h"])


# -- the fleet: rows and the resistance trend ----------------------------------------------
def test_batch_row_has_the_charge_and_the_identified_resistance(tmp_path):
    from exolog.app.batch.row import battery_columns

    d = DeviceSettings(battery_internal_resistance_ohm=0.2,
                       battery_polarisation_resistance_ohm=0.08,
                       battery_polarisation_time_constant_s=20.0)
    sim = simulate_scenario("drain", seed=3, duration_s=120.0, device=d, battery_soc_start=0.8)
    path = tmp_path / "row.mcap"
    write_log(path, sim.info, sim.streams, start_ns=sim.start_ns)
    # analysed with the default device: its priors (0.12 ohm, 0.04 ohm over 30 s) are not
    # what the log shows
    aut = session_autonomy(read_log(path))
    fit = aut.end_state.battery
    assert fit.r1_ohm.source == "identified"
    assert abs(fit.r1_ohm.value - 0.08) < 2.0 * fit.r1_ohm.std
    assert fit.tau1_s == pytest.approx(20.0, rel=0.5)
    row = battery_columns(aut)
    assert row["battery_internal_resistance_source"] == "identified"
    assert row["battery_internal_resistance_ohm"] == pytest.approx(0.2, rel=0.05)
    assert row["state_of_charge_start"] == pytest.approx(0.8, abs=0.03)
    assert row["state_of_charge_end"] == pytest.approx(sim.truth["state_of_charge_end"], abs=0.03)
    assert math.isfinite(row["remaining_operating_h"])


def test_fleet_summary_trends_the_resistance():
    import datetime as dt

    from exolog.app.batch.runner import fleet_summary, trend_quantities

    t0 = dt.datetime(2026, 1, 5, 9, tzinfo=dt.timezone.utc)
    rows = [{"device_id": "exo-a", "start_time_utc": t0 + dt.timedelta(days=k),
             "battery_internal_resistance_ohm": 0.12 + 0.01 * k + 0.002 * (-1) ** k,
             "battery_internal_resistance_ohm_std": 0.003} for k in range(8)]
    assert "battery_internal_resistance_ohm" in trend_quantities(list(rows[0]))

    class _Settings:
        digest = "x"

        def to_model(self):
            return {}

        def to_device(self):
            return {}

    doc = fleet_summary(rows, _Settings())
    tr = doc["devices"]["exo-a"]["trends"]["battery_internal_resistance_ohm"]
    assert tr["significant"] and tr["slope_per_day"] == pytest.approx(0.01, rel=0.1)


def test_a_wrong_capacity_shows_as_voltage_and_counted_charge_disagreeing():
    truth = _linear(capacity_Ah=0.5, r0_ohm=0.1)
    rng = np.random.default_rng(4)
    cur = np.concatenate([np.full(rng.integers(5, 40), rng.uniform(0.5, 3.0))
                          for _ in range(300)])[:4000]
    run = discharge(truth, 0.9, 0.1, current_A=cur)
    t = np.arange(len(cur)) * 0.1
    right = identify_battery(t, run.terminal_V, cur, truth)
    assert not any("capacity" in n for n in right.notes)
    wrong = identify_battery(t, run.terminal_V, cur, truth.replace(capacity_Ah=1.0))
    assert any("the capacity or the OCV curve" in n for n in wrong.notes)


# A motor-heavy duty of about 3.5 A at the bus: the drain scenario's motor carries the load
# through a drive with a smaller torque constant and more winding resistance than the
# default Harmonic Drive (which converts the same torque into a third of the current).
HEAVY = {"motor_torque_constant_Nm_per_A": 1.0, "motor_winding_resistance_ohm": 0.45}


@pytest.mark.parametrize("soc", [0.6, pytest.param(0.95, marks=pytest.mark.slow)])
def test_time_left_under_a_motor_heavy_duty_of_3_5_A(tmp_path, soc):
    d = DeviceSettings(battery_capacity_Ah=0.3, **HEAVY)
    truth, rep = _drain(tmp_path, d, soc, duration_s=60.0)
    log = read_log(tmp_path / f"drain_{soc}.mcap")
    pr = log.power_raw
    pack_A = np.asarray(pr["motor_current_A"]) + (
        d.board_power_W + 2 * d.valve_power_W) / np.asarray(pr["bus_voltage_V"])
    assert 3.0 <= float(np.nanmean(pack_A)) <= 4.0, np.nanmean(pack_A)
    _check_battery(truth, rep)
    assert rep.remaining.limiting == "battery"


def test_a_leak_within_two_stds_of_zero_reads_as_none_seen():
    # an unbiased estimate of no leak is as often below zero as above: it reads as none
    assert leak_text(-0.03, 0.05) == "no leak seen (-0.03 ± 0.05 NL/min)"
    assert leak_text(0.09, 0.05).startswith("no leak seen")
    assert leak_text(0.56, 0.27) == "leak 0.56 ± 0.27 NL/min"
    assert leak_text(LEAK_SIGNIFICANCE * 0.05 + 1e-6, 0.05).startswith("leak ")
    assert leak_text(-0.5, 0.05).startswith("leak -0.50")  # a rise the muscles do not explain
