#!/usr/bin/env python3
"""Generate the long benchmark logs (not committed): repeated 5 kg lifts.

    python bench/make_logs.py [--hours 1] [--out bench/data]

Writes ``lift_<H>h.mcap``: the ``lift`` scenario of ``exolog simulate`` for H hours
(360,000 ticks an hour on every 100 Hz topic, ~1.5 M messages, ~37 MB zstd).
An existing file is kept. The folder is ``bench/data`` (gitignored), or
``$EXOLOG_BENCH_DATA`` if set (``tests/test_bench.py`` uses a temporary one).
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

from exolog.dynamics.scenarios import write_scenario

DATA = Path(os.environ.get("EXOLOG_BENCH_DATA") or Path(__file__).resolve().parent / "data")


def long_log(hours: float, out: Path = DATA) -> Path:
    """Path of the ``hours``-long lift log, generated if missing."""
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"lift_{hours:g}h.mcap"
    if not path.exists():
        t = time.perf_counter()
        write_scenario(path, "lift", seed=11, duration_s=hours * 3600.0)
        print(f"generated {path} ({path.stat().st_size / 1e6:.1f} MB) "
              f"in {time.perf_counter() - t:.1f} s")
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=1.0)
    ap.add_argument("--out", type=Path, default=DATA)
    args = ap.parse_args()
    print(long_log(args.hours, args.out))


if __name__ == "__main__":
    main()
