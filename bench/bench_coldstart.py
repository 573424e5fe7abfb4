#!/usr/bin/env python3
"""Cold start: CPU of a fresh install's first command against the second.

    python bench/bench_coldstart.py [LOG] [--repeat N]

Each command runs twice in a fresh process with an empty numba cache (a temporary
``NUMBA_CACHE_DIR``): the first run compiles whatever it compiles, the second loads
it from the cache. CPU is user + system time of the child process (``resource``),
so other load on the machine inflates it less than wall time; the peak memory is
the child's maximum resident set. The goal (issue 14): the first run costs at most
2 s of CPU more than the second.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
DEFAULT_LOG = ROOT / "sample_logs" / "lift_5kg.mcap"
GOAL_EXTRA_CPU_S = 2.0


def commands(log: Path, out: Path) -> dict[str, list[str]]:
    """The commands measured, as ``exolog`` argument lists."""
    return {
        "resim": ["resim", str(log)],
        "identify": ["identify", str(log)],
        "report --format json": ["report", str(log), "-o", str(out), "--format", "json"],
    }


def run_cpu(args: list[str], env: dict[str, str]) -> tuple[float, float]:
    """CPU seconds (user + system) and peak RSS (MB) of ``exolog ARGS`` in a new process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    subprocess.run([sys.executable, "-m", "exolog", *args], env=env, check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return cpu, after.ru_maxrss / 1024.0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("log", nargs="?", type=Path, default=DEFAULT_LOG)
    ap.add_argument("--repeat", type=int, default=1, help="fresh caches per command")
    args = ap.parse_args()
    env = {**os.environ, "PYTHONPATH": f"{ROOT}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    env.pop("EXOLOG_NO_JIT", None)
    print(f"log: {args.log}")
    print(f"{'command':<22} {'first s':>8} {'second s':>9} {'extra s':>8} {'ratio':>6} "
          f"{'peak MB':>8}  goal: extra <= {GOAL_EXTRA_CPU_S:g} s")
    worst = 0.0
    with tempfile.TemporaryDirectory() as tmp:
        for name, argv in commands(args.log, Path(tmp) / "report").items():
            for r in range(args.repeat):
                cache = Path(tmp) / f"numba-{name.split()[0]}-{r}"
                run_env = {**env, "NUMBA_CACHE_DIR": str(cache)}
                first, _ = run_cpu(argv, run_env)
                second, peak = run_cpu(argv, run_env)
                extra = first - second
                worst = max(worst, extra)
                print(f"{name:<22} {first:8.2f} {second:9.2f} {extra:8.2f} "
                      f"{first / second:6.2f} {peak:8.0f}  "
                      f"{'ok' if extra <= GOAL_EXTRA_CPU_S else 'over'}")
    print(f"largest extra CPU of a first run: {worst:.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
