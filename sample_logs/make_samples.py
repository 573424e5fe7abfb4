#!/usr/bin/env python3
"""Regenerate the bundled sample logs, bit for bit.

    python sample_logs/make_samples.py [--out DIR] [--check]

Each log is a named scenario of ``exolog simulate`` with a fixed seed; the same
exolog, mcap and zstandard versions give the same bytes. ``truth.json`` holds what
the simulation knew: the true parameters and the true energy and air use. With
``--check`` the logs are written to a temporary folder and compared with the
committed ones; the exit code is 1 if any differs.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import tempfile
from pathlib import Path

from exolog.analysis.device import DeviceSettings
from exolog.dynamics.scenarios import write_scenario

HERE = Path(__file__).resolve().parent
#: The device the samples were simulated on: the default one, but with muscles of a
#: constant volume (their volume does not grow as they contract), as exolog's air
#: model had it when they were made. Only the tank pressure and the true air depend
#: on it; ``exolog energy``'s tank check finds it (a volume growth of 1.0).
SAMPLE_DEVICE = DeviceSettings(muscle_volume_at_max_contraction_L=DeviceSettings().muscle_volume_L)

#: file name -> (scenario, seed, duration in s or None for the scenario's own)
SAMPLES = {
    "fig3.mcap": ("fig3", 1, None),
    "lift_5kg.mcap": ("lift", 1, 45.0),
    "excitation.mcap": ("excitation", 2, 60.0),
    "joystick_2kg.mcap": ("joystick", 3, 40.0),
}


def generate(out: Path) -> dict:
    truth = {}
    for name, (scenario, seed, duration) in SAMPLES.items():
        sim = write_scenario(out / name, scenario, seed=seed, duration_s=duration,
                             device=SAMPLE_DEVICE)
        truth[name] = sim.truth
    (out / "truth.json").write_text(json.dumps(truth, indent=2, sort_keys=True) + "\n")
    return truth


def digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=HERE)
    ap.add_argument("--check", action="store_true")
    args = ap.parse_args()
    if not args.check:
        generate(args.out)
        for name in [*SAMPLES, "truth.json"]:
            print(f"{digest(args.out / name)[:16]}  {args.out / name}")
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        generate(Path(tmp))
        bad = [n for n in [*SAMPLES, "truth.json"]
               if digest(Path(tmp) / n) != digest(HERE / n)]
    for n in bad:
        print(f"differs: {n}", file=sys.stderr)
    print("all sample logs regenerate bit for bit" if not bad else f"{len(bad)} differ")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
