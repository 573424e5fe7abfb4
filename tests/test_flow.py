"""Stages compose: parameters identified on one session give right numbers on another.

The truth is the simulator's: the bundled sample logs come from one simulated
device (``HARDWARE_TRUTH``) with different loads, so a 2 kg session's true inertia
is that device's forearm plus 2 kg at the load arm.
"""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys

import pytest
from click.testing import CliRunner

import exolog
from exolog.cli import main
from exolog.dynamics.physics import DeviceParams, load_device_params
from exolog.dynamics.controllers import SUBOPTIMAL_ABSOLUTE
from exolog.dynamics.scenarios import HARDWARE_TRUTH, START_NS, simulate_scenario
from exolog.io.writer import write_log

from conftest import REPO

LIFT = REPO / "sample_logs" / "lift_5kg.mcap"
JOY = REPO / "sample_logs" / "joystick_2kg.mcap"
SHELF = REPO / "examples" / "tasks" / "shelf_2kg_until_empty.toml"
TRUE_J_2KG = HARDWARE_TRUTH.replace(load_kg=2.0).J_kgm2


@pytest.fixture(scope="module")
def ident5():
    """The device identified on the 5 kg lift."""
    return exolog.identify([exolog.open_log(LIFT)])


def _cli(*args: str):
    """Run the command line in-process; an exception or a failure is the test's failure."""
    res = CliRunner().invoke(main, list(args))
    assert res.exit_code == 0 and res.exception is None, (res.stderr, res.exception)
    return res


@pytest.fixture(scope="module")
def params_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("flow") / "p.toml"
    _cli("identify", str(LIFT), "-o", str(path))
    return path


def test_identified_params_are_device_physics(ident5):
    p = ident5.params
    assert isinstance(p, DeviceParams)
    assert "load_kg" not in p.values and "inertia_kgm2" not in p.values
    # the forearm's own inertia: the 5 kg session's J less its load
    assert p.values["forearm_inertia_kgm2"] == pytest.approx(
        HARDWARE_TRUTH.forearm_own_inertia_kgm2, rel=0.05)
    assert p.provenance["loads_kg"] == [5.0]


def test_5kg_params_on_a_2kg_session(ident5):
    s2 = exolog.open_log(JOY)
    r = exolog.resimulate(s2, params=ident5.params)
    nominal = exolog.resimulate(s2)
    assert r.to_dict()["model"]["load_kg"] == 2.0
    assert r.params.J_kgm2 == pytest.approx(TRUE_J_2KG, rel=0.02)
    assert r.open_loop.score.angle_fit_percent > nominal.open_loop.score.angle_fit_percent
    e = exolog.energy(s2, params=ident5.params).to_dict()
    assert e["model"]["inertia_kgm2"] == pytest.approx(TRUE_J_2KG, rel=0.02)
    assert e["model"]["muscle1_gain_N_per_bar"] == pytest.approx(
        ident5.params.values["muscle1_gain_N_per_bar"])


def test_5kg_params_on_a_2kg_task(ident5):
    task = exolog.load_task(SHELF)
    assert task.load_kg == 2.0
    r = exolog.plan(task, params=ident5.params, samples=4)
    d = r.to_dict()
    assert d["model"]["load_kg"] == 2.0
    assert d["model"]["inertia_kgm2"] == pytest.approx(TRUE_J_2KG, rel=0.02)


def test_cli_params_file_carries_over(params_file):
    text = params_file.read_text()
    assert "load_kg" not in text.split("[uncertainty]")[0]
    assert "loads_kg = [5.0]" in text
    res = _cli("resim", str(JOY), "--params", str(params_file), "--json")
    d = json.loads(res.stdout)
    assert d["model"]["load_kg"] == 2.0
    assert d["model"]["inertia_kgm2"] == pytest.approx(TRUE_J_2KG, rel=0.02)
    assert "states" not in res.stderr  # a new file states no session fact


def test_old_params_file_session_facts_warn(tmp_path):
    old = tmp_path / "old.toml"
    J5 = HARDWARE_TRUTH.J_kgm2  # the 5 kg total, as exolog 0.1 wrote it
    old.write_text(f"[model]\nload_kg = 5.0\ninertia_kgm2 = {J5!r}\nsample_time_s = 0.01\n"
                   "viscous_friction_Nms = 0.05\n")
    p = load_device_params(old)
    assert p.stated_facts["load_kg"] == 5.0
    res = _cli("resim", str(JOY), "--params", str(old), "--json")
    d = json.loads(res.stdout)
    assert d["model"]["inertia_kgm2"] == pytest.approx(TRUE_J_2KG, rel=1e-9)
    warn = [ln for ln in res.stderr.splitlines() if "load_kg" in ln]
    # The values themselves, not digits that the temporary path may hold.
    assert len(warn) == 1, res.stderr
    assert "states load_kg = 5," in warn[0] and "own load_kg = 2 is used" in warn[0], warn[0]


def test_identify_with_old_params_does_not_write_the_old_inertia_back(tmp_path):
    old = tmp_path / "old.toml"
    old.write_text("[model]\nload_kg = 5.0\ninertia_kgm2 = 9.0\n")
    new = tmp_path / "new.toml"
    _cli("identify", str(LIFT), "--params", str(old), "-o", str(new))
    back = load_device_params(new)
    assert "inertia_kgm2" not in back.stated_facts
    assert back.values["forearm_inertia_kgm2"] == pytest.approx(
        HARDWARE_TRUTH.forearm_own_inertia_kgm2, rel=0.05)


def test_multi_log_identify_records_every_load(runner, tmp_path, sim_logs):
    out = tmp_path / "p.toml"
    res = runner.invoke(main, ["identify", str(sim_logs["lift"]), str(sim_logs["excitation"]),
                               "-o", str(out)])
    assert res.exit_code == 0, (res.stderr, res.exception)
    prov = load_device_params(out).provenance
    assert prov["loads_kg"] == [5.0, 0.2]
    assert len(prov["logs"]) == 2


@pytest.mark.parametrize("command", ["resim", "identify", "energy", "autonomy"])
def test_device_motor_limit_reaches_every_command(runner, tmp_path, command, sim_logs):
    dev = tmp_path / "dev.toml"
    dev.write_text("motor_torque_max_Nm = 20\n")
    extra = ["--method", "idim"] if command == "identify" else []
    res = runner.invoke(main, [command, str(sim_logs["lift"]), "--device", str(dev), "--json",
                               *extra])
    assert res.exit_code == 0, (res.stderr, res.exception)
    d = json.loads(res.stdout)
    assert d["model"]["motor_torque_max_Nm"] == 20.0
    assert d["device"]["motor_torque_max_Nm"] == 20.0


def test_device_motor_limit_reaches_plan_and_report(runner, tmp_path):
    dev = tmp_path / "dev.toml"
    dev.write_text("motor_torque_max_Nm = 20\n")
    res = runner.invoke(main, ["plan", str(SHELF), "--device", str(dev), "--samples", "1",
                               "--json"])
    assert res.exit_code == 0, (res.stderr, res.exception)
    assert json.loads(res.stdout)["model"]["motor_torque_max_Nm"] == 20.0
    out = tmp_path / "rep"
    res = runner.invoke(main, ["report", str(JOY), "--device", str(dev), "--format", "json",
                               "-o", str(out)])
    assert res.exit_code == 0, (res.stderr, res.exception)
    rep = json.loads((out / "report.json").read_text())
    assert rep["model"]["motor_torque_max_Nm"] == 20.0
    assert rep["sessions"][0]["model"]["motor_torque_max_Nm"] == 20.0


@pytest.fixture(scope="module")
def foreign_log(tmp_path_factory):
    """A session whose firmware recorded the paper's weights in its own words."""
    sim = simulate_scenario("fig3", seed=1, controller="suboptimal-paper")
    info = dataclasses.replace(sim.info, controller="suboptimal-paper",
                               controller_params={"Q": [10, 15], "R": [1e-8, 1e-8, 1e-3],
                                                  "firmware": "2.1"})
    path = tmp_path_factory.mktemp("foreign") / "foreign.mcap"
    write_log(path, info, sim.streams, start_ns=START_NS)
    return path


def test_foreign_controller_params_resim_runs_with_a_warning(runner, foreign_log):
    res = runner.invoke(main, ["resim", str(foreign_log), "--json"])
    assert res.exit_code == 0, (res.stderr, res.exception)
    d = json.loads(res.stdout)
    assert d["closed_loop"] is not None
    s = d["controller_settings"]
    assert (s["q_angle"], s["q_velocity"], s["r_motor"]) == (10.0, 15.0, 1e-3)
    assert d["controller_params_recorded"]["firmware"] == "2.1"
    warn = [ln for ln in res.stderr.splitlines() if "controller_params" in ln]
    assert len(warn) == 1 and "firmware" in warn[0]


def test_unusable_controller_params_fall_back_to_defaults(tmp_path):
    sim = simulate_scenario("fig3", seed=1)
    info = dataclasses.replace(sim.info, controller_params={"q_velocity": "high", "gain": []})
    path = tmp_path / "odd.mcap"
    write_log(path, info, sim.streams, start_ns=START_NS)
    r = exolog.resimulate(exolog.open_log(path))
    # the defaults of the law the session ran (its weights unsaid: exolog's law before)
    assert r.closed_loop is not None and r.controller_settings == SUBOPTIMAL_ABSOLUTE
    assert any("defaults" in w for w in r.warnings)


def test_foreign_controller_params_full_report(tmp_path, foreign_log):
    rep = exolog.report([exolog.open_log(foreign_log)], tmp_path, formats=("json",))
    s = rep.summary["sessions"][0]
    assert s["tracking"]["available"] and s["control"]["available"]


@pytest.mark.slow
def test_notebook_example_runs():
    res = subprocess.run([sys.executable, str(REPO / "examples" / "notebook.py")],
                         capture_output=True, text=True, cwd=REPO)
    assert res.returncode == 0, res.stderr
    lines = res.stdout.splitlines()
    assert len(lines) == 5 and "at 2 kg" in lines[1]


def test_import_is_light_and_exports_the_api():
    code = ("import sys, exolog; assert callable(exolog.open_log) and callable(exolog.report);"
            "print(sorted(m for m in ('scipy', 'matplotlib', 'numba') if m in sys.modules))")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "[]"
    assert set(exolog.__all__) >= {"open_log", "identify", "resimulate", "energy",
                                   "autonomy", "plan", "report"}
