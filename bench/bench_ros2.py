"""Benchmark: decoding a one-hour 100 Hz ROS 2 JointState bag, exolog vs mcap-ros2-support.

Run by hand (not a test)::

    python bench/bench_ros2.py [--minutes 60] [--baseline-minutes M] [--repeat 3]

The bag, ``bench/data/ros2_jointstate_<minutes>min.mcap`` (generated with
mcap-ros2-support's writer if missing, never deleted), holds one
``sensor_msgs/msg/JointState`` topic at 100 Hz with three joints (shoulder,
elbow, wrist; position, velocity, effort), a header stamp 1.7 ms before
``log_time``, chunked zstd. Measured in the same run:

(a) baseline: ``mcap.reader.make_reader(f, decoder_factories=[DecoderFactory()])
    .iter_decoded_messages()``, picking the elbow's position, velocity and header
    stamp out of each decoded message into lists (with ``--baseline-minutes M``
    only the first M minutes are timed and the rate extrapolated; the output says so);
(b) exolog: :func:`exolog.io.decode_log` with the elbow's angle and speed
    mapped (time from the header stamp): stamps and values as arrays, through
    mcap-ros2-support's decoder (layout read once per layout, see
    :mod:`exolog.io.ros2`), then (c) the full :func:`exolog.io.open_log`
    (alignment onto the 10 ms grid and the quality report) — best of ``--repeat``.

Figures measured on the dev box (2 vCPU VM, Python 3.11, mcap 1.6.0,
mcap-ros2-support 0.6.0, numba 0.68.1, file in the page cache), one hour:
360,000 messages, 16.3 MB zstd; one run of ``python bench/bench_ros2.py``:

    (a) mcap-ros2-support iter_decoded_messages :   7.90 s,    45,592 msg/s
    (b) exolog decode_log                       :   0.23 s, 1,592,739 msg/s
    (c) exolog open_log (decode + align)        :   0.24 s, 1,513,752 msg/s
    => exolog decodes the bag 34.9x faster (goal: the hour in under 10 s)

(The baseline ran at 45k msg/s here, not the 17k msg/s once measured on a
different box; both are measured in the same run, so the ratio is what counts.)
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

START_NS = 1_767_603_600_000_000_000
MAPPING = """format = "mcap"
time = "header"
[session]
sample_time_s = 0.01
load_kg = 2.0
theta0_deg = 15.0
[signals.angle_rad]
topic = "/joint_states"
joint = "elbow"
field = "position"
[signals.velocity_rad_s]
topic = "/joint_states"
joint = "elbow"
field = "velocity"
"""


def make_bag(path: Path, minutes: float) -> int:
    """Write the bag (:func:`exolog.io.ros2bag.write_jointstate_bag`); returns the count."""
    n = int(round(minutes * 60 * 100))
    rng = np.random.default_rng(0)
    t = np.arange(n) * 0.01
    angle = np.radians(45 + 25 * np.sin(2 * math.pi * t / 4.0)) + rng.normal(0, 1e-4, n)
    speed = np.gradient(angle, 0.01)
    stamp = START_NS + np.rint((t + rng.uniform(-5e-4, 5e-4, n)) * 1e9).astype(np.int64)
    from exolog.io.ros2bag import write_jointstate_bag

    zeros = np.zeros(n)
    write_jointstate_bag(path, stamp, ["shoulder", "elbow", "wrist"],
                         np.column_stack([zeros + 0.1, angle, zeros - 0.3]),
                         np.column_stack([zeros, speed, zeros]),
                         np.column_stack([zeros, zeros + 0.5, zeros]), log_delay_ns=1_700_000)
    return n


def baseline(path: Path, minutes_limit: float | None) -> tuple[float, int]:
    """(seconds, messages) of mcap-ros2-support's plain decoding."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    stop_ns = None
    t0 = time.perf_counter()
    stamps, pos, vel = [], [], []
    count = 0
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for _schema, _channel, msg, ros in reader.iter_decoded_messages(topics=["/joint_states"]):
            if stop_ns is None and minutes_limit is not None:
                stop_ns = msg.log_time + int(minutes_limit * 60e9)
            if stop_ns is not None and msg.log_time > stop_ns:
                break
            k = ros.name.index("elbow")
            pos.append(ros.position[k])
            vel.append(ros.velocity[k])
            stamps.append(ros.header.stamp.sec * 10**9 + ros.header.stamp.nanosec)
            count += 1
    return time.perf_counter() - t0, count


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--minutes", type=float, default=60.0)
    ap.add_argument("--baseline-minutes", type=float, default=None)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()

    from exolog.io.mapping import load_mapping
    from exolog.io import decode_log, open_log

    from make_logs import DATA as data

    data.mkdir(parents=True, exist_ok=True)
    bag = data / f"ros2_jointstate_{args.minutes:g}min.mcap"
    if not bag.exists():
        t = time.perf_counter()
        make_bag(bag, args.minutes)
        print(f"wrote {bag} in {time.perf_counter() - t:.1f} s")
    with tempfile.TemporaryDirectory() as d:
        mp = Path(d) / "m.toml"
        mp.write_text(MAPPING)
        mapping = load_mapping(mp)
        decode_log(HERE.parent / "sample_logs" / "lift_5kg.mcap")  # warm-up (page cache)
        best_dec = best_open = math.inf
        for _ in range(args.repeat):
            t = time.perf_counter()
            dec = decode_log(bag, mapping)
            best_dec = min(best_dec, time.perf_counter() - t)
            t = time.perf_counter()
            log = open_log(bag, mapping)
            best_open = min(best_open, time.perf_counter() - t)
    n = len(dec.topics["/exo/joint"][0])
    tb, nb = baseline(bag, args.baseline_minutes)
    rate_b = nb / tb
    extrap = nb != n
    tb_full = n / rate_b
    size = bag.stat().st_size / 1e6
    print(f"{bag.name}: {n:,} messages, {size:.1f} MB; grid {len(log.t_s):,} slots")
    print(f"(a) mcap-ros2-support iter_decoded_messages : {tb_full:6.2f} s, {rate_b:9,.0f} msg/s"
          + (f" (timed {nb:,} messages, extrapolated)" if extrap else ""))
    print(f"(b) exolog decode_log                       : {best_dec:6.2f} s, "
          f"{n / best_dec:9,.0f} msg/s")
    print(f"(c) exolog open_log (decode + align)        : {best_open:6.2f} s, "
          f"{n / best_open:9,.0f} msg/s")
    print(f"=> exolog decodes the bag {tb_full / best_dec:.1f}x faster (goal: the hour in "
          "under 10 s)")


if __name__ == "__main__":
    main()
