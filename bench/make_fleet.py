#!/usr/bin/env python3
"""Write a simulated fleet (not committed): N devices × M sessions over calendar dates.

    python bench/make_fleet.py [--devices 4] [--sessions 50] [--days 60] [--duration 60]
                               [--out bench/data/fleet] [--seed 0]

Device 1 wears: its muscle 1 loses 0.6 % of its gain a day and a leak upstream of
the muscles grows by 0.02 NL/min a day; the others are stable. Each session is the
``lift`` scenario (5 kg, repeated lifts) of ``--duration`` seconds, at a working
hour of its day, written to ``OUT/DEVICE/DEVICE_YYYY-MM-DDTHHMM.mcap``; the truth of
every session goes to ``OUT/truth.json``. An existing fleet of the same shape is kept.
The default folder is ``bench/data/fleet`` (gitignored), or ``$EXOLOG_BENCH_DATA/fleet``.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

from exolog.dynamics.scenarios import FleetDevice, write_fleet

DATA = Path(os.environ.get("EXOLOG_BENCH_DATA") or Path(__file__).resolve().parent / "data") / "fleet"


def fleet(devices: int = 4, sessions: int = 50, days: float = 60.0, duration_s: float = 60.0,
          out: Path = DATA, seed: int = 0) -> Path:
    """The fleet's folder, written unless a fleet of this shape is already there."""
    shape = {"devices": devices, "sessions": sessions, "days": days,
             "duration_s": duration_s, "seed": seed}
    truth = out / "truth.json"
    if truth.exists() and json.loads(truth.read_text()).get("shape") == shape:
        return out
    devs = [FleetDevice("exo-01", muscle1_gain_loss_per_day=0.006, leak_NL_per_min=0.05,
                        leak_growth_NL_per_min_per_day=0.02)]
    devs += [FleetDevice(f"exo-{i + 1:02d}") for i in range(1, devices)]
    t = time.perf_counter()
    sessions_truth = write_fleet(out, devs, sessions, days, duration_s=duration_s, seed=seed)
    truth.write_text(json.dumps({"shape": shape, "sessions": sessions_truth}, indent=1))
    print(f"wrote {len(sessions_truth)} sessions to {out} in {time.perf_counter() - t:.0f} s")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--devices", type=int, default=4)
    ap.add_argument("--sessions", type=int, default=50, help="sessions a device")
    ap.add_argument("--days", type=float, default=60.0)
    ap.add_argument("--duration", type=float, default=60.0, help="seconds a session")
    ap.add_argument("--out", type=Path, default=DATA)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    print(fleet(a.devices, a.sessions, a.days, a.duration, a.out, a.seed))


if __name__ == "__main__":
    main()
