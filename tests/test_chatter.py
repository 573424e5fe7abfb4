"""The chatter measure: one implementation for the report and the plan."""

import math

import numpy as np
import pytest

from exolog.analysis.chatter import (CHATTER, CHATTER_SHARE, STEADY, command_chatter,
                                     phase_chatter)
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
