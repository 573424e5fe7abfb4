#!/usr/bin/env python3
"""``exolog identify --method both`` on the hour and on eight hours, against the baseline decode.

    python bench/bench_identify.py [--hours 1] [--long-hours 8] [--repeat 1]

Runs ``exolog identify LOG --method both --json`` in a fresh process on the
``--hours`` log and the ``--long-hours`` log (``0``: skip it) of
``bench/make_logs.py`` (the 5 kg ``lift`` scenario, generated if missing), and
times the baseline decode of the short one in the same run (see ``bench/common.py``).
Prints wall and CPU seconds and peak memory of each, the ratio to the baseline
(goal: at least 10x for the hour), long / short (goal: 8 h at most 8.5 times 1 h)
and the memory per hour of log (goal: the 8 h log under 1 GB).

``--repeat N`` runs each of them N times, interleaved round by round (the short
log's command, the long log's, the baseline; again), each command in a fresh
process, and prints the median wall and CPU seconds with their min-max range, the
highest peak memory, and the ratio of the medians with the range of the ratios
round by round (``bench/common.py``: ``repeat``). One run of either side moves by
20-40 % on a shared machine; the default, 1, prints the figures of one run.

DIDIM fits at most 3000 segments (20 min) spread over a longer log, so past 20 min
only reading, filtering and IDIM grow with the log. ``--stages`` also prints the
wall time of each identification stage (prepare, valve, idim, didim, report) on the
two logs, each in a fresh process, with their ratio.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

from common import (SAMPLE, Run, add_repeat_option, decode_baseline, long_log, repeat, run_command,
                    scaling)


STAGES = r"""
import sys, json
from exolog.io import read_log
from exolog.analysis.identify import identify_logs
r = identify_logs([read_log(sys.argv[1])], method="both")
sys.stderr.write("STAGES " + json.dumps(r.timings_s) + "\n")
"""


def stages(path) -> dict[str, float]:
    """Wall time of each stage of one identification, in a fresh process."""
    r = subprocess.run([sys.executable, "-c", STAGES, str(path)], capture_output=True, text=True)
    line = [ln for ln in r.stderr.splitlines() if ln.startswith("STAGES")]
    if not line:
        raise SystemExit(r.stderr)
    return json.loads(line[0].split(" ", 1)[1])


def print_stages(hours: list[float]) -> None:
    st = {h: stages(long_log(h)) for h in hours}
    print(f"{'stage':>8} " + " ".join(f"{h:>7g} h" for h in hours) + "   ratio (log ratio "
          f"{hours[-1] / hours[0]:g})")
    for n in st[hours[0]]:
        ratio = st[hours[-1]][n] / max(st[hours[0]][n], 1e-9)
        print(f"{n:>8} " + " ".join(f"{st[h][n]:9.2f}" for h in hours) + f"   {ratio:5.1f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=1.0)
    ap.add_argument("--long-hours", type=float, default=8.0, help="0: skip the long log")
    ap.add_argument("--no-warm-up", action="store_true",
                    help="Skip the untimed run on the sample log (files already in the page cache).")
    ap.add_argument("--stages", action="store_true", help="Also time each stage.")
    add_repeat_option(ap)
    args = ap.parse_args()

    def identify(path: Path) -> Callable[[], Run]:
        return lambda: run_command(["identify", str(path), "--method", "both", "--json"])

    if not args.no_warm_up:
        identify(SAMPLE)()  # warms the page cache and the bytecode
    short_path = long_log(args.hours)
    jobs = {"short": identify(short_path)}
    if args.long_hours > 0:
        jobs["long"] = identify(long_log(args.long_hours))
    jobs["base"] = lambda: decode_baseline(short_path)
    runs = repeat(args.repeat, **jobs)
    short = (args.hours, runs["short"])
    long = (args.long_hours, runs["long"]) if "long" in runs else None
    print("\n".join(scaling("identify --method both", short, long, runs["base"], 10.0)))
    if args.stages:
        print_stages([args.hours] + ([args.long_hours] if args.long_hours > 0 else []))


if __name__ == "__main__":
    main()
