"""Benchmark: ``exolog plan`` with 1,000 parameter samples and ``exolog energy`` on an hour.

Run by hand (not a test)::

    python bench/bench_energy.py [--samples 1000] [--hours 1] [--repeat 3]

(a) plan: :func:`exolog.analysis.plan.run_plan` on ``examples/tasks/lift_5kg.toml`` (a
    10-cycle 5 kg lift, 11 s a cycle) with a params file of the simulated device's
    true parameters plus an ``[uncertainty]`` table (J, k1, b, tau_p), ``samples``
    draws. One cycle is simulated per sample (RK4 at 1 ms, 1,200 ticks with the
    1 s warm-up) and scaled to ten: simulating ten would be ten times the work for
    the same numbers, since every cycle ends where it starts. Goal: < 5 s.
(b) energy: :func:`exolog.analysis.energy.session_energy` on ``bench/data/lift_1h.mcap``
    (:func:`bench.make_logs.long_log`, generated if missing), after its ingest,
    which is timed apart. Goal: < 3 s beyond ingest.

Both run after an untimed warm-up on the sample log, so first-use costs (imports,
the page cache) are not in the figures; the best of ``--repeat`` runs is reported.

Figures on the dev box (2 vCPU VM shared with other jobs, Python 3.11.7, numba
0.68.1), one run of ``python bench/bench_energy.py``:

    (a) plan, 1000 samples x 10-cycle task : 1.89 s (1.89 ms a sample, 2 threads;
                                             3.1 ms a sample on one core)
        operating h p10/p50/p90            : 0.329 / 0.407 / 0.564 (air-limited)
    (b) ingest of lift_1h.mcap             : 0.81 s
        energy beyond ingest               : 0.69 s (359,801 ticks, 327 cycles,
                                             1,309 phases)
        air M1 168.1 NL, motor 896 J (measured), tank check +0.1 % over 6 swaps

Where (b)'s time went (cProfile, figures above): the command-model air filter's fit
of the valve lag (a bounded scalar search, 4 dead times x ~11 IIR passes over each
muscle, 0.6 s) about 80 %. Each pass is now one compiled loop that allocates
nothing (:func:`exolog.filters.first_order_lag_mse`), and a muscle at rest no
longer decays into subnormal numbers (which had made muscle 2's passes 5x slower).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent
sys.path.insert(0, str(ROOT.parent))
sys.path.insert(0, str(ROOT))

from exolog.analysis.energy import session_energy  # noqa: E402
from exolog.io import read_log  # noqa: E402
from exolog.dynamics.physics import load_device_params  # noqa: E402
from exolog.analysis.plan import load_task, run_plan  # noqa: E402
from common import PLAN_TASK, best, hardware_params_file  # noqa: E402
from make_logs import long_log  # noqa: E402

TASK = PLAN_TASK
WARMUP_LOG = ROOT.parent / "sample_logs" / "lift_5kg.mcap"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=1000)
    ap.add_argument("--hours", type=float, default=1.0)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()

    with tempfile.TemporaryDirectory() as tmp:
        params = hardware_params_file(Path(tmp))
        run_plan(load_task(TASK), params=load_device_params(params), samples=8)  # warm-up
        t_plan, rep = best(lambda: run_plan(load_task(TASK), params=load_device_params(params), samples=args.samples),
                           args.repeat)
    run = rep.runs[0]
    q = run.percentiles
    print(f"(a) plan, {args.samples} samples x {run.task_cycles}-cycle task : {t_plan:.2f} s "
          f"({1e3 * t_plan / args.samples:.2f} ms a sample; goal < 5 s)")
    print(f"    operating h p10/p50/p90: {q['operating_h']['p10']:.3f} / "
          f"{q['operating_h']['p50']:.3f} / {q['operating_h']['p90']:.3f}")

    session_energy(read_log(WARMUP_LOG))  # warm-up
    path = long_log(args.hours)
    t_ing, log = best(lambda: read_log(path), 1)
    t_en, r = best(lambda: session_energy(log), args.repeat)
    print(f"(b) ingest of {path.name}            : {t_ing:.2f} s")
    print(f"    energy beyond ingest           : {t_en:.2f} s ({len(log.t_s):,} ticks, "
          f"{len(r.cycles)} cycles, {len(r.segments)} phases; goal < 3 s)")
    print(f"    air M1 {r.totals.air_NL[0]:.1f} NL, motor {r.motor.electrical_J:.0f} J "
          f"({r.motor.source}), tank check {r.tank.difference_percent:+.1f} % "
          f"({r.tank.swaps} swaps)")


if __name__ == "__main__":
    main()
