"""The paper's results (section V-A), reproduced with exolog's simulator.

Fig. 3 task: paper parameters, ts = 0.05 s, 20° → 70°, hold 5 s, back to 20° along a
minimum-jerk velocity profile. See docs/DESIGN.md for what the paper's own law does
with a 5 kg load and why exolog's ``suboptimal`` variant exists.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from exolog.dynamics.params import ModelParams
from exolog.dynamics.reference import hold, move, profile
from exolog.analysis.resim import control_effort
from exolog.dynamics.simulate import closed_loop

STEPS = [hold(1.0), move(70, 2.0), hold(5.0), move(20, 2.0), hold(2.0)]


@pytest.fixture(scope="module")
def fig3():
    p = ModelParams.paper()
    th, om, _ = profile(math.radians(20), STEPS, p.sample_time_s)
    return p, th, om


def test_suboptimal_returns_within_half_a_degree(fig3):
    p, th, om = fig3
    tr = closed_loop(p, "suboptimal", th, om)
    assert abs(math.degrees(tr.theta_rad[-1]) - 20.0) < 0.5
    assert np.max(np.abs(np.degrees(tr.theta_rad - th))) < 2.0


def test_paper_law_never_corrects_a_position_error():
    # Property of the paper's law: f1's first row is zero, so a position error persists while
    # exolog's variant removes it. No gravity, the arm at rest 3° off its reference.
    p = ModelParams.paper(gravity_m_s2=1e-12)
    n = 200
    th = np.full(n, math.radians(40.0))
    om = np.zeros(n)
    paper = closed_loop(p, "suboptimal-paper", th, om, x0=(math.radians(43.0), 0.0))
    ours = closed_loop(p, "suboptimal", th, om, x0=(math.radians(43.0), 0.0))
    assert np.degrees(paper.theta_rad[-1] - th[-1]) == pytest.approx(3.0, abs=1e-6)
    assert abs(np.degrees(ours.theta_rad[-1] - th[-1])) < 0.01


@pytest.mark.parametrize("scale", [1.0, 100.0, 1e4])
def test_paper_law_drifts_in_the_fig3_task(fig3, scale):
    # Whatever the velocity weight, the law leaves a position error it never removes
    # over the hold or the rest; with the literal weights the 5 kg load is not held.
    p, th, om = fig3
    q = 15.0 * scale
    tr = closed_loop(p, "suboptimal-paper", th, om, settings={"q_velocity": q, "h_velocity": q})
    err = np.degrees(tr.theta_rad - th)
    hold_start, hold_end = int(3.0 / p.sample_time_s), int(8.0 / p.sample_time_s)
    assert abs(err[-1]) > 0.5
    assert np.min(np.abs(err[hold_start:hold_end])) > 0.1


def test_fig5_suboptimal_needs_less_effort_than_pdg(fig3):
    # Fig. 5: the paper's measure ts Σ u'Ru (R = I) of the two laws on the same task,
    # PD + G with the same split over the actuators (the README quotes the ratio).
    p, th, om = fig3
    sub = closed_loop(p, "suboptimal", th, om)
    pdg = closed_loop(p, "pdg", th, om)
    e_sub = control_effort(sub.u, p.sample_time_s)
    e_pdg = control_effort(pdg.u, p.sample_time_s)
    assert e_pdg / e_sub > 1.0
    # Both deliver the torque the task needs; PD + G tracks with a larger peak error.
    assert np.max(np.abs(pdg.theta_rad - th)) > np.max(np.abs(sub.theta_rad - th))
