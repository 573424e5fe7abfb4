"""`exolog identify` on real devices' sessions: motor only, an offset, recorded commands
beyond the limits, the valve's dead time, the widening rule, determinism.

Truth comes from simulated sessions with known parameters (``exolog.dynamics.scenarios``)
and from closed-form valve responses.
"""

from __future__ import annotations

import importlib.util
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from exolog.analysis.identify import estimate_valve, identify_logs
from exolog.analysis.identify import didim as didim_module
from exolog.analysis.identify.checks import widen_std
from exolog.analysis.identify.valve import valve_response
from exolog.cli import main
from exolog.dynamics.scenarios import SCENARIOS, write_scenario
from exolog.io import read_log

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def axis(tmp_path_factory: pytest.TempPathFactory):
    """A 20 s session of the motor-only 1 kHz axis, and its identification."""
    path = tmp_path_factory.mktemp("axis") / "axis.mcap"
    sim = write_scenario(path, "axis", seed=0, duration_s=20.0)
    r = identify_logs([read_log(path)], fixed={"gravity_moment_Nm": 0.0})
    return path, sim, r


def _rel(value: float, truth: float) -> float:
    return abs(value / truth - 1.0)


# -- motor only, offset, horizontal axis --------------------------------------------
def test_motor_only_axis_identified(axis):
    _, sim, r = axis
    truth = SCENARIOS["axis"].truth
    P = r.parameters
    assert _rel(P["inertia_kgm2"].value, sim.truth["inertia_kgm2"]) < 0.01
    assert _rel(P["viscous_friction_Nms"].value, truth.viscous_friction_Nms) < 0.03
    assert _rel(P["coulomb_friction_Nm"].value, truth.coulomb_friction_Nm) < 0.03
    off = P["torque_offset_Nm"]
    assert off.identifiable and not off.fixed and off.std is not None and off.std > 0


@pytest.mark.skipif(importlib.util.find_spec("exolog.dynamics.plant") is None,
                    reason="the simulator applies the torque offset once it steps the one "
                    "plant (exolog.dynamics.plant)")
def test_motor_only_axis_offset(axis):
    _, _, r = axis
    off = r.parameters["torque_offset_Nm"]
    assert _rel(off.value, SCENARIOS["axis"].truth.torque_offset_Nm) < 0.05, off


def test_motor_only_axis_says_what_is_not_in_the_session(axis):
    _, _, r = axis
    for n in ("muscle1_gain_N_per_bar", "muscle2_gain_N_per_bar", "pressure_time_constant_s",
              "muscle_beta", "valve_dead_time_s"):
        p = r.parameters[n]
        assert not p.identifiable and p.std is None and "not in this session" in p.reason, n
    g = r.parameters["gravity_moment_Nm"]
    assert g.fixed and g.value == 0.0
    # A zero gravity moment sets no scale: freeing the motor gain is not "checked"
    # against it (that would lose the scale and report nonsense).
    assert not any("motor_gain" in w and "contradict" in w for w in r.warnings), r.warnings
    assert r.actuators[0]["motor"] and not r.actuators[0]["muscle1"]


def test_motor_only_cli_exit_0(axis, runner):
    path, _, _ = axis
    res = runner.invoke(main, ["identify", str(path), "--fixed", "gravity_moment_Nm=0",
                               "--method", "idim", "--json"])
    assert res.exception is None and res.exit_code == 0, res.stderr
    doc = json.loads(res.stdout)
    assert doc["parameters"]["torque_offset_Nm"]["std"] > 0
    assert "not in this session" in doc["parameters"]["muscle1_gain_N_per_bar"]["reason"]


def test_free_gravity_with_zero_fixed_elsewhere_loses_the_scale(axis):
    path, _, _ = axis
    from exolog.errors import UsageError
    with pytest.raises(UsageError, match="common scale"):
        identify_logs([read_log(path)], fixed={"gravity_moment_Nm": 0.0},
                      free=["inertia_kgm2", "viscous_friction_Nms", "motor_gain"])


# -- recorded commands beyond the limits -------------------------------------------
def test_command_beyond_limit_is_a_warning_not_a_clip(axis):
    path, sim, r = axis
    u3 = np.abs(sim.trajectory.u[:, 2])
    limit = float(np.quantile(u3, 0.9))  # 10 % of the samples beyond it
    low = identify_logs([read_log(path)], fixed={"gravity_moment_Nm": 0.0,
                                                  "motor_torque_max_Nm": limit})
    msgs = [w for w in low.warnings if "exceeds the device limit" in w]
    assert len(msgs) == 1 and "motor_torque_max_Nm" in msgs[0], low.warnings
    share = float(msgs[0].split(" on ")[1].split(" %")[0])
    assert 5.0 < share < 15.0, msgs[0]
    # Used as recorded: the estimates do not move with the limit.
    for n in ("inertia_kgm2", "viscous_friction_Nms", "coulomb_friction_Nm"):
        assert low.parameters[n].value == r.parameters[n].value, n
    assert not any("exceeds the device limit" in w for w in r.warnings)


# -- the valve -----------------------------------------------------------------------
@pytest.mark.parametrize("dead,tau", [(0, 0.03), (3, 0.03), (2, 0.008)])
def test_valve_dead_time_exact_and_lag(dead, tau):
    ts = 0.01
    rng = np.random.default_rng(dead)
    steps = np.repeat(rng.uniform(0.0, 3.0, 80), rng.integers(15, 60, 80))
    pm = valve_response(steps, tau, ts, 0.0, dead)
    noisy = np.round(pm + rng.normal(0.0, 0.01, len(pm)), 3)
    est = estimate_valve([(noisy, steps)], ts)
    assert est.dead_time_ticks == dead
    assert abs(est.time_constant_s / tau - 1.0) < 0.05, est
    assert est.rms_bar < 0.02


@pytest.mark.parametrize("gaps", [[], [(0, 40), (1450, 1500)], [(0, 40), (600, 620)]])
def test_valve_sums_only_the_finite_pairs(gaps):
    """NaN edges (the samples one run) and gaps inside (several runs) enter the
    equation-error sums alike: only pairs of finite samples, as the closed form says."""
    ts, tau, dead = 0.01, 0.03, 2
    rng = np.random.default_rng(5)
    steps = np.repeat(rng.uniform(0.0, 3.0, 40), rng.integers(15, 60, 40))[:1500]
    pm = valve_response(steps, tau, ts, 0.0, dead) + rng.normal(0.0, 0.01, len(steps))
    for a, b in gaps:
        pm[a:b] = np.nan
    est = estimate_valve([(pm, steps)], ts)
    n = len(pm)
    for d, rms in enumerate(est.rms_by_dead_time_bar):
        y = pm[d + 1:] - steps[:n - 1 - d]
        z = pm[d:n - 1] - steps[:n - 1 - d]
        ok = np.isfinite(y) & np.isfinite(z)
        y, z = y[ok], z[ok]
        e = min(max(float(z @ y) / float(z @ z), 0.0), 1.0 - 1e-12)
        want = math.sqrt(max(float(y @ y) - 2 * e * float(z @ y) + e * e * float(z @ z), 0.0)
                         / len(y))
        assert rms == pytest.approx(want, rel=1e-9), d
    assert est.dead_time_ticks == dead


def test_runs_finds_the_one_run_the_valve_sums_in_place():
    from exolog.analysis.identify.data import runs

    ok = np.zeros(10, dtype=bool)
    assert runs(ok) == []
    ok[3:7] = True
    assert runs(ok) == [(3, 7)]
    ok[9] = True
    assert runs(ok) == [(3, 7), (9, 10)]
    assert runs(np.ones(5, dtype=bool)) == [(0, 5)]


def test_valve_needs_a_moving_command():
    assert estimate_valve([(np.zeros(100), np.zeros(100))], 0.01) is None


# -- uncertainty that admits model error --------------------------------------------
def test_widen_std_rule():
    # White residuals, methods agreeing: unchanged.
    assert widen_std(1.0, None, (10.0, 10.5, 1.0)) == (1.0, [])
    # Lag-1 autocorrelation 0.6: sqrt(1.6/0.4) = 2.
    sd, why = widen_std(1.0, 0.6, None)
    assert sd == pytest.approx(2.0) and "not white" in why[0]
    # Disagreement beyond 2 combined stds: the difference in quadrature.
    sd, why = widen_std(1.0, None, (10.0, 14.0, 1.0))
    assert sd == pytest.approx(math.hypot(1.0, 4.0)) and "disagree" in why[0]
    # Both, in that order.
    sd, _ = widen_std(1.0, 0.6, (10.0, 20.0, 1.0))
    assert sd == pytest.approx(math.hypot(2.0, 10.0))


# -- determinism -----------------------------------------------------------------------
def test_same_json_whatever_the_thread_count(sim_logs, monkeypatch):
    docs = []
    for threads in (1, 2, 4):
        monkeypatch.setattr(didim_module, "THREADS", threads)
        r = identify_logs([read_log(sim_logs["excitation"])], method="both")
        docs.append(json.dumps(r.to_dict(), sort_keys=True, default=str))
    assert docs[0] == docs[1] == docs[2]


@pytest.mark.slow
def test_same_output_in_three_processes(sim_logs, tmp_path):
    outs = []
    for i in range(3):
        out = tmp_path / f"p{i}.toml"
        res = subprocess.run([sys.executable, "-m", "exolog", "identify",
                              str(sim_logs["lift"]), "--json", "-o", str(out)],
                             capture_output=True, text=True, cwd=REPO, timeout=300)
        assert res.returncode == 0, res.stderr
        outs.append((res.stdout, out.read_text()))
    assert outs[0] == outs[1] == outs[2]


def test_muscle_model_option(sim_logs, runner):
    res = runner.invoke(main, ["identify", str(sim_logs["lift"]), "--muscle-model", "linear",
                               "--method", "idim", "--json"])
    assert res.exception is None and res.exit_code == 0, res.stderr
    doc = json.loads(res.stdout)
    assert doc["muscle_model"] == "linear" and list(doc["model_comparison"]) == ["linear"]
    bad = runner.invoke(main, ["identify", str(sim_logs["lift"]), "--muscle-model", "cubic"])
    assert bad.exit_code == 2
