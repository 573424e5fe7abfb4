"""The user's torque against the device's on the joint (the report's human section)."""

from types import SimpleNamespace

import numpy as np
import pytest

from exolog.analysis.assist import ASSIST_SIGNALS, assist_torques
from exolog.dynamics.params import ModelParams


def _log(**signals: np.ndarray) -> SimpleNamespace:
    return SimpleNamespace(signals=signals, has=lambda s: s in signals)


def test_the_joystick_is_a_spring_and_the_motor_alone_is_its_clipped_gain():
    p = ModelParams()
    n = 50
    stick = np.linspace(-0.5, 0.5, n)
    # Muscles unpressurised: the joint torque is the motor's, its command clipped to the
    # motor's limit and times its gain.
    u3 = np.linspace(-2.0, 2.0, n) * p.motor_torque_max_Nm
    log = _log(joystick_rad=stick, angle_rad=np.full(n, 0.8), p1_bar=np.zeros(n),
               p2_bar=np.zeros(n), u3_Nm=u3)
    assert set(log.signals) == set(ASSIST_SIGNALS)
    human, joint = assist_torques(log, p)
    assert human == pytest.approx(3.0 * stick, rel=1e-12)   # 3 N·m/rad from rest at 0
    expect = p.motor_gain * np.clip(u3, -p.motor_torque_max_Nm, p.motor_torque_max_Nm)
    assert joint == pytest.approx(expect, rel=1e-12, abs=1e-12)
    assert np.abs(joint).max() == pytest.approx(p.motor_gain * p.motor_torque_max_Nm)
