#!/usr/bin/env python3
"""`exolog batch` on 200 one-minute sessions: 1 worker against 2.

    python bench/bench_batch.py [--sessions 200] [--workers 2] [--devices 4] [--duration 60]
                                [--repeat 1] [--local processes,distributed]

``--workers`` N runs on each local back end of ``--local``: Dask's multiprocessing
scheduler (``processes``, the default of ``exolog batch``) and a
``distributed.LocalCluster`` (``distributed``).

The fleet comes from ``bench/make_fleet.py`` (4 devices × 50 one-minute lifts,
generated once). Each configuration runs as its own fresh Python process, as a user's
``exolog batch DIR -o OUT --force --workers N`` would (its imports, every session
analysed again, the table, fleet.json and fleet.html written), so 1 worker (in that
process) and a local cluster of ``--workers`` processes pay the same. Printed for each:

* wall time of the process, seconds per session-hour, and the speed-up over 1 worker;
* CPU seconds of the process and of every worker process (user + system, from the
  kernel's accounting of finished children) per session: on a machine that other
  work shares, wall times lie and this does not;
* peak memory (max RSS) of each worker process;
* where the wall time went: Python's start and exit, imports, hashing (while a
  local cluster starts and warms its workers up), the sessions, then the serial
  tail (table, trends, page) and waiting for the cluster to close.

The load average before each run is printed with it.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def child(folder: str, workers: int, local: str) -> None:
    """One configuration, in this (fresh) process; its timings as JSON on stdout."""
    t = time.perf_counter()
    from exolog.cli import skip_exit_collection
    from exolog.report.fleet import build_fleet

    imports = time.perf_counter() - t
    skip_exit_collection()  # as `exolog batch` does
    with tempfile.TemporaryDirectory() as out:
        o = build_fleet([folder], Path(out), workers=workers, force=True, local=local)
    timings = dict(o.timings)
    timings["imports_s_in_batch"] = timings.pop("imports_s", 0.0)
    if workers > 1:
        from exolog.app.batch.local import local_start_method

        timings["start_method"] = local_start_method()
    print(json.dumps({"imports_s": imports, "analysed": o.analysed, "failed": o.failed,
                      **timings}))


def _env() -> dict[str, str]:
    """This environment with this checkout of exolog (and bench/) first on the path."""
    old = [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]
    return {**os.environ, "PYTHONPATH": os.pathsep.join([str(HERE.parent), str(HERE)] + old)}


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def run(folder: Path, workers: int, local: str) -> dict:
    """Run one configuration in a fresh process: its timings, wall and CPU seconds."""
    env = _env()
    cpu = _children_cpu()
    t = time.perf_counter()
    res = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--child",
                          str(folder), str(workers), local], env=env, capture_output=True,
                         text=True)
    wall = time.perf_counter() - t
    if res.returncode != 0:
        sys.exit(f"the run with {workers} workers failed:\n{res.stderr}")
    out = json.loads(res.stdout.strip().splitlines()[-1])
    out.update(wall_s=wall, cpu_s=_children_cpu() - cpu)
    return out


def _session_hours(folder: Path) -> float:
    truth = json.loads((folder / "truth.json").read_text())
    return truth["shape"]["duration_s"] * len(truth["sessions"]) / 3600.0


NAMES = {"processes": "Dask's multiprocessing scheduler", "distributed": "LocalCluster"}


def report(w: int, r: dict, hours: float, base: dict | None, local: str = "") -> None:
    n = r["analysed"] + r["failed"]
    workers = r.get("workers") or {}
    peaks = ([v["peak_rss_MB"] for v in workers.values()] if workers
             else [r["driver"]["peak_rss_MB"]])
    worker_cpu = sum(v["cpu_s"] for v in workers.values())
    name = f"{w} worker{'s' if w > 1 else ''}" + (" (in process)" if w == 1 else
                                                   f" ({NAMES[local]})")
    print(f"{name}: {n} sessions ({hours:.2f} h of log), load average before "
          f"{r['load']:.1f}")
    print(f"  wall {r['wall_s']:6.1f} s = {r['wall_s'] / hours:5.1f} s per session-hour"
          + (f"; speed-up over 1 worker {base['wall_s'] / r['wall_s']:.2f}x" if base else ""))
    print(f"  CPU  {r['cpu_s']:6.1f} s = {r['cpu_s'] / n:.3f} s per session (driver "
          f"{r['driver']['cpu_s']:.1f} s, workers {worker_cpu:.1f} s)"
          + (f"; {r['cpu_s'] / base['cpu_s']:.2f}x the CPU of 1 worker" if base else ""))
    dc = r.get("driver_cpu_s", {})
    print(f"  driver CPU: {dc.get('analyse', 0.0):.1f} s while the sessions ran (hashing, "
          f"{'its Dask scheduler and prefetched imports' if w > 1 else 'the sessions'}"
          f"), {sum(dc.get(k, 0.0) for k in ('table', 'trends', 'page')):.1f} s for the "
          "table, trends and page")
    if workers and r.get("sessions_s"):
        busy = sum(v.get("sessions_cpu_s", 0.0) for v in workers.values())
        print(f"  workers' CPU while the sessions ran: {busy:.1f} s = "
              f"{busy / len(workers) / r['sessions_s']:.0%} of their wall time (less than "
              "100 %: other work on the cores, or waiting for tasks)")
    print(f"  peak RSS per worker {', '.join(f'{p:.0f}' for p in peaks)} MB")
    steps = [("Python start and exit", r["wall_s"] - r["total_s"] - r["imports_s"]),
             ("imports", r["imports_s"] + r.get("imports_s_in_batch", 0.0)),
             ("find logs, old table", r.get("start_s", 0.0)),
             ("the analyses' imports for forked workers", r.get("imports_for_workers_s", 0.0)),
             ("hashing", r.get("hash_while_starting_s", 0.0) + r.get("hash_s", 0.0)),
             ("then waiting for the cluster", r.get("waiting_for_cluster_s", 0.0)),
             ("sessions", r.get("sessions_s", 0.0)),
             ("table", r.get("table_s", 0.0)), ("trends", r.get("trends_s", 0.0)),
             ("page", r.get("page_s", 0.0)),
             ("cluster close (waited)", r.get("close_wait_s", 0.0))]
    print("  wall by step: " + ", ".join(f"{k} {v:.2f} s" for k, v in steps))
    if w > 1 and local == "distributed":
        print(f"  the cluster ({r.get('start_method', '?')}): start "
              f"{r.get('cluster_start_s', 0.0):.2f} s, then warm-up of its workers "
              f"{r.get('warm_up_s', 0.0):.2f} s (the driver hashes meanwhile)")
    elif w > 1:
        print(f"  the pool ({r.get('start_method', '?')}): start "
              f"{r.get('cluster_start_s', 0.0):.2f} s (then the workers hash)")


def main() -> None:
    if len(sys.argv) == 5 and sys.argv[1] == "--child":
        child(sys.argv[2], int(sys.argv[3]), sys.argv[4])
        return
    from make_fleet import fleet  # not in the child: a user's batch does not import it

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sessions", type=int, default=200)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--devices", type=int, default=4)
    ap.add_argument("--duration", type=float, default=60.0, help="seconds a session")
    ap.add_argument("--repeat", type=int, default=1, help="runs of each configuration "
                    "(the fastest counts)")
    ap.add_argument("--local", default="processes,distributed",
                    help="the local back ends to run --workers on, comma-separated")
    a = ap.parse_args()
    locals_ = [b for b in a.local.split(",") if b]
    if not set(locals_) <= set(NAMES):
        ap.error(f"--local: give some of {', '.join(NAMES)}")
    folder = fleet(devices=a.devices, sessions=max(1, a.sessions // a.devices), days=60.0,
                   duration_s=a.duration)
    hours = _session_hours(folder)
    # the files read once (the page cache) and bytecode compiled, outside the timing
    subprocess.run([sys.executable, "-c", "import sys; from exolog.app.batch.row "
                    "import session_row; session_row(sys.argv[1])",
                    str(next(folder.rglob("*.mcap")))], check=True, env=_env())
    best: dict[str, dict] = {}
    configs = [(1, "processes")] + [(a.workers, b) for b in locals_]
    for _ in range(max(1, a.repeat)):
        for w, local in configs:
            key = "1" if w == 1 else local
            load = os.getloadavg()[0]
            r = run(folder, w, local)
            r["load"] = load
            if key not in best or r["wall_s"] < best[key]["wall_s"]:
                best[key] = r
    report(1, best["1"], hours, None)
    for local in locals_:
        report(a.workers, best[local], hours, best["1"], local)
    for local in locals_:
        print(f"speed-up {a.workers} workers ({NAMES[local]}) / 1 worker: "
              f"{best['1']['wall_s'] / best[local]['wall_s']:.2f}x wall, "
              f"{best[local]['cpu_s'] / best['1']['cpu_s']:.2f}x the CPU")


if __name__ == "__main__":
    main()
