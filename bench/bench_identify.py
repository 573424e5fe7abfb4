#!/usr/bin/env python3
"""``exolog identify --method both`` on the hour and on eight hours, against the baseline decode.

    python bench/bench_identify.py [--hours 1] [--long-hours 8]

Runs ``exolog identify LOG --method both --json`` in a fresh process on the
``--hours`` log and the ``--long-hours`` log (``0``: skip it) of
``bench/make_logs.py`` (the 5 kg ``lift`` scenario, generated if missing), and
times the baseline decode of the short one in the same run (see ``bench/common.py``).
Prints wall and CPU seconds and peak memory of each, the ratio to the baseline
(goal: at least 10x for the hour), long / short (goal: 8 h at most 8.5 times 1 h)
and the memory per hour of log (goal: the 8 h log under 1 GB).

DIDIM fits at most 3000 segments (20 min) spread over a longer log, so past 20 min
only reading, filtering and IDIM grow with the log.
"""

from __future__ import annotations

import argparse

from common import SAMPLE, decode_baseline, long_log, run_command, scaling


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=1.0)
    ap.add_argument("--long-hours", type=float, default=8.0, help="0: skip the long log")
    ap.add_argument("--no-warm-up", action="store_true",
                    help="Skip the untimed run on the sample log (numba's cache already full).")
    args = ap.parse_args()
    argv = ["identify", "", "--method", "both", "--json"]
    if not args.no_warm_up:
        run_command([argv[0], str(SAMPLE), *argv[2:]])  # fills numba's cache
    short = (args.hours, run_command([argv[0], str(long_log(args.hours)), *argv[2:]]))
    long = None
    if args.long_hours > 0:
        long = (args.long_hours,
                run_command([argv[0], str(long_log(args.long_hours)), *argv[2:]]))
    base_s, _ = decode_baseline(long_log(args.hours))
    print("\n".join(scaling("identify --method both", short, long, base_s, 10.0)))


if __name__ == "__main__":
    main()
