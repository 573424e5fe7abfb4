"""Every benchmark script runs, on logs of seconds, so none rots between hand runs.

The figures they print on such logs mean nothing; what is checked is that each
script finishes and prints the lines its README figures come from. Those that run
exolog commands in fresh processes (20-30 s each here, or more) are ``slow``: run them
with ``pytest -m slow tests/test_bench.py`` after changing a benchmark.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import REPO

pytestmark = pytest.mark.e2e

BENCH = REPO / "bench"
SHORT_H = 0.005   # 18 s of log
LONG_H = 0.01

#: script, arguments, text its output must hold
SCRIPTS = [
    ("make_logs.py", ["--hours", str(SHORT_H)], "lift_0.005h.mcap"),
    pytest.param("bench_identify.py", ["--hours", str(SHORT_H), "--long-hours", str(LONG_H),
                                       "--no-warm-up"], "MB per hour of log",
                 marks=pytest.mark.slow),
    pytest.param("bench_report.py", ["--hours", str(SHORT_H), "--long-hours", str(LONG_H),
                                     "--no-warm-up"], "faster than the baseline",
                 marks=pytest.mark.slow),
    pytest.param("bench_resim.py", ["--hours", str(SHORT_H), "--baseline-minutes", "0.05",
                                    "--no-warm-up"], "faster than the baseline",
                 marks=pytest.mark.slow),
    ("bench_ingest.py", ["--hours", str(SHORT_H)], "faster"),
    ("bench_energy.py", ["--hours", str(SHORT_H), "--samples", "4", "--repeat", "1"],
     "energy"),
    ("bench_ros2.py", ["--minutes", "0.2", "--repeat", "1"], "faster"),
    ("paper_fig5.py", [], "Fig. 5"),
    ("make_fleet.py", ["--devices", "2", "--sessions", "1", "--duration", "12"], "fleet"),
    pytest.param("bench_batch.py", ["--sessions", "4", "--devices", "2", "--duration", "12"],
                 "speed-up", marks=pytest.mark.slow),
    pytest.param("bench_coldstart.py", [], "largest extra CPU", marks=pytest.mark.slow),
]


@pytest.fixture(scope="module")
def bench_data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("bench_data")


def test_every_script_is_listed() -> None:
    scripts = {p.name for p in BENCH.glob("*.py")} - {"common.py"}
    assert scripts == {_script(s) for s in SCRIPTS}


def _script(case: object) -> str:
    return case.values[0] if hasattr(case, "values") else case[0]


@pytest.mark.slow
@pytest.mark.parametrize("script,args,expect", SCRIPTS, ids=[_script(s) for s in SCRIPTS])
def test_script_runs_on_a_short_log(script: str, args: list[str], expect: str,
                                    bench_data: Path) -> None:
    env = {**os.environ, "EXOLOG_BENCH_DATA": str(bench_data),
           "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}
    r = subprocess.run([sys.executable, str(BENCH / script), *args], capture_output=True,
                       text=True, env=env, cwd=REPO, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    assert expect in r.stdout, r.stdout[-3000:]
