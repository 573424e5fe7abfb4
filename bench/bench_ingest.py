"""Benchmark: ingest of a one-hour v1 log, exolog vs the mcap package's default reader.

Run by hand (not a test)::

    python bench/bench_ingest.py [--hours 1] [--repeat 1] [--baseline-minutes M]
    python bench/bench_ingest.py --synthetic [--minutes 60] [--keep]

By default the log is the project's shared long log, ``bench/data/lift_<H>h.mcap`` of
:func:`bench.make_logs.long_log` (generated if missing, never deleted): the ``lift``
scenario of ``exolog simulate`` -- a realistic simulated lifting session, 100 Hz
joint/muscles/command/reference, 10 Hz power, chunked zstd. ``--synthetic`` uses
this script's own generator instead (``bench/data/bench_<minutes>min.mcap`` written
with :func:`exolog.io.writer.write_log`: smooth signals plus noise, ±1 ms stamp
jitter; deleted afterwards unless ``--keep`` or it existed before). Measured:

(a) baseline: ``mcap.reader.make_reader(f).iter_messages()`` + ``json.loads`` of
    every message (with ``--baseline-minutes M`` only the first M minutes are timed
    and the time is extrapolated by message count; the output says so);
(b) exolog: :func:`exolog.io.read_log`, full ingest into aligned series, in a
    fresh subprocess; (c) the same on a copy of the log whose JSON is written with
    ``json.dumps``' default spacing (``bench/data/<name>_spaced.mcap``, made once),
    as other loggers write it; for both, the floor: decompress, scan, key-strip and
    parse with exolog's own kernels (:class:`exolog.io.reader.RecordWalker` and
    :class:`exolog.io.v1.V1JsonDecoder`, the same C kernels as (b)), no sorting or
    alignment. That subprocess first reads ``sample_logs/lift_5kg.mcap`` (untimed
    warm-up: imports, the kernels' library loaded); then it times ``--repeat`` reads
    of the log and the best is reported. Its peak memory is ``VmHWM`` of
    ``/proc/self/status`` read by the subprocess at its end (includes the
    interpreter, numpy, the warm-up and the mapped file pages it touched). Not ``getrusage(RUSAGE_CHILDREN).ru_maxrss``: on Linux that carries
    over the pages of this (large) parent process at fork.

Every exolog ratio compares CPU seconds (``time.process_time``), compact and spaced
reads interleaved: on this shared 2-core machine (load average ~11 while measured)
wall time mostly measures the other processes.

Figures, ``lift_1h.mcap``: 1,475,185 messages (4 topics x 359,801 at 100 Hz, 35,980
power, 1 session), 37.5 MB zstd; four runs of ``python bench/bench_ingest.py
--repeat 5 --baseline-minutes 5`` (Python 3.11, orjson 3.13.0, load average 2.2-3.0,
2026-12-16 09:16-09:20 UTC; the kernels in C, exolog/_native/io.c)::

    (a) mcap make_reader + json.loads : 18.6-30.0 s CPU
    (b) exolog read_log, compact JSON : 0.43-0.66 s CPU; floor 0.30-0.43 s CPU
    (c) exolog read_log, spaced JSON  : 0.43-0.46 s CPU
    => 43-59x faster than (a); spaced/compact 0.96-1.05 (one run 0.70, its
       compact read disturbed); exolog/floor 1.35-1.42 (the disturbed run 1.52)

Before (numba kernels, the same machine and day, load 2.5-3.2): compact 0.72-0.76 s
CPU, floor 0.52 s, exolog/floor 1.39-1.47; spaced/compact 0.92-1.15; 233 MB peak.

The peak (~140 MB VmHWM) is the interpreter, numpy, the warm-up and the reads; the
1 h read alone peaks at ~120 MB (its topics are below the size from which the
heap is trimmed after each, exolog.io.align._TRIM_BYTES). The floor is the walk and
the decode to float arrays; the rest of (b) is sorting, alignment and the quality
report, a third to a half of it system time (the page faults of the arrays a read
returns: ~16k against the floor's ~600).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent
sys.path.insert(0, str(ROOT.parent))
sys.path.insert(0, str(ROOT))

from exolog.io.logformat import SessionInfo
from exolog.io.writer import Stream, write_log  # noqa: E402

WARMUP_LOG = ROOT.parent / "sample_logs" / "lift_5kg.mcap"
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


def baseline(path: Path, minutes: float | None) -> tuple[float, float, int]:
    """mcap default reader + json.loads; returns (seconds, CPU seconds, messages decoded).

    With ``minutes``, stops at the first message more than ``minutes`` after the first.
    """
    from mcap.reader import make_reader

    stop = None
    n = 0
    t_start, c_start = time.perf_counter(), time.process_time()
    with open(path, "rb") as f:
        for _schema, _channel, message in make_reader(f).iter_messages():
            if stop is None and minutes is not None:
                stop = message.log_time + int(minutes * 60e9)
            if stop is not None and message.log_time > stop:
                break
            json.loads(message.data)
            n += 1
    return time.perf_counter() - t_start, time.process_time() - c_start, n


_CHILD = """
import json, resource, sys, time
from pathlib import Path
from exolog.io import read_log
from exolog.io.reader import RecordWalker
from exolog.io.v1 import V1Topics


class Floor(V1Topics):
    # decompress, scan, key-strip and parse with exolog's kernels; no sort, no alignment
    def take(self, key, channel, group):
        if channel.topic != "/exo/session":
            self._decoders[channel.id].decode(group)


def floor(path):
    t = time.process_time()
    RecordWalker(Path(path), Floor(Path(path))).run()
    return time.process_time() - t


read_log(sys.argv[2])  # warm-up: imports and the kernels' library, not timed
floor(sys.argv[2])
paths = {"compact": sys.argv[1], "spaced": sys.argv[4]}
runs = {name: {"wall": [], "cpu": [], "floor": []} for name in paths}
log = None
for _ in range(int(sys.argv[3])):  # interleaved: both see the same machine load
    for name, path in paths.items():
        log = None  # not two results alive at once: peak memory is one read's
        t, c = time.perf_counter(), time.process_time()
        log = read_log(path)
        runs[name]["wall"].append(time.perf_counter() - t)
        runs[name]["cpu"].append(time.process_time() - c)
        runs[name]["floor"].append(floor(path))
        runs[name]["messages"] = sum(q.count for q in log.topics.values())
        runs[name]["samples"] = len(log.t_s)
        runs[name]["warnings"] = log.warnings
out = {name: {"seconds": min(r["wall"]), "all_seconds": r["wall"], "cpu_s": min(r["cpu"]),
              "floor_s": min(r["floor"]), "messages": r["messages"],
              "samples": r["samples"], "warnings": r["warnings"]}
       for name, r in runs.items()}
try:  # peak RSS of this process image (ru_maxrss would include the parent's pages)
    with open("/proc/self/status") as fh:
        peak_kb = int(next(l for l in fh if l.startswith("VmHWM")).split()[1])
except OSError:
    peak_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
out["peak_kb"] = peak_kb
print(json.dumps(out))
"""


def spaced_copy(path: Path) -> Path:
    """``path`` rewritten with ``json.dumps``' default spacing (``{"k": v, ...}``), once.

    Message for message (schemas, channels, times unchanged), zstd chunks of the size
    exolog's writer uses; kept beside the log as ``<name>_spaced.mcap``.
    """
    out = path.with_name(path.stem + "_spaced.mcap")
    if out.exists() and out.stat().st_mtime >= path.stat().st_mtime:
        return out
    from mcap.reader import make_reader
    from mcap.writer import CompressionType, Writer

    tmp = out.with_suffix(".part")
    with open(path, "rb") as f, open(tmp, "wb") as g:
        w = Writer(g, chunk_size=1024 * 1024, compression=CompressionType.ZSTD)
        w.start(profile="", library="bench_ingest spaced copy")
        schemas: dict[int, int] = {}
        channels: dict[int, int] = {}
        for schema, channel, m in make_reader(f).iter_messages():
            if channel.id not in channels:
                if schema.id not in schemas:
                    schemas[schema.id] = w.register_schema(schema.name, schema.encoding,
                                                           schema.data)
                channels[channel.id] = w.register_channel(
                    channel.topic, channel.message_encoding, schemas[schema.id])
            w.add_message(channels[channel.id], m.log_time,
                          json.dumps(json.loads(m.data)).encode(), m.publish_time,
                          sequence=m.sequence)
        w.finish()
    tmp.replace(out)
    return out


def measure_exolog(path: Path, spaced: Path, repeat: int = 1) -> dict:
    """Run (b), (c) and the floors in a fresh subprocess; its JSON result."""
    proc = subprocess.run([sys.executable, "-c", _CHILD, str(path), str(WARMUP_LOG),
                           str(repeat), str(spaced)], check=True, capture_output=True,
                          text=True, env={**os.environ, "PYTHONPATH": str(ROOT.parent)})
    return json.loads(proc.stdout)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=1.0,
                    help="length of the shared lift log (bench/make_logs.py)")
    ap.add_argument("--synthetic", action="store_true",
                    help="use this script's synthetic generator instead of the lift log")
    ap.add_argument("--minutes", type=float, default=60.0,
                    help="length of the synthetic log (with --synthetic)")
    ap.add_argument("--repeat", type=int, default=1,
                    help="timed exolog reads after the warm-up; the best is reported")
    ap.add_argument("--baseline-minutes", type=float, default=None,
                    help="time the baseline on this prefix only and extrapolate")
    ap.add_argument("--keep", action="store_true", help="keep the generated synthetic log")
    args = ap.parse_args()

    if args.synthetic:
        from make_logs import DATA

        path = DATA / f"bench_{args.minutes:g}min.mcap"
        existed = path.exists()
        what = f"synthetic, {args.minutes:g} min"
        if not existed:
            t = time.perf_counter()
            generate(path, args.minutes)
            print(f"generated {path} in {time.perf_counter() - t:.1f} s")
    else:
        from make_logs import long_log

        path = long_log(args.hours)
        existed = True  # shared with the other benchmarks: never deleted here
        what = f"lift scenario, {args.hours:g} h"
    try:
        size_mb = path.stat().st_size / 1e6
        spaced = spaced_copy(path)
        # (b), (c) first, in a fresh process so that its peak RSS is its own.
        res = measure_exolog(path, spaced, args.repeat)
        peak_mb = res["peak_kb"] / 1024
        comp, spc = res["compact"], res["spaced"]
        total = comp["messages"]
        b_s, c_s = comp["seconds"], spc["seconds"]

        a_s, a_cpu, a_n = baseline(path, args.baseline_minutes)
        note = ""
        if a_n < total:
            note = (f" (timed on the first {args.baseline_minutes:g} min, {a_n} messages, "
                    "extrapolated by message count)")
            a_s, a_cpu = a_s * total / a_n, a_cpu * total / a_n
        print(f"log: {path.name} ({what}), {total} messages, {size_mb:.1f} MB compact, "
              f"{spaced.stat().st_size / 1e6:.1f} MB spaced, {comp['samples']} grid samples")
        print(f"(a) mcap make_reader + json.loads : {a_s:7.2f} s, {total / a_s:10,.0f} msg/s; "
              f"CPU {a_cpu:.2f} s{note}")
        for tag, name, r in (("b", "compact JSON", comp), ("c", "spaced JSON ", spc)):
            reads = "" if len(r["all_seconds"]) == 1 else \
                " (best of " + ", ".join(f"{x:.3f}" for x in r["all_seconds"]) + ")"
            print(f"({tag}) exolog read_log, {name}: {r['seconds']:7.2f} s, "
                  f"{total / r['seconds']:10,.0f} msg/s; CPU {r['cpu_s']:.2f} s, floor "
                  f"{r['floor_s']:.2f} s CPU, exolog/floor {r['cpu_s'] / r['floor_s']:.2f}"
                  f"{reads}")
        print(f"peak RSS {peak_mb:.0f} MB (VmHWM of the subprocess; warmed up on "
              f"{WARMUP_LOG.name}, not timed)")
        # The exolog ratios compare CPU seconds (process time): on a shared machine
        # wall time mostly measures the other processes.
        print(f"=> exolog is {a_cpu / comp['cpu_s']:.1f}x faster than (a) in CPU seconds "
              f"({a_s / b_s:.1f}x wall); spaced/compact "
              f"{spc['cpu_s'] / comp['cpu_s']:.2f} CPU, {c_s / b_s:.2f} wall (goal <= 1.10); "
              f"exolog/floor {comp['cpu_s'] / comp['floor_s']:.2f} CPU (goal <= 1.5)")
        if comp["warnings"]:
            print("warnings:", *comp["warnings"], sep="\n  ")
    finally:
        if not existed and not args.keep:
            path.unlink(missing_ok=True)
            path.with_name(path.stem + "_spaced.mcap").unlink(missing_ok=True)


if __name__ == "__main__":
    main()
