#!/usr/bin/env python3
"""`exolog identify --method both` on 1 min, 10 min and 1 h logs (8 h with --hours8).

    python bench/bench_identify.py [--hours8] [--baseline-s 30]

Each size runs in a fresh subprocess (``exolog identify`` as a user runs it: import,
read, IDIM, DIDIM, report), after one warm-up on the 1 min log so that numba's on-disk
cache is filled; wall time and peak memory (``VmHWM`` from ``/proc/self/status``) are
measured inside the subprocess around ``main()``. The logs are the ``lift`` scenario of
``bench/make_logs.py`` (5 kg, generated if missing).

Baseline, in the same run: one plain ``scipy.optimize.least_squares`` output-error fit
(default 2-point Jacobian, parameters J, b, k1, tau_p) over a per-sample Python
simulation of the same model (valve lag, RK4 two steps a tick, 0.4 s segments from
the measured state), timed on the first ``--baseline-s`` seconds of the hour and
scaled linearly to the hour (its cost is linear in samples; running it on the whole
hour would take tens of minutes).

Measured here (2 cores, 2026-12-14, warm numba cache; wall time of the whole
``exolog identify`` including about 1 s of import and the reading of the log), two runs::

    log       ticks     wall s        peak MB
    1 min       5,800     1.22 / 1.33      213
    10 min     60,000     2.26 / 3.37      262
    1 h       360,000     4.28 / 4.65      478
    8 h     2,880,000       –  / 23.66   2,214   (--hours8)
    baseline: plain least_squares over a per-sample Python simulation, 30 s prefix:
              0.6 s (4 parameters), scaled to the hour 73-77 s: 16-18x exolog.

DIDIM fits at most 3000 segments (20 min) spread over a longer log, so past 20 min only
reading and IDIM grow (linearly). Goal "1 h in under 5 s": met end to end. DIDIM's
kernel takes one RK4 step a tick; two (the first version: 5.7 s for the hour) gave the
same estimates to four digits. The baseline's 4-parameter fit converged in few
evaluations from a close start; a fit of all of exolog's 6 parameters would cost it
proportionally more.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from make_logs import long_log  # noqa: E402

RUN = r"""
import sys, time
t = time.perf_counter()
from exolog.cli import main
try:
    main(["identify", sys.argv[1], "--method", "both", "--json"], standalone_mode=False)
except SystemExit:
    pass
wall = time.perf_counter() - t
hwm = [l for l in open("/proc/self/status") if l.startswith("VmHWM")][0].split()[1]
sys.stderr.write(f"BENCH {wall:.3f} {int(hwm) / 1024:.1f}\n")
"""

BASELINE = r"""
import sys, time, math
import numpy as np
from scipy.optimize import least_squares
from exolog.io import read_log
from exolog.analysis.resim import session_model
log = read_log(sys.argv[1])
n = int(float(sys.argv[2]) / log.sample_time_s)
p = session_model(log).model
S = log.signals
th_m = S["angle_rad"][:n]; u1 = S["u1_N"][:n]; u3 = S["u3_Nm"][:n]; p1m = S["p1_bar"][:n]
ts = p.sample_time_s; L = 40
om_m = np.gradient(th_m, ts)
G = p.gravity_sign * p.gravity_torque_max_Nm

def simulate(x):
    J, b, k1, tau = x
    out = []
    for s0 in range(0, n - L - 1, L):
        th, om, pp = th_m[s0], om_m[s0], p1m[s0]
        for k in range(s0, s0 + L):
            pc = min(max(u1[k] / p.muscle_nominal_gain_N_per_bar, 0.0), p.supply_pressure_bar)
            h = ts / 2
            for _ in range(2):
                def f(t_, o_, q_):
                    return (k1 * q_ * p.muscle1_arm_m * math.sin(t_) + u3[k] + G * math.sin(t_)
                            - b * o_) / J
                e = math.exp(-h / tau)
                q0, q1 = pp, pc + (pp - pc) * e
                qm = pc + (pp - pc) * math.exp(-h / 2 / tau)
                a1 = f(th, om, q0); a2 = f(th + h / 2 * om, om + h / 2 * a1, qm)
                a3 = f(th + h / 2 * (om + h / 2 * a1), om + h / 2 * a2, qm)
                a4 = f(th + h * (om + h / 2 * a2), om + h * a3, q1)
                th, om = (th + h * (om + 2 * (om + h / 2 * a1) + 2 * (om + h / 2 * a2)
                                    + (om + h * a3)) / 6, om + h * (a1 + 2 * a2 + 2 * a3 + a4) / 6)
                pp = q1
            out.append(th - th_m[k + 1])
            out.append(10.0 * (pp - p1m[k + 1]))
    return np.array(out)

t = time.perf_counter()
sol = least_squares(simulate, [0.6, 0.02, 450.0, 0.02], x_scale="jac")
sys.stderr.write(f"BASELINE {time.perf_counter() - t:.3f} {n} {sol.nfev}+{sol.njev}jac {sol.x}\n")
"""


STAGES = r"""
import sys, json
from exolog.io import read_log
from exolog.analysis.identify import identify_logs
r = identify_logs([read_log(sys.argv[1])], method="both")
sys.stderr.write("STAGES " + json.dumps(r.timings_s) + "\n")
"""


def stages(path: Path) -> dict[str, float]:
    """Wall time of each identification stage (prepare, valve, idim, didim, report)."""
    r = subprocess.run([sys.executable, "-c", STAGES, str(path)], capture_output=True, text=True)
    line = [ln for ln in r.stderr.splitlines() if ln.startswith("STAGES")]
    if not line:
        raise SystemExit(r.stderr)
    import json
    return json.loads(line[0].split(" ", 1)[1])


def run(path: Path) -> tuple[float, float]:
    r = subprocess.run([sys.executable, "-c", RUN, str(path)], capture_output=True, text=True)
    line = [ln for ln in r.stderr.splitlines() if ln.startswith("BENCH")]
    if not line:
        raise SystemExit(r.stderr)
    _, wall, mb = line[0].split()
    return float(wall), float(mb)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours8", action="store_true", help="Also the 8 h log.")
    ap.add_argument("--baseline-s", type=float, default=30.0)
    args = ap.parse_args()
    sizes = [1 / 60, 1 / 6, 1.0] + ([8.0] if args.hours8 else [])
    paths = {h: long_log(h) for h in sizes}
    run(paths[sizes[0]])  # warm-up: numba's cache
    print(f"{'log':>8} {'wall s':>8} {'peak MB':>8}")
    results = {}
    for h in sizes:
        wall, mb = run(paths[h])
        results[h] = wall
        label = f"{h * 60:g} min" if h < 1 else f"{h:g} h"
        print(f"{label:>8} {wall:8.2f} {mb:8.0f}")
    # Stage by stage: each should grow linearly with the log (DIDIM stops growing
    # past 20 min, where it fits an even subset of 3000 segments).
    st = {h: stages(paths[h]) for h in sizes[1:]}
    names = list(next(iter(st.values())))
    print(f"{'stage s':>8} " + " ".join(f"{(f'{h * 60:g} min' if h < 1 else f'{h:g} h'):>8}"
                                         for h in st) + "   ratio to 10 min (x log length)")
    for n in names:
        ratios = " ".join(f"{st[h][n] / max(st[sizes[1]][n], 1e-9):5.1f} (x{h / sizes[1]:g})"
                          for h in list(st)[1:])
        print(f"{n:>8} " + " ".join(f"{st[h][n]:8.2f}" for h in st) + "   " + ratios)
    t = time.perf_counter()
    r = subprocess.run([sys.executable, "-c", BASELINE, str(paths[1.0]), str(args.baseline_s)],
                       capture_output=True, text=True)
    line = [ln for ln in r.stderr.splitlines() if ln.startswith("BASELINE")]
    if not line:
        raise SystemExit(r.stderr)
    parts = line[0].split()
    base_s = float(parts[1])
    scaled = base_s * 3600.0 / args.baseline_s
    print(f"baseline: plain least_squares over per-sample Python, {args.baseline_s:g} s prefix: "
          f"{base_s:.1f} s ({parts[3]} evaluations), scaled to 1 h: {scaled:.0f} s "
          f"(wall {time.perf_counter() - t:.1f} s)")
    print(f"ratio baseline / exolog on 1 h: {scaled / results[1.0]:.0f}x")


if __name__ == "__main__":
    main()
