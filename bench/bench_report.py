#!/usr/bin/env python3
"""``exolog report --format json`` on the hour and on eight hours, against the baseline decode.

    python bench/bench_report.py [--hours 1] [--long-hours 8] [--repeat 1]

Runs ``exolog report LOG --format json`` (every analysis: re-simulation,
identification, energy, autonomy; no figure drawn, matplotlib not imported) in a
fresh process on the ``--hours`` and ``--long-hours`` (``0``: skip) logs of
``bench/make_logs.py``, then the full report (HTML, PDF and JSON) of the short one,
whose difference is what drawing and writing the figures cost. The baseline decode
of the short log is timed in the same run (``bench/common.py``). Goals: the hour
at least 5x faster than the baseline, 8 h at most 8.5 times 1 h, the 8 h log
under 1 GB, the full report of the hour under 15 s. Figures are drawn from min/max
envelopes of at most 1,200 points a series (``exolog.report.figures.MAX_POINTS``) and
a one-minute window of the time plots, never from the samples of the hour.

``--repeat N`` runs each of them N times, interleaved round by round (the json
report of the short log, of the long one, the full report, the baseline; again),
each command in a fresh process, and prints the median wall and CPU seconds with
their min-max range, the highest peak memory, and the ratio of the medians with the
range of the ratios round by round (``bench/common.py``: ``repeat``); what the
figures cost is then the difference of the medians. One run of either side moves
by 20-40 % on a shared machine; the default, 1, prints the figures of one run.

Then, in this process on the short log, what each stage of the full report costs:
the analyses (:func:`exolog.report.data.build`), the page with its inline SVG
figures (:func:`exolog.report.page.render_html`) and the PDF printed by headless
Chromium (:func:`exolog.report.pdf.print_pdf`), once whatever ``--repeat``.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from common import (SAMPLE, Run, add_repeat_option, decode_baseline, long_log, repeat,
                    run_command, scaling)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=1.0)
    ap.add_argument("--long-hours", type=float, default=8.0, help="0: skip the long log")
    ap.add_argument("--no-warm-up", action="store_true",
                    help="Skip the untimed run on the sample log (files already in the page cache).")
    add_repeat_option(ap)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        def report(path: Path, formats: str = "json") -> Callable[[], Run]:
            return lambda: run_command(["report", str(path), "-o", str(Path(d) / path.stem),
                                        "--format", formats])

        if not args.no_warm_up:
            report(SAMPLE, "html,pdf,json")()  # the page cache and the bytecode
        short_path = long_log(args.hours)
        jobs = {"short": report(short_path)}
        if args.long_hours > 0:
            jobs["long"] = report(long_log(args.long_hours))
        jobs["full"] = report(short_path, "html,pdf,json")
        jobs["base"] = lambda: decode_baseline(short_path)
        runs = repeat(args.repeat, **jobs)
    short = (args.hours, runs["short"])
    long = (args.long_hours, runs["long"]) if "long" in runs else None
    full = runs["full"]
    print("\n".join(scaling("report --format json", short, long, runs["base"], 5.0)))
    print(f"full report (html, pdf, json) of the short log: {full.wall_s:.2f} s, so drawing "
          f"and writing the figures take {full.wall_s - short[1].wall_s:.2f} s{full.spread()}")
    print(f"goal for the full report of the hour: under 15 s ({full.wall_s:.2f} s here on "
          f"{args.hours:g} h)")
    if short[1].modules and "matplotlib" in short[1].modules:
        print("note: --format json imported matplotlib")
    stages(short_path)


def stages(path: Path) -> None:
    """Analyses, page and PDF of ``path`` timed apart, in this process."""
    from exolog.report.data import build
    from exolog.report.page import render_html
    from exolog.report.pdf import find_browser, print_pdf

    t = time.perf_counter()
    rep = build([path])
    t_an = time.perf_counter() - t
    t = time.perf_counter()
    page = render_html(rep)
    t_page = time.perf_counter() - t
    line = (f"stages: analyses {t_an:.2f} s, page and SVG figures {t_page:.2f} s "
            f"({len(page) / 1e3:.0f} kB)")
    if find_browser():
        with tempfile.TemporaryDirectory() as d:
            html = Path(d) / "report.html"
            html.write_text(page, encoding="utf-8")
            t = time.perf_counter()
            pdf = print_pdf(html)
            line += f", PDF by Chromium {time.perf_counter() - t:.2f} s ({len(pdf) / 1e3:.0f} kB)"
    else:
        line += ", no browser for the PDF"
    print(line)


if __name__ == "__main__":
    main()
