"""The same command on the same input gives the same bytes.

Run as separate processes, as a user runs them: three times one after another,
then eight at once on the same inputs (threads and a loaded machine must not
change a digit).
"""

from __future__ import annotations

import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from exolog.dynamics.scenarios import write_scenario

from conftest import REPO

pytestmark = [pytest.mark.e2e, pytest.mark.slow]


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("det")
    write_scenario(d / "lift.mcap", "lift", seed=11, duration_s=6.0)
    write_scenario(d / "exc.mcap", "excitation", seed=12, duration_s=8.0)
    (d / "params.toml").write_text(
        "[model]\nviscous_friction_Nms = 0.02\npressure_time_constant_s = 0.03\n\n"
        "[uncertainty]\nviscous_friction_Nms = 0.005\ninertia_kgm2 = 0.01\n"
        "muscle1_gain_N_per_bar = 20.0\n")
    task = (REPO / "examples" / "tasks" / "hold_3kg.toml").read_text()
    (d / "task.toml").write_text(task.replace("repetitions = 20", "repetitions = 2")
                                 .replace("hold for 1 min", "hold for 3 s")
                                 .replace("rest for 30 s", "rest for 2 s"))
    return {"dir": d, "lift": d / "lift.mcap", "exc": d / "exc.mcap",
            "params": d / "params.toml", "task": d / "task.toml"}


def exolog_bytes(args: list[str], cwd: Path, threads: str | None = None) -> bytes:
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    if threads is not None:
        env["OMP_NUM_THREADS"] = env["OPENBLAS_NUM_THREADS"] = threads
    res = subprocess.run([sys.executable, "-m", "exolog", *map(str, args)], cwd=cwd, env=env,
                         capture_output=True, timeout=300)
    assert res.returncode == 0, res.stderr.decode()
    return res.stdout


def commands(inp: dict[str, Path]) -> dict[str, list[str]]:
    return {
        "identify": ["identify", inp["lift"], inp["exc"], "--json"],
        "plan": ["plan", inp["task"], "--params", inp["params"], "--samples", "24",
                 "--controller", "all", "--json"],
    }


def report_json(inp: dict[str, Path], out: str) -> bytes:
    exolog_bytes(["report", inp["lift"], "--format", "json", "-o", out], inp["dir"])
    return (inp["dir"] / out / "report.json").read_bytes()


@pytest.mark.parametrize("name", ["identify", "plan"])
def test_three_runs_give_identical_bytes(inputs, name):
    args = commands(inputs)[name]
    outs = [exolog_bytes(args, inputs["dir"], threads=t) for t in ("1", "2", None)]
    assert outs[0] == outs[1] == outs[2], f"{name} differs between runs"


def test_three_reports_give_identical_json(inputs):
    reports = [report_json(inputs, f"rep{i}") for i in range(3)]
    assert reports[0] == reports[1] == reports[2]


@pytest.mark.parametrize("name", ["identify", "plan"])
def test_eight_parallel_processes_match_one_at_a_time(inputs, name):
    args = commands(inputs)[name]
    alone = exolog_bytes(args, inputs["dir"])
    with ThreadPoolExecutor(8) as pool:
        together = list(pool.map(lambda _i: exolog_bytes(args, inputs["dir"]), range(8)))
    assert all(t == alone for t in together), f"{name} changes under load"
