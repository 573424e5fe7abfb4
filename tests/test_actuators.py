"""A session's actuators are what it logged: every command runs on what is there."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import exolog
from exolog.dynamics.scenarios import START_NS, simulate_scenario
from exolog.io.writer import write_log


def _write(path, sim, drop_topics=(), keep_fields=None):
    streams = []
    for s in sim.streams:
        if s.topic in drop_topics:
            continue
        if keep_fields and s.topic in keep_fields:
            s = dataclasses.replace(s, fields={k: s.fields[k] for k in keep_fields[s.topic]})
        streams.append(s)
    write_log(path, sim.info, streams, start_ns=START_NS)
    return exolog.open_log(path)


@pytest.fixture(scope="module")
def sim():
    return simulate_scenario("lift", seed=4, duration_s=12.0)


def test_motor_only_session(tmp_path, sim):
    s = _write(tmp_path / "motor.mcap", sim, drop_topics=("/exo/muscles",),
               keep_fields={"/exo/command": ["u3_Nm"]})
    r = exolog.resimulate(s)
    assert r.open_loop is not None and r.open_loop.source == "motor command"
    e = exolog.energy(s)
    assert e.totals.air_total_NL == 0.0 and e.totals.valves_electrical_J == 0.0
    assert "air consumption" in e.ruled_out and "valve energy" in e.ruled_out
    assert e.motor.modelled_J is not None and e.motor.modelled_J > 0  # from u3 alone
    a = exolog.autonomy(s, energy=e)
    assert a.result.limiting == "battery" and a.result.air_h is None


def test_muscles_only_session_counts_no_motor_command(tmp_path, sim):
    s = _write(tmp_path / "muscles.mcap", sim, drop_topics=("/exo/power",),
               keep_fields={"/exo/command": ["u1_N", "u2_N"]})
    r = exolog.resimulate(s)
    assert r.open_loop.source == "pressures"
    e = exolog.energy(s)
    assert e.motor.modelled_J is None and "modelled motor energy" in e.ruled_out
    assert e.totals.air_total_NL > 0


def test_closed_loop_without_reference_speed_differentiates_the_angle(tmp_path, sim):
    full = _write(tmp_path / "full.mcap", sim)
    s = _write(tmp_path / "noref.mcap", sim,
               keep_fields={"/exo/reference": ["angle_rad", "joystick_rad"]})
    assert not s.has("ref_velocity_rad_s")
    r = exolog.resimulate(s)
    ref = exolog.resimulate(full)
    assert r.closed_loop is not None
    assert any("differentiated" in w for w in r.warnings)
    # the recorded reference speed is the derivative of the angle: nearly the same run
    assert r.closed_loop.score.angle_rmse_deg == pytest.approx(
        ref.closed_loop.score.angle_rmse_deg, abs=0.2)
    np.testing.assert_allclose(r.closed_loop.trajectory.theta_rad,
                               ref.closed_loop.trajectory.theta_rad, atol=np.radians(1.0))
