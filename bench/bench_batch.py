#!/usr/bin/env python3
"""`exolog batch` on 200 one-minute sessions: 1 worker against 2 (issue 12).

    python bench/bench_batch.py [--sessions 200] [--workers 2] [--devices 4] [--duration 60]

The fleet comes from ``bench/make_fleet.py`` (4 devices × 50 one-minute lifts,
generated once). Each run analyses every session again (``force``) into a fresh
folder. Prints, for 1 worker (in this process: the baseline) and for a local
cluster of ``--workers`` processes: wall time, seconds per session-hour, the
speed-up over 1 worker, and the peak memory (max RSS) of each worker process.
The cluster's time includes starting it; the machine's load average is printed
with it, since other work on the cores changes the ratio.
"""

from __future__ import annotations

import argparse
import os
import resource
import tempfile
import time
from pathlib import Path

from make_fleet import fleet


def _peak_rss_MB() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def run(folder: Path, workers: int) -> tuple[float, list[float], int, float]:
    """Wall time, peak RSS of each worker (MB), sessions analysed, session-hours."""
    from exolog.analysis.batch.cluster import dask_client
    from exolog.analysis.batch.runner import analyse, find_logs, make_settings
    from exolog.analysis.batch.table import frame, write_table

    logs = find_logs([str(folder)])
    settings = make_settings(None, None)
    t = time.perf_counter()
    with dask_client(workers, None) as client:
        done = analyse(logs, [], client, settings, force=True)
        peaks = ([_peak_rss_MB()] if client is None else
                 sorted(client.run(_peak_rss_MB).values()))
    with tempfile.TemporaryDirectory() as out:
        write_table(Path(out) / "sessions.parquet", frame(done.rows))
    wall = time.perf_counter() - t
    hours = sum(r.get("duration_s") or 0.0 for r in done.rows) / 3600.0
    return wall, peaks, done.analysed, hours


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sessions", type=int, default=200)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--devices", type=int, default=4)
    ap.add_argument("--duration", type=float, default=60.0, help="seconds a session")
    a = ap.parse_args()
    folder = fleet(devices=a.devices, sessions=max(1, a.sessions // a.devices), days=60.0,
                   duration_s=a.duration)
    # warm the caches (numba's compiled kernels, the files) outside the timing
    from exolog.analysis.batch.row import session_row
    session_row(str(next(folder.rglob("*.mcap"))))
    results = {}
    for w in (1, a.workers):
        load = os.getloadavg()[0]
        wall, peaks, n, hours = run(folder, w)
        results[w] = wall
        print(f"{w} worker{'s' if w > 1 else ' '}: {n} sessions ({hours:.2f} h of log) in "
              f"{wall:6.1f} s = {wall / hours:5.1f} s per session-hour; peak RSS per worker "
              f"{', '.join(f'{p:.0f}' for p in peaks)} MB; load average before {load:.1f}")
    print(f"speed-up {a.workers} workers / 1 worker: {results[1] / results[a.workers]:.2f}x")


if __name__ == "__main__":
    main()
