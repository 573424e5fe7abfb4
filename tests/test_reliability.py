"""Hostile inputs and outputs: an input is never written, side files are
bounded, every failure is one documented line, a full disk leaves nothing behind.

Exit codes are checked in a subprocess where the process's own behaviour matters
(tracebacks, rlimits, signals); elsewhere through CliRunner, always with a check of
``result.exception`` (CliRunner catches exceptions, so their absence from the
output proves nothing).
"""

from __future__ import annotations

import hashlib
import math
import os
import resource
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from exolog import fileio
from exolog.cli import main
from exolog.errors import ConfigError

from conftest import REPO

SAMPLES = REPO / "sample_logs"
TASK = REPO / "examples" / "tasks" / "hold_3kg.toml"


def sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def run_exolog(*args: str, cwd: Path | None = None, env: dict | None = None,
               fsize: int | None = None, timeout: float = 120) -> subprocess.CompletedProcess:
    """``python -m exolog ARGS`` with this tree first on the path."""
    def limits() -> None:
        if fsize is not None:  # a file-size limit makes writes fail as a full disk does
            signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
            resource.setrlimit(resource.RLIMIT_FSIZE, (fsize, fsize))

    full_env = {**os.environ, "PYTHONPATH": str(REPO), **(env or {})}
    return subprocess.run([sys.executable, "-m", "exolog", *map(str, args)], cwd=cwd,
                          env=full_env, capture_output=True, text=True, timeout=timeout,
                          preexec_fn=limits)


def assert_one_line(res, code: int, *needles: str) -> str:
    """Exit ``code`` and exactly one non-warning line on stderr holding ``needles``."""
    stderr = res.stderr
    exit_code = res.returncode if hasattr(res, "returncode") else res.exit_code
    assert exit_code == code, (exit_code, stderr)
    if hasattr(res, "exception"):  # CliRunner: only sys.exit may end the command
        assert res.exception is None or isinstance(res.exception, SystemExit), res.exception
    lines = [ln for ln in stderr.splitlines() if not ln.startswith("warning:")]
    assert len(lines) == 1, stderr
    assert "internal error" not in lines[0] and "Traceback" not in stderr
    for n in needles:
        assert n in lines[0], lines[0]
    return lines[0]


@pytest.fixture
def work(tmp_path: Path) -> Path:
    """A folder with a copy of a small sample log, ``in.mcap``."""
    shutil.copy(SAMPLES / "fig3.mcap", tmp_path / "in.mcap")
    return tmp_path


def csv_log(folder: Path) -> tuple[Path, Path]:
    """A small CSV log and its mapping."""
    rows = ["t,angle"] + [f"{i * 0.01:.2f},{0.3 + 0.2 * math.sin(i * 0.02):.5f}"
                          for i in range(300)]
    (folder / "run.csv").write_text("\n".join(rows) + "\n")
    (folder / "map.toml").write_text(
        'format = "csv"\ntime = "t"\ntime_unit = "s"\nstart_time = "2024-05-01T10:00:00Z"\n'
        '[session]\nload_kg = 2.0\ntheta0_deg = 15.0\nsample_time_s = 0.01\n'
        '[signals.angle_rad]\ncolumn = "angle"\n')
    return folder / "run.csv", folder / "map.toml"


# -- 1. an input is never written ---------------------------------------------------------
@pytest.mark.parametrize("args", [
    ["identify", "in.mcap", "-o", "in.mcap"],
    ["export", "in.mcap", "--to", "csv", "-o", "./in.mcap"],
    ["resim", "in.mcap", "-o", "hard.mcap"],
    ["resim", "in.mcap", "-o", "link.mcap"],
    ["convert", "in.mcap", "-o", "in.mcap"],
    ["identify", "in.mcap", "--params", "p.toml", "-o", "p.toml"],
])
def test_an_output_that_is_an_input_is_refused(runner, work, args, monkeypatch):
    os.link(work / "in.mcap", work / "hard.mcap")
    os.symlink(work / "in.mcap", work / "link.mcap")
    (work / "p.toml").write_text("[model]\nviscous_friction_Nms = 0.01\n")
    before = {p.name: sha(p) for p in work.iterdir()}
    monkeypatch.chdir(work)
    res = runner.invoke(main, args)
    assert_one_line(res, 2, "input")
    assert {p.name: sha(p) for p in work.iterdir()} == before


def test_report_into_the_folder_of_its_input_json_is_refused(runner, work, monkeypatch):
    monkeypatch.chdir(work)
    res = runner.invoke(main, ["report", "in.mcap", "--format", "json", "-o", "."])
    assert res.exit_code == 0, res.stderr
    before = sha(work / "report.json")
    res = runner.invoke(main, ["report", "report.json", "-o", "."])
    assert_one_line(res, 2, "report.json", "input")
    assert sha(work / "report.json") == before


def test_export_without_o_never_takes_the_inputs_name(runner, tmp_path, monkeypatch):
    csv, mapping = csv_log(tmp_path)
    before = sha(csv)
    monkeypatch.chdir(tmp_path)
    res = runner.invoke(main, ["export", "run.csv", "--mapping", "map.toml", "--to", "csv"])
    assert res.exit_code == 0, res.stderr
    assert sha(csv) == before
    out = tmp_path / "run.exolog.csv"
    assert out.exists() and out.read_text().startswith("t_s,log_time_ns,angle_rad")


def test_atomic_write_refuses_a_protected_input_even_without_the_cli(tmp_path):
    src = tmp_path / "a.mcap"
    src.write_bytes(b"log")
    os.link(src, tmp_path / "b.mcap")
    with fileio.protect_inputs([src]):
        with pytest.raises(Exception, match="input"):
            fileio.atomic_write(tmp_path / "b.mcap", lambda fh: fh.write(b"x"))
    assert src.read_bytes() == b"log"
    fileio.atomic_write(tmp_path / "b.mcap", lambda fh: fh.write(b"x"))  # not protected now


@pytest.mark.parametrize("target,needle", [
    ("task.toml/out.mcap", "task.toml is a file"),
    ("nofolder/out.mcap", "the folder nofolder does not exist"),
])
def test_output_folder_problems_name_the_folder_and_are_exit_2(runner, work, target, needle,
                                                               monkeypatch):
    (work / "task.toml").write_text("x")
    monkeypatch.chdir(work)
    res = runner.invoke(main, ["resim", "in.mcap", "-o", target])
    err = assert_one_line(res, 2, needle)
    assert ".tmp" not in err


def test_a_folder_without_write_permission_is_named(runner, work, monkeypatch):
    # As root, permission bits do not stop writes; a refused mkstemp is the same event.
    def refuse(*a, **k):
        raise PermissionError(13, "Permission denied")

    monkeypatch.chdir(work)
    monkeypatch.setattr(fileio.os, "access", lambda *a, **k: True)
    monkeypatch.setattr(fileio.tempfile, "mkstemp", refuse)
    res = runner.invoke(main, ["export", "in.mcap", "--to", "csv", "-o", "out.csv"])
    err = assert_one_line(res, 2, "no permission to write in the folder .")
    assert ".tmp" not in err


@pytest.mark.slow
@pytest.mark.parametrize("args", [
    ["export", "in.mcap", "--to", "csv", "-o", "out/x.csv"],
    ["convert", "in.mcap", "-o", "out/c.mcap"],
    ["report", "in.mcap", "--format", "json", "-o", "out/new/deeper"],
])
def test_a_full_disk_is_one_line_exit_7_and_leaves_nothing(work, args):
    (work / "out").mkdir()
    before = sha(work / "in.mcap")
    res = run_exolog(*args, cwd=work, fsize=4096)
    assert_one_line(res, 7, "no space left", "nothing was written")
    assert sha(work / "in.mcap") == before
    assert list((work / "out").iterdir()) == []  # no temporary file, no folder it made


@pytest.mark.slow
def test_a_real_full_tmpfs(work):
    tiny = work / "tiny"
    tiny.mkdir()
    if os.geteuid() != 0 or subprocess.run(["mount", "-t", "tmpfs", "-o", "size=16k", "tmpfs",
                                            str(tiny)], capture_output=True).returncode:
        pytest.skip("mounting a tmpfs needs root")
    try:
        res = run_exolog("export", "in.mcap", "--to", "csv", "-o", "tiny/x.csv", cwd=work)
        assert_one_line(res, 7, "no space left")
        assert list(tiny.iterdir()) == []
    finally:
        subprocess.run(["umount", str(tiny)], check=True)


def test_a_failed_report_leaves_no_folder_it_made(runner, work, monkeypatch):
    (work / "bad.mcap").write_bytes(b"not an mcap file at all")
    monkeypatch.chdir(work)
    res = runner.invoke(main, ["report", "bad.mcap", "-o", "new/report"])
    assert_one_line(res, 3, "bad.mcap")
    assert not (work / "new").exists()


# -- 2. bounded side files ------------------------------------------------------------------
def test_a_huge_side_file_is_refused_before_parsing(tmp_path):
    big = tmp_path / "p.toml"
    big.write_text("[model]\n" + "# padding\n" * 5_000_000)  # 50 MB
    t = time.perf_counter()
    with pytest.raises(ConfigError, match="too large"):
        fileio.read_toml(big, "parameters")
    assert time.perf_counter() - t < 1.0


@pytest.mark.parametrize("text", [
    "a = " + "[" * 3000 + "]" * 3000 + "\n",            # deep arrays: RecursionError in tomllib
    "a = " + "{b = " * 3000 + "1" + "}" * 3000 + "\n",  # deep inline tables
    "[" + ".".join(["t"] * 40) + "]\nx = 1\n",          # deep dotted tables: no recursion
])
def test_deeply_nested_toml_is_a_config_error(tmp_path, text):
    f = tmp_path / "d.toml"
    f.write_text(text)
    with pytest.raises(ConfigError, match="nested"):
        fileio.read_toml(f, "device")


@pytest.mark.parametrize("option,path", [("--params", "/dev/zero"),
                                         ("--device", "/dev/urandom"),
                                         ("--params", "fifo")])
def test_non_regular_side_files_are_refused(tmp_path, option, path):
    os.mkfifo(tmp_path / "fifo")
    res = run_exolog("plan", TASK, option, path, cwd=tmp_path, timeout=60)
    assert_one_line(res, 6, path, "not a regular file")


@pytest.mark.parametrize("args,needle", [
    (["plan", str(TASK), "--samples", "9223372036854775807"], "--samples"),
    (["plan", str(TASK), "--samples", "10000000"], "--samples"),
    (["resim", "in.mcap", "--segment", "inf"], "--segment"),
    (["resim", "in.mcap", "--segment", "1e300"], "--segment"),
    (["resim", "in.mcap", "--segment", "nan"], "--segment"),
    (["simulate", "lift", "-o", "x.mcap", "--duration", "1e300"], "--duration"),
    (["simulate", "lift", "-o", "x.mcap", "--seed", "-1"], "--seed"),
    (["autonomy", "in.mcap", "--tanks", "0"], "--tanks"),
    (["autonomy", "in.mcap", "--min-supply-bar", "inf"], "--min-supply-bar"),
    (["identify", "in.mcap", "--fixed", "motor_gain=nan"], "--fixed"),
    (["identify", "in.mcap", "--validate", "1"], "--validate"),
])
def test_numeric_options_are_range_checked(runner, work, args, needle, monkeypatch):
    monkeypatch.chdir(work)
    t = time.perf_counter()
    assert_one_line(runner.invoke(main, args), 2, needle)
    assert time.perf_counter() - t < 5.0


def test_report_with_a_missing_task_file_is_an_error(runner, work, monkeypatch):
    monkeypatch.chdir(work)
    res = runner.invoke(main, ["report", "in.mcap", "--task", "nope.toml", "-o", "r"])
    assert_one_line(res, 6, "nope.toml")
    assert not (work / "r").exists()


# -- 3. the CLI's last resort -------------------------------------------------------------
def test_click_usage_errors_are_one_line(runner):
    for args in (["info"], ["info", "--bogus", "x.mcap"], ["nosuchcommand"],
                 ["resim", "x.mcap", "--controller", "nope"]):
        res = runner.invoke(main, args)
        assert_one_line(res, 2, "exolog")


BUG = ("import sys, exolog.io as m\n"
       "def boom(*a, **k):\n    raise ZeroDivisionError('float division by zero')\n"
       "m.describe_log = boom\nfrom exolog.cli import main\nmain(prog_name='exolog')\n")


def test_an_unexpected_exception_is_one_line_exit_1(work):
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    res = subprocess.run([sys.executable, "-c", BUG, "info", "in.mcap"], cwd=work, env=env,
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 1, res.stderr
    lines = res.stderr.splitlines()
    assert len(lines) == 1 and "Traceback" not in res.stderr, res.stderr
    assert "internal error" in lines[0] and "in.mcap" in lines[0]
    assert "ZeroDivisionError" in lines[0] and "EXOLOG_DEBUG=1" in lines[0]
    debug = subprocess.run([sys.executable, "-c", BUG, "info", "in.mcap"], cwd=work,
                           env={**env, "EXOLOG_DEBUG": "1"}, capture_output=True, text=True,
                           timeout=60)
    assert debug.returncode == 1 and "Traceback (most recent call last)" in debug.stderr


def test_python_warnings_do_not_reach_the_user(runner, work, monkeypatch):
    import warnings

    import numpy as np

    import exolog.io as ingest

    real = ingest.describe_log

    def noisy(*a, **k):
        np.log(np.zeros(1))  # RuntimeWarning: divide by zero
        warnings.warn("something deprecated", DeprecationWarning, stacklevel=1)
        return real(*a, **k)

    monkeypatch.setattr(ingest, "describe_log", noisy)
    monkeypatch.chdir(work)
    res = runner.invoke(main, ["info", "in.mcap"])
    assert res.exit_code == 0 and res.exception is None
    assert "Warning" not in res.stderr, res.stderr


# -- physical ranges --------------------------------------------------------------------------
@pytest.fixture(scope="module")
def short_sim():
    from exolog.dynamics.scenarios import simulate_scenario

    return simulate_scenario("lift", seed=1, duration_s=3.0)


def write_with_info(path: Path, sim, **changes) -> Path:
    from dataclasses import replace

    from exolog.dynamics.scenarios import START_NS
    from exolog.io.writer import write_log

    return write_log(path, replace(sim.info, **changes), sim.streams, start_ns=START_NS)


@pytest.mark.parametrize("changes,key", [
    ({"load_kg": -5.0}, "load_kg"),
    ({"load_kg": 1000.0}, "load_kg"),
    ({"load_kg": math.inf}, "load_kg"),
    ({"sample_time_s": 1e-9}, "sample_time_s"),
    ({"geometry": "zeros"}, "geometry.L1_m"),
])
@pytest.mark.parametrize("command", ["info", "resim", "energy"])
def test_impossible_session_facts_in_a_log_are_exit_5(runner, tmp_path, short_sim, changes,
                                                       key, command):
    from exolog.io.logformat import Geometry

    if changes.get("geometry") == "zeros":
        changes = {"geometry": Geometry(0.0, 0.0, 0.0, 0.0, 0.0)}
    log = write_with_info(tmp_path / "bad.mcap", short_sim, **changes)
    res = runner.invoke(main, [command, str(log)])
    assert_one_line(res, 5, "bad.mcap", key, "physical range")


def test_an_impossible_fact_on_the_command_line_is_exit_2(runner, work, monkeypatch):
    monkeypatch.chdir(work)
    res = runner.invoke(main, ["info", "in.mcap", "--fact", "sample_time_s=1e-9"])
    assert_one_line(res, 2, "--fact", "sample_time_s", "[0.0001, 1] s")


def test_an_impossible_fact_in_a_mapping_is_exit_6(runner, tmp_path):
    csv, mapping = csv_log(tmp_path)
    mapping.write_text(mapping.read_text().replace("load_kg = 2.0", "load_kg = nan"))
    res = runner.invoke(main, ["info", str(csv), "--mapping", str(mapping)])
    assert_one_line(res, 6, "map.toml", "load_kg")


@pytest.mark.parametrize("text,needle", [
    ("[model]\nmuscle1_arm_m = 1e300\n", "muscle1_arm_m"),
    ("[model]\nforearm_inertia_kgm2 = 1e-9\n", "forearm_inertia_kgm2"),
    ("[model]\nmotor_torque_max_Nm = 0\n", "motor_torque_max_Nm"),
    ("[model]\nviscous_friction_Nms = 0.01\n[uncertainty]\ninertia_kgm2 = 1e300\n",
     "[uncertainty] inertia_kgm2"),
])
def test_impossible_parameters_are_exit_6_naming_file_and_key(runner, tmp_path, text, needle):
    params = tmp_path / "p.toml"
    params.write_text(text)
    res = runner.invoke(main, ["plan", str(TASK), "--params", str(params), "--samples", "5"])
    assert_one_line(res, 6, "p.toml", needle)


@pytest.mark.parametrize("text,needle", [
    ("tank_start_pressure_bar = 1e300\n", "tank_start_pressure_bar"),
    ("tank_start_pressure_bar = 6.2\nmin_supply_bar = 7\n", "tank_start_pressure_bar"),
    ("battery_capacity_Ah = 1e9\n", "battery_capacity_Ah"),
])
def test_a_bad_device_file_is_blamed_on_the_device_file(runner, tmp_path, text, needle):
    device = tmp_path / "dev.toml"
    device.write_text(text)
    res = runner.invoke(main, ["plan", str(TASK), "--device", str(device)])
    err = assert_one_line(res, 6, "dev.toml", needle)
    assert TASK.name not in err


def test_a_wide_uncertainty_draws_only_simulatable_devices(runner, tmp_path):
    params = tmp_path / "p.toml"
    params.write_text("[model]\nviscous_friction_Nms = 0.01\n[uncertainty]\ninertia_kgm2 = 900\n")
    res = runner.invoke(main, ["plan", str(TASK), "--params", str(params), "--samples", "20"])
    assert res.exit_code == 0 and res.exception is None, res.stderr


def test_one_impossible_pressure_sample_is_a_bad_sample_not_a_tank_problem(runner, tmp_path,
                                                                           short_sim):
    from dataclasses import replace

    from exolog.dynamics.scenarios import START_NS
    from exolog.io.writer import write_log

    streams = []
    for s in short_sim.streams:
        if s.topic == "/exo/muscles":
            p2 = s.fields["p2_bar"].copy()
            p2[100] = 1e15
            s = replace(s, fields={**s.fields, "p2_bar": p2})
        streams.append(s)
    log = write_log(tmp_path / "p2.mcap", short_sim.info, streams, start_ns=START_NS)
    res = runner.invoke(main, ["autonomy", str(log)])
    assert res.exit_code == 0 and res.exception is None, res.stderr
    assert "p2_bar: 1 samples out of range" in res.stderr
    res = runner.invoke(main, ["info", str(log), "--strict"])
    assert_one_line(res, 5, "p2.mcap", "p2_bar")


@pytest.mark.parametrize("args,needle", [
    # found by `python -m tests.fuzz --cases 2000 --seed 1` (cases 387, 835, 1723)
    (["info", "in.mcap", "--fact", "sample_time_s=-1"], "--fact sample_time_s"),
    (["info", "in.mcap", "--fact", "geometry.x=5"], "--fact geometry.x"),
    (["identify", "in.mcap", "--fixed", "motor_gain=1e300"], "--fixed"),
])
def test_fuzz_found_command_lines_name_their_option(runner, work, args, needle, monkeypatch):
    monkeypatch.chdir(work)
    assert_one_line(runner.invoke(main, args), 2, needle)
