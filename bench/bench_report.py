#!/usr/bin/env python3
"""A full report of the one-hour log: total time, and how much of it is drawing.

    python bench/bench_report.py [--hours 1]

Times, in one run on the same log: ``build_report`` with JSON only (every analysis,
no figure written) and with HTML + PDF + JSON; the difference is what rendering
costs. Figures are drawn from min/max envelopes of at most 2,000 points a series
(``exolog.report.render.MAX_POINTS``), never from the 360,000 samples of the hour.

Measured here (2 cores, 2026-12-14, lift_1h.mcap): analyses only (JSON) 6.2 s, full
report 6.5 s, so drawing and writing the figures take 0.3 s; ``exolog report`` end to
end (imports, a cold numba cache) 10.3 s. Goal: under 15 s.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from make_logs import long_log  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=1.0)
    args = ap.parse_args()
    path = long_log(args.hours)
    from exolog.report.render import build_report

    sample = HERE.parent / "sample_logs" / "fig3.mcap"
    with tempfile.TemporaryDirectory() as d:
        build_report([sample], Path(d) / "warm", formats=("json",))  # compile / load caches
        t = time.perf_counter()
        build_report([path], Path(d) / "json", formats=("json",))
        t_json = time.perf_counter() - t
        t = time.perf_counter()
        out = build_report([path], Path(d) / "full")
        t_full = time.perf_counter() - t
        sizes = {k: p.stat().st_size / 1e3 for k, p in out.files.items()}
    print(f"log: {path.name}")
    print(f"analyses only (json)        {t_json:7.2f} s")
    print(f"full report (html,pdf,json) {t_full:7.2f} s")
    print(f"drawing and writing         {t_full - t_json:7.2f} s")
    print("sizes: " + ", ".join(f"{k} {v:.0f} kB" for k, v in sizes.items()))


if __name__ == "__main__":
    main()
