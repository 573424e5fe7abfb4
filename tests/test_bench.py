"""Every benchmark script runs, on logs of seconds, so none rots between hand runs.

The figures they print on such logs mean nothing; what is checked is that each
script finishes and prints the lines its README figures come from. Those that run
exolog commands in fresh processes (20-30 s each here, or more) are ``slow``: run them
with ``pytest -m slow tests/test_bench.py`` after changing a benchmark. The
repetition the command benchmarks share (``bench/common.py``: ``repeat``, ``Runs``)
is checked here on made-up runs, and once end to end with ``--repeat 2``.
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import os
import re
import subprocess
import sys
from pathlib import Path
from types import ModuleType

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
    pytest.param("bench_optimize.py", ["--samples", "2"], "evaluations:",
                 marks=pytest.mark.slow),
    pytest.param("bench_autonomy.py", ["--hours", str(SHORT_H), "--repeat", "1"],
                 "ratio now/before", marks=pytest.mark.slow),
    pytest.param("bench_plan_state.py", ["--samples", "8", "--repeat", "1"], "pack circuit",
                 marks=pytest.mark.slow),
]


def _load_common() -> ModuleType:
    spec = importlib.util.spec_from_file_location("bench_common", BENCH / "common.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def common() -> ModuleType:
    return _load_common()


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
    r = subprocess.run([sys.executable, str(BENCH / script), *args], capture_output=True,
                       text=True, env=_env(bench_data), cwd=REPO, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    assert expect in r.stdout, r.stdout[-3000:]


def _env(bench_data: Path) -> dict[str, str]:
    return {**os.environ, "EXOLOG_BENCH_DATA": str(bench_data),
            "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}


def test_repeat_interleaves_the_jobs_and_pairs_their_runs(common: ModuleType) -> None:
    order: list[str] = []
    walls = {"cmd": [1.0, 3.0, 2.0], "base": [20.0, 21.0, 40.0]}

    def job(name: str):
        def run():
            i = sum(o == name for o in order)
            order.append(name)
            return common.Run(walls[name][i], walls[name][i] / 2, 100.0 + i, [f"m{i % 2}"])
        return run

    runs = common.repeat(3, cmd=job("cmd"), base=job("base"))
    assert order == ["cmd", "base"] * 3
    cmd, base = runs["cmd"], runs["base"]
    assert (cmd.n, cmd.wall_s, cmd.cpu_s) == (3, 2.0, 1.0)
    assert cmd.wall_range_s == (1.0, 3.0) and cmd.cpu_range_s == (0.5, 1.5)
    assert cmd.peak_MB == 102.0 and cmd.modules == ["m0", "m1"]
    mid, pairs = common.ratio(base, cmd)
    assert mid == pytest.approx(21.0 / 2.0)
    # round by round: 20/1, 21/3, 40/2
    assert pairs == pytest.approx((7.0, 20.0))
    with pytest.raises(ValueError):
        common.repeat(0, cmd=job("cmd"))


def test_one_run_prints_what_a_single_run_printed(common: ModuleType) -> None:
    short, long = common.Run(1.5, 1.8, 229.0, []), common.Run(13.2, 13.0, 799.0, [])
    base = common.Run(17.0, 16.5, math.nan, [])
    plain = common.scaling("identify", (1.0, short), (8.0, long), base, 10.0)
    wrapped = common.scaling("identify", (1.0, common.Runs((short,))),
                             (8.0, common.Runs((long,))), common.Runs((base,)), 10.0)
    assert wrapped == plain
    assert plain[4] == (f"identify, 1 h: {17.0 / 1.5:.1f}x faster than the baseline "
                        f"(goal >= 10x); in CPU time {16.5 / 1.8:.1f}x")
    assert not any("median" in line for line in plain)


def test_the_repeat_option_refuses_fewer_than_one_run(common: ModuleType) -> None:
    ap = argparse.ArgumentParser()
    common.add_repeat_option(ap)
    assert ap.parse_args([]).repeat == 1
    assert ap.parse_args(["--repeat", "3"]).repeat == 3
    with pytest.raises(SystemExit):
        ap.parse_args(["--repeat", "0"])


_RANGE = r"(\d+\.\d+)-(\d+\.\d+)"


#: long enough that the baseline's decode, 0.3 s, prints a ratio above 0.0x under any load
REPEAT_H = 0.02


@pytest.mark.slow
def test_bench_identify_repeat_prints_medians_and_ranges(bench_data: Path) -> None:
    r = subprocess.run([sys.executable, str(BENCH / "bench_identify.py"), "--hours", str(REPEAT_H),
                        "--long-hours", "0", "--no-warm-up", "--repeat", "2"],
                       capture_output=True, text=True, env=_env(bench_data), cwd=REPO,
                       timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    lines = r.stdout.splitlines()
    assert "median" in next(ln for ln in lines if ln.lstrip().startswith("log"))
    row = next(ln for ln in lines if ln.lstrip().startswith(f"{REPEAT_H * 3600:g} s"))
    wall_s, cpu_s = (float(x) for x in row.split()[2:4])
    (w0, w1), (c0, c1) = [tuple(map(float, m)) for m in re.findall(_RANGE, row)]
    assert "2 runs" in row and w0 <= wall_s <= w1 and c0 <= cpu_s <= c1
    base = next(ln for ln in lines if ln.startswith("baseline"))
    assert "median of 2" in base and len(re.findall(_RANGE, base)) == 2
    line = next(ln for ln in lines if "faster than the baseline" in ln)
    ratio = float(re.search(r"(\d+\.\d+)x faster", line).group(1))
    lo, hi = map(float, re.search(_RANGE + r"x wall", line).groups())
    # The ratio of two medians of two runs is their mediant, between the two paired ratios.
    assert 0 < lo <= ratio <= hi, line


def test_a_command_that_fails_stops_the_benchmark(common: ModuleType, tmp_path: Path) -> None:
    run = common.run_command(["info", str(REPO / "sample_logs" / "lift_5kg.mcap")])
    assert run.wall_s > 0 and run.peak_MB > 0
    with pytest.raises(SystemExit, match="exited with 3"):  # a log that cannot be read
        common.run_command(["info", str(tmp_path / "missing.mcap")])
