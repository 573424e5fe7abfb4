"""Alignment: every reader's samples onto the controller's grid, with a quality report.

The grid is ``t_k = t0 + k*ts``, ``k = 0 .. n-1``: ``ts`` is the session's
``sample_time_s`` when the session states it, otherwise the log's own median
``/exo/joint`` interval (rounded to 0.1 ms); ``t0`` is the first ``/exo/joint``
``log_time`` and the grid ends at the last ``/exo/joint`` stamp.

* Stamps are sorted first (``out_of_order`` counts how often ``log_time``
  decreases in file order, chunks taken in order of their start time).
* A topic whose logger stamps on the grid — every sample within half a period of
  its own slot, one per slot (a myRIO's exact 10 ms) — is read slot by slot: each
  sample goes to the nearest slot ``round((t - t0)/ts)``; a repeated stamp is a
  duplicate (the first is kept); a slot without a sample stays NaN and is a gap.
* Any other topic (a ROS logger's jitter, another rate) is resampled from its own
  stamps: state signals (angle, speed, pressures) are interpolated linearly,
  commands and references held (zero-order). A gap is a real silence: grid slots
  inside an interval longer than :data:`GAP_PERIODS` periods stay NaN. A duplicate
  is a repeated stamp. Jitter statistics go into :class:`TopicQuality`.
* ``/exo/power`` (10 Hz) is kept on its own time base in
  :attr:`SessionLog.power_raw`, and put on the grid by linear interpolation
  between consecutive power samples at most :data:`POWER_MAX_INTERP_S` (2.5 power
  periods) apart; farther apart, or outside the power samples, the slot is NaN.
* A joint angle that wraps (jumps of about a turn, or a mapping's ``wrap = true``)
  is unwrapped into a continuous angle first, with a warning (:func:`wrap_jumps`).
* Out-of-range values (table :data:`LIMITS`) and non-finite values become NaN;
  saturated values are kept. Every NaN is ``False`` in :attr:`SessionLog.valid`.

Each data-quality problem gives one warning line (file, topic/field, count, first
time in s from ``t0``); with ``strict=True`` the first of NaN, out of range,
out-of-order, duplicates or truncation raises :class:`~exolog.errors.DataQualityError`
instead.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._malloc import trim
from .._native import BOOLA, F64, F64A, I64, I64A, native
from ..errors import ConfigError, DataQualityError, LogContentError, LogError
from .logformat import SIGNAL_NAMES, TOPICS, SessionInfo
from .session import SessionLog, TopicQuality, ValidMasks

__all__ = ["LIMITS", "POWER_MAX_INTERP_S", "GAP_PERIODS", "ANALYSIS_NEEDS", "HELD_TOPICS",
           "TopicQuality", "SessionLog", "ValidMasks", "TopicSamples", "Problems",
           "align_topics", "session_from_topics", "truncation_message"]

#: Power samples farther apart than this (2.5 periods at 10 Hz) are not interpolated.
POWER_MAX_INTERP_S = 0.25
#: A resampled topic's interval longer than this many grid periods is a gap.
GAP_PERIODS = 2.5
#: Topics whose values are set-points, held until the next one (zero-order hold).
HELD_TOPICS = frozenset({"/exo/command", "/exo/reference"})
#: A topic's decoded samples from this size on are given back to the system once
#: aligned (:func:`exolog._malloc.trim`); smaller, their pages are kept for the next
#: topic's arrays. A trim makes every later array fault its pages in afresh: on the
#: 1 h log trimming after each topic (8-12 MB) doubled the page faults (16k -> 32k,
#: +0.04 s of system time) for 24 MB less peak; at 8 h (topics of 70-90 MB) it
#: keeps the peak at 505 MB instead of 705 MB.
_TRIM_BYTES = 16 * 2**20
#: A topic that starts later / ends earlier than the grid by more than this is reported.
_COVERAGE_TOL_S = 0.25

_VACUUM_BAR = -1.01325  # gauge pressure of a perfect vacuum
#: Value limits per aligned signal: ``(lowest possible, highest possible, saturation)``.
#: Outside [lowest, highest] a value is impossible → NaN and counted as out of range;
#: at or beyond ``saturation`` (sensor full scale) it is kept and counted as saturated.
#: Non-finite values (±Infinity) are out of range for every signal.
#: A joint may turn full circles (a pendulum's swing-up): its continuous angle is
#: allowed this many turns either way; past that a value is a glitch, not a motion.
ANGLE_TURNS_MAX = 4
_ANGLE_MAX_RAD = 2 * math.pi * ANGLE_TURNS_MAX
LIMITS: dict[str, tuple[float, float, float | None]] = {
    "angle_rad": (-_ANGLE_MAX_RAD, _ANGLE_MAX_RAD, None),
    "ref_angle_rad": (-_ANGLE_MAX_RAD, _ANGLE_MAX_RAD, None),
    "joystick_rad": (-math.pi, math.pi, None),
    # 10 bar full scale = tank pressure; no pneumatic muscle holds 50 bar (one corrupt
    # 1e15 bar sample would otherwise become tonnes of air and a supply no tank has).
    "p1_bar": (_VACUUM_BAR, 50.0, 10.0),
    "p2_bar": (_VACUUM_BAR, 50.0, 10.0),
    "tank_pressure_bar": (_VACUUM_BAR, 12.0, None),
    "bus_voltage_V": (0.0, 60.0, None),
    # No elbow turns at 200 rad/s; no muscle pulls 1e6 N, no motor gives 1e5 N·m or 1e4 A.
    "velocity_rad_s": (-200.0, 200.0, None),
    "ref_velocity_rad_s": (-200.0, 200.0, None),
    "u1_N": (-1e6, 1e6, None),
    "u2_N": (-1e6, 1e6, None),
    "u3_Nm": (-1e5, 1e5, None),
    "motor_current_A": (-1e4, 1e4, None),
}

#: The topics each analysis needs: a tuple of alternatives, each a tuple of topics
#: that must all be present.
ANALYSIS_NEEDS: dict[str, tuple[tuple[str, ...], ...]] = {
    "closed-loop resim": (("/exo/reference", "/exo/session"),),
    "open-loop resim": (("/exo/command",), ("/exo/muscles",)),
    # a motor-only session identifies the motor and link; muscles add their gains, and
    # a muscles-only session (no command topic: no motor) identifies from the pressures
    "identification": (("/exo/command",), ("/exo/muscles",)),
    "measured motor energy": (("/exo/power",),),
    "air consumption": (("/exo/muscles",),),
    "tank check": (("/exo/power",),),
}

# Problems that --strict turns into DataQualityError (gaps and saturation are reported only).
_STRICT_KINDS = frozenset({"nan", "out_of_range", "out_of_order", "duplicates", "truncated"})


def _runs(missing: np.ndarray) -> tuple[int, int, int, int]:
    """(missing count, number of runs, longest run, index where the first starts)."""
    if not missing.any():
        return 0, 0, 0, -1
    d = np.diff(np.concatenate(([0], missing.view(np.int8), [0])))
    starts = np.flatnonzero(d == 1)
    lengths = np.flatnonzero(d == -1) - starts
    return int(missing.sum()), len(starts), int(lengths.max()), int(starts[0])


class Problems:
    """Warning lines with their kind, in the order found."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.items: list[tuple[str, str]] = []

    def add(self, kind: str, message: str) -> None:
        self.items.append((kind, message))

    def lines(self) -> list[str]:
        return [f"{self.path}: {m}" for _, m in self.items]

    def raise_strict(self) -> None:
        for kind, m in self.items:
            if kind in _STRICT_KINDS:
                raise DataQualityError(m, self.path)


@dataclass
class TopicSamples:
    """One topic's samples as decoded, before sorting and alignment.

    ``pieces`` are ``(key, stamps, {field: values})``; ``key`` orders them (chunk start
    time, byte offset), ``seen`` names the fields some message carried and
    ``non_numeric`` counts values that were not numbers (with an example).
    """

    topic: str
    pieces: list[list[Any]] = field(default_factory=list)
    seen: set[str] = field(default_factory=set)
    non_numeric: dict[str, tuple[int, Any]] = field(default_factory=dict)

    def add(self, key: tuple[int, int], times: np.ndarray, cols: dict[str, np.ndarray],
            present: set[str], non_numeric: dict[str, tuple[int, Any]] | None = None
            ) -> None:
        """One piece: every field of the topic in ``cols`` (NaN where absent)."""
        self.pieces.append([key, times, dict(cols)])
        self.seen.update(present)
        for f, (n, example) in (non_numeric or {}).items():
            m, ex = self.non_numeric.get(f, (0, example))
            self.non_numeric[f] = (m + n, ex)

    def assemble(self) -> tuple[np.ndarray, dict[str, np.ndarray], int, int]:
        """Concatenate pieces (in key order) and sort by time.

        Returns sorted times, sorted fields (those seen), the out-of-order count and
        the first stamp that went backwards (in file order). The pieces are released
        field by field as they are joined: a topic is held once, plus one field twice
        for a moment (at 8 h a topic's pieces are 70-90 MB, a field 23 MB).
        """
        pieces = sorted(self.pieces, key=lambda p: p[0])
        self.pieces = []
        times = _join([p[1] for p in pieces])
        for p in pieces:
            p[1] = None
        cols = {}
        for f in [f for f in TOPICS[self.topic].fields if f in self.seen]:
            # field by field, each piece's part dropped once it is joined
            cols[f] = _join([p[2].pop(f) for p in pieces])
        del pieces
        facts = np.empty(2, np.int64)
        _backwards(times, len(times), facts)
        ooo = int(facts[0])
        first_back = int(times[facts[1]]) if ooo else 0
        if ooo:
            order = np.argsort(times, kind="stable")
            times = times[order]
            cols = {f: v[order] for f, v in cols.items()}
        return times, cols, ooo, first_back


@native("exo_backwards", None, [I64A, I64, I64A])
def _backwards(times: np.ndarray, n: int, facts: np.ndarray) -> None:
    """How many of ``times[:n]`` are smaller than the one before (``facts[0]``) and the
    index of the first (``facts[1]``, -1: none); no temporary arrays."""
    back = np.flatnonzero(np.diff(times[:n]) < 0)
    facts[0] = len(back)
    facts[1] = back[0] + 1 if len(back) else -1


def _join(parts: list[np.ndarray]) -> np.ndarray:
    """``np.concatenate`` that does not copy a single part."""
    return parts[0] if len(parts) == 1 else np.concatenate(parts)


@native("exo_value_facts", F64, [F64A, I64, F64, F64, F64, I64A])
def _value_facts(v: np.ndarray, n: int, lo: float, hi: float, sat: float,
                 facts: np.ndarray) -> float:
    """NaN, out-of-range and saturated values of ``v[:n]``; out-of-range ones become NaN.

    ``facts``: NaN count and first index, out-of-range (outside ``[lo, hi]`` or
    infinite) count and first index, count and first index of values ``>= sat``
    after that (none for NaN ``sat``); -1 where there is none. Returns the first
    out-of-range value as it was (0.0 if none).
    """
    v = v[:n]
    nan = np.isnan(v)
    with np.errstate(invalid="ignore"):
        bad = ~nan & ((v < lo) | (v > hi) | np.isinf(v))
    example = float(v[np.argmax(bad)]) if bad.any() else 0.0
    v[bad] = np.nan
    with np.errstate(invalid="ignore"):
        s = v >= sat
    for k, m in enumerate((nan, bad, s)):
        facts[2 * k] = np.count_nonzero(m)
        facts[2 * k + 1] = np.argmax(m) if facts[2 * k] else -1
    return example


def _check_values(topic: str, fields: dict[str, np.ndarray], rel_s: _RelTimes,
                  q: TopicQuality, probs: Problems, acc: TopicSamples) -> None:
    """Count NaN, out of range and saturation per field; out-of-range → NaN in place."""
    facts = np.empty(6, np.int64)
    for f in TOPICS[topic].fields:
        if f not in fields:
            continue
        v = fields[f]
        sig = SIGNAL_NAMES[topic][f]
        lo, hi, sat = LIMITS.get(sig, (-math.inf, math.inf, None))
        example = _value_facts(v, len(v), lo, hi, math.nan if sat is None else sat, facts)
        n_nan, at_nan, n_bad, at_bad, n_sat, at_sat = facts.tolist()
        q.nan[f] = n_nan
        if n_nan:
            extra = ""
            if f in acc.non_numeric and acc.non_numeric[f][0]:
                n_bad_json, ex = acc.non_numeric[f]
                extra = f" ({n_bad_json} of them non-numeric, e.g. {ex!r})"
            probs.add("nan", f"{topic} {f}: {n_nan} NaN samples{extra}, first at "
                             f"{rel_s[at_nan]:.2f} s; marked as gaps")
        q.out_of_range[f] = n_bad
        if n_bad:
            rng = f"[{lo:.5g}, {hi:.5g}]" if math.isfinite(lo) or math.isfinite(hi) \
                else "(finite values)"
            probs.add("out_of_range",
                      f"{topic} {f}: {n_bad} samples out of range {rng} "
                      f"(e.g. {example:.6g}), first at {rel_s[at_bad]:.2f} s; set to NaN")
        if sat is not None:
            q.saturated[f] = n_sat
            if n_sat:
                probs.add("saturated",
                          f"{topic} {f}: {n_sat} samples at sensor full scale "
                          f"(>= {sat:g}), first at {rel_s[at_sat]:.2f} s; kept, "
                          "the true value may be higher")


def wrap_jumps(v: np.ndarray) -> np.ndarray:
    """Indices ``i`` where a wrapped angle jumps by about a turn from ``v[i]`` to the next
    finite sample (NaN skipped): a step larger than half a turn whose size is within a
    quarter turn of a whole turn, in a signal that stays within one turn's span (a
    wrapped signal does: ``[-pi, pi)`` or ``[0, 2 pi)``)."""
    idx = np.flatnonzero(np.isfinite(v))
    if len(idx) < 2:
        return np.zeros(0, np.int64)
    x = v[idx]
    if float(x.max() - x.min()) > 2 * math.pi * 1.01:
        return np.zeros(0, np.int64)  # spans more than a turn: not a wrapped signal
    d = np.diff(x)
    turn = 2 * math.pi
    jump = (np.abs(d) > math.pi) & (np.abs(np.abs(d) - turn) < turn / 4)
    return idx[:-1][jump]


def _unwrap_angle(topic: str, cols: dict[str, np.ndarray], rel_s: _RelTimes,
                  wrap: bool | None, probs: Problems) -> None:
    """Unwrap a wrapped joint angle in place (``wrap``: True always, False never, None
    when jumps of about a turn are found), and say so. Samples are in time order."""
    if topic != "/exo/joint" or "angle_rad" not in cols or wrap is False:
        return
    v = cols["angle_rad"]
    jumps = wrap_jumps(v)
    if not len(jumps) and not wrap:
        return
    ok = np.isfinite(v)
    if ok.sum() >= 2:
        v[ok] = np.unwrap(v[ok])
    why = "as the mapping asks (wrap = true)" if wrap else "jumps of about 2π detected"
    first = f", the first at {rel_s[int(jumps[0])]:.2f} s" if len(jumps) else ""
    probs.add("unwrapped", f"{topic} angle_rad: unwrapped into a continuous angle ({why}; "
                           f"{len(jumps)} wraps{first})")


def _gap_report(topic: str, missing: np.ndarray, offset: int, ts: float,
                q: TopicQuality, probs: Problems) -> None:
    n, runs, longest, at = _runs(missing)
    q.gap_slots, q.gap_runs, q.longest_gap_s = n, runs, longest * ts
    if n:
        probs.add("gaps", f"{topic}: {n} missing samples in {runs} gap(s), first at "
                          f"{(offset + at) * ts:.2f} s, longest {longest * ts:.2f} s; "
                          "left as gaps (NaN), not filled")


def _coverage(topic: str, first_s: float, last_s: float, end_s: float,
              probs: Problems) -> None:
    if first_s > _COVERAGE_TOL_S or last_s < end_s - _COVERAGE_TOL_S:
        probs.add("coverage", f"{topic}: covers only {first_s:.2f}..{last_s:.2f} s of the "
                              f"0..{end_s:.2f} s session; NaN outside")



@dataclass(frozen=True)
class _Grid:
    """The controller's grid: ``t0`` (ns), period ``ts`` (s), ``n`` slots, times ``t_s``."""

    t0: int
    ts: float
    t_s: np.ndarray

    @property
    def n(self) -> int:
        return len(self.t_s)

    @property
    def ts_ns(self) -> float:
        return self.ts * 1e9

    @property
    def end_s(self) -> float:
        return float(self.t_s[-1])


def _grid(path: Path, jt: np.ndarray, median_s: float | None, info: SessionInfo | None,
          probs: Problems) -> _Grid:
    """The grid from the sorted ``/exo/joint`` stamps, their median interval (None:
    no two differ) and the session's sample time."""
    t0 = int(jt[0])
    med_dt = math.nan if median_s is None else median_s
    if info is not None:
        ts = info.sample_time_s
    else:
        if not math.isfinite(med_dt):
            raise LogContentError("no /exo/session and a single /exo/joint stamp: the "
                                  "sample time is unknown; log more than one sample", path)
        ts = round(med_dt, 4)
        if ts <= 0:
            raise LogContentError(f"no /exo/session and /exo/joint stamps only "
                                  f"{med_dt * 1e3:.3f} ms apart: sample time unknown", path)
        probs.add("session", f"no /exo/session: session facts unknown (defaults apply); "
                             f"sample time {ts:g} s taken from the /exo/joint stamps")
    n = int(round((int(jt[-1]) - t0) / (ts * 1e9))) + 1
    if n > 20 * len(jt) + 10000:
        raise LogError(f"/exo/joint stamps span {(int(jt[-1]) - t0) / 1e9:.6g} s for only "
                       f"{len(jt)} samples (a bogus log_time?); the file is corrupt", path)
    if math.isfinite(med_dt) and abs(med_dt - ts) > 0.25 * ts:
        probs.add("rate", f"/exo/joint stamps are {med_dt * 1e3:.2f} ms apart (median) but "
                          f"sample_time_s is {ts * 1e3:.2f} ms; check the session record")
    return _Grid(t0, ts, np.arange(n, dtype=np.float64) * ts)


#: Grid slots handled at a time where a step needs several grid-long temporaries (an
#: 8 h log has 2.9 M slots, 23 MB per float array): 2 MB per temporary instead.
_BLOCK = 1 << 18


def _blocks(n: int) -> list[slice]:
    """``[0, n)`` in slices of :data:`_BLOCK`."""
    return [slice(a, min(a + _BLOCK, n)) for a in range(0, n, _BLOCK)]


class _RelTimes:
    """A topic's stamps in s from ``t0``, computed where read (not a second array)."""

    def __init__(self, times: np.ndarray, t0: int) -> None:
        self.times, self.t0 = times, t0

    def __getitem__(self, i: Any) -> Any:
        return (self.times[i] - self.t0) / 1e9


class _Scratch:
    """One int64 buffer a read reuses for each topic's stamp-long temporaries (its
    intervals, its slots): a new array would fault its pages in again each time."""

    def __init__(self) -> None:
        self._buf = np.empty(0, np.int64)

    def get(self, n: int) -> np.ndarray:
        """``n`` int64 entries (the same memory as the last call's, when it fits)."""
        if len(self._buf) < n:
            self._buf = np.empty(n, np.int64)
        return self._buf[:n]


def _positive_steps(times: np.ndarray, scratch: _Scratch) -> np.ndarray:
    """The intervals of sorted stamps that are not zero (in ``scratch`` when all are)."""
    d = np.subtract(times[1:], times[:-1], out=scratch.get(max(len(times) - 1, 0)))
    return d if len(d) and d.min() > 0 else d[d > 0]


def _timing(times: np.ndarray, q: TopicQuality, scratch: _Scratch) -> None:
    """Rate and interval statistics of a topic's sorted stamps."""
    d = _positive_steps(times, scratch)
    if len(d):
        stats = {"min": float(d.min()) / 1e9, "max": float(d.max()) / 1e9,
                 "std": float(d.std()) / 1e9}
        med = float(np.median(d, overwrite_input=True))  # d is ours: no copy to partition
        q.rate_hz = 1e9 / med
        q.interval_s = {"min": stats["min"], "median": med / 1e9, "max": stats["max"],
                        "std": stats["std"]}


@native("exo_slots", F64, [I64A, I64, I64, F64, I64A, I64A])
def _slots(times: np.ndarray, n: int, base_ns: int, period_ns: float, idx: np.ndarray,
           facts: np.ndarray) -> float:
    """Nearest slots ``idx = rint((times - base) / period)`` of sorted stamps, and facts.

    ``facts``: how many stamps share their slot with the one before, the first of
    them (-1: none), and 1 if the stamps are on the grid (no two different stamps
    share a slot, no slot is skipped between stamps less than 1.5 periods apart),
    else 0. Returns the largest distance of a stamp from its slot in ns (0.0 without
    stamps). The Python tier works a block at a time (no stamp-long float copy).
    """
    times = times[:n]
    jitter = 0.0
    for b in _blocks(n):
        idx[b] = np.rint((times[b] - base_ns) / period_ns)
        jitter = max(jitter, float(np.abs((times[b] - base_ns) - idx[b] * period_ns).max()))
    dups, first, on_grid = 0, -1, 1
    for b in _blocks(n - 1):
        nxt = slice(b.start + 1, b.stop + 1)
        dt = times[nxt] - times[b]
        di = idx[nxt] - idx[b]
        same = di == 0
        if first < 0 and same.any():
            first = b.start + 1 + int(np.argmax(same))
        dups += int(np.count_nonzero(same))
        if np.any(same & (dt != 0)) or np.any((di > 1) & (dt < 1.5 * period_ns)):
            on_grid = 0
    facts[0], facts[1], facts[2] = dups, first, on_grid
    return jitter


@dataclass(frozen=True)
class _Slots:
    """A topic's nearest slots on a grid (:func:`_slots`)."""

    idx: np.ndarray
    jitter_ns: float
    duplicates: int
    first_duplicate: int
    on_grid: bool


def _nearest_slots(times: np.ndarray, base_ns: int, period_ns: float, scratch: _Scratch
                   ) -> _Slots:
    """The nearest slots of sorted ``times`` on the grid ``base + k * period`` (ns); the
    slots are in ``scratch`` (good until its next use)."""
    idx = scratch.get(len(times))
    facts = np.empty(3, np.int64)
    jitter = _slots(times, len(times), base_ns, period_ns, idx, facts)
    return _Slots(idx, jitter, int(facts[0]), int(facts[1]), bool(facts[2]))


def _on_slots(times: np.ndarray, grid: _Grid, median_s: float | None, scratch: _Scratch
              ) -> _Slots | None:
    """The nearest slots of sorted stamps if the logger stamps on the grid, else None.

    On the grid means: the median interval ``median_s`` is the grid's period (within
    25 %), two stamps share a slot only if they are equal (a repeated sample), and
    no slot is skipped between two stamps less than 1.5 periods apart.
    """
    if len(times) >= 2 and median_s is not None and abs(median_s - grid.ts) > 0.25 * grid.ts:
        return None  # another rate than the grid's
    slots = _nearest_slots(times, grid.t0, grid.ts_ns, scratch)
    return slots if slots.on_grid or len(times) < 2 else None


def _slot_stats(topic: str, times: np.ndarray, slots: _Slots, period_ns: float,
                q: TopicQuality, probs: Problems, t0: int) -> np.ndarray | None:
    """Which samples to keep of those at their nearest slots.

    Returns the indices (into ``times``) of the first sample in each slot, or None
    when that is every sample (no duplicates); fills jitter and duplicate counts.
    """
    idx = slots.idx
    q.max_jitter_s = slots.jitter_ns / 1e9 if len(idx) else None
    q.duplicates = slots.duplicates
    if not q.duplicates:
        return None
    first = (times[slots.first_duplicate] - t0) / 1e9
    probs.add("duplicates", f"{topic}: {q.duplicates} duplicate samples (two in one "
                            f"{period_ns / 1e6:g} ms slot), first at {first:.2f} s; "
                            "kept the first of each")
    keep = np.ones(len(idx), dtype=bool)
    keep[1:] = idx[1:] != idx[:-1]
    return np.flatnonzero(keep)


def _put_on_slots(topic: str, times: np.ndarray, cols: dict[str, np.ndarray],
                  slots: _Slots, grid: _Grid, q: TopicQuality, probs: Problems,
                  out: dict[str, np.ndarray], stamps_wanted: bool) -> np.ndarray | None:
    """Slot-by-slot alignment (a logger on the grid).

    Returns the stamp kept per slot (-1: none) if ``stamps_wanted``, else None.
    """
    n = grid.n
    kept = _slot_stats(topic, times, slots, grid.ts_ns, q, probs, grid.t0)
    idx = slots.idx
    slot = idx if kept is None else idx[kept]
    on_grid = (slot >= 0) & (slot < n)
    q.outside_grid = int(len(slot) - np.count_nonzero(on_grid))
    if q.outside_grid:
        inside = np.flatnonzero(on_grid)
        kept = inside if kept is None else kept[inside]
        slot = slot[inside]
    del on_grid
    if kept is None and len(times) == n and slot[0] == 0 and slot[-1] == n - 1:
        # One sample in every slot (slots increase): the columns are the series.
        out.update(cols)
        return times if stamps_wanted else None
    stamps = None
    if stamps_wanted:
        stamps = np.full(n, -1, np.int64)
        stamps[slot] = times if kept is None else times[kept]
    for f, v in cols.items():
        a = np.full(n, np.nan)
        a[slot] = v if kept is None else v[kept]
        out[f] = a
    if len(slot):
        present = np.zeros(int(slot[-1]) - int(slot[0]) + 1, dtype=bool)
        present[slot - slot[0]] = True
        _gap_report(topic, ~present, int(slot[0]), grid.ts, q, probs)
        _coverage(topic, float(slot[0]) * grid.ts, float(slot[-1]) * grid.ts, grid.end_s,
                  probs)
    return stamps


def _resample(topic: str, times: np.ndarray, cols: dict[str, np.ndarray], grid: _Grid,
              q: TopicQuality, probs: Problems, out: dict[str, np.ndarray]) -> None:
    """Interpolate (state) or hold (commands) a topic onto the grid from its own stamps.

    The grid is filled block by block (:data:`_BLOCK` slots): each slot's value is
    the same expression of its two neighbouring samples as in one pass.
    """
    q.resampled = True
    keep = np.ones(len(times), bool)
    keep[1:] = times[1:] != times[:-1]
    q.duplicates = int(len(times) - keep.sum())
    if q.duplicates:
        first = (times[np.argmin(keep)] - grid.t0) / 1e9
        probs.add("duplicates", f"{topic}: {q.duplicates} duplicate samples (a repeated "
                                f"stamp), first at {first:.2f} s; kept the first of each")
        cols = {f: v[keep] for f, v in cols.items()}
        t = (times[keep] - grid.t0) / 1e9
    else:
        t = (times - grid.t0) / 1e9
    del keep
    ts = grid.ts
    d = np.diff(t)
    q.max_jitter_s = float(np.abs(d - ts).max()) if len(d) else None
    del d
    q.outside_grid = int(np.count_nonzero((t < -ts / 2) | (t > grid.end_s + ts / 2)))
    hold = topic in HELD_TOPICS
    last = len(t) - 1
    inside = np.zeros(grid.n, bool)
    silent = np.zeros(grid.n, bool)
    for f in cols:
        out[f] = np.full(grid.n, np.nan)
    for b in _blocks(grid.n):
        g = grid.t_s[b]
        j = np.searchsorted(t, g, side="right") - 1  # the sample at or before each slot
        ins = (j >= 0) & ((g <= t[-1]) if not hold else (g < t[-1] + ts))
        jj = np.clip(j, 0, max(last - 1, 0))
        if last >= 1:
            span = t[jj + 1] - t[jj]
            sil = ins & (j < last) & (span > GAP_PERIODS * ts) & (g != t[jj])
        else:
            span = np.ones_like(g)
            sil = np.zeros(len(g), bool)
        inside[b], silent[b] = ins, sil
        ok = ins & ~sil
        at_end = ok & (j == last)
        for f, v in cols.items():
            a = out[f][b]
            if hold or last < 1:
                a[ok] = v[np.clip(j[ok], 0, last)]
            else:
                w = (g - t[jj]) / np.where(span > 0, span, 1.0)
                va, vb = v[jj], v[jj + 1]
                a[ok] = (va + w * (vb - va))[ok]
                a[at_end] = v[last]
    first_slot = int(np.searchsorted(grid.t_s, t[0] - 1e-9))
    last_slot = int(np.flatnonzero(inside)[-1]) if inside.any() else first_slot - 1
    if last_slot >= first_slot:
        _gap_report(topic, silent[first_slot:last_slot + 1], first_slot, ts, q, probs)
    _coverage(topic, float(t[0]), float(t[-1]), grid.end_s, probs)


@native("exo_interp_short_gaps", None, [F64A, I64, F64A, I64, F64A, F64, F64A, BOOLA])
def _interp_short_gaps(tp: np.ndarray, m: int, g: np.ndarray, n: int, v: np.ndarray,
                       max_dt: float, out: np.ndarray, ok: np.ndarray) -> None:
    """``v`` (at sorted times ``tp[:m]``) onto the increasing grid ``g[:n]``, in ``out``.

    Linear between two samples at most ``max_dt`` apart, ``v[m-1]`` on the last
    sample's time, NaN elsewhere; ``ok`` says which slots have a value. The Python
    tier works a block of slots at a time.
    """
    tp, v = tp[:m], v[:m]
    for b in _blocks(n):
        t_s = g[b]
        a = out[b]
        a[:] = np.nan
        j = np.searchsorted(tp, t_s, side="right") - 1
        inside = (j >= 0) & (t_s <= tp[-1])
        at_last = inside & (j == m - 1)  # exactly on the last sample
        if m > 1:
            jj = np.clip(j, 0, m - 2)
            ta, tb = tp[jj], tp[jj + 1]
            dt = tb - ta
            good = inside & (dt <= max_dt)
            w = np.where(good, (t_s - ta) / np.where(dt > 0, dt, 1.0), 0.0)
            va, vb = v[jj], v[jj + 1]
            a[good] = (va + w * (vb - va))[good]
            good |= at_last
        else:
            good = at_last
        a[at_last] = v[-1]
        ok[b] = good


def _put_power(topic: str, times: np.ndarray, cols: dict[str, np.ndarray], rel_s: _RelTimes,
               grid: _Grid, q: TopicQuality, probs: Problems, out: dict[str, np.ndarray],
               scratch: _Scratch) -> dict[str, np.ndarray]:
    """``/exo/power`` onto the grid by interpolation over short gaps; returns its raw base.

    Consecutive samples at most :data:`POWER_MAX_INTERP_S` apart are interpolated
    (:func:`_interp_short_gaps`).
    """
    period_ns = 1e9 / TOPICS[topic].rate_hz
    base = int(times[0])
    slots = _nearest_slots(times, base, period_ns, scratch)
    kept = _slot_stats(topic, times, slots, period_ns, q, probs, grid.t0)
    del slots
    if kept is None:
        kept = np.arange(len(times))
    tp = rel_s[kept]
    vks = {f: v[kept] for f, v in cols.items()}
    n, ts = grid.n, grid.ts
    ok_all = np.zeros(n, bool)
    for f, vk in vks.items():
        out[f] = np.empty(n)
        _interp_short_gaps(tp, len(tp), grid.t_s, n, vk, POWER_MAX_INTERP_S + 1e-9, out[f],
                           ok_all)
    first_slot = int(np.searchsorted(grid.t_s, tp[0] - 1e-9))
    last_slot = int(np.searchsorted(grid.t_s, tp[-1] + 1e-9)) - 1
    if last_slot >= first_slot:
        _gap_report(topic, ~ok_all[first_slot:last_slot + 1], first_slot, ts, q, probs)
    q.outside_grid = int(np.count_nonzero((tp < -ts / 2) | (tp > grid.end_s + ts / 2)))
    _coverage(topic, float(tp[0]), float(tp[-1]), grid.end_s, probs)
    return {"t_s": tp, **vks}


def _ruled_out(topics: dict[str, TopicQuality], probs: Problems) -> tuple[list[str],
                                                                           dict[str, str]]:
    """Missing topics and the analyses they rule out (one warning)."""
    missing = [t for t in TOPICS if t not in topics]
    ruled_out: dict[str, str] = {}
    for analysis, alternatives in ANALYSIS_NEEDS.items():
        if any(all(t in topics for t in alt) for alt in alternatives):
            continue
        lacks = sorted({t for alt in alternatives for t in alt if t not in topics})
        ruled_out[analysis] = f"no {' and no '.join(lacks)}"
    if missing:
        detail = "; ".join(f"{a} ({r})" for a, r in ruled_out.items())
        probs.add("missing", f"topics missing: {', '.join(missing)}"
                             + (f"; ruled out: {detail}" if detail else ""))
    return missing, ruled_out


def truncation_message(res: Any, salvaged: int = 0) -> str | None:
    """The warning of a walk (:class:`~exolog.io.reader.WalkResult`) that stopped short."""
    if res.truncated_at is None:
        return None
    note = (f" (including {salvaged} messages from the partly written last chunk)"
            if salvaged else "")
    return (f"truncated at byte {res.truncated_at} of {res.size} (power cut while "
            "logging?); recovered {end_s} s" + note + ", the rest is lost")


def _align_topic(topic: str, acc: TopicSamples,
                 assembled: tuple[np.ndarray, dict[str, np.ndarray], int, int] | None,
                 timed: TopicQuality | None, grid: _Grid, scratch: _Scratch,
                 wrap_angle: bool | None, probs: Problems
                 ) -> tuple[TopicQuality, dict[str, np.ndarray], dict[str, np.ndarray] | None,
                            np.ndarray | None, int]:
    """One topic on the grid: ``(quality, signals by field, power_raw, joint stamps, bytes)``.

    ``power_raw`` is the ``/exo/power`` samples on their own base (else None), the stamps
    the ``/exo/joint`` stamp kept in each slot (else None), and ``bytes`` what the
    topic's decoded pieces held (freed when this returns). ``assembled``: the topic's
    samples already joined (the joint's, for the grid), else they are joined here;
    ``timed``: its timing already measured.
    """
    times, cols, ooo, back = assembled if assembled is not None else acc.assemble()
    q = TopicQuality(topic, count=len(times),
                     fields=sorted(acc.seen, key=TOPICS[topic].fields.index))
    q.out_of_order = ooo
    if ooo:
        probs.add("out_of_order", f"{topic}: log_time goes backwards {ooo} times, first "
                                  f"at {(back - grid.t0) / 1e9:.2f} s; sorted by time")
    if timed is not None:
        q.rate_hz, q.interval_s = timed.rate_hz, timed.interval_s
    else:
        _timing(times, q, scratch)
    rel_s = _RelTimes(times, grid.t0)
    q.first_s, q.last_s = float(rel_s[0]), float(rel_s[-1])
    q.duration_s = q.last_s - q.first_s
    for f in TOPICS[topic].required_fields:
        if f not in acc.seen:
            probs.add("field", f"{topic}: field {f} is absent from every message; "
                               f"{SIGNAL_NAMES[topic][f]} is not available")
    _unwrap_angle(topic, cols, rel_s, wrap_angle, probs)
    _check_values(topic, cols, rel_s, q, probs, acc)
    out: dict[str, np.ndarray] = {}
    power_raw = stamps = None
    if topic == "/exo/power":
        power_raw = _put_power(topic, times, cols, rel_s, grid, q, probs, out, scratch)
    else:
        slots = _on_slots(times, grid, q.interval_s.get("median"), scratch)
        is_joint = topic == "/exo/joint"
        if slots is not None:
            stamps = _put_on_slots(topic, times, cols, slots, grid, q, probs, out, is_joint)
        else:
            _resample(topic, times, cols, grid, q, probs, out)
            stamps = np.full(grid.n, -1, np.int64) if is_joint else None
    return q, out, power_raw, stamps, q.count * 8 * (1 + len(cols))


def align_topics(path: Path, samples: dict[str, TopicSamples], info: SessionInfo | None,
                 probs: Problems, *, strict: bool, session_count: int,
                 truncation: str | None, bytes_lost: int, size_bytes: int,
                 unknown_topics: list[str], wrap_angle: bool | None = None) -> SessionLog:
    """The grid, alignment and quality checks shared by every reader (module docstring).

    ``wrap_angle``: unwrap the joint angle (True), never (False), or when it is seen
    to wrap (None, :func:`wrap_jumps`).
    """
    joint = samples["/exo/joint"]
    assembled = {"/exo/joint": joint.assemble()}
    timed = {"/exo/joint": TopicQuality("/exo/joint")}  # the grid needs the joint's timing
    scratch = _Scratch()
    _timing(assembled["/exo/joint"][0], timed["/exo/joint"], scratch)
    grid = _grid(path, assembled["/exo/joint"][0],
                 timed["/exo/joint"].interval_s.get("median"), info, probs)
    if truncation is not None:
        probs.items.insert(0, ("truncated", truncation.replace("{end_s}",
                                                               f"{grid.end_s:.1f}")))
    signals: dict[str, np.ndarray] = {}
    topics: dict[str, TopicQuality] = {}
    power_raw: dict[str, np.ndarray] | None = None
    joint_stamp_ns: np.ndarray | None = None
    if session_count:
        topics["/exo/session"] = TopicQuality("/exo/session", count=session_count)
    for topic in TOPICS:
        acc = samples.get(topic)
        if acc is None:
            continue
        # a function per topic: its decoded pieces are freed when it returns
        q, out, raw, stamps, held = _align_topic(
            topic, acc, assembled.pop(topic, None), timed.get(topic), grid, scratch,
            wrap_angle, probs)
        topics[topic] = q
        for f, v in out.items():
            signals[SIGNAL_NAMES[topic][f]] = v
        if topic == "/exo/power":
            power_raw = raw
        elif topic == "/exo/joint":
            joint_stamp_ns = stamps
        del out
        if held >= _TRIM_BYTES:
            trim()  # give their pages back
    missing, ruled_out = _ruled_out(topics, probs)
    if strict:
        probs.raise_strict()
    return SessionLog(
        path=path, info=info, start_ns=grid.t0, sample_time_s=grid.ts, t_s=grid.t_s,
        signals=signals, valid=ValidMasks(signals),
        power_raw=power_raw, topics=topics, missing_topics=missing, ruled_out=ruled_out,
        warnings=probs.lines(), truncated=truncation is not None, bytes_lost=bytes_lost,
        size_bytes=size_bytes, unknown_topics=unknown_topics, joint_stamp_ns=joint_stamp_ns,
    )


def session_from_topics(
    path: str | Path,
    info: SessionInfo | None,
    topics: dict[str, tuple[np.ndarray, dict[str, np.ndarray]]],
    *,
    strict: bool = False,
    problems: list[tuple[str, str]] | tuple[tuple[str, str], ...] = (),
    truncation: str | None = None,
    bytes_lost: int = 0,
    size_bytes: int = 0,
    unknown_topics: list[str] | tuple[str, ...] = (),
    wrap_angle: bool | None = None,
) -> SessionLog:
    """Build a :class:`SessionLog` from already-decoded per-topic arrays.

    The readers of other loggers' files (ROS 2 bags, TDMS, CSV; see
    :mod:`exolog.io.ros2`, :mod:`exolog.io.tdms`, :mod:`exolog.io.text`) call this so
    that their data go through exactly the alignment and quality checks of v1 logs.

    Parameters
    ----------
    path
        The source file (named in warnings and errors).
    info
        The session facts; None behaves as a log without ``/exo/session`` (sample
        time from the joint stamps, defaults apply).
    topics
        Per v1 topic (keys of :data:`~exolog.io.logformat.TOPICS`, not ``/exo/session``):
        ``(log_time_ns, {v1 field: values})``, stamps int64 in file order (they are
        sorted here and the reversals counted), values float (NaN = no value).
    strict
        As in :func:`exolog.io.v1.read_log`.
    problems
        File-level problems found while decoding, ``(kind, message)``; kinds
        ``"truncated"`` (which ``strict`` makes an error) or any other (warning only).
    truncation
        A truncation message, or None; ``{end_s}`` in it is replaced by the recovered
        duration in s.
    bytes_lost, size_bytes, unknown_topics
        Copied into the result.
    wrap_angle
        As in :func:`align_topics` (a mapping's ``wrap`` on ``angle_rad``).

    Returns
    -------
    SessionLog
    """
    path = Path(path)
    probs = Problems(path)
    for kind, message in problems:
        probs.add(kind, message)
    accs: dict[str, TopicSamples] = {}
    for topic, (times, cols) in topics.items():
        if topic not in TOPICS or topic == "/exo/session":
            raise ValueError(f"{topic!r} is not a data topic of log format v1")
        bad = set(cols) - set(TOPICS[topic].fields)
        if bad:
            raise ValueError(f"{topic} has no field(s) {', '.join(sorted(bad))}")
        t = np.asarray(times, dtype=np.int64)
        if not len(t):
            continue
        n = len(t)
        full = {f: (np.array(cols[f], dtype=np.float64) if f in cols else np.full(n, np.nan))
                for f in TOPICS[topic].fields}
        accs[topic] = TopicSamples(topic)
        accs[topic].add((0, 0), t, full, present=set(cols))
    if "/exo/joint" not in accs:
        raise LogContentError("no joint angle samples (/exo/joint): nothing to analyse; "
                              "map angle_rad to the elbow's angle", path)
    if info is not None and not (info.sample_time_s > 0 and math.isfinite(info.sample_time_s)):
        raise ConfigError(f"sample_time_s = {info.sample_time_s} is not a positive time; "
                          "fix the session facts", path)
    return align_topics(path, accs, info, probs, strict=strict,
                  session_count=0 if info is None else 1, truncation=truncation,
                  bytes_lost=bytes_lost, size_bytes=size_bytes,
                  unknown_topics=list(unknown_topics), wrap_angle=wrap_angle)


