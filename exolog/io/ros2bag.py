"""Writing ROS 2 bags of ``sensor_msgs/msg/JointState`` (mcap-ros2-support's writer).

Real ROS loggers' files for tests and benchmarks: :func:`write_jointstate_bag`
writes one JointState topic from arrays, and :func:`logger_stamps` gives the stamps
of a logger with jitter (a ROS node publishing at about 48 Hz whose stamps wander
±30 ms around the nominal times, as the teleoperated arm's bag does), so a test
knows the truth behind every message.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..extras import require

__all__ = ["JOINT_STATE", "header", "logger_stamps", "write_joint_state",
           "write_jointstate_bag"]

#: The message definition of ``sensor_msgs/msg/JointState`` (with its Header).
JOINT_STATE = """std_msgs/Header header
string[] name
float64[] position
float64[] velocity
float64[] effort
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
"""


def header(t_ns: int, frame_id: str = "exo_base") -> dict[str, Any]:
    """A ``std_msgs/Header`` stamped ``t_ns`` (ns since the Unix epoch)."""
    return {"stamp": {"sec": t_ns // 1_000_000_000, "nanosec": t_ns % 1_000_000_000},
            "frame_id": frame_id}


def logger_stamps(rate_hz: float, duration_s: float, start_ns: int, *,
                  jitter_s: float = 0.030, seed: int = 0) -> np.ndarray:
    """Stamps (int64 ns, increasing) of a logger at ``rate_hz`` with bounded jitter.

    Each stamp is its nominal time ``start + k / rate`` plus an offset that wanders
    (a random walk of steps with std a fifth of a period, reflected at
    ``±jitter_s``), so intervals vary around the period and stamps drift up to
    ``jitter_s`` off the nominal grid, but none repeats and no interval is longer
    than about 1.8 periods: no real silence, no duplicate.
    """
    period = 1.0 / rate_hz
    n = int(duration_s * rate_hz) + 1
    rng = np.random.default_rng(seed)
    steps = rng.normal(0.0, period / 5, n)
    steps = np.clip(steps, -0.75 * period, 0.75 * period)  # keeps stamps increasing
    off = np.empty(n)
    o = 0.0
    for k in range(n):
        o += steps[k]
        if o > jitter_s:
            o = 2 * jitter_s - o
        elif o < -jitter_s:
            o = -2 * jitter_s - o
        off[k] = o
    t = np.arange(n) * period + off
    return start_ns + np.rint(t * 1e9).astype(np.int64)


def write_joint_state(writer: Any, schema_id: int, t_ns: int, names: Sequence[str],
                      position: Sequence[float], velocity: Sequence[float] = (),
                      effort: Sequence[float] = (), *, topic: str = "/joint_states",
                      log_delay_ns: int = 0) -> None:
    """One JointState message stamped ``t_ns``, logged ``log_delay_ns`` later."""
    writer.write_message(topic, schema_id, {
        "header": header(int(t_ns)), "name": list(names),
        "position": [float(x) for x in position], "velocity": [float(x) for x in velocity],
        "effort": [float(x) for x in effort]}, log_time=int(t_ns) + log_delay_ns)


def write_jointstate_bag(path: str | Path, stamps_ns: np.ndarray, names: Sequence[str],
                         position: np.ndarray, velocity: np.ndarray | None = None,
                         effort: np.ndarray | None = None, *, topic: str = "/joint_states",
                         log_delay_ns: int = 0) -> Path:
    """A bag with one JointState topic; ``position`` (and ``velocity``, ``effort``) are
    ``messages x joints`` arrays in ``names`` order (None: an empty array, as ROS
    allows). The file is written whole, then renamed into place."""
    Writer = require("mcap_ros2.writer", "ros2", "writing ROS 2 bags").Writer

    path = Path(path)
    pos = np.asarray(position, dtype=np.float64).reshape(len(stamps_ns), -1)
    vel = None if velocity is None else np.asarray(velocity, np.float64).reshape(pos.shape)
    eff = None if effort is None else np.asarray(effort, np.float64).reshape(pos.shape)
    tmp = path.with_name(f".{path.name}.part")
    with open(tmp, "wb") as fh:
        w = Writer(fh)
        sid = w.register_msgdef("sensor_msgs/msg/JointState", JOINT_STATE)
        for i, t in enumerate(np.asarray(stamps_ns, dtype=np.int64).tolist()):
            write_joint_state(w, sid, t, names, pos[i].tolist(),
                              () if vel is None else vel[i].tolist(),
                              () if eff is None else eff[i].tolist(),
                              topic=topic, log_delay_ns=log_delay_ns)
        w.finish()
    tmp.replace(path)
    return path
