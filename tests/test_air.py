"""The McKibben air model: closed forms and the constant-volume limit."""

import math

import numpy as np
import pytest

from exolog.dynamics.air import (BRAID_ANGLE_DEG, braid_angle_rad, muscle_air_NL,
                                 muscle_air_ticks_NL, muscle_strain, muscle_volume_L)
from exolog.dynamics.device import DeviceSettings, air_mass_kg, normal_litres
from exolog.dynamics.params import ModelParams
from exolog.errors import ConfigError


@pytest.fixture
def lift():
    n = 300
    th = np.radians(20.0) + np.radians(50.0) * 0.5 * (1 - np.cos(np.linspace(0, math.pi, n)))
    return th


def test_volume_holds_both_end_points_and_grows():
    for vmax in (0.25, 0.3, 0.4, 0.7, 1.0):
        d = DeviceSettings(muscle_volume_at_max_contraction_L=vmax)
        v = muscle_volume_L(np.linspace(0.0, d.muscle_max_contraction, 51), d)
        assert v[0] == pytest.approx(0.25, abs=1e-12)
        assert v[-1] == pytest.approx(vmax, abs=1e-12)
        assert np.all(np.diff(v) >= -1e-15)
    # beyond the rating and stretched: the end's volume
    d = DeviceSettings()
    assert muscle_volume_L(np.array([-0.1, 0.9]), d).tolist() == pytest.approx([0.25, 0.4])


def test_volume_follows_the_ideal_braid_where_it_alone_gives_the_growth():
    # An ideal braid from 20 deg grows 3.2x by 25 %: no constant part, V ∝ sin²α cos α.
    a0 = math.radians(20.0)
    c0 = math.cos(a0)

    def braid(e):
        x = (1 - e) * c0
        return (1 - x * x) * x

    growth = braid(0.25) / braid(0.0)
    d = DeviceSettings(muscle_volume_at_max_contraction_L=0.25 * growth)
    assert math.degrees(braid_angle_rad(growth, 0.25)) == pytest.approx(20.0, abs=1e-6)
    e = np.linspace(0, 0.25, 11)
    assert muscle_volume_L(e, d) == pytest.approx(0.25 * braid(e) / braid(0.0), rel=1e-9)
    # a smaller growth keeps the default angle (a braid plus a constant part)
    assert math.degrees(braid_angle_rad(1.6, 0.25)) == BRAID_ANGLE_DEG


def test_constant_pressure_through_a_contraction_draws_p_abs_dV(lift):
    d, p = DeviceSettings(), ModelParams()
    pb = np.full(len(lift), 4.0)
    eps = muscle_strain(lift, 1, p, d)
    dv_L = float(muscle_volume_L(eps[-1], d) - muscle_volume_L(eps[0], d))
    want = (4.0 + d.p_atm_bar) * dv_L / d.p_atm_bar      # NL at 20 °C
    assert muscle_air_NL(pb, lift, 1, p, d) == pytest.approx(want, rel=1e-12)
    assert want > 0.3
    # M2 lengthens as the elbow flexes: at constant pressure it vents, draws nothing
    assert muscle_air_NL(pb, lift, 2, p, d) == 0.0
    # and lowering back draws what M1 vented, into M2
    back = lift[::-1]
    eps2 = muscle_strain(back, 2, p, d)
    dv2 = float(muscle_volume_L(eps2[-1], d) - muscle_volume_L(eps2[0], d))
    assert muscle_air_NL(pb, back, 2, p, d) == pytest.approx(
        (4.0 + d.p_atm_bar) * dv2 / d.p_atm_bar, rel=1e-12)


def test_a_vented_muscle_draws_nothing_from_the_tanks(lift):
    d, p = DeviceSettings(), ModelParams()
    assert muscle_air_NL(np.zeros(len(lift)), lift, 1, p, d) == 0.0


def test_equal_volumes_give_the_constant_volume_model_exactly(lift):
    d, p = DeviceSettings(muscle_volume_at_max_contraction_L=0.25), ModelParams()
    rng = np.random.default_rng(3)
    pb = np.cumsum(rng.normal(0, 0.05, len(lift))) + 3.0
    old = np.zeros(len(pb))
    old[:-1] = np.maximum(np.diff(pb), 0.0)
    old = np.asarray(normal_litres(air_mass_kg(old, d), d))
    assert np.array_equal(muscle_air_ticks_NL(pb, lift, 1, p, d), old)


def test_a_pressure_cycle_at_fixed_angle_draws_its_rises():
    d, p = DeviceSettings(), ModelParams()
    th = np.full(5, math.radians(70.0))
    pb = np.array([0.0, 2.0, 1.0, 3.0, 3.0])
    r = float(muscle_volume_L(muscle_strain(th[:1], 1, p, d), d)[0] + d.tube_dead_volume_L)
    want = 4.0 * r / d.p_atm_bar        # two rises of 2 bar; the fall is vented
    assert muscle_air_NL(pb, th, 1, p, d) == pytest.approx(want, rel=1e-12)


def test_the_contracted_volume_below_the_rest_volume_is_refused():
    with pytest.raises(ConfigError, match="muscle_volume_at_max_contraction_L"):
        DeviceSettings(muscle_volume_at_max_contraction_L=0.2)


def test_the_contraction_follows_the_joints_geometry(lift):
    d = DeviceSettings()
    lever = ModelParams()
    pulley = ModelParams(joint_geometry="pulley")
    r1, r2 = pulley.muscle_arms_m
    assert muscle_strain(lift, 1, lever, d) == pytest.approx(
        0.0532 * (1 - np.cos(lift)) / 0.25)
    assert muscle_strain(lift, 1, pulley, d) == pytest.approx(r1 * lift / 0.25)
    assert muscle_strain(lift, 2, pulley, d) == pytest.approx(r2 * (math.pi / 2 - lift) / 0.25)
    # and the air with it: constant pressure over a pulley draws p_abs dV of its strain
    pb = np.full(len(lift), 3.0)
    eps = muscle_strain(lift, 1, pulley, d)
    dv = float(muscle_volume_L(eps[-1], d) - muscle_volume_L(eps[0], d))
    assert muscle_air_NL(pb, lift, 1, pulley, d) == pytest.approx(
        (3.0 + d.p_atm_bar) * dv / d.p_atm_bar, rel=1e-12)
