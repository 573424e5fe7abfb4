"""End to end: the CLI on simulated and bundled logs, and on bad input."""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from exolog.cli import main
from exolog.io.writer import write_log
from exolog.dynamics.scenarios import START_NS, simulate_scenario

from conftest import REPO

pytestmark = pytest.mark.e2e
SAMPLES = REPO / "sample_logs"


def sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def lift_session():
    return simulate_scenario("lift", seed=4, duration_s=12.0)


def write_variant(path: Path, sim, drop_topics=(), edit=None) -> Path:
    streams = [s for s in sim.streams if s.topic not in drop_topics]
    if edit:
        streams = [edit(s) for s in streams]
    return write_log(path, sim.info, streams, start_ns=START_NS)


def one_line_error(result, code: int, *needles: str) -> str:
    assert result.exit_code == code, (result.exit_code, result.output, result.stderr)
    err = result.stderr.strip()
    assert len(err.splitlines()) == 1, err
    # CliRunner catches exceptions: only sys.exit may have ended the command.
    assert isinstance(result.exception, (SystemExit, type(None))), result.exception
    for n in needles:
        assert n in err, err
    return err


def test_info_json_matches_what_was_written(runner, lift_session, tmp_path):
    path = write_variant(tmp_path / "lift.mcap", lift_session)
    res = runner.invoke(main, ["info", str(path), "--json"])
    assert res.exit_code == 0, res.stderr
    d = json.loads(res.stdout)
    n = len(lift_session.streams[0].log_time_ns)
    assert d["topics"]["/exo/joint"]["count"] == n
    assert d["topics"]["/exo/power"]["count"] == len(lift_session.streams[-1].log_time_ns)
    assert d["session"]["load_kg"] == 5.0
    assert d["duration_s"] == pytest.approx((n - 1) * 0.01, abs=0.005)
    assert d["missing_topics"] == []


def test_info_text_on_a_sample_log(runner):
    res = runner.invoke(main, ["info", str(SAMPLES / "lift_5kg.mcap")])
    assert res.exit_code == 0
    assert "/exo/joint" in res.stdout and "suboptimal" in res.stdout


def test_resim_on_the_bundled_log_is_what_the_readme_promises(runner):
    # The README's first command.
    res = runner.invoke(main, ["resim", str(SAMPLES / "lift_5kg.mcap"), "--json"])
    assert res.exit_code == 0, res.stderr
    d = json.loads(res.stdout)
    assert d["closed_loop"]["angle_fit_percent"] > 90
    assert d["open_loop"]["source"] == "pressures"
    assert d["control_effort"]["recorded"] > 0


def test_resim_at_the_true_parameters_reproduces_the_session(runner, tmp_path):
    truth = json.loads((SAMPLES / "truth.json").read_text())["lift_5kg.mcap"]["params"]
    keys = ("muscle1_gain_N_per_bar", "muscle2_gain_N_per_bar", "viscous_friction_Nms",
            "pressure_time_constant_s")
    params = tmp_path / "true.toml"
    params.write_text("[model]\n" + "".join(f"{k} = {truth[k]!r}\n" for k in keys))
    nominal = json.loads(runner.invoke(main, ["resim", str(SAMPLES / "lift_5kg.mcap"), "--json"]).stdout)
    res = runner.invoke(main, ["resim", str(SAMPLES / "lift_5kg.mcap"), "--json", "--params", str(params)])
    true = json.loads(res.stdout)
    # The true plant predicts the motion far better open loop than the nominal one,
    # and its closed loop spends the effort the device really spent.
    assert true["open_loop"]["angle_rmse_deg"] < 0.5 * nominal["open_loop"]["angle_rmse_deg"]
    assert true["open_loop"]["angle_fit_percent"] > 95
    eff = true["control_effort"]
    assert eff["simulated"] == pytest.approx(eff["recorded"], rel=0.05)


@pytest.mark.parametrize("controller", ["suboptimal-paper", "suboptimal", "pdg"])
def test_resim_each_controller(runner, controller):
    res = runner.invoke(main, ["resim", str(SAMPLES / "fig3.mcap"), "--controller", controller, "--json"])
    assert res.exit_code == 0, res.stderr
    d = json.loads(res.stdout)
    assert d["controller"] == controller
    fit = d["closed_loop"]["angle_fit_percent"]
    assert (fit < 50) if controller == "suboptimal-paper" else (fit > 90)


def test_resim_without_reference_does_open_loop_and_says_why_not_closed(runner, lift_session, tmp_path):
    path = write_variant(tmp_path / "noref.mcap", lift_session, drop_topics=("/exo/reference",))
    res = runner.invoke(main, ["resim", str(path), "--json"])
    assert res.exit_code == 0, res.stderr
    d = json.loads(res.stdout)
    assert d["closed_loop"] is None and "/exo/reference" in d["ruled_out"]["closed-loop resim"]
    assert d["open_loop"]["angle_fit_percent"] > 50
    info = json.loads(runner.invoke(main, ["info", str(path), "--json"]).stdout)
    assert "/exo/reference" in info["missing_topics"]


def test_resim_without_muscles_drives_the_valve_model(runner, lift_session, tmp_path):
    path = write_variant(tmp_path / "nomus.mcap", lift_session, drop_topics=("/exo/muscles",))
    res = runner.invoke(main, ["resim", str(path), "--json"])
    assert res.exit_code == 0, res.stderr
    assert json.loads(res.stdout)["open_loop"]["source"] == "commands"


def test_simulate_writes_a_log_that_reads_back(runner, tmp_path):
    out = tmp_path / "ex.mcap"
    res = runner.invoke(main, ["simulate", "excitation", "-o", str(out), "--seed", "5",
                               "--duration", "8", "--json"])
    assert res.exit_code == 0, res.stderr
    truth = json.loads(res.stdout)
    assert truth["seed"] == 5 and truth["params"]["load_kg"] == 0.2
    d = json.loads(runner.invoke(main, ["info", str(out), "--json"]).stdout)
    assert d["topics"]["/exo/muscles"]["count"] == pytest.approx(800, abs=2)
    assert not list(tmp_path.glob("*.tmp"))


# -- bad input ---------------------------------------------------------------------------
def test_not_an_mcap_file(runner, tmp_path):
    bad = tmp_path / "notes.mcap"
    bad.write_text("this is not a log\n")
    before = sha(bad)
    for cmd in ("info", "resim"):
        one_line_error(runner.invoke(main, [cmd, str(bad)]), 3, str(bad))
    assert sha(bad) == before


def test_missing_file(runner, tmp_path):
    one_line_error(runner.invoke(main, ["info", str(tmp_path / "nope.mcap")]), 3, "nope.mcap")


def test_log_without_joint_topic(runner, lift_session, tmp_path):
    path = write_variant(tmp_path / "nojoint.mcap", lift_session, drop_topics=("/exo/joint",))
    one_line_error(runner.invoke(main, ["resim", str(path)]), 4, "/exo/joint")


def test_unknown_controller_is_a_usage_error(runner):
    res = runner.invoke(main, ["resim", str(SAMPLES / "fig3.mcap"), "--controller", "lqr"])
    assert res.exit_code == 2 and "lqr" in res.stderr
    assert isinstance(res.exception, (SystemExit, type(None))), res.exception


@pytest.mark.parametrize("text, needle", [
    ("[model]\nmass_kg = 3\n", "unknown key 'mass_kg'"),
    ("[model]\nload_kg = 'heavy'\n", "load_kg must be a number"),
])
def test_bad_params_file(runner, tmp_path, text, needle):
    params = tmp_path / "p.toml"
    params.write_text(text)
    one_line_error(runner.invoke(main, ["resim", str(SAMPLES / "fig3.mcap"), "--params", str(params)]),
                   6, needle, str(params))


def test_nan_samples_warn_and_strict_fails(runner, lift_session, tmp_path):
    def spoil(s):
        if s.topic == "/exo/joint":
            a = s.fields["angle_rad"].copy()
            a[100:110] = np.nan
            s = type(s)(s.topic, s.log_time_ns, {**s.fields, "angle_rad": a})
        return s

    path = write_variant(tmp_path / "nan.mcap", lift_session, edit=spoil)
    res = runner.invoke(main, ["resim", str(path), "--json"])
    assert res.exit_code == 0
    assert "NaN" in res.stderr and "/exo/joint" in res.stderr
    assert json.loads(res.stdout)["closed_loop"]["samples"] == len(lift_session.streams[0].log_time_ns) - 10
    one_line_error(runner.invoke(main, ["resim", str(path), "--strict"]), 5, "NaN")


def test_truncated_log_is_recovered_with_a_warning(runner, tmp_path):
    src = SAMPLES / "lift_5kg.mcap"
    cut = tmp_path / "cut.mcap"
    data = src.read_bytes()
    cut.write_bytes(data[: len(data) * 2 // 3])
    before = sha(cut)
    res = runner.invoke(main, ["resim", str(cut), "--json"])
    assert res.exit_code == 0, res.stderr
    assert "truncated" in res.stderr
    d = json.loads(res.stdout)
    assert 15.0 < d["duration_s"] < 45.0
    one_line_error(runner.invoke(main, ["info", str(cut), "--strict"]), 5, "truncated")
    assert sha(cut) == before


@pytest.mark.slow
def test_sample_logs_regenerate_within_tolerance():
    # Bit for bit on the machine that made them; on another CPU within the stated
    # tolerances (sample_logs/make_samples.py), and the output says by how much.
    res = subprocess.run([sys.executable, str(SAMPLES / "make_samples.py"), "--check"],
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stdout + res.stderr
    assert all(f"{name}: " in res.stdout for name in ("fig3.mcap", "excitation.mcap",
                                                      "truth.json")), res.stdout


@pytest.mark.parametrize("log", sorted(p.name for p in SAMPLES.glob("*.mcap")))
@pytest.mark.parametrize("command", ["info", "resim", "identify", "energy", "autonomy"])
def test_every_command_runs_on_every_sample_log(runner, command, log):
    # The sample logs differ in sample time (fig3 is 50 ms), load and topics' use;
    # each command must give a result, not a traceback, on each of them.
    res = runner.invoke(main, [command, str(SAMPLES / log), "--json"])
    assert res.exit_code == 0, (res.stderr, res.exception)
    assert isinstance(json.loads(res.stdout), dict)
