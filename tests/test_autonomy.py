"""exolog autonomy: the arithmetic by hand, and the limiting resource both ways."""

from __future__ import annotations

import json
import math

import pytest

from exolog.analysis.autonomy import autonomy, session_autonomy
from exolog.cli import main
from exolog.dynamics.device import DeviceSettings
from exolog.io import read_log

from conftest import REPO

LIFT = REPO / "sample_logs" / "lift_5kg.mcap"


def test_hand_calculation():
    d = DeviceSettings()  # 24 V, 5 Ah, 0.8 usable; 2 x 4 L at 10 bar
    # a draw of 8 W and 150 NL/h, min supply 1.5 bar
    a = autonomy(d, 8.0, 150.0 / 3600.0, 1.5, "set", cycle=(11.0, 88.0, 0.5))
    battery_J = 24.0 * 5.0 * 0.8 * 3600.0            # 345,600 J
    assert a.battery_usable_J == pytest.approx(battery_J)
    assert a.battery_h == pytest.approx(battery_J / 8.0 / 3600.0)   # 12.0 h
    assert a.battery_h == pytest.approx(12.0)
    nl = 2 * 4.0 * (10.0 - 1.5) / 1.01325             # 67.11 NL
    assert a.air_usable_NL == pytest.approx(nl)
    assert a.air_h == pytest.approx(nl / 150.0)        # 0.447 h
    assert a.operating_h == pytest.approx(a.air_h) and a.limiting == "air"
    assert a.cycles == math.floor(min(battery_J / 88.0, nl / 0.5))   # 134
    assert a.cycles == 134


def test_session_autonomy_matches_its_energy():
    r = session_autonomy(read_log(LIFT))
    e = r.energy
    a = r.result
    assert a.battery_W == pytest.approx(e.totals.battery_J / e.duration_s)
    assert a.battery_h == pytest.approx(345600.0 / a.battery_W / 3600.0)
    ms = e.highest_pressure_bar + 0.5
    assert a.min_supply_bar == pytest.approx(ms)
    assert a.air_h == pytest.approx(8.0 * (10.0 - ms) / 1.01325
                                    / (e.totals.air_total_NL / e.duration_s) / 3600.0)
    assert a.operating_h == min(a.battery_h, a.air_h)


def test_limiting_resource_both_ways(runner):
    tiny_tank = runner.invoke(main, ["autonomy", str(LIFT), "--tank-L", "0.01", "--json"])
    assert tiny_tank.exit_code == 0, tiny_tank.stderr
    d = json.loads(tiny_tank.stdout)
    assert d["limiting"] == "air" and d["operating_h"] == d["air_h"] < d["battery_h"]
    tiny_bat = runner.invoke(main, ["autonomy", str(LIFT), "--battery-Ah", "0.001",
                                    "--tank-L", "50", "--json"])
    d2 = json.loads(tiny_bat.stdout)
    assert d2["limiting"] == "battery" and d2["operating_h"] == d2["battery_h"] < d2["air_h"]
    for k in ("battery_h", "air_h", "operating_h", "limiting", "cycles"):
        assert k in d and k in d2
    # The cycles that fit: each store's usable amount over one cycle's draw, the
    # smaller of the two, whole cycles only.
    for doc in (d, d2):
        assert doc["cycles_battery"] == pytest.approx(
            doc["battery_usable_J"] / doc["cycle_battery_J"], rel=1e-12)
        assert doc["cycles_air"] == pytest.approx(
            doc["air_usable_NL"] / doc["cycle_air_NL"], rel=1e-12)
        assert doc["cycles"] == math.floor(min(doc["cycles_battery"], doc["cycles_air"]))
    assert d["cycles_air"] < d["cycles_battery"] and d2["cycles_battery"] < d2["cycles_air"]
    # the battery's cycles scale with its capacity: 5 A·h against 0.001 A·h
    assert d["cycles_battery"] / d2["cycles_battery"] == pytest.approx(5.0 / 0.001, rel=1e-9)


def test_min_supply_option_and_text(runner):
    res = runner.invoke(main, ["autonomy", str(LIFT), "--min-supply-bar", "6", "--json"])
    d = json.loads(res.stdout)
    assert d["min_supply_bar"] == 6.0
    assert d["air_usable_NL"] == pytest.approx(8.0 * 4.0 / 1.01325)
    text = runner.invoke(main, ["autonomy", str(LIFT)])
    assert text.exit_code == 0 and "limited by" in text.stdout


@pytest.mark.parametrize("args,code,needle", [
    (["--tank-bar", "0.5"], 2, "minimum supply pressure"),
    (["--min-supply-bar", "12"], 2, "minimum supply pressure"),
    (["--battery-Ah", "-1"], 2, "--battery-Ah"),
    (["--min-supply-bar", "lots"], 2, "--min-supply-bar"),
])
def test_bad_autonomy_options(runner, args, code, needle):
    res = runner.invoke(main, ["autonomy", str(LIFT), *args])
    assert res.exit_code == code, (res.exit_code, res.stderr)
    assert isinstance(res.exception, (SystemExit, type(None))), res.exception
    assert needle in res.stderr


def test_the_motor_heat_is_a_third_limit(tmp_path):
    # The bundled lift's motor: 2.3 N·m RMS. Rated at 1 N·m with a 30 s time constant it
    # overheats within the session; the shift ends there.
    from exolog.analysis.heat import motor_heat

    d = DeviceSettings(motor_continuous_torque_Nm=1.0, motor_thermal_time_constant_s=30.0)
    r = session_autonomy(read_log(LIFT), device=d)
    a = r.result
    assert a.limiting == "motor heat"
    assert a.operating_h == a.motor_heat_h < min(a.battery_h, a.air_h)
    log = read_log(LIFT)
    want = motor_heat(log.signals["u3_Nm"], log.sample_time_s, d)   # motor_gain 1
    assert a.motor_heat_h == pytest.approx(want.time_to_limit_h)
    assert a.motor_heat_h * 3600 < r.duration_s
    assert a.cycles == math.floor(a.motor_heat_h * 3600 / a.cycle_s)
    # the default drive never reaches its 9 N·m rating on this session
    b = session_autonomy(read_log(LIFT)).result
    assert b.limiting == "air" and math.isinf(b.motor_heat_h)
    default = motor_heat(log.signals["u3_Nm"], log.sample_time_s, DeviceSettings())
    assert b.motor_rms_torque_Nm == pytest.approx(default.rms_torque_Nm)


def test_hand_calculation_with_the_motor_heat():
    from exolog.analysis.heat import motor_heat

    d = DeviceSettings(motor_continuous_torque_Nm=9.0, motor_thermal_time_constant_s=600.0)
    h = motor_heat([12.0] * 100, 0.01, d)               # 12 N·m held, a 1 s trace
    a = autonomy(d, 8.0, 1.0 / 3600.0, 1.5, "set", cycle=(1.0, 8.0, 1.0 / 3600.0), heat=h)
    t = -600.0 * math.log(1.0 - 81.0 / 144.0)           # 496.0 s
    assert a.limiting == "motor heat" and a.operating_h == pytest.approx(t / 3600, abs=1e-5)
    assert a.cycles == math.floor(a.cycles_motor_heat) == 496
