"""The chatter measure: one implementation for the report and the plan."""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from exolog.analysis.chatter import (CHATTER, CHATTER_SHARE, STEADY, command_chatter,
                                     phase_chatter, session_chatter)
from exolog.analysis.energy import Segment
from exolog.dynamics.device import DeviceSettings
from exolog.dynamics.params import ModelParams

TS = 0.01


def test_an_oscillation_over_the_share_chatters_and_one_under_it_does_not():
    n = 300
    flip = np.where(np.arange(n) % 2 == 0, 1.0, -1.0)
    mask = np.ones(n, dtype=bool)
    # a ±a/2 square wave at the tick rate: tick-to-tick RMS change a
    over = command_chatter(150.0 + 0.5 * (1.5 * CHATTER_SHARE * 28.0) * flip, mask, 28.0)
    under = command_chatter(150.0 + 0.5 * (0.5 * CHATTER_SHARE * 28.0) * flip, mask, 28.0)
    assert over.chatter and not under.chatter
    assert over.share_of_range == pytest.approx(1.5 * CHATTER_SHARE)
    assert over.range_low == pytest.approx(150.0 - 0.75 * CHATTER_SHARE * 28.0)


def test_a_fast_move_is_not_chatter_but_an_oscillation_on_it_is():
    n = 50                                             # 0.5 s: 0 -> 28 N·m min-jerk
    s = np.linspace(0.0, 1.0, n)
    ramp = 28.0 * (10 * s**3 - 15 * s**4 + 6 * s**5)
    mask = np.ones(n, dtype=bool)
    assert command_chatter(ramp, mask, 28.0).chatter          # the change itself: large
    assert not command_chatter(ramp, mask, 28.0, moving=True, ts=TS).chatter
    wobble = ramp + 0.3 * np.where(np.arange(n) % 2 == 0, 1.0, -1.0)
    assert command_chatter(wobble, mask, 28.0, moving=True, ts=TS).chatter


def test_too_short_a_phase_is_not_judged():
    assert command_chatter(np.zeros(20), np.arange(20) < 5, 28.0) is None


def test_phase_chatter_judges_each_phase_by_any_of_its_commands():
    p = ModelParams()
    n = 400
    phase = np.repeat([0, 1, 2, 3], n // 4)
    u = np.zeros((n, 3))
    u[:, 0] = 200.0
    u[phase == 3, 2] = 5.0 + 0.5 * np.where(np.arange(100) % 2 == 0, 1.0, -1.0)
    out = phase_chatter(u, phase, ("lift", "hold", "lower", "rest"), p)
    assert out == {"lift": STEADY, "hold": STEADY, "lower": STEADY, "rest": CHATTER}
    assert phase_chatter(u, np.full(n, -1), ("lift",), p) == {"lift": None}
    assert math.isfinite(p.muscle_force_max_N)


def test_a_sessions_chatter_is_judged_per_still_phase_with_its_cost():
    """Hold: muscle 1 flips at the tick rate; rest: the motor does. The verdicts, the
    tick-to-tick RMS and the cost against closed forms."""
    n, half = 400, 200
    p, d = ModelParams(sample_time_s=TS), DeviceSettings()
    flip = np.where(np.arange(n) % 2 == 0, 1.0, -1.0)
    a1 = 2.0 * CHATTER_SHARE * p.muscle_force_max_N        # twice the threshold
    u1 = np.where(np.arange(n) < half, 150.0 + 0.5 * a1 * flip, 150.0)
    u3 = np.where(np.arange(n) < half, 0.2, 0.2 + 0.1 * flip)
    signals = {"u1_N": u1, "u2_N": np.full(n, 80.0), "u3_Nm": u3,
               "ref_velocity_rad_s": np.zeros(n), "velocity_rad_s": np.zeros(n)}
    log = SimpleNamespace(sample_time_s=TS, signals=signals, has=lambda s: s in signals)
    air = np.random.default_rng(0).uniform(0.0, 1e-3, (n, 2))
    got = session_chatter(log, p, d, [Segment("hold", 0, half), Segment("rest", half, n)],
                          air)
    assert got.ruled_out is None
    verdict = {(r.phase, r.signal): r for r in got.rows}
    assert {k for k, r in verdict.items() if r.chatter} == {("hold", "u1_N"), ("rest", "u3_Nm")}
    assert verdict["hold", "u1_N"].tick_rms == pytest.approx(a1, rel=1e-12)
    assert verdict["rest", "u3_Nm"].tick_rms == pytest.approx(0.2, rel=1e-12)
    cost = {c.phase: c for c in got.costs}
    assert cost["hold"].still_s == pytest.approx(half * TS)
    assert cost["hold"].air_NL == pytest.approx(air[:half].sum(), rel=1e-12)
    assert cost["hold"].air_share_percent == pytest.approx(100 * air[:half].sum() / air.sum())
    # At rest (no speed) the drive burns I^2 R / eta: beyond the mean torque held steady,
    # ts R / (K^2 eta) times the torque's variance over each tick.
    tau_sd = 0.1 * p.motor_gain
    extra = (half * TS * d.motor_winding_resistance_ohm * tau_sd ** 2
             / (d.motor_torque_constant_Nm_per_A ** 2 * d.drive_efficiency))
    assert cost["rest"].motor_extra_J == pytest.approx(extra, rel=1e-9)
    assert cost["hold"].motor_extra_J == pytest.approx(0.0, abs=1e-15)
    # No reference: nothing judged, and it says why.
    del signals["ref_velocity_rad_s"]
    assert session_chatter(log, p, d).ruled_out == "needs /exo/command and /exo/reference"
