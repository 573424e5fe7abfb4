"""Reference trajectories from a list of moves and holds.

A move goes to a target angle in a given time along a minimum-jerk profile (zero
speed and acceleration at both ends, the smooth "velocity profile" of the paper's
Fig. 3 task); a hold keeps the angle. Task plans (autonomy forecasts) and the
simulator's scenarios are built from these steps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError


@dataclass(frozen=True)
class Step:
    """One step of a reference: ``move`` to ``angle_rad`` in ``duration_s``, or ``hold``."""

    kind: str
    duration_s: float
    angle_rad: float | None = None

    def __post_init__(self) -> None:
        if self.kind not in ("move", "hold"):
            raise ConfigError(f"unknown step kind '{self.kind}'; use move or hold")
        if not (math.isfinite(self.duration_s) and self.duration_s > 0):
            raise ConfigError(f"step duration must be positive, got {self.duration_s!r} s")
        if self.kind == "move" and self.angle_rad is None:
            raise ConfigError("a move step needs a target angle")


def move(angle_deg: float, duration_s: float) -> Step:
    """A minimum-jerk move to ``angle_deg`` in ``duration_s``."""
    return Step("move", duration_s, math.radians(angle_deg))


def hold(duration_s: float) -> Step:
    """Hold the current angle for ``duration_s``."""
    return Step("hold", duration_s)


def profile(start_rad: float, steps: list[Step], ts: float,
            repeat: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sample a reference on the grid ``k*ts``.

    Returns
    -------
    theta_rad, omega_rad_s, step_index
        Angle and speed of the reference at each tick, and the index of the step
        each tick belongs to (``-1`` after the last step).
    """
    bounds = []
    t = 0.0
    for _ in range(repeat):
        for i, s in enumerate(steps):
            bounds.append((t, t + s.duration_s, i, s))
            t += s.duration_s
    n = int(round(t / ts)) + 1
    tk = np.arange(n) * ts
    theta = np.full(n, start_rad, dtype=np.float64)
    omega = np.zeros(n)
    idx = np.full(n, -1, dtype=np.int64)
    current = start_rad
    for t0, t1, i, s in bounds:
        sel = (tk >= t0 - 1e-9) & (tk < t1 - 1e-9)
        idx[sel] = i
        if s.kind == "hold":
            theta[sel] = current
            omega[sel] = 0.0
            continue
        tau = (tk[sel] - t0) / s.duration_s
        assert s.angle_rad is not None  # a move has a target (Step.__post_init__)
        delta = s.angle_rad - current
        theta[sel] = current + delta * (10 * tau**3 - 15 * tau**4 + 6 * tau**5)
        omega[sel] = delta * (30 * tau**2 - 60 * tau**3 + 30 * tau**4) / s.duration_s
        current = s.angle_rad
    theta[tk >= t - 1e-9] = current
    return theta, omega, idx
