"""``plan --optimize``: the search, its constraints, its JSON and its bad input."""

from __future__ import annotations

import itertools
import json
import math
import subprocess
import sys

import pytest

from exolog.dynamics.device import DeviceSettings
from click.testing import CliRunner

from exolog.analysis.optimize import (SPACE, check_max_error, evaluate, format_optimized,
                                      optimize_plan, pareto_front)
from exolog.cli import main
from exolog.analysis.plan import _setup, load_task, run_plan
from exolog.analysis.resolve import resolve_model
from exolog.errors import UsageError

from conftest import REPO

LIFT = REPO / "examples" / "tasks" / "lift_5kg.toml"


def _exolog(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "exolog", *args], capture_output=True,
                          text=True, cwd=REPO)


@pytest.fixture(scope="module")
def short_task(tmp_path_factory):
    path = tmp_path_factory.mktemp("opt") / "short.toml"
    path.write_text('name = "short lift"\nload_kg = 4.0\nstart_deg = 20\ntheta0_deg = 15\n'
                    'cycle = ["lift to 60 deg in 1 s", "hold for 1.5 s", '
                    '"lower to 20 deg in 1 s", "rest for 1 s"]\n')
    return path


def test_max_error_must_be_a_positive_angle():
    r = _exolog("plan", str(LIFT), "--optimize", "--max-error-deg", "nan")
    assert r.returncode == 2 and "--max-error-deg" in r.stderr
    assert "Traceback" not in r.stderr
    for bad in ("0", "-1", "nan", "inf"):
        res = CliRunner().invoke(main, ["plan", str(LIFT), "--optimize", "--max-error-deg", bad])
        assert res.exit_code == 2 and isinstance(res.exception, SystemExit), res.output
        with pytest.raises(UsageError):
            check_max_error(float(bad))


def test_a_bound_without_the_search_is_refused():
    # a plan without --optimize applies no bound: taking one silently would mislead
    res = CliRunner().invoke(main, ["plan", str(LIFT), "--max-error-deg", "3"])
    assert res.exit_code == 2 and isinstance(res.exception, SystemExit), res.output
    assert "--max-error-deg" in res.output and "--optimize" in res.output


def test_a_small_search_finds_settings_that_replan_to_its_time(short_task):
    task = load_task(short_task)
    report, o = optimize_plan(task, max_error_deg=1.0, samples=1, popsize=2, maxiter=2)
    assert o.evaluated >= 2 * len(SPACE) * 2   # the first population and a generation
    assert o.best is not None and o.best.feasible
    out = o.to_dict()
    assert set(out) >= {"settings", "operating_h", "limiting", "tracking_rms_deg",
                        "tracking_max_deg", "motor_rms_torque_Nm", "gain_over_default",
                        "evaluated", "front"}
    assert set(out["settings"]) == {n for n, _, _ in SPACE}
    assert out["tracking_rms_deg"] <= 1.0 and out["tracking_max_deg"] <= 3.0
    assert out["motor_rms_torque_Nm"] <= DeviceSettings().motor_continuous_torque_Nm
    # The best is at least the default law (which the search starts from) ...
    assert out["operating_h"]["p50"] >= o.default.operating_h * 0.999 or not o.default.feasible
    # ... and pasted into the task it gives the same operating time.
    task.controller_settings["suboptimal"] = dict(out["settings"])
    again = run_plan(task, controller="suboptimal", samples=1).runs[0].autonomy.operating_h
    assert again == pytest.approx(out["operating_h"]["p50"], rel=0.03)
    # The front: tracking error up, operating time up, each point meeting the others.
    front = out["front"]
    assert front and all(a["tracking_rms_deg"] <= b["tracking_rms_deg"] and
                         a["operating_h"] < b["operating_h"] for a, b in zip(front, front[1:]))


def test_no_setting_within_the_error_gives_no_settings_and_the_best_error(short_task):
    report, o = optimize_plan(load_task(short_task), max_error_deg=1e-4, samples=1, popsize=2,
                              maxiter=1)
    assert o.best is None and o.to_dict() is None
    assert math.isfinite(o.best_error_deg) and o.best_error_deg > 1e-4
    note = format_optimized(o, "air model: x")
    assert "no setting" in note and f"{o.best_error_deg:.3g}°" in note


@pytest.mark.slow
def test_a_task_no_setting_tracks_gives_no_settings_and_names_the_best_error(short_task):
    r = _exolog("plan", str(short_task), "--optimize", "--max-error-deg", "0.0001", "--json",
                "--samples", "1")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["optimized"] is None
    best = d["optimize"]["best_error_deg"]
    assert math.isfinite(best) and best > 0.0001
    assert f"{best:.3g}" in r.stderr and "no setting" in r.stderr
    assert "model" in d and "task" in d


def _grid_best(task, p, d, e):
    """The longest operating time over a coarse grid of the same settings, constraints met."""
    setup = _setup(task, p.sample_time_s)
    best = None
    grid = {"r_muscle1": (0.3, 1.0, 3.0), "r_muscle2": (1.0,), "r_motor": (0.3, 1.0, 3.0),
            "position_gain_1_s": (5.0, 10.0, 15.0), "r_muscle_rise": (0.001, 1.0, 10.0)}
    for values in itertools.product(*grid.values()):
        ev = evaluate(task, p, d, dict(zip(grid, values)), e, setup)
        if ev.feasible and (best is None or ev.operating_h > best.operating_h):
            best = ev
    return best


@pytest.mark.slow
def test_optimize_the_lift_with_the_identified_parameters(tmp_path):
    """The issue's check: ``plan lift_5kg.toml --optimize --params P``."""
    P = tmp_path / "P.toml"
    r = _exolog("identify", "sample_logs/lift_5kg.mcap", "-o", str(P))
    assert r.returncode == 0, r.stderr
    r = _exolog("plan", str(LIFT), "--optimize", "--params", str(P), "--json",
                "--samples", "50")
    assert r.returncode == 0, r.stderr
    # the closing note: the gains, with the air model assumed
    assert "gain over the default law" in r.stderr and "over PD+G" in r.stderr
    assert "volume growing" in r.stderr
    d = json.loads(r.stdout)
    o = d["optimized"]
    pdg = d["controllers"]["pdg"]["percentiles"]["operating_h"]["p50"]
    assert o["operating_h"]["p50"] >= pdg
    assert o["tracking_rms_deg"] <= 1.0
    assert o["motor_rms_torque_Nm"] <= DeviceSettings().motor_continuous_torque_Nm
    assert "volume growing" in d["optimize"]["air_model"]
    # at least as long as every point of a coarse grid that meets the constraints
    from exolog.dynamics.physics import load_device_params

    task = load_task(LIFT)
    dev = DeviceSettings()
    p = resolve_model(task.session_facts(), load_device_params(P), dev, where="t").model
    grid = _grid_best(task, p, dev, 1.0)
    assert grid is not None
    nominal = evaluate(task, p, dev, o["settings"], 1.0)
    assert nominal.operating_h >= grid.operating_h * 0.999
    # pasted into the task, the same operating time within 3 %
    pasted = tmp_path / "pasted.toml"
    pasted.write_text(LIFT.read_text() + "\n[controller.suboptimal]\n" + "".join(
        f"{k} = {v!r}\n" for k, v in o["settings"].items()))
    r = _exolog("plan", str(pasted), "--params", str(P), "--json", "--samples", "50")
    again = json.loads(r.stdout)["percentiles"]["operating_h"]["p50"]
    assert again == pytest.approx(o["operating_h"]["p50"], rel=0.03)


def test_pareto_front_keeps_only_unbeaten_points():
    from exolog.analysis.optimize import Evaluation

    def ev(rms, h, chatter="steady"):
        e = Evaluation({}, h, "air", rms, 2 * rms, 1.0, {"hold": chatter, "rest": "steady"},
                       False, 0.1)
        e.motor_rating_Nm = 9.0
        return e

    front = pareto_front([ev(0.5, 1.0), ev(0.4, 0.8), ev(0.6, 0.9), ev(0.7, 2.0),
                          ev(0.3, 5.0, "chatter")])
    assert [(f["tracking_rms_deg"], f["operating_h"]) for f in front] == \
        [(0.4, 0.8), (0.5, 1.0), (0.7, 2.0)]
