"""A session's phases (lift, hold, lower, rest) and task cycles, from the motion.

From the motion: the measured angle smoothed over 0.2 s; a run moving faster
than 0.05 rad/s by more than 2° is a lift (up) or a lower (down); a still run is
a rest near the session's lowest angle (within a fifth of the range, at least
5°) and a hold elsewhere. A task cycle starts at each lift that follows a rest.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..session import hold_gaps

__all__ = ["PHASE_SMOOTH_S", "PHASE_SPEED_RAD_S", "PHASE_MIN_MOVE_RAD", "PHASE_MIN_S", "PHASES",
           "Segment", "find_phases", "find_cycles"]


#: Phase detection.
PHASE_SMOOTH_S = 0.2
PHASE_SPEED_RAD_S = 0.05
PHASE_MIN_MOVE_RAD = math.radians(2.0)
PHASE_MIN_S = 0.3
PHASES = ("lift", "hold", "lower", "rest")


@dataclass
class Segment:
    """A stretch of one phase kind, ticks ``[start, stop)``."""

    phase: str
    start: int
    stop: int


def find_phases(theta_rad: np.ndarray, ts: float) -> list[Segment]:
    """Split a session into lift, hold, lower and rest stretches from the motion."""
    th, _ = hold_gaps(np.asarray(theta_rad, dtype=np.float64))
    n = len(th)
    if n == 0:
        return []
    w = max(1, int(round(PHASE_SMOOTH_S / ts)))
    kernel = np.ones(w) / w
    pad = np.concatenate([np.full(w, th[0]), th, np.full(w, th[-1])])
    sm = np.convolve(pad, kernel, mode="same")[w:w + n]
    speed = np.gradient(sm, ts) if n > 1 else np.zeros(n)
    state = np.sign(speed) * (np.abs(speed) > PHASE_SPEED_RAD_S)
    # runs of constant state
    edges = np.flatnonzero(np.diff(state)) + 1
    starts = np.concatenate([[0], edges])
    stops = np.concatenate([edges, [n]])
    runs = []
    for a, b in zip(starts, stops):
        s = int(state[a])
        if s != 0 and abs(sm[b - 1] - sm[a]) < PHASE_MIN_MOVE_RAD:
            s = 0
        runs.append([s, int(a), int(b)])
    # merge short runs into the run before them, then equal neighbours
    min_len = int(round(PHASE_MIN_S / ts))
    merged: list[list[int]] = []
    for r in runs:
        if merged and (r[0] == merged[-1][0] or r[2] - r[1] < min_len):
            merged[-1][2] = r[2]
        else:
            merged.append(r)
    lo, hi = float(np.percentile(th, 2)), float(np.percentile(th, 98))
    rest_band = max(math.radians(5.0), 0.2 * (hi - lo))
    segs: list[Segment] = []
    for s, a, b in merged:
        if s > 0:
            kind = "lift"
        elif s < 0:
            kind = "lower"
        else:
            kind = "rest" if float(np.mean(sm[a:b])) <= lo + rest_band else "hold"
        if segs and segs[-1].phase == kind:
            segs[-1].stop = b
        else:
            segs.append(Segment(kind, a, b))
    return segs


def find_cycles(segs: list[Segment], n: int) -> list[tuple[int, int, bool]]:
    """Task cycles ``(start, stop, complete)``: from a lift that follows a rest to the next."""
    starts = [s.start for i, s in enumerate(segs)
              if s.phase == "lift" and (i == 0 or segs[i - 1].phase == "rest")]
    out = []
    j = 0  # segments are in time order: walk them once, not once per cycle
    for i, a in enumerate(starts):
        b = starts[i + 1] if i + 1 < len(starts) else n
        while j < len(segs) and segs[j].start < a:
            j += 1
        kinds = []
        while j < len(segs) and segs[j].start < b:
            kinds.append(segs[j].phase)
            j += 1
        complete = "lower" in kinds and (i + 1 < len(starts) or kinds[-1] == "rest")
        out.append((a, b, complete))
    return out
