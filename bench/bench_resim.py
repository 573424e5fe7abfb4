#!/usr/bin/env python3
"""``exolog resim`` of the hour against the baseline decode; the compiled loop against Python.

    python bench/bench_resim.py [--hours 1] [--baseline-minutes 2] [--repeat 1]

Reads the ``--hours`` log of ``bench/make_logs.py`` (generated if missing), then
times in one run:

(a) ``exolog resim LOG --json`` as a user runs it, in a fresh process (import,
    read, open loop in 0.5 s segments, closed loop over the whole log), against
    the baseline decode of the same file, mcap's ``iter_messages`` +
    ``json.loads`` (``bench/common.py``); goal: at least 15x;
(b) in this process, after a warm-up on the sample log: the ingest, exolog's
    ``resimulate``, and the closed loop alone, in C (``exolog/_native/simulate.c``)
    against its Python tier (``EXOLOG_NO_NATIVE=1``), timed on the first
    ``--baseline-minutes`` and scaled to the log. The in-process figures are wall
    and CPU seconds (CPU is what other load on the machine inflates least).

``--repeat N`` runs (a) N times, the command and the baseline interleaved (command,
baseline, command, baseline, ...), and prints the median wall and CPU seconds of
each with their min-max range, the highest peak memory, and the ratio of the
medians with the range of the ratios round by round (``bench/common.py``:
``repeat``); one run of either side moves by 20-40 % on a shared machine. The
default, 1, prints the figures of one run. (b) runs once whatever N.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

from common import (SAMPLE, add_repeat_option, decode_baseline, long_log, ratio_line, repeat,
                    run_command)

BASELINE = r"""
import sys, time
import numpy as np
from exolog.io import read_log
from exolog.analysis.session import session_model
from exolog.dynamics.simulate import closed_loop
log = read_log(sys.argv[1])
n = int(float(sys.argv[2]) / log.sample_time_s)
p = session_model(log).model
th = log.signals["ref_angle_rad"][:n]
om = log.signals["ref_velocity_rad_s"][:n]
t = time.process_time()
closed_loop(p, log.info.controller, th, om, x0=(log.signals["angle_rad"][0], 0.0))
print(time.process_time() - t)
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=1.0)
    ap.add_argument("--baseline-minutes", type=float, default=2.0)
    ap.add_argument("--no-warm-up", action="store_true",
                    help="Skip the untimed run on the sample log (the OS's file cache warm).")
    add_repeat_option(ap)
    args = ap.parse_args()
    path = long_log(args.hours)
    if not args.no_warm_up:
        run_command(["resim", str(SAMPLE), "--json"])  # imports and files in the OS's cache
    runs = repeat(args.repeat, cli=lambda: run_command(["resim", str(path), "--json"]),
                  base=lambda: decode_baseline(path))
    cli, base = runs["cli"], runs["base"]

    from exolog.io import read_log
    from exolog.analysis.resim import resimulate
    from exolog.analysis.session import session_model
    from exolog.dynamics.simulate import closed_loop

    resimulate(read_log(SAMPLE))  # imports, first calls

    t = time.perf_counter()
    log = read_log(path)
    t_ingest = time.perf_counter() - t
    t = time.perf_counter()
    result = resimulate(log)
    t_resim = time.perf_counter() - t
    p = session_model(log).model
    t, c = time.perf_counter(), time.process_time()
    closed_loop(p, log.info.controller, log.signals["ref_angle_rad"],
                log.signals["ref_velocity_rad_s"], x0=(log.signals["angle_rad"][0], 0.0))
    t_closed, c_closed = time.perf_counter() - t, time.process_time() - c

    env = {**os.environ, "EXOLOG_NO_NATIVE": "1"}
    seconds = args.baseline_minutes * 60.0
    out = subprocess.run([sys.executable, "-c", BASELINE, str(path), str(seconds)],
                         capture_output=True, text=True, env=env, check=True)
    t_py = float(out.stdout.strip()) * log.duration_s / seconds

    cl = result.closed_loop.score
    print(f"log: {path.name}, {log.duration_s:.0f} s, {len(log.t_s)} ticks")
    print(f"exolog resim, end to end                {cli.wall_s:8.2f} s "
          f"(cpu {cli.cpu_s:.2f} s, peak {cli.peak_MB:.0f} MB){cli.spread()}")
    print(f"baseline, mcap iter_messages + json.loads {base.wall_s:6.2f} s "
          f"(cpu {base.cpu_s:.2f} s){base.spread()}")
    print(ratio_line("resim", base, cli, 15.0))
    print(f"ingest                                  {t_ingest:8.2f} s")
    print(f"resimulate (open + closed loop)         {t_resim:8.2f} s")
    print(f"  closed loop alone (C)                 {t_closed:8.2f} s (cpu {c_closed:.2f} s)")
    print(f"  closed loop, Python tier              {'':8} cpu {t_py:.2f} s "
          f"(timed on {args.baseline_minutes:g} min, scaled to the log)")
    print(f"C / Python tier speed-up (CPU)          {t_py / max(c_closed, 1e-9):8.1f} x")
    print(f"closed-loop fit {cl.angle_fit_percent:.2f} %, RMSE {cl.angle_rmse_deg:.3f} deg")


if __name__ == "__main__":
    main()
