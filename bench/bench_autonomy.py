#!/usr/bin/env python3
"""``exolog autonomy`` of the hour: what the time left (battery state, tank, leak) adds.

    python bench/bench_autonomy.py [--hours 1] [--repeat 5] [--baseline-rev REV]

(a) In fresh processes, as a user runs it: ``exolog autonomy LOG --json`` on the
    ``--hours`` log of ``bench/make_logs.py`` from this checkout and from a checkout of
    ``--baseline-rev`` (default: the merge base with ``main``, the autonomy without the
    time left), made with ``git worktree add`` in a temporary folder, the compiled
    kernels copied when their sources are the same. Interleaved ``--repeat`` times
    (``bench/common.py``: ``repeat``); the ratio of the medians. Goal: at most 1.10.
(b) In this process, the stages the time left adds (the battery's fit and state of
    charge, the tank's leak, the forecast's 200 draws), best of ``--repeat``, after
    the log is read and its energy computed, against the command's CPU before.

Figures on the dev box (2 vCPU VM shared with up to eight other jobs, load average
10-13 during the run, Python 3.11.7), ``python bench/bench_autonomy.py --repeat 5``
at 148b288 + this branch, 2026-12-23 17:46 UTC::

    before (148b288): 6.84 s wall, 1.94 s CPU; median of 5, wall 5.35-9.46 s, cpu 1.67-2.23 s
    now:              7.71 s wall, 1.99 s CPU; median of 5, wall 6.05-8.90 s, cpu 1.65-2.25 s
    ratio now/before: 1.127 wall, 1.027 CPU (goal <= 1.10)
    (b) the time left adds 0.087 s wall, 0.056 s CPU

The CPU ratio is the figure: +2.7 %, +0.06 s of CPU in process. The wall medians
move by more than the whole difference from run to run on this machine (their
ranges overlap); an earlier run the same hour gave 1.83 wall with 1.04 CPU.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from common import REPO, add_repeat_option, long_log, repeat, run_command

sys.path.insert(0, str(REPO))


def _baseline_tree(rev: str, where: Path) -> Path:
    """A checkout of ``rev`` at ``where`` with this checkout's kernels if they fit."""
    subprocess.run(["git", "-C", str(REPO), "worktree", "add", "--detach", str(where), rev],
                   check=True, capture_output=True)
    native = REPO / "exolog" / "_native"
    same = subprocess.run(["git", "-C", str(REPO), "diff", "--quiet", rev, "--",
                           "exolog/_native"]).returncode == 0
    if same:
        for so in native.glob("_lib*.so"):
            shutil.copy2(so, where / "exolog" / "_native" / so.name)
    else:
        print("note: the kernels' sources differ; the baseline runs its Python tier")
    return where


def _in_process(path: Path, n: int) -> tuple[tuple[float, float], tuple[float, float]]:
    """Best (wall, CPU) seconds of today's stages and of the added ones, on the read log."""
    from exolog.analysis.autonomy import autonomy, resolve_min_supply
    from exolog.analysis.blas import one_blas_thread
    from exolog.dynamics.device import DeviceSettings
    from exolog.analysis.energy import session_energy
    from exolog.analysis.remaining import remaining_time, session_end_state
    from exolog.io import read_log

    log = read_log(path)
    d = DeviceSettings()
    old, new = [], []
    for _ in range(n):
        t, c = time.perf_counter(), time.process_time()
        rep = session_energy(log, device=d)
        ms, src = resolve_min_supply(d, rep.highest_pressure_bar, None)
        full = autonomy(d, rep.totals.battery_J / rep.duration_s,
                        rep.totals.air_total_NL / rep.duration_s, ms, src)
        old.append((time.perf_counter() - t, time.process_time() - c))
        t, c = time.perf_counter(), time.process_time()
        with one_blas_thread():
            state = session_end_state(log, d, rep)
            remaining_time(state, rep, d, ms, True, full.battery_h)
        new.append((time.perf_counter() - t, time.process_time() - c))
    return ((min(w for w, _ in old), min(c for _, c in old)),
            (min(w for w, _ in new), min(c for _, c in new)))


def _default_baseline() -> str:
    """The merge base with ``main``, or ``origin/main`` in a clone of another branch
    (CI's clone has no local ``main``); HEAD itself, with a note, if neither is there."""
    for ref in ("main", "origin/main"):
        res = subprocess.run(["git", "-C", str(REPO), "merge-base", "HEAD", ref],
                             capture_output=True, text=True)
        if res.returncode == 0:
            return res.stdout.strip()
    print("note: no main branch here; the baseline is HEAD itself")
    return subprocess.run(["git", "-C", str(REPO), "rev-parse", "HEAD"], check=True,
                          capture_output=True, text=True).stdout.strip()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=1.0)
    ap.add_argument("--baseline-rev", default=None,
                    help="The revision to compare with (default: merge base with main).")
    add_repeat_option(ap)
    args = ap.parse_args()
    path = long_log(args.hours)
    rev = args.baseline_rev or _default_baseline()
    argv = ["autonomy", str(path), "--json"]
    with tempfile.TemporaryDirectory() as tmp:
        base = _baseline_tree(rev, Path(tmp) / "baseline")
        try:
            run_command(argv)  # the page cache and the bytecode, untimed
            run_command(argv, root=base)
            runs = repeat(args.repeat, now=lambda: run_command(argv),
                          before=lambda: run_command(argv, root=base))
        finally:
            subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force",
                            str(base)], capture_output=True)
    now, before = runs["now"], runs["before"]
    print(f"(a) exolog autonomy {path.name} --json, fresh processes, {args.repeat} rounds")
    print(f"    before ({rev[:7]}): {before.wall_s:.2f} s wall, {before.cpu_s:.2f} s CPU"
          f"{before.spread()}")
    print(f"    now:            {now.wall_s:.2f} s wall, {now.cpu_s:.2f} s CPU{now.spread()}")
    print(f"    ratio now/before: {now.wall_s / before.wall_s:.3f} wall, "
          f"{now.cpu_s / before.cpu_s:.3f} CPU (goal <= 1.10)")
    _, (nw, nc) = _in_process(path, args.repeat)
    print(f"(b) in process, best of {args.repeat}: the time left adds {nw:.3f} s wall, "
          f"{nc:.3f} s CPU: {100 * nc / before.cpu_s:.1f} % of the command's CPU before")


if __name__ == "__main__":
    main()
