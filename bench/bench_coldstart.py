#!/usr/bin/env python3
"""Cold start: CPU of a fresh install's first command against the second.

    python bench/bench_coldstart.py [--hours H]

Each command runs twice, each time in a fresh process (``common.run_command``),
with an empty numba cache of its own (a temporary ``NUMBA_CACHE_DIR``): the first
run compiles whatever it compiles, the second loads it from the cache. CPU is user
plus system time of that process, which other load on the machine inflates less
than wall time. The goal (issue 14): a first run costs at most 2 s of CPU more than
the second. The bundled 45 s lift is measured; ``--hours`` adds a generated log of
that length (its simulator loops run compiled, see ``exolog._jit.kernel``).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

from common import SAMPLE, hours_label, long_log, run_command

GOAL_EXTRA_CPU_S = 2.0


def commands(log: Path, out: Path) -> dict[str, list[str]]:
    """The commands measured, as ``exolog`` argument lists."""
    return {
        "resim": ["resim", str(log)],
        "identify": ["identify", str(log)],
        "report --format json": ["report", str(log), "-o", str(out), "--format", "json"],
    }


def measure(log: Path, label: str, tmp: Path) -> list[tuple[str, float]]:
    """Print first and second run of each command on ``log``; each command's extra CPU."""
    extras = []
    for name, argv in commands(log, tmp / "report").items():
        cache = Path(tempfile.mkdtemp(prefix="numba-", dir=tmp))
        os.environ["NUMBA_CACHE_DIR"] = str(cache)
        first = run_command(argv)
        second = run_command(argv)
        extra = first.cpu_s - second.cpu_s
        extras.append((f"{label} {name}", extra))
        print(f"{label:>8} {name:<22} {first.cpu_s:8.2f} {second.cpu_s:9.2f} {extra:8.2f} "
              f"{first.cpu_s / second.cpu_s:6.2f} {first.peak_MB:8.0f} {first.wall_s:7.2f}")
    return extras


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=None, help="also a log this long")
    args = ap.parse_args()
    os.environ.pop("EXOLOG_NO_JIT", None)
    os.environ.pop("EXOLOG_JIT", None)
    logs = [(SAMPLE, "45 s")]
    if args.hours:
        logs.append((long_log(args.hours), hours_label(args.hours)))
    load = os.getloadavg()
    print(f"load average {load[0]:.1f} (CPU times below; wall is stretched by other jobs)")
    print(f"{'log':>8} {'command':<22} {'first s':>8} {'second s':>9} {'extra s':>8} "
          f"{'ratio':>6} {'peak MB':>8} {'wall s':>7}   (CPU seconds; wall of the first run)")
    with tempfile.TemporaryDirectory() as tmp:
        extras = [e for log, label in logs for e in measure(log, label, Path(tmp))]
    print(f"extra CPU of a fresh install's first run over the second "
          f"(goal <= {GOAL_EXTRA_CPU_S:g} s each):")
    for name, extra in extras:
        verdict = "met" if extra <= GOAL_EXTRA_CPU_S else "NOT met"
        print(f"  {name:<30} +{extra:5.2f} s CPU  {verdict}")
    worst = max(e for _, e in extras)
    print(f"largest extra CPU of a first run: {worst:.2f} s "
          f"({'goal met' if worst <= GOAL_EXTRA_CPU_S else 'goal not met'})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
