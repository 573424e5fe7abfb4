#!/usr/bin/env python3
"""Cold start: CPU of a fresh install's first command against the second.

    python bench/bench_coldstart.py [--hours H]

exolog is installed afresh into a temporary folder (``pip install --no-deps
--target``, which builds the C kernels and compiles the bytecode as any install
does), then each command runs twice from that install, each time in a fresh process
(``common.run_command``): the first run is what a user sees right after ``pip
install``, the second what they see from then on. CPU is user plus system time of
that process, which other load on the machine inflates less than wall time. The
goal: a first run costs at most 2 s of CPU more than the second. The
bundled 45 s lift is measured; ``--hours`` adds a generated log of that length.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from common import REPO, SAMPLE, hours_label, long_log, run_command

GOAL_EXTRA_CPU_S = 2.0


def commands(log: Path, out: Path) -> dict[str, list[str]]:
    """The commands measured, as ``exolog`` argument lists."""
    return {
        "resim": ["resim", str(log)],
        "identify": ["identify", str(log)],
        "report --format json": ["report", str(log), "-o", str(out), "--format", "json"],
    }


def fresh_install(target: Path) -> float:
    """Install this checkout into ``target`` as ``pip install .`` would; its wall seconds."""
    t = time.perf_counter()
    # Build isolation, as a user's install: pip fetches the setuptools pyproject.toml
    # asks for, whatever the running environment holds.
    subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps",
                    "--target", str(target), str(REPO)], check=True)
    return time.perf_counter() - t


def measure(log: Path, label: str, tmp: Path) -> list[tuple[str, float]]:
    """Print first and second run of each command on ``log``; each command's extra CPU."""
    extras = []
    for name, argv in commands(log, tmp / "report").items():
        root = tmp / f"install-{len(list(tmp.glob('install-*')))}"
        fresh_install(root)
        first = run_command(argv, root)
        second = run_command(argv, root)
        extra = first.cpu_s - second.cpu_s
        extras.append((f"{label} {name}", extra))
        print(f"{label:>8} {name:<22} {first.cpu_s:8.2f} {second.cpu_s:9.2f} {extra:8.2f} "
              f"{first.cpu_s / second.cpu_s:6.2f} {first.peak_MB:8.0f} {first.wall_s:7.2f}")
    return extras


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=None, help="also a log this long")
    args = ap.parse_args()
    os.environ.pop("EXOLOG_NO_NATIVE", None)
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
        print(f"  {name:<30} {extra:+6.2f} s CPU  {verdict}")
    worst = max(e for _, e in extras)
    print(f"largest extra CPU of a first run: {worst:.2f} s "
          f"({'goal met' if worst <= GOAL_EXTRA_CPU_S else 'goal not met'})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
