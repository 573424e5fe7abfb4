"""exolog's suboptimal law: resource prices, the rise weight, the valves' dead band, and
the default law against PD + G on the example tasks (steady, longer, tracking)."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from scipy.optimize import minimize

from exolog.dynamics.device import DeviceSettings
from exolog.dynamics.law import REFERENCE_CYCLE_S, resource_prices
from exolog.analysis.optimize import evaluate
from exolog.analysis.plan import _setup, load_task
from exolog.analysis.resolve import resolve_model
from exolog.analysis.resim import resimulate
from exolog.dynamics.controllers import SUBOPTIMAL_ABSOLUTE, solve_rise_core
from exolog.dynamics.params import ModelParams
from exolog.dynamics.reference import hold, move, profile
from exolog.dynamics.simulate import closed_loop
from exolog.io import read_log

from conftest import REPO

TASKS = sorted((REPO / "examples" / "tasks").glob("*.toml"))


# -- prices --------------------------------------------------------------------------------
def test_prices_are_the_ratio_of_the_stores_lifetimes():
    # By hand, on a device whose motor may carry any torque (no thermal cap).
    d = DeviceSettings(motor_continuous_torque_Nm=1e3, muscle_volume_at_max_contraction_L=0.25)
    p = ModelParams(load_kg=5.0)
    pr = resource_prices(d, p)
    tau = p.gravity_torque_max_Nm
    dp = tau / (p.muscle_nominal_gain_N_per_bar * p.muscle1_arm_m)
    fill = 0.27 * dp / d.p_atm_bar                      # constant volume: V dp / p_atm
    usable = 2 * 4.0 * (10.0 - (dp + 0.5)) / d.p_atm_bar
    air_h = usable / fill * REFERENCE_CYCLE_S / 3600
    batt_h = 24 * 5 * 3600 * 0.8 / ((tau / 2.9) ** 2 * 0.07 / 0.9) / 3600
    assert pr.fill_air_NL == pytest.approx(fill, rel=1e-12)
    assert pr.muscle_price == pytest.approx(batt_h / air_h, rel=1e-12)
    assert pr.limited_by == "resources" and 20 < pr.muscle_price < 40  # "30 times sooner"


def test_prices_follow_the_stores_and_the_motors_heat():
    p = ModelParams(load_kg=5.0)
    free = DeviceSettings(motor_continuous_torque_Nm=1e3)
    base = resource_prices(free, p).muscle_price
    # Twice the tanks: air half as dear; twice the battery: the motor half as dear.
    assert resource_prices(free.replace(tank_count=4), p).muscle_price < base
    assert resource_prices(free.replace(battery_capacity_Ah=10.0), p).muscle_price == \
        pytest.approx(2 * base, rel=1e-12)
    # A muscle that grows as it contracts draws more air for the same torque.
    grown = resource_prices(free.replace(muscle_volume_at_max_contraction_L=0.5), p)
    assert grown.muscle_price > base
    # The default motor (9 N·m continuous) cannot carry 5 kg alone: the cap binds,
    # at the price that gives it its rating's share of the load's moment.
    capped = resource_prices(DeviceSettings(), p)
    share = 9.0 / p.gravity_torque_max_Nm
    assert capped.limited_by == "thermal"
    assert capped.muscle_price == pytest.approx(share / (1 - share), rel=1e-12)


# -- the bounded step with a rise weight and a feedforward ----------------------------------------
def test_rise_step_is_the_exact_minimiser():
    rng = np.random.default_rng(5)
    for _ in range(30):
        a = rng.normal(0, 1, 3)
        r = rng.uniform(0.1, 3.0, 3)
        s = rng.uniform(0, 5, 3) * (rng.random(3) < 0.7)
        up = rng.uniform(-0.5, 1.5, 3)
        b = rng.normal(0, 1, 3)
        lo = np.array([0.0, 0.0, -rng.uniform(0.2, 2)])
        hi = np.array([rng.uniform(0.2, 2), rng.uniform(0.2, 2), -lo[2]])
        c, q22 = rng.normal(0, 3), rng.uniform(0.1, 20)
        u = np.zeros(3)
        solve_rise_core(c, q22, a, r, s, up, b, lo, hi, u)

        def cost(v, a=a, c=c, q22=q22, r=r, s=s, up=up, b=b):
            w = a @ v
            return (0.5 * q22 * w * w + c * w + 0.5 * np.sum(r * (v - b) ** 2)
                    + 0.5 * np.sum(s * np.maximum(v - up, 0.0) ** 2))

        def grad(v, a=a, c=c, q22=q22, r=r, s=s, up=up, b=b):
            return (q22 * (a @ v) + c) * a + r * (v - b) + s * np.maximum(v - up, 0.0)

        ref = minimize(cost, np.clip(b, lo, hi), jac=grad, method="L-BFGS-B",
                       bounds=list(zip(lo, hi)),
                       options={"ftol": 1e-15, "gtol": 1e-12, "maxiter": 2000})
        assert np.all(u >= lo - 1e-12) and np.all(u <= hi + 1e-12)
        assert cost(u) <= ref.fun + 1e-9
        # strictly convex (r > 0): a point this close in cost is this close in place
        assert np.sum((u - ref.x) ** 2) <= 2 * (ref.fun - cost(u)) / r.min() + 1e-8
        for _ in range(20):   # and no feasible neighbour is cheaper
            v = np.clip(u + rng.normal(0, 1e-3, 3), lo, hi)
            assert cost(u) <= cost(v) + 1e-12


# -- the valves' dead band ---------------------------------------------------------------
def test_dead_band_holds_every_small_change_of_a_muscle_command():
    p = ModelParams(load_kg=3.0, pressure_time_constant_s=0.03)
    th, om, _ = profile(math.radians(20), [hold(0.5), move(70, 1.5), hold(2.0)],
                        p.sample_time_s)
    d = DeviceSettings(valve_deadband_bar=0.02)
    band = 0.02 * p.muscle_nominal_gain_N_per_bar
    for ctrl, s in (("suboptimal", SUBOPTIMAL_ABSOLUTE), ("pdg", None)):
        tr = closed_loop(p, ctrl, th, om, substeps=5, settings=s, device=d)
        du = np.abs(np.diff(tr.u[:, :2], axis=0))
        assert np.all((du == 0.0) | (du >= band))
        assert np.count_nonzero(du) > 10           # the muscles worked
        free = closed_loop(p, ctrl, th, om, substeps=5, settings=s, device=d.replace(
            valve_deadband_bar=0.0))
        assert np.any((np.abs(np.diff(free.u[:, 0])) > 0) &
                      (np.abs(np.diff(free.u[:, 0])) < band))  # without it: small steps


# -- the default law against PD + G --------------------------------------------------------------
def _task_results(path, params=None):
    task = load_task(path)
    d = DeviceSettings()
    p = resolve_model(task.session_facts(), params, d, where=str(path)).model
    setup = _setup(task, p.sample_time_s)
    sub = evaluate(task, p, d, task.controller_settings.get("suboptimal", {}), 1.0, setup)
    pdg = evaluate(task, p, d, task.controller_settings.get("pdg", {}), 1.0, setup,
                   controller="pdg")
    return sub, pdg


def _holds_the_claim(sub, pdg):
    assert sub.chatter["hold"] == "steady" and sub.chatter["rest"] == "steady"
    assert sub.operating_h >= pdg.operating_h
    assert sub.tracking_rms_deg <= pdg.tracking_rms_deg + 0.2
    assert sub.motor_rms_torque_Nm <= DeviceSettings().motor_continuous_torque_Nm


@pytest.mark.parametrize("path", TASKS, ids=lambda p: p.stem)
def test_default_law_is_steady_and_outlasts_pdg_on_the_example_tasks(path):
    _holds_the_claim(*_task_results(path))


def test_default_law_is_steady_on_the_bundled_lift(tmp_path):
    log = read_log(REPO / "sample_logs" / "lift_5kg.mcap")
    # The session ran exolog's law before (its settings unsaid): resim replays that one;
    # proposed settings run the law with the others at its defaults.
    old = resimulate(log, controller="suboptimal")
    assert old.controller_settings["weights"] == "absolute"
    r = resimulate(log, controller="suboptimal", settings={"position_gain_1_s": 10.0})
    assert r.controller_settings == {"position_gain_1_s": 10.0}
    assert r.closed_loop.chatter == "steady"
    assert r.closed_loop.score.angle_rmse_deg < 1.0
    # the command line: a [controller.suboptimal] table, as plan --optimize prints it
    f = tmp_path / "s.toml"
    f.write_text("[controller.suboptimal]\nposition_gain_1_s = 10.0\n")
    done = subprocess.run([sys.executable, "-m", "exolog", "resim", str(log.path),
                           "--controller", "suboptimal", "--settings", str(f), "--json"],
                          capture_output=True, text=True, cwd=REPO)
    assert done.returncode == 0, done.stderr
    d = json.loads(done.stdout)
    assert d["controller_settings"] == {"position_gain_1_s": 10.0}
    assert d["closed_loop"]["chatter"] == "steady"
    bad = tmp_path / "bad.toml"
    bad.write_text("[controller.suboptimal]\nr_motor = -1\n")
    done = subprocess.run([sys.executable, "-m", "exolog", "resim", str(log.path),
                           "--controller", "suboptimal", "--settings", str(bad)],
                          capture_output=True, text=True, cwd=REPO)
    assert done.returncode == 6 and "bad.toml" in done.stderr and "Traceback" not in done.stderr


@pytest.fixture(scope="module")
def identified(tmp_path_factory):
    """The parameters identified from the bundled lift."""
    from exolog.dynamics.physics import load_device_params

    out = tmp_path_factory.mktemp("law") / "P.toml"
    done = subprocess.run([sys.executable, "-m", "exolog", "identify",
                           str(REPO / "sample_logs" / "lift_5kg.mcap"), "-o", str(out)],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return load_device_params(out)


@pytest.mark.slow
@pytest.mark.parametrize("path", TASKS, ids=lambda p: p.stem)
def test_default_law_outlasts_pdg_with_the_identified_parameters(path, identified):
    _holds_the_claim(*_task_results(path, identified))


@pytest.mark.parametrize("ts, load", [(0.005, 5.0), (0.02, 5.0), (0.01, 0.5)])
def test_one_set_of_weights_behaves_alike_at_any_sample_time_and_load(ts, load):
    # A 2° offset at rest, removed by the feedback alone: how long it takes does not
    # depend on the sample time or the load (the weights per unit of (ts/J)², q per
    # second, the position gain per second); the paper's SI weights sag at 5 kg.
    def settle_s(p):
        n = int(round(3.0 / p.sample_time_s))
        th = np.full(n, math.radians(50.0))
        tr = closed_loop(p, "suboptimal", th, np.zeros(n), x0=(math.radians(52.0), 0.0))
        err = np.abs(np.degrees(tr.theta_rad - th))
        assert err[-1] < 0.05
        return np.argmax(err < 0.5) * p.sample_time_s   # first time within 0.5°

    base = settle_s(ModelParams(load_kg=5.0, sample_time_s=0.01))
    other = settle_s(ModelParams(load_kg=load, sample_time_s=ts))
    assert 0.1 < base < 1.0
    assert other == pytest.approx(base, rel=0.25)
