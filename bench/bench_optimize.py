#!/usr/bin/env python3
"""``exolog plan examples/tasks/lift_5kg.toml --optimize`` as a user runs it; goal: under 2 min.

    python bench/bench_optimize.py [--params P.toml] [--samples 200]

Identifies the bundled lift's parameters first (``exolog identify
sample_logs/lift_5kg.mcap -o P``) unless ``--params`` names a file, then times in
one run, each in a fresh process:

(a) the baseline: ``exolog plan TASK --controller all --params P`` (one plan of the
    three laws, the parameter samples included);
(b) ``exolog plan TASK --optimize --params P --json``: the same plan, the search (its
    candidates in threads over the cores) and the winner's plan.

Prints the wall and CPU seconds of each, their ratio, the number of settings the
search evaluated, the optimized and the default operating time, and the verdict
against the goal (120 s on this machine's two cores).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
TASK = REPO / "examples" / "tasks" / "lift_5kg.toml"
GOAL_S = 120.0


def _timed(args: list[str]) -> tuple[float, float, str]:
    """Wall and CPU seconds (children's) of ``python -m exolog ARGS``, and its stdout."""
    t0, c0 = time.perf_counter(), os.times()
    r = subprocess.run([sys.executable, "-m", "exolog", *args], capture_output=True,
                       text=True, cwd=REPO)
    wall, c1 = time.perf_counter() - t0, os.times()
    if r.returncode != 0:
        sys.exit(f"exolog {' '.join(args)} failed ({r.returncode}): {r.stderr}")
    return wall, (c1.children_user - c0.children_user) + (c1.children_system
                                                          - c0.children_system), r.stdout


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--params", type=Path, help="parameters file (default: identify the lift)")
    ap.add_argument("--samples", type=int, default=200)
    a = ap.parse_args()
    params = a.params
    if params is None:
        params = Path(tempfile.mkdtemp()) / "P.toml"
        _timed(["identify", "sample_logs/lift_5kg.mcap", "-o", str(params)])
    common = [str(TASK), "--params", str(params), "--samples", str(a.samples)]
    w0, c0, _ = _timed(["plan", *common, "--controller", "all", "--json"])
    w1, c1, out = _timed(["plan", *common, "--optimize", "--json"])
    d = json.loads(out)
    o = d["optimized"]
    print(f"cores: {os.cpu_count()}")
    print(f"plan --controller all (baseline): {w0:7.2f} s wall, {c0:7.2f} s CPU")
    print(f"plan --optimize:                  {w1:7.2f} s wall, {c1:7.2f} s CPU "
          f"({w1 / w0:.1f}x the baseline's wall, CPU/wall {c1 / w1:.2f})")
    print(f"evaluations: {d['optimize']['evaluated']}")
    if o is not None:
        print(f"optimized p50 {o['operating_h']['p50']:.3f} h, x{o['gain_over_default']:.2f} "
              f"over the default law, x{o['gain_over_pdg']:.2f} over PD+G "
              f"({d['optimize']['air_model']})")
    print(f"goal: under {GOAL_S:g} s: {'met' if w1 < GOAL_S else 'NOT met'}")


if __name__ == "__main__":
    main()
