#!/usr/bin/env python3
"""Regenerate the bundled sample logs, and check a regeneration against them.

    python sample_logs/make_samples.py [--out DIR] [--check]

Each log is a named scenario of ``exolog simulate`` with a fixed seed. ``truth.json``
holds what the simulation knew: the true parameters and the true energy and air use.

On one machine (the same CPU, libm, numpy, exolog, mcap and zstandard) a
regeneration gives the same bytes. On another it need not: the closed loop calls
libm's ``sin``, ``tanh`` and ``exp``, whose x86-64 builds pick an FMA or a plain
SSE2 variant by the CPU, and one last-bit difference moves an encoder count or a
muscle's switch-on tick, after which the runs part at the noise level. With
``--check`` the logs are written to a temporary folder and compared with the
committed ones for what they mean, within the tolerances below; each log says
whether it matched bit for bit, and a difference says by how much. The exit code
is 1 if any log or truth is outside its tolerance.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import sys
import tempfile
from pathlib import Path

import numpy as np

from exolog.dynamics.device import DeviceSettings
from exolog.dynamics.scenarios import write_scenario
from exolog.io.logs import decode_log

HERE = Path(__file__).resolve().parent
#: The device the samples were simulated on: the default one (``exolog device``), whose
#: muscles' volume grows as they contract, so that the tank's drop in the logs agrees
#: with the air ``exolog energy`` counts on the default device.
SAMPLE_DEVICE = DeviceSettings()

#: file name -> (scenario, seed, duration in s or None for the scenario's own)
SAMPLES = {
    "fig3.mcap": ("fig3", 1, None),
    "lift_5kg.mcap": ("lift", 1, 45.0),
    "excitation.mcap": ("excitation", 2, 60.0),
    "joystick_2kg.mcap": ("joystick", 3, 40.0),
}

#: Truth keys that come from the parameters by arithmetic alone: equal to rounding.
FROM_PARAMETERS = ("params", "inertia_kgm2", "gravity_moment_Nm", "duration_s",
                   "electronics_electrical_J", "state_of_charge_start", "leak_NL_per_min")
PARAMETER_REL = 1e-12
#: Every other float of the truth is a result of the closed loop (energies, air,
#: charge, end states): relative tolerance. Two CPUs differ by up to 4e-4 (the
#: excitation run's net motor work).
CLOSED_LOOP_REL = 1e-3
#: A logged series' RMS difference may be this fraction of its spread (standard
#: deviation) in the committed log; two CPUs differ by up to 0.6 % (motor torque).
SERIES_REL = 0.02
#: ... or this much in the field's own unit, whichever is larger: the coarsest
#: rounding a logged field gets (1 mV, 1 mbar), one step of which may flip.
SERIES_FLOOR = 1e-3
#: Stamps: the jitter is drawn before the loop; a regeneration keeps them to 1 us.
STAMP_NS = 1000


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


def _rel(new: float, old: float) -> float:
    """``|new - old|`` relative to ``|old|`` (an absolute difference where ``old`` is 0)."""
    return abs(new - old) / abs(old) if old else abs(new - old)


def compare_logs(new: Path, old: Path) -> tuple[list[str], list[str]]:
    """``(outside, largest)``: what is outside the tolerances, and each topic's largest
    RMS difference as a fraction of its limit (for the report of a passing log)."""
    dn, do = decode_log(new), decode_log(old)
    bad: list[str] = []
    notes: list[str] = []
    if dn.info != do.info:
        bad.append("the session message differs")
    if set(dn.topics) != set(do.topics):
        bad.append(f"topics {sorted(dn.topics)} against {sorted(do.topics)}")
    for topic in sorted(set(dn.topics) & set(do.topics)):
        (tn, cn), (to, co) = dn.topics[topic], do.topics[topic]
        if len(tn) != len(to) or set(cn) != set(co):
            bad.append(f"{topic}: {len(tn)} messages of {sorted(cn)} against {len(to)} "
                       f"of {sorted(co)}")
            continue
        if len(tn):
            worst_ns = int(np.max(np.abs(tn.astype(np.int64) - to.astype(np.int64))))
            if worst_ns > STAMP_NS:
                bad.append(f"{topic}: a stamp differs by {worst_ns} ns (limit {STAMP_NS})")
        for f in sorted(co):
            x, y = np.asarray(cn[f], float), np.asarray(co[f], float)
            if not np.array_equal(np.isnan(x), np.isnan(y)):
                bad.append(f"{topic} {f}: NaN at other samples")
                continue
            ok = ~np.isnan(y)
            if not ok.any():
                continue
            rms = float(np.sqrt(np.mean((x[ok] - y[ok]) ** 2)))
            limit = max(SERIES_REL * float(np.std(y[ok])), SERIES_FLOOR)
            if not rms <= limit:
                bad.append(f"{topic} {f}: RMS difference {rms:.3g} > limit {limit:.3g} "
                           f"({rms / limit:.1f}x)")
            elif rms > 0:
                notes.append(f"{topic} {f}: RMS difference {rms:.3g}, "
                             f"{100 * rms / limit:.0f} % of its limit {limit:.3g}")
    return bad, notes


def compare_truth(new: dict, old: dict) -> tuple[list[str], list[str]]:
    """``(outside, differing)`` of two ``truth.json`` contents, key by key."""
    bad: list[str] = []
    notes: list[str] = []

    def walk(a: object, b: object, where: str, exact: bool) -> None:
        if isinstance(b, dict) and isinstance(a, dict):
            if set(a) != set(b):
                bad.append(f"{where}: keys {sorted(set(a) ^ set(b))} in one only")
            for k in sorted(set(a) & set(b)):
                walk(a[k], b[k], f"{where}.{k}", exact or k in FROM_PARAMETERS)
        elif isinstance(b, float) and isinstance(a, (int, float)) and not isinstance(a, bool):
            tol = PARAMETER_REL if exact else CLOSED_LOOP_REL
            r = _rel(float(a), b)
            if not (math.isfinite(r) and r <= tol):
                bad.append(f"{where}: {a!r} against {b!r}, {r:.2g} relative (limit {tol:g})")
            elif r > 0:
                notes.append(f"{where}: {r:.2g} relative (limit {tol:g})")
        elif a != b or type(a) is not type(b):
            bad.append(f"{where}: {a!r} against {b!r}")

    for name in sorted(set(new) | set(old)):
        if name not in new or name not in old:
            bad.append(f"truth.json: {name} in one only")
            continue
        walk(new[name], old[name], f"truth.json {name}", False)
    return bad, notes


def check(committed: Path = HERE) -> int:
    """Regenerate into a temporary folder and compare; print what differs; 0 if all hold."""
    outside = []
    with tempfile.TemporaryDirectory() as tmp:
        fresh = Path(tmp)
        truth = generate(fresh)
        for name in SAMPLES:
            if digest(fresh / name) == digest(committed / name):
                print(f"{name}: bit for bit")
                continue
            bad, notes = compare_logs(fresh / name, committed / name)
            outside += [f"{name}: {b}" for b in bad]
            print(f"{name}: {'OUTSIDE its tolerances' if bad else 'within tolerance'}, "
                  "not bit for bit")
            for line in bad or notes:
                print(f"  {line}")
        bad, notes = compare_truth(truth, json.loads((committed / "truth.json").read_text()))
        outside += bad
        print(f"truth.json: {'OUTSIDE its tolerances' if bad else 'within tolerance'}"
              if bad or notes else "truth.json: equal")
        for line in bad or notes:
            print(f"  {line}")
    for line in outside:
        print(f"differs: {line}", file=sys.stderr)
    print(f"{len(outside)} outside tolerance" if outside
          else "all sample logs regenerate within tolerance")
    return 1 if outside else 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=HERE)
    ap.add_argument("--check", action="store_true")
    args = ap.parse_args()
    if args.check:
        return check()
    generate(args.out)
    for name in [*SAMPLES, "truth.json"]:
        print(f"{digest(args.out / name)[:16]}  {args.out / name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
