"""Benchmark: ingest of a one-hour v1 log, exolog vs the mcap package's default reader.

Run by hand (not a test)::

    python bench/bench_ingest.py [--minutes 60] [--baseline-minutes M] [--keep]

Generates (if missing) ``bench/data/bench_<minutes>min.mcap`` with
:func:`exolog.logformat.write_log` -- 100 Hz joint/muscles/command/reference with
smooth signals plus noise and ±1 ms stamp jitter, 10 Hz power, chunked zstd -- then
measures

(a) baseline: ``mcap.reader.make_reader(f).iter_messages()`` + ``json.loads`` of
    every message (with ``--baseline-minutes M`` only the first M minutes are timed
    and the time is extrapolated by message count; the output says so);
(b) exolog: :func:`exolog.ingest.read_log`, full ingest into aligned series, in a
    fresh subprocess; its peak memory is that subprocess's peak resident set size,
    ``VmHWM`` of ``/proc/self/status`` read by the subprocess at its end (includes the
    interpreter, numpy and the mapped file pages it touched). Not
    ``getrusage(RUSAGE_CHILDREN).ru_maxrss``: on Linux that carries over the pages of
    this (large) parent process at fork and reported 539 MB for a 44 MB reader.

The generated file is deleted afterwards unless ``--keep`` (a file that existed
before the run is always kept).

Figures measured on the dev box (2 vCPU VM, Python 3.11.7, mcap 1.6.0, file in the
page cache), 60 min log: 1,476,001 messages (4 topics x 360,000 at 100 Hz, 36,000
power, 1 session), 83.2 MB zstd; two runs:

    (a) mcap make_reader + json.loads : 16.2 / 17.2 s,  91,200 / 85,600 msg/s
    (b) exolog read_log               :  1.50 / 1.49 s, 986,000 / 990,000 msg/s,
                                         peak RSS 171 MB (VmHWM)
    => exolog is 10.8x / 11.6x faster

Where (b)'s time goes (in-process, per hour of log): scanning records 0.36 s,
orjson 0.33 s, building field arrays 0.2 s, zstd 0.16 s, alignment and quality
0.14 s.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent
sys.path.insert(0, str(ROOT.parent))

from exolog.logformat import SessionInfo, Stream, write_log  # noqa: E402

START_NS = 1_717_243_200_000_000_000  # 2024-06-01T12:00:00Z


def generate(path: Path, minutes: float, seed: int = 1) -> None:
    """Write a plausible v1 session of ``minutes`` with :func:`write_log`."""
    rng = np.random.default_rng(seed)
    ts = 0.01
    n = int(round(minutes * 60 / ts))
    t = np.arange(n) * ts
    stamps = START_NS + np.rint(t * 1e9 + rng.uniform(-1e6, 1e6, n)).astype(np.int64)
    stamps[0] = START_NS
    ref = 0.6 + 0.5 * np.sin(2 * np.pi * 0.1 * t) + 0.2 * np.sin(2 * np.pi * 0.37 * t)
    ref_v = np.gradient(ref, ts)
    ang = ref - 0.02 * np.sin(2 * np.pi * 0.1 * t - 0.3) + rng.normal(0, 0.002, n)
    vel = np.gradient(ang, ts) + rng.normal(0, 0.01, n)
    p1 = 3.0 + 2.0 * np.sin(2 * np.pi * 0.1 * t) + rng.normal(0, 0.02, n)
    p2 = 3.0 - 2.0 * np.sin(2 * np.pi * 0.1 * t) + rng.normal(0, 0.02, n)
    u1 = 200 + 150 * np.sin(2 * np.pi * 0.1 * t) + rng.normal(0, 2, n)
    u2 = 200 - 150 * np.sin(2 * np.pi * 0.1 * t) + rng.normal(0, 2, n)
    u3 = 1.5 * np.cos(2 * np.pi * 0.37 * t) + rng.normal(0, 0.05, n)
    joy = ref + rng.normal(0, 0.01, n)
    m = n // 10
    tp = np.arange(m) * 0.1
    pstamps = START_NS + np.rint(tp * 1e9 + rng.uniform(-2e6, 2e6, m)).astype(np.int64)
    pstamps[0] = START_NS + 1_000_000
    streams = [
        Stream("/exo/joint", stamps, {"angle_rad": ang, "velocity_rad_s": vel}),
        Stream("/exo/muscles", stamps + 200_000, {"p1_bar": p1, "p2_bar": p2}),
        Stream("/exo/command", stamps + 300_000, {"u1_N": u1, "u2_N": u2, "u3_Nm": u3}),
        Stream("/exo/reference", stamps + 100_000,
               {"angle_rad": ref, "velocity_rad_s": ref_v, "joystick_rad": joy}),
        Stream("/exo/power", pstamps, {
            "bus_voltage_V": 48 + rng.normal(0, 0.2, m),
            "motor_current_A": 2 + np.abs(np.sin(2 * np.pi * 0.1 * tp)) + rng.normal(0, 0.1, m),
            "tank_pressure_bar": 10 - 4 * tp / max(tp[-1], 1) + rng.normal(0, 0.01, m)}),
    ]
    path.parent.mkdir(parents=True, exist_ok=True)
    write_log(path, SessionInfo(notes="bench"), streams, START_NS, compression="zstd")


def baseline(path: Path, minutes: float | None) -> tuple[float, int]:
    """mcap default reader + json.loads; returns (seconds, messages decoded)."""
    from mcap.reader import make_reader

    stop = None if minutes is None else START_NS + int(minutes * 60e9)
    n = 0
    t_start = time.perf_counter()
    with open(path, "rb") as f:
        for _schema, _channel, message in make_reader(f).iter_messages():
            if stop is not None and message.log_time > stop:
                break
            json.loads(message.data)
            n += 1
    return time.perf_counter() - t_start, n


_CHILD = """
import json, sys, time
from exolog.ingest import read_log
t = time.perf_counter()
log = read_log(sys.argv[1])
dt = time.perf_counter() - t
try:  # peak RSS of this process image (ru_maxrss would include the parent's pages)
    with open("/proc/self/status") as fh:
        peak_kb = int(next(l for l in fh if l.startswith("VmHWM")).split()[1])
except OSError:
        peak_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps({"seconds": dt, "messages": sum(q.count for q in log.topics.values()),
                  "samples": len(log.t_s), "warnings": log.warnings, "peak_kb": peak_kb}))
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=60.0)
    ap.add_argument("--baseline-minutes", type=float, default=None,
                    help="time the baseline on this prefix only and extrapolate")
    ap.add_argument("--keep", action="store_true", help="keep the generated log")
    args = ap.parse_args()

    path = ROOT / "data" / f"bench_{args.minutes:g}min.mcap"
    existed = path.exists()
    if not existed:
        t = time.perf_counter()
        generate(path, args.minutes)
        print(f"generated {path} in {time.perf_counter() - t:.1f} s")
    try:
        size_mb = path.stat().st_size / 1e6
        # (b) first, in a fresh process so that its peak RSS is its own.
        proc = subprocess.run([sys.executable, "-c", _CHILD, str(path)], check=True,
                              capture_output=True, text=True,
                              env={**__import__("os").environ,
                                   "PYTHONPATH": str(ROOT.parent)})
        res = json.loads(proc.stdout)
        peak_mb = res["peak_kb"] / 1024
        total = res["messages"]
        b_s = res["seconds"]

        a_s, a_n = baseline(path, args.baseline_minutes)
        note = ""
        if a_n < total:
            note = (f" (timed on the first {args.baseline_minutes:g} min, {a_n} messages, "
                    "extrapolated by message count)")
            a_s = a_s * total / a_n
        print(f"log: {args.minutes:g} min, {total} messages, {size_mb:.1f} MB, "
              f"{res['samples']} grid samples")
        print(f"(a) mcap make_reader + json.loads: {a_s:7.2f} s, {total / a_s:10,.0f} msg/s"
              f"{note}")
        print(f"(b) exolog read_log             : {b_s:7.2f} s, {total / b_s:10,.0f} msg/s, "
              f"peak RSS {peak_mb:.0f} MB (VmHWM of the subprocess)")
        print(f"=> exolog is {a_s / b_s:.1f}x faster")
        if res["warnings"]:
            print("warnings:", *res["warnings"], sep="\n  ")
    finally:
        if not existed and not args.keep:
            path.unlink(missing_ok=True)


if __name__ == "__main__":
    main()
