"""The model (docs/model.md) against closed forms and the continuous equations."""

from __future__ import annotations

import math

import numpy as np
import pytest

from exolog.errors import ConfigError
from exolog.dynamics.physics import DeviceParams, load_device_params
from exolog.dynamics.params import ModelParams
from exolog.dynamics.plant import (
    f0, f1, gate, gravity_torque_Nm, step_discrete,
)


def test_inertia_counts_the_load_as_a_point_mass():
    p = ModelParams()
    assert p.J_kgm2 == pytest.approx(0.0469 + 0.2 * 0.18**2 + 5.0 * 0.35**2)
    assert p.replace(inertia_kgm2=0.5).J_kgm2 == 0.5


@pytest.mark.parametrize("sign, theta, expected_sign", [(-1, 1.0, -1), (1, 1.0, 1), (-1, -0.5, 1)])
def test_gravity_convention(sign, theta, expected_sign):
    p = ModelParams(gravity_sign=sign)
    tg = gravity_torque_Nm(theta, p)
    assert np.sign(tg) == expected_sign
    assert abs(tg) == pytest.approx((5.0 * 0.35 + 0.2 * 0.18) * p.gravity_m_s2 * abs(math.sin(theta)))


def test_gate_switches_the_muscles_at_theta0():
    assert gate(0.0) == 1.0 and gate(-1e-12) == 0.0 and gate(0.3) == 1.0


@pytest.mark.parametrize("theta_deg", [10.0, 20.0, 45.0, 80.0])
def test_discrete_step_is_euler_of_the_continuous_model(theta_deg):
    # eq. (3), (4) and (9) written out here from the paper's symbols, not through
    # the plant module: x(k+1) = x + ts * [omega, domega/dt], the gate on the forces.
    ts, I_cm, m, l, Mp, Lm = 0.01, 0.0469, 0.2, 0.18, 5.0, 0.35
    L1 = L2 = 0.0532
    b, fc, theta0, g = 0.010, 0.2, math.radians(30.0), 9.80665
    p = ModelParams(theta0_rad=theta0, coulomb_friction_Nm=fc)
    th, om = math.radians(theta_deg), 0.7
    F1, F2, tau3 = 300.0, 200.0, 4.0
    J = I_cm + m * l**2 + Mp * Lm**2
    s1 = 1.0 if th - theta0 >= 0 else 0.0
    s2 = 1.0 if theta0 - th >= 0 else 0.0
    tau_g = -(Mp * Lm + m * l) * g * math.sin(th)
    acc = ((F1 * s1 * L1 - F2 * s2 * L2) * math.sin(th) + tau3 + tau_g - b * om
           - fc * math.copysign(1.0, om)) / J
    expected = np.array([th + ts * om, om + ts * acc])
    np.testing.assert_allclose(step_discrete(np.array([th, om]), np.array([F1, F2, tau3]), p),
                               expected, rtol=1e-12)


def test_f1_has_the_factor_ts_and_a_zero_first_row():
    p = ModelParams()
    F = f1(np.array([1.0, 0.0]), p)
    assert np.all(F[0] == 0.0)
    assert F[1, 2] == pytest.approx(p.sample_time_s / p.J_kgm2)
    assert F[1, 0] == pytest.approx(p.sample_time_s * p.muscle1_arm_m * math.sin(1.0) / p.J_kgm2)


def test_f0_and_f1_broadcast_over_a_batch():
    p = ModelParams()
    X = np.array([[0.3, 1.0, 1.5], [0.0, -0.2, 0.4]])
    assert f0(X, p).shape == (2, 3) and f1(X, p).shape == (2, 3, 3)
    U = np.ones((3, 3))
    batch = step_discrete(X, U, p)
    for i in range(3):
        np.testing.assert_allclose(batch[:, i], step_discrete(X[:, i], U[:, i], p))


def test_params_file_round_trip(tmp_path):
    dp = DeviceParams.from_model(ModelParams(load_kg=2.5, inertia_kgm2=0.31, gravity_sign=1,
                                             muscle_model="mckibben", muscle_beta=0.3),
                                 std={"inertia_kgm2": 0.01}, provenance={"logs": ["a.mcap"]})
    path = tmp_path / "p.toml"
    path.write_text(dp.to_toml(header="test"))
    back = load_device_params(path)
    assert back.values == dp.values and back.std == dp.std
    assert back.provenance["logs"] == ["a.mcap"] and not back.stated_facts
    # the forearm's own inertia: a 2 kg session of that device has J = 0.31 - 0.5 * Lm^2 ...
    p2 = back.apply(ModelParams(load_kg=2.0))
    assert p2.J_kgm2 == pytest.approx(0.31 - 0.5 * 0.35**2)


@pytest.mark.parametrize("text, needle", [
    ("[model]\nmass = 3\n", "unknown key 'mass'"),
    ("[model]\nviscous_friction_Nms = 'five'\n", "viscous_friction_Nms must be a number"),
    ("[model]\nviscous_friction_Nms = -1\n", "viscous_friction_Nms"),
    ("[modle]\nload_kg = 1\n", "unknown table [modle]"),
    ("load_kg = 1\n", "unknown table [load_kg]"),
    ("[model\n", "not valid TOML"),
    ("", "missing table [model]"),
])
def test_params_file_errors_name_the_file_and_key(tmp_path, text, needle):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as exc:
        load_device_params(path)
    assert needle in str(exc.value) and str(path) in str(exc.value)
