"""The device file fixes the McKibben force curve: beta, c (or c from the geometry), eps0.

c from the geometry is checked against the contraction the device's own kinematics
give (the muscle shortens by ``L (1 - cos theta)``), and every bad value is one line,
exit 6, naming the file and the key.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from exolog.dynamics.device import DeviceSettings, load_device
from exolog.analysis.resolve import resolve_model
from exolog.cli import main
from exolog.dynamics.params import ModelParams
from exolog.dynamics.physics import DeviceParams
from exolog.errors import ConfigError

from conftest import REPO

SAMPLES = REPO / "sample_logs"


def test_c_from_geometry_is_arm_over_rest_length():
    facts = ModelParams(muscle1_arm_m=0.05, muscle2_arm_m=0.05)
    d = DeviceSettings(muscle_contraction_per_rad="geometry", muscle_rest_length_m=0.4)
    r = resolve_model(facts, device=d)
    assert r.model.muscle_contraction_per_rad == pytest.approx(0.05 / 0.4, rel=1e-12)
    assert r.warnings == ()


def test_c_from_geometry_is_the_kinematics_slope_at_the_largest_moment_arm():
    """The slope of the contraction the device's kinematics give, where it is steepest."""
    d = DeviceSettings(muscle_contraction_per_rad="geometry", muscle_rest_length_m=0.3)
    arm = 0.06
    c = resolve_model(ModelParams(muscle1_arm_m=arm, muscle2_arm_m=arm),
                      device=d).model.muscle_contraction_per_rad
    th = np.linspace(0.0, math.pi, 2001)
    slope = np.gradient(d.muscle_contraction(th, arm, 1), th)
    assert c == pytest.approx(slope.max(), rel=1e-5)
    assert th[np.argmax(slope)] == pytest.approx(math.pi / 2, abs=2e-3)


def test_unequal_arms_use_their_mean_and_say_so():
    facts = ModelParams(muscle1_arm_m=0.05, muscle2_arm_m=0.07)
    d = DeviceSettings(muscle_contraction_per_rad="geometry", muscle_rest_length_m=0.4)
    r = resolve_model(facts, device=d)
    assert r.model.muscle_contraction_per_rad == pytest.approx(0.06 / 0.4, rel=1e-12)
    assert len(r.warnings) == 1 and "mean" in r.warnings[0]


def test_stated_c_beyond_the_rest_length_is_used_with_a_warning():
    facts = ModelParams(muscle1_arm_m=0.05, muscle2_arm_m=0.05)
    d = DeviceSettings(muscle_contraction_per_rad=0.3, muscle_rest_length_m=0.25, source="d.toml")
    r = resolve_model(facts, device=d)
    assert r.model.muscle_contraction_per_rad == 0.3  # the stated number wins
    assert len(r.warnings) == 1 and "d.toml" in r.warnings[0] and "0.2 1/rad" in r.warnings[0]
    ok = resolve_model(facts, device=d.replace(muscle_contraction_per_rad=0.19))
    assert ok.warnings == ()


def test_device_wins_over_the_params_file_with_a_warning():
    facts = ModelParams()
    params = DeviceParams(values={"muscle_model": "mckibben", "muscle_beta": 0.2},
                          source="p.toml")
    r = resolve_model(facts, params, DeviceSettings(muscle_beta=0.3, source="d.toml"))
    assert r.model.muscle_beta == 0.3 and r.model.muscle_model == "mckibben"
    assert any("p.toml" in w and "d.toml" in w and "muscle_beta" in w for w in r.warnings)
    same = resolve_model(facts, params, DeviceSettings(muscle_beta=0.2))
    assert not any("muscle_beta" in w for w in same.warnings)


def test_not_fixed_leaves_the_params_file_value():
    params = DeviceParams(values={"muscle_model": "mckibben", "muscle_beta": 0.2,
                                  "muscle_contraction_per_rad": 0.1})
    r = resolve_model(ModelParams(), params, DeviceSettings())
    assert (r.model.muscle_beta, r.model.muscle_contraction_per_rad) == (0.2, 0.1)


def test_device_file_round_trip_and_json(runner, tmp_path):
    f = tmp_path / "d.toml"
    f.write_text('muscle_beta = 0.3\nmuscle_contraction_per_rad = "geometry"\n'
                 'muscle_rest_length_m = 0.4\nmuscle_precontraction = "identify"\n')
    d = load_device(f)
    assert (d.muscle_beta, d.muscle_contraction_per_rad, d.muscle_precontraction) == \
        (0.3, "geometry", None)
    res = runner.invoke(main, ["device", str(f)])
    assert res.exit_code == 0 and res.exception is None, res.stderr
    again = tmp_path / "again.toml"
    again.write_text(res.stdout)
    assert load_device(again) == d
    res = runner.invoke(main, ["device", str(f), "--json"])
    assert res.exit_code == 0 and res.exception is None, res.stderr
    doc = json.loads(res.stdout)
    assert doc["source"] == str(f)
    assert doc["device"]["muscle_contraction_per_rad"] == "geometry"
    assert doc["device"]["muscle_beta"] == 0.3 and doc["device"]["muscle_precontraction"] is None


def test_every_model_block_carries_the_derived_c(runner, tmp_path):
    f = tmp_path / "d.toml"
    f.write_text('muscle_beta = 0.25\nmuscle_contraction_per_rad = "geometry"\n'
                 "muscle_rest_length_m = 0.4\n")
    res = runner.invoke(main, ["resim", str(SAMPLES / "fig3.mcap"), "--device", str(f),
                               "--json"])
    assert res.exit_code == 0 and res.exception is None, res.stderr
    doc = json.loads(res.stdout)
    arm = 0.5 * (doc["model"]["muscle1_arm_m"] + doc["model"]["muscle2_arm_m"])
    assert doc["model"]["muscle_contraction_per_rad"] == pytest.approx(arm / 0.4, rel=1e-12)
    assert doc["model"]["muscle_beta"] == 0.25
    assert doc["device"]["muscle_contraction_per_rad"] == "geometry"


@pytest.mark.parametrize("text,key", [
    ("muscle_beta = 1.0\n", "muscle_beta"),
    ("muscle_beta = -0.1\n", "muscle_beta"),
    ('muscle_beta = "geometry"\n', "muscle_beta"),
    ("muscle_contraction_per_rad = 0\n", "muscle_contraction_per_rad"),
    ("muscle_contraction_per_rad = 1.5\n", "muscle_contraction_per_rad"),
    ("muscle_contraction_per_rad = nan\n", "muscle_contraction_per_rad"),
    ('muscle_contraction_per_rad = "0.12 1/rad"\n', "muscle_contraction_per_rad = 0.12"),
    ("muscle_precontraction = 1.0\n", "muscle_precontraction"),
    ("muscle_rest_length_m = 0\n", "muscle_rest_length_m"),
    ("muscle_rest_length_m = inf\n", "muscle_rest_length_m"),
    ("muscle_rest_length_mm = 250\n", "muscle_rest_length_m"),
])
def test_bad_shape_value_is_exit_6_naming_file_and_key(runner, tmp_path, text, key):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(ConfigError):
        load_device(f)
    res = runner.invoke(main, ["device", str(f)])
    assert res.exit_code == 6 and isinstance(res.exception, SystemExit), res.exception
    err = res.stderr.strip()
    assert len(err.splitlines()) == 1 and str(f) in err and key in err


def test_c_from_a_rest_length_too_short_is_exit_6(runner, tmp_path):
    """Derived per session (from its arms): the error names the device file and the fix."""
    f = tmp_path / "short.toml"
    f.write_text('muscle_contraction_per_rad = "geometry"\nmuscle_rest_length_m = 0.02\n')
    with pytest.raises(ConfigError) as exc:
        resolve_model(ModelParams(), device=load_device(f))
    assert exc.value.exit_code == 6
    res = runner.invoke(main, ["resim", str(SAMPLES / "fig3.mcap"), "--device", str(f)])
    assert res.exit_code == 6 and isinstance(res.exception, SystemExit), res.exception
    err = res.stderr.strip()
    assert len(err.splitlines()) == 1 and str(f) in err and "rest length" in err
