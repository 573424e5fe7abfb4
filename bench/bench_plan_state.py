"""Benchmark: what the pack's circuit, a period's idle and ``--shift-h`` add to ``plan``.

Run by hand (not a test)::

    python bench/bench_plan_state.py [--samples 1000] [--repeat 3]

On ``examples/tasks/lift_5kg.toml`` with the simulated device's parameters and an
``[uncertainty]`` table (as ``bench_energy.py``), ``samples`` draws, the best of
``--repeat`` runs, in one process:

(a) baseline: the plan with the battery as ``V · A·h · usable fraction`` (the
    circuit's step switched off in this run), the cost before the circuit;
(b) the plan as it is: each sample's cycle also runs the pack's circuit
    (:func:`exolog.analysis.planstate.battery_h_per_Ah`); ratio (b)/(a);
(c) (b) with ``--shift-h 8`` (the sizing's bisections over the samples); ratio (c)/(b);
(d) the same task with ``period = "60 s"`` (49 s idle a cycle: 20 s simulated, the rest
    drawn at its rate), against the same with the whole idle simulated.

Figures on the dev box (2 vCPU VM shared with up to 8 other jobs), one run of
``python bench/bench_plan_state.py --samples 1000 --repeat 2``: see the README.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent
sys.path.insert(0, str(ROOT.parent))
sys.path.insert(0, str(ROOT))

from exolog.analysis import plan as plan_mod  # noqa: E402
from exolog.analysis.plan import load_task, run_plan  # noqa: E402
from common import PLAN_TASK, best, hardware_params_file  # noqa: E402
from exolog.dynamics.physics import load_device_params  # noqa: E402

TASK = PLAN_TASK


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=1000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        params = hardware_params_file(Path(tmp))
        prm = load_device_params(params)
        task = load_task(TASK)
        periodic = Path(tmp) / "periodic.toml"
        periodic.write_text(TASK.read_text().replace("repetitions = 10", 'period = "60 s"\n'
                                                     "repetitions = 10"))
        ptask = load_task(periodic)
        n = args.samples
        run_plan(task, params=prm, samples=8)  # warm-up

        circuit = plan_mod.battery_h_per_Ah
        plan_mod.battery_h_per_Ah = lambda *a, **k: None     # (a): no circuit
        t_a, _ = best(lambda: run_plan(task, params=prm, samples=n), args.repeat)
        plan_mod.battery_h_per_Ah = circuit
        t_b, rep = best(lambda: run_plan(task, params=prm, samples=n), args.repeat)
        t_c, sized = best(lambda: run_plan(task, params=prm, samples=n, shift_h=8.0),
                          args.repeat)
        m = max(n // 10, 8)
        t_d, per = best(lambda: run_plan(ptask, params=prm, samples=m), args.repeat)
        plan_mod.IDLE_SIM_S = 1e9
        t_e, full = best(lambda: run_plan(ptask, params=prm, samples=m), args.repeat)
    q = rep.runs[0].percentiles["operating_h"]
    z = sized.runs[0].sizing
    print(f"(a) plan, {n} samples, battery V·A·h      : {t_a:.2f} s")
    print(f"(b) plan, {n} samples, pack circuit       : {t_b:.2f} s  ({t_b / t_a:.2f}x (a)); "
          f"operating h p10/p50/p90 {q['p10']:.3f}/{q['p50']:.3f}/{q['p90']:.3f}")
    print(f"(c) (b) with --shift-h 8                 : {t_c:.2f} s  ({t_c / t_b:.2f}x (b)); "
          f"{z.battery_capacity_Ah} A·h, {z.tank_count} tanks")
    ea, eb = per.runs[0].cycle.totals, full.runs[0].cycle.totals
    print(f"(d) period 60 s, {m} samples, idle drawn  : {t_d:.2f} s; whole idle simulated "
          f"{t_e:.2f} s ({t_e / t_d:.2f}x); air a cycle {ea.air_total_NL:.3f} vs "
          f"{eb.air_total_NL:.3f} NL, battery {ea.battery_J:.1f} vs {eb.battery_J:.1f} J")


if __name__ == "__main__":
    main()
