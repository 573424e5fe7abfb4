"""The motor's heat: the first-order thermal model against its closed form."""

import math

import numpy as np
import pytest

from exolog.dynamics.device import DeviceSettings
from exolog.analysis.heat import mean_square_torque, motor_heat

TS = 0.01


def test_constant_torque_above_the_rating_crosses_at_the_closed_form_time():
    d = DeviceSettings(motor_continuous_torque_Nm=9.0, motor_thermal_time_constant_s=120.0)
    tau = 12.0
    h = motor_heat(np.full(100, tau), TS, d)          # a 1 s cycle, repeated
    want = -120.0 * math.log(1.0 - 81.0 / 144.0)
    assert h.exceeds and h.rms_torque_Nm == pytest.approx(tau, rel=1e-9)
    assert h.time_to_limit_s == pytest.approx(want, abs=TS)


def test_constant_torque_below_the_rating_never_ends_the_shift():
    h = motor_heat(np.full(500, 8.9), TS, DeviceSettings())
    assert not h.exceeds and math.isinf(h.time_to_limit_s)
    assert h.rms_torque_Nm == pytest.approx(8.9, rel=1e-9)


def test_the_mean_square_from_cold_is_the_first_order_step_response():
    m = mean_square_torque(np.full(3000, 10.0), TS, 5.0)
    t = np.arange(3000) * TS
    assert m == pytest.approx(100.0 * (1 - np.exp(-t / 5.0)), rel=1e-9, abs=1e-9)


def test_a_repeated_cycle_against_a_brute_force_run():
    # 2 s at 14 N·m, 3 s at 2 N·m: RMS 9.06 N·m over the cycle, a little over 9
    cyc = np.concatenate([np.full(200, 14.0), np.full(300, 2.0)])
    d = DeviceSettings(motor_thermal_time_constant_s=60.0)
    h = motor_heat(cyc, TS, d)
    reps = 400
    m = mean_square_torque(np.tile(cyc, reps), TS, 60.0)
    over = np.flatnonzero(m >= 81.0)
    assert h.exceeds and len(over)
    assert h.time_to_limit_s == pytest.approx(over[0] * TS, abs=1e-9)
    last = m[-len(cyc):]
    assert h.rms_torque_Nm == pytest.approx(math.sqrt(last.max()), rel=1e-6)
    assert h.trace_rms_torque_Nm == pytest.approx(math.sqrt((200 * 196 + 300 * 4) / 500))
