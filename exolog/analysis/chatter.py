"""Command chatter: a command that oscillates from tick to tick where it should be steady.

The measure (one implementation, for the report of a session and for a planned task)
is the RMS of a command's tick-to-tick change over a phase, as a share of the
actuator's full scale (the muscles' largest force, the motor's largest torque). Over
:data:`CHATTER_SHARE` the command chatters. A change counts where both of its ticks
belong to the phase; a phase with fewer than :data:`MIN_PAIRS` such changes is not
judged.

While the reference is still (hold, rest) the change itself is measured. While it
moves (lift, lower) a command also changes because the load's moment does: there
the change's local cubic fit over :data:`TREND_S` (Savitzky–Golay: the move's smooth
part) is taken out first, and what is left is the oscillation; half a window at each
end of a move is not measured. A full-scale min-jerk move in 0.5 s leaves 0.02 % of
full scale; an oscillation of two to twelve ticks a period is kept whole.

A session's hold and rest are the ticks where its reference is still for at least
:data:`CHATTER_MIN_S` (:func:`still_mask`); a planned task's are its steps.

A session's chatter (:func:`session_chatter`, what the report shows) is judged over
its still ticks in each phase kind (hold, rest, or ``still`` where the phases are not
known), with what those ticks cost: the air they drew (a steady command draws none)
and the motor's electrical power beyond its mean torque held steady.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from functools import lru_cache
from typing import TYPE_CHECKING, Any

import numpy as np

from ..dynamics.device import DeviceSettings, motor_electrical_power_W
from ..dynamics.params import ModelParams
from ..io import SessionLog

if TYPE_CHECKING:  # for annotations only: the energy package imports resim, which imports this
    from .energy.phases import Segment

#: A reference slower than this is "still" (rad/s): about 0.3°/s.
STILL_RAD_S = 0.005
#: Command chatter: a tick-to-tick RMS change of the command above this share of the
#: actuator's full scale. The bundled lift's rest (u1 150–210 N, 0.7 %; u3 1.1 %) is
#: over it, its hold (0.2 %) and a joystick session's rest (0.3–0.4 %) under it.
CHATTER_SHARE = 0.005
#: Shortest still stretch looked at for chatter, s.
CHATTER_MIN_S = 0.5
#: Fewest tick-to-tick changes a phase needs to be judged.
MIN_PAIRS = 10
#: While the reference moves: the span of the local fit taken out of the change, s.
TREND_S = 0.25
#: The commands measured: signal -> (actuator, unit).
SIGNALS = {"u1_N": ("muscle1", "N"), "u2_N": ("muscle2", "N"), "u3_Nm": ("motor", "N·m")}
STEADY, CHATTER = "steady", "chatter"


@dataclass
class ChatterMeasure:
    """One command over one phase."""

    tick_rms: float           # RMS tick-to-tick change, the command's unit
    share_of_range: float     # tick_rms / full scale
    range_low: float          # 1st and 99th percentile of the command over the phase
    range_high: float
    chatter: bool


def full_scales(p: ModelParams) -> dict[str, float]:
    """Each command's full scale: the muscles' largest force, the motor's largest torque."""
    return {"u1_N": p.muscle_force_max_N, "u2_N": p.muscle_force_max_N,
            "u3_Nm": p.motor_torque_max_Nm}


@lru_cache(maxsize=16)
def _smoother(ticks: int) -> np.ndarray:
    """Savitzky–Golay weights: a cubic fitted over ``ticks`` (odd), its value at the centre."""
    h = ticks // 2
    x = np.arange(-h, h + 1, dtype=np.float64)
    return np.linalg.pinv(np.vander(x, 4, increasing=True))[0]


def _detrended(du: np.ndarray, pair: np.ndarray, ticks: int) -> np.ndarray:
    """``du`` less its local cubic fit over ``ticks`` (Savitzky–Golay), stretch by stretch
    of ``pair``; NaN where the fit's window leaves its stretch (half a window at each
    end) or on a stretch shorter than one window."""
    out = np.full(len(du), np.nan)
    w = ticks if ticks % 2 else ticks - 1
    if w < 5:
        return np.where(pair, du, np.nan)
    c = _smoother(w)
    h = w // 2
    edges = np.flatnonzero(np.diff(np.concatenate(([0], pair.astype(np.int8), [0]))))
    for a, b in zip(edges[::2], edges[1::2]):
        if b - a < w:
            continue
        seg = np.nan_to_num(du[a:b])
        out[a + h:b - h] = seg[h:len(seg) - h] - np.convolve(seg, c[::-1], mode="valid")
    return out


def command_chatter(u: np.ndarray, mask: np.ndarray, full_scale: float, *,
                    moving: bool = False, ts: float = 0.01,
                    steps: np.ndarray | None = None,
                    with_range: bool = True) -> ChatterMeasure | None:
    """The chatter measure of one command ``u`` over the ticks ``mask`` (module docstring).

    ``moving``: the reference moves over these ticks (take out the change's trend).
    ``steps``: ``np.diff(u)`` when already computed (a log-long array, once for all
    phases). ``with_range``: also the command's 1st and 99th percentiles (else NaN).
    ``None`` when the phase has too few ticks to judge.
    """
    m = np.asarray(mask, dtype=bool)
    pair = m[1:] & m[:-1]
    if pair.sum() < MIN_PAIRS:
        return None
    du_all = np.diff(u) if steps is None else steps
    if moving:
        du_all = _detrended(du_all, pair, max(1, int(round(TREND_S / ts))))
    du = du_all[pair]
    du = du[np.isfinite(du)]
    us = np.asarray(u)[m]
    us = us[np.isfinite(us)]
    if len(du) == 0 or len(us) == 0:
        return None
    rms = float(np.sqrt(np.mean(du * du)))
    share = rms / full_scale if full_scale > 0 else math.inf
    lo, hi = (float(np.percentile(us, 1)), float(np.percentile(us, 99))) if with_range \
        else (math.nan, math.nan)
    return ChatterMeasure(rms, share, lo, hi, share > CHATTER_SHARE)


def phase_chatter(u: np.ndarray, phase_of_tick: np.ndarray, phases: tuple[str, ...],
                  p: ModelParams) -> dict[str, str | None]:
    """``"steady"`` or ``"chatter"`` for each phase of a run, ``None`` where not judged.

    ``u`` is ``(n, 3)``, the commands ``[u1_N, u2_N, u3_Nm]``; ``phase_of_tick`` the
    index into ``phases`` of each tick (-1: none). A phase chatters when any of its
    three commands does. Lift and lower are moving phases.
    """
    scales = full_scales(p)
    ts = p.sample_time_s
    steps = {sig: np.diff(u[:, i]) for i, sig in enumerate(SIGNALS)}
    out: dict[str, str | None] = {}
    for k, name in enumerate(phases):
        m = phase_of_tick == k
        verdicts = [command_chatter(u[:, i], m, scales[sig], moving=name in ("lift", "lower"),
                                    ts=ts, steps=steps[sig], with_range=False)
                    for i, sig in enumerate(SIGNALS)]
        judged = [v for v in verdicts if v is not None]
        out[name] = None if not judged else (
            CHATTER if any(v.chatter for v in judged) else STEADY)
    return out


def still_mask(ref_velocity_rad_s: np.ndarray, ts: float,
               min_s: float = CHATTER_MIN_S) -> np.ndarray:
    """Ticks where the reference is still, in stretches of at least ``min_s``."""
    still = np.abs(ref_velocity_rad_s) < STILL_RAD_S
    out = np.zeros_like(still)
    edges = np.flatnonzero(np.diff(np.concatenate(([0], still.astype(np.int8), [0]))))
    for a, b in zip(edges[::2], edges[1::2]):
        if (b - a) * ts >= min_s:
            out[a:b] = True
    return out


# -- a session ------------------------------------------------------------------------
@dataclass
class ChatterRow:
    """Command oscillation of one actuator in one phase kind while the reference is still."""

    phase: str
    actuator: str
    signal: str
    unit: str
    still_s: float
    range_low: float
    range_high: float
    tick_rms: float
    share_of_range: float
    chatter: bool


@dataclass
class ChatterCost:
    """Air and motor energy drawn while the reference is still, in one phase kind."""

    phase: str
    still_s: float
    air_NL: float
    air_NL_per_min: float
    air_share_percent: float
    motor_extra_J: float
    motor_extra_W: float


@dataclass
class SessionChatter:
    """Command chatter of a session at hold and rest, and what it costs.

    ``ruled_out`` says why nothing was judged (then ``rows`` and ``costs`` are empty).
    """

    rows: list[ChatterRow]
    costs: list[ChatterCost]
    ruled_out: str | None = None

    @property
    def detected(self) -> bool:
        return any(r.chatter for r in self.rows)

    def flagged_phases(self) -> list[str]:
        return list(dict.fromkeys(r.phase for r in self.rows if r.chatter))

    def to_dict(self) -> dict[str, Any]:
        return {"detected": self.detected,
                "phases": self.flagged_phases(),
                "actuators": [asdict(r) for r in self.rows],
                "cost": {c.phase: asdict(c) for c in self.costs},
                "threshold": {"still_rad_s": STILL_RAD_S, "share_of_range": CHATTER_SHARE}}


def session_still_mask(log: SessionLog, min_s: float = CHATTER_MIN_S) -> np.ndarray:
    """Ticks where the session's reference is still, in stretches of at least ``min_s``."""
    ts = log.sample_time_s
    if log.has("ref_velocity_rad_s"):
        v = log.signals["ref_velocity_rad_s"]
    else:
        v = np.gradient(log.signals["ref_angle_rad"], ts)
    return still_mask(v, ts, min_s)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    edges = np.flatnonzero(np.diff(np.concatenate(([0], mask.astype(np.int8), [0]))))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist()))


def _phase_kinds(n: int, segments: Sequence[Segment] | None) -> tuple[np.ndarray, list[str]]:
    """The phase kind of each tick, as an index into the names returned (``still``
    where the phases are not known); one byte a tick, not an object pointer (8 h: 2.9
    MB, where an array of strings was 200 MB while it was filled)."""
    names = ["still"]
    kind = np.zeros(n, dtype=np.int8)
    for s in segments or ():
        if s.phase not in names:
            names.append(s.phase)
        kind[s.start:s.stop] = names.index(s.phase)
    return kind, names


def _chatter_cost(phase: str, m: np.ndarray, u3: np.ndarray, om: np.ndarray, ts: float,
                  d: DeviceSettings, air_ticks: np.ndarray | None) -> ChatterCost:
    """What the ticks ``m`` drew: air (a steady command draws none) and the motor's power
    beyond its mean torque held steady, stretch by stretch."""
    still_s = float(m.sum() * ts)
    air = total = math.nan
    if air_ticks is not None:
        a = air_ticks.sum(axis=1)
        k = min(len(a), len(m))
        air = float(a[:k][m[:k]].sum())
        total = float(a.sum())
    extra = 0.0
    for a0, b0 in _runs(m):
        seg = u3[a0:b0]
        extra += float((motor_electrical_power_W(seg, om[a0:b0], d).sum()
                        - motor_electrical_power_W(np.full_like(seg, seg.mean()),
                                                   np.zeros_like(seg), d).sum()) * ts)
    return ChatterCost(phase, still_s, air, 60.0 * air / still_s if still_s else math.nan,
                       100.0 * air / total if total else math.nan, extra,
                       extra / still_s if still_s else math.nan)


def session_chatter(log: SessionLog, p: ModelParams, d: DeviceSettings,
                    segments: Sequence[Segment] | None = None,
                    air_ticks: np.ndarray | None = None) -> SessionChatter:
    """Command chatter of ``log`` at hold and rest (module docstring).

    ``segments``: the session's phases (:func:`exolog.analysis.energy.find_phases`),
    None where not known (the still ticks are then judged together, as ``still``);
    ``air_ticks``: the air per tick and muscle (NL) of the session's energy, None
    without it (the cost's air is then NaN).
    """
    if any(not log.has(s) for s in ("u1_N", "u2_N", "u3_Nm")) or not (
            log.has("ref_velocity_rad_s") or log.has("ref_angle_rad")):
        return SessionChatter([], [], "needs /exo/command and /exo/reference")
    never = "the reference is never still for 0.5 s (no hold or rest)"
    ts = log.sample_time_s
    still = session_still_mask(log)
    if still.sum() < 10:
        return SessionChatter([], [], never)
    kind, names = _phase_kinds(len(still), segments)
    scales = full_scales(p)
    full = {sig: (act, unit, scales[sig]) for sig, (act, unit) in SIGNALS.items()}
    u3 = np.nan_to_num(np.clip(log.signals["u3_Nm"], -p.motor_torque_max_Nm,
                               p.motor_torque_max_Nm) * p.motor_gain)
    om = np.nan_to_num(log.signals.get("velocity_rad_s", np.zeros(len(u3))))
    steps = {sig: np.diff(log.signals[sig]) for sig in full}  # once, not once a phase
    rows, costs = [], []
    for ph in ("hold", "rest", "still"):
        m = still & (kind == names.index(ph)) if ph in names else np.zeros_like(still)
        pair = m[1:] & m[:-1]   # a tick-to-tick change counts where both ticks are still
        if pair.sum() < MIN_PAIRS:
            continue
        for sig, (act, unit, span) in full.items():
            c = command_chatter(log.signals[sig], m, span, steps=steps[sig])
            if c is None:
                continue
            rows.append(ChatterRow(ph, act, sig, unit, float(m.sum() * ts), c.range_low,
                                   c.range_high, c.tick_rms, c.share_of_range, c.chatter))
        costs.append(_chatter_cost(ph, m, u3, om, ts, d, air_ticks))
    if not rows:
        return SessionChatter([], [], never)
    return SessionChatter(rows, costs)
