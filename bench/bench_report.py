#!/usr/bin/env python3
"""A full report of the one-hour log: total time, and what the analyses, the drawing
and the printing each cost.

    python bench/make_logs.py            # once: the hour log (bench/data/lift_1h.mcap)
    python bench/bench_report.py [--hours 1]

In one run on the same log: the analyses (:func:`exolog.report.data.build`), the page
with its inline SVG figures (:func:`exolog.report.page.render_html`), the PDF printed
by headless Chromium, and ``exolog report`` end to end in a fresh process (imports,
numba cache, Chromium start-up). Figures are drawn from min/max envelopes of at most
2,000 points a series and a one-minute window of the time plots, never from the
360,000 samples of the hour. Prints the share of each stage and the peak memory.

Goal: ``exolog report`` of the hour under 15 s.
"""

from __future__ import annotations

import argparse
import resource
import subprocess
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
    from exolog.report.data import build
    from exolog.report.page import render_html
    from exolog.report.pdf import find_browser, print_pdf

    sample = HERE.parent / "sample_logs" / "fig3.mcap"
    build([sample])  # compile / load the numba caches
    t = time.perf_counter()
    rep = build([path])
    t_an = time.perf_counter() - t
    t = time.perf_counter()
    page = render_html(rep)
    t_draw = time.perf_counter() - t
    t_pdf = float("nan")
    with tempfile.TemporaryDirectory() as d:
        html = Path(d) / "report.html"
        html.write_text(page, encoding="utf-8")
        if find_browser():
            t = time.perf_counter()
            pdf = print_pdf(html)
            t_pdf = time.perf_counter() - t
        t = time.perf_counter()
        subprocess.run([sys.executable, "-m", "exolog", "report", str(path), "-o",
                        str(Path(d) / "out")], check=True, capture_output=True)
        t_cli = time.perf_counter() - t
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"log: {path.name}")
    print(f"analyses                     {t_an:7.2f} s")
    print(f"page and SVG figures         {t_draw:7.2f} s  ({len(page) / 1e3:.0f} kB)")
    if t_pdf == t_pdf:
        print(f"PDF by Chromium              {t_pdf:7.2f} s  ({len(pdf) / 1e3:.0f} kB)")
    else:
        print("PDF by Chromium              (no browser found)")
    print(f"rendering / analyses         {(t_draw + (t_pdf if t_pdf == t_pdf else 0)) / t_an:7.2f}")
    print(f"exolog report, end to end    {t_cli:7.2f} s  (goal: under 15 s)")
    print(f"peak memory (this process)   {rss:7.0f} MB")


if __name__ == "__main__":
    main()
