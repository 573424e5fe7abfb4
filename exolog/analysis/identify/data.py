"""Data preparation: one log turned into filtered signals, regressors and gate timing.

Everything the two methods need from a log is computed here once: the runs of
valid samples, IDIM's filtered angle and its derivatives, the filtered regressor
columns (parallel filtering, see :mod:`exolog.analysis.identify`), the McKibben
force's travel terms, and the M1 gate schedule DIDIM switches on. Which actuators
the session has is decided here too: a muscle without pressures, or whose pressure
never leaves zero, and a motor without a command are "not in this session".
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import partial
from typing import Callable

import numpy as np

from ...errors import LogContentError
from ...filters import cutoff_Hz, lowpass_sos, sosfiltfilt
from ...io import SessionLog
from ...dynamics.params import ModelParams
from ...dynamics.plant import muscle_geometry
from ..blas import in_threads
from .names import (GATE_CUTOFF_HZ, IDIM_BANDWIDTH_FACTOR, IDIM_BLOCK_S, IDIM_CUTOFF_HZ,
                    IDIM_CUTOFF_MIN_HZ, MIN_ACTIVE_S, MIN_DIRECTION_S, MIN_MOTION_RAD, MIN_PRESSURE_BAR,
                    CUTOFF_REFERENCE_TS_S, MIN_SPEED_RAD_S, SIGN_SMOOTH_RAD_S,
                    SIGN_SMOOTH_SPEED_FRACTION, SPLIT_THREADS,
                    edge_ticks)

#: Columns of :attr:`PreparedLog.columns`: one per linear parameter, then each muscle's
#: column times its travel and times the travel squared (the McKibben force's terms).
(COL_J, COL_B, COL_FC, COL_K1, COL_K2, COL_KM, COL_G, COL_TAU0,
 COL_M1_X, COL_M1_XX, COL_M2_X, COL_M2_XX) = range(12)
N_COLUMNS = 12
#: The aligned signals identification reads (a caller holding nothing else of a long
#: log may drop the rest: :meth:`exolog.io.SessionLog.keeping`).
SIGNALS_READ = ("angle_rad", "p1_bar", "p2_bar", "u1_N", "u2_N", "u3_Nm")


@dataclass
class Actuators:
    """Which actuators a session has, and why one is absent."""

    muscle1: bool
    muscle2: bool
    motor: bool
    muscle_commands: bool
    absent: dict[str, str]

    @property
    def muscles(self) -> bool:
        return self.muscle1 or self.muscle2

    def to_dict(self) -> dict[str, object]:
        return {"muscle1": self.muscle1, "muscle2": self.muscle2, "motor": self.motor,
                "absent": dict(self.absent)}


@dataclass
class PreparedLog:
    """One log, ready for IDIM and DIDIM."""

    path: str
    p: ModelParams
    n: int
    n_train: int
    edge: int
    theta: np.ndarray
    p1: np.ndarray
    p2: np.ndarray
    u1: np.ndarray
    u2: np.ndarray
    u3: np.ndarray
    actuators: Actuators
    usable: np.ndarray      # inside a valid run, ``edge`` ticks from its ends
    theta_f: np.ndarray     # IDIM-filtered angle (NaN off runs)
    theta_gate: np.ndarray  # lightly filtered angle the gates switch on
    columns: np.ndarray     # (n, 12) IDIM regressors, filtered (see N_COLUMNS)
    gate_start: np.ndarray  # DIDIM's M1 gate schedule (see gate_schedule)
    cross_frac: np.ndarray
    dJ: float               # J of this log minus J of the first log (known masses)
    dG: float
    G_session: float
    idim_cutoff_Hz: float   # the IDIM filter's cut-off for this log (idim_cutoff_Hz)
    #: Per-tick arrays derived once and shared by every user (DIDIM's valve drive).
    derived: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def ts(self) -> float:
        return self.p.sample_time_s

    # The filtered angle's derivatives are the first two regressor columns (negated,
    # exactly): made from them when asked for, not held twice (46 MB for 8 h).
    @property
    def omega_f(self) -> np.ndarray:
        """IDIM-filtered angular speed (NaN off runs)."""
        return -self.columns[:, COL_B]

    @property
    def acc_f(self) -> np.ndarray:
        """IDIM-filtered angular acceleration (NaN off runs)."""
        return -self.columns[:, COL_J]

    @property
    def idim_block_ticks(self) -> int:
        return max(1, int(round(IDIM_BLOCK_S / self.ts)))


def runs(ok: np.ndarray) -> list[tuple[int, int]]:
    """``[start, stop)`` of each run of True in ``ok``."""
    d = np.diff(np.r_[0, ok.astype(np.int8), 0])
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def gate_weights(gate_start: np.ndarray, cross_frac: np.ndarray) -> np.ndarray:
    """M1 gate as IDIM sees it: its mean over each sample's triangular window.

    The second difference of the angle at ``t_k`` weighs the torque over
    ``[t_k - ts, t_k + ts]`` with a triangle; a gate that flips at ``tc`` inside that
    window (timed by :func:`gate_schedule`) counts with the triangle's share past it.
    """
    g = gate_start.astype(np.float64).copy()
    n = len(g)
    for kk in np.flatnonzero(cross_frac >= 0):
        tc = kk + cross_frac[kk]
        old = gate_start[kk]
        for k in (kk, kk + 1):
            if k >= n:
                continue
            x = tc - k  # in (-1, 1)
            beyond = (1.0 - x) ** 2 / 2.0 if x >= 0 else 1.0 - (1.0 + x) ** 2 / 2.0
            g[k] = old * (1.0 - beyond) + (1.0 - old) * beyond
    return g


def _spline_pieces() -> np.ndarray:
    """``(3, 4, 8)``: the cubic coefficients (``t^0..t^3``) of the not-a-knot spline
    through eight samples at ``-3..4`` on its pieces ``[-1, 0]``, ``[0, 1]``, ``[1, 2]``,
    as linear maps of the samples (the grid is fixed, so the spline is linear in them).

    Second derivatives ``M``: ``M[i-1] + 4 M[i] + M[i+1] = 6 (y[i-1] - 2 y[i] + y[i+1])``
    inside, ``M[0] - 2 M[1] + M[2] = 0`` and the same at the other end (not-a-knot:
    one cubic over the first two and the last two intervals), as
    ``scipy.interpolate.CubicSpline``'s default.
    """
    A = np.zeros((8, 8))
    D = np.zeros((8, 8))
    A[0, :3] = A[7, 5:] = (1.0, -2.0, 1.0)
    for i in range(1, 7):
        A[i, i - 1:i + 2] = (1.0, 4.0, 1.0)
        D[i, i - 1:i + 2] = (6.0, -12.0, 6.0)
    K = np.linalg.solve(A, D)  # M = K y
    E = np.eye(8)
    out = np.empty((3, 4, 8))
    for n, i in enumerate((2, 3, 4)):
        out[n] = (E[i], E[i + 1] - E[i] - (2.0 * K[i] + K[i + 1]) / 6.0, K[i] / 2.0,
                  (K[i + 1] - K[i]) / 6.0)
    return out


def crossing_times(y: np.ndarray) -> np.ndarray:
    """Where a cubic spline through each row of ``y`` (samples at ticks ``-3..4``) is
    zero: the root in ``[-1, 2)`` nearest ``0.5``, in ticks (NaN: none).

    The not-a-knot spline of :func:`_spline_pieces`, each piece's real roots in
    ``[0, 1]`` found as the eigenvalues of its companion matrix, all crossings at once.
    """
    c = np.einsum("pkj,nj->npk", _spline_pieces(), y)  # (n, 3 pieces, 4 coefficients)
    n = len(y)
    best = np.full(n, np.nan)
    for piece, lo in enumerate((-1.0, 0.0, 1.0)):
        cp = c[:, piece]
        cubic = np.abs(cp[:, 3]) > 1e-12 * np.abs(cp).max(axis=1)
        roots = np.full((n, 3), np.nan + 0j)
        if cubic.any():
            m = cp[cubic, :3] / cp[cubic, 3:4]
            comp = np.zeros((len(m), 3, 3))
            comp[:, 1, 0] = comp[:, 2, 1] = 1.0
            comp[:, :, 2] = -m
            roots[cubic] = np.linalg.eigvals(comp)
        for i in np.flatnonzero(~cubic):  # a piece of lower degree: rare
            r = np.roots(cp[i, ::-1]) if np.any(cp[i, 1:]) else np.zeros(0)
            roots[i, :len(r)] = r
        real = np.abs(roots.imag) <= 1e-9 * np.maximum(1.0, np.abs(roots.real))
        t = np.where(real, roots.real, np.nan)
        t = np.where((t >= -1e-12) & (t <= 1.0 + 1e-12), np.clip(t, 0.0, 1.0) + lo, np.nan)
        t[t >= 2.0] = np.nan
        for col in range(3):
            better = np.isfinite(t[:, col]) & ~(np.abs(best - 0.5) <= np.abs(t[:, col] - 0.5))
            best[better] = t[better, col]
    return best


def gate_schedule(theta: np.ndarray, theta_gate: np.ndarray, theta0: float
                  ) -> tuple[np.ndarray, np.ndarray]:
    """M1 gate at each tick's start and the fraction of the tick where it flips.

    A crossing of ``theta0`` is found on the lightly filtered angle, then timed on
    the raw samples around it (eight) by the root of a cubic spline through them
    (:func:`crossing_times`): on simulated data it times a crossing to 0.2 ms rms,
    against 0.7 ms for a straight line between two samples (a light arm's speed moves
    by 0.01 rad/s for each 0.1 ms a 12 N·m gate jump is mistimed).
    """
    n = len(theta)
    tg = np.where(np.isfinite(theta_gate), theta_gate, theta0 + 1.0)
    above = tg >= theta0
    gate_start = above.astype(np.float64)
    frac = np.full(n, -1.0)
    ks = np.flatnonzero(above[1:] != above[:-1])
    tcs = ks + 0.5
    inner = (ks >= 3) & (ks + 5 <= n)
    if inner.any():
        win = theta[ks[inner, None] + np.arange(-3, 5)] - theta0
        ok = np.all(np.isfinite(win), axis=1)
        t = np.full(len(win), np.nan)
        if ok.any():
            t[ok] = crossing_times(win[ok])
        idx = np.flatnonzero(inner)[np.isfinite(t)]
        tcs[idx] = ks[idx] + t[np.isfinite(t)]
    for k, tc in zip(ks, tcs):
        kk = int(math.floor(tc))
        old = gate_start[k]
        for j in range(max(int(k) - 1, 0), min(int(k) + 3, n)):
            gate_start[j] = old if j <= tc else 1.0 - old
        if 0 <= kk < n:
            frac[kk] = tc - kk
    return gate_start, frac


def idim_cutoff_Hz(theta: np.ndarray, runs: list[tuple[int, int]], ts: float) -> float:
    """IDIM's low-pass cut-off for this log's motion.

    The acceleration is a regressor measured with noise (the encoder's quantisation,
    differentiated twice), and least squares shrinks the inertia in proportion to
    the noise it lets through (errors in variables): with a fixed 10 Hz cut-off the
    slow 5 kg lifts came out 4 % light. The cut-off is set to five times the
    frequency below which 90 % of the speed's power lies (0.6 Hz on a lift, about
    3 Hz on an excitation run), kept within 3–10 Hz on 10 ms logs. A faster log
    spreads the encoder's noise over a wider band, so the same noise in the
    acceleration allows bounds higher by ``(10 ms / ts)^(1/5)`` (4.8–16 Hz at 1 kHz):
    the EMPS axis at 1 kHz, whose accelerations change sharply, had its inertia 1.2 %
    light at 3 Hz and 0.8 % at 4.8 Hz.
    """
    power = None
    grid = np.linspace(0.0, 0.5 / ts, 4096)
    for a, b in runs:
        if b - a < 16:
            continue
        v = np.diff(theta[a:b])
        spec = np.abs(np.fft.rfft(v - v.mean())) ** 2
        f = np.fft.rfftfreq(len(v), ts)
        # Runs differ in length: add their power on one frequency grid.
        part = np.interp(grid, f, np.cumsum(spec))
        power = part if power is None else power + part
    rate = max(1.0, CUTOFF_REFERENCE_TS_S / ts) ** 0.2  # faster logs: see names.py
    if power is None or power[-1] <= 0:
        return IDIM_CUTOFF_HZ * rate
    f90 = float(grid[np.searchsorted(power / power[-1], 0.9)])
    return float(np.clip(IDIM_BANDWIDTH_FACTOR * f90, IDIM_CUTOFF_MIN_HZ * rate,
                         IDIM_CUTOFF_HZ * rate))


def sign_width(theta_gate: np.ndarray, runs: list[tuple[int, int]], ts: float) -> float:
    """Width of IDIM's ``tanh`` sign of the speed: :data:`SIGN_SMOOTH_RAD_S`, or a
    hundredth of the motion's RMS speed if that is smaller (a slow axis in m/s)."""
    ss, n = 0.0, 0
    for a, b in runs:
        if b - a > 2:
            v = np.diff(theta_gate[a:b]) / ts
            ss += float(np.sum(v * v))
            n += len(v)
    rms = math.sqrt(ss / n) if n else 0.0
    width = SIGN_SMOOTH_SPEED_FRACTION * rms
    return SIGN_SMOOTH_RAD_S if not width > 0 else min(SIGN_SMOOTH_RAD_S, width)


def _signal(log: SessionLog, name: str, n: int) -> np.ndarray:
    """Signal ``name``, which the actuators found (:func:`session_actuators`) say
    the log has."""
    return np.asarray(log.signals[name], dtype=np.float64)


def session_actuators(log: SessionLog, need_commands: bool) -> Actuators:
    """The actuators ``log`` recorded (see the module docstring).

    A session without ``/exo/command`` has no motor (a muscles-only session, the
    motor unpowered): the muscles' pressures and the motion identify the rest.
    Raises :class:`LogContentError` when the log has no actuator at all.
    """
    path = str(log.path)
    absent: dict[str, str] = {}
    motor = log.has("u3_Nm")
    if not motor:
        absent["motor"] = ("no /exo/command topic: no motor in this session (muscles only; "
                           "if the motor was powered, its torque is missing from the model)"
                           if "/exo/command" in log.missing_topics
                           else "no motor command (u3_Nm) in this session")
    muscles = []
    for i in (1, 2):
        pn = f"p{i}_bar"
        if not log.has(pn):
            why = ("no /exo/muscles topic" if "/exo/muscles" in log.missing_topics
                   else f"no {pn} field")
            absent[f"muscle{i}"] = f"{why}: muscle {i} is not in this session"
            muscles.append(False)
            continue
        pr = np.asarray(log.signals[pn], dtype=np.float64)
        fin = pr[np.isfinite(pr)]
        if fin.size == 0 or float(np.max(np.abs(fin))) < MIN_PRESSURE_BAR:
            absent[f"muscle{i}"] = (f"its pressure stays below {MIN_PRESSURE_BAR} bar: "
                                    f"muscle {i} is not in this session (vented or absent)")
            muscles.append(False)
        else:
            muscles.append(True)
    cmds = log.has("u1_N") and log.has("u2_N")
    if not (motor or any(muscles)):
        raise LogContentError(
            "no actuator in this session: no motor command and no muscle pressure above "
            f"{MIN_PRESSURE_BAR} bar; identification needs the motor or the muscles to move "
            "the joint (check the pressure sensors or the mapping)", path)
    return Actuators(muscles[0], muscles[1], motor, cmds, absent)


def prepare_log(log: SessionLog, base: ModelParams, ref: ModelParams | None,
                validate: float, need_commands: bool) -> PreparedLog:
    """Filter, differentiate and build the regressors of one log.

    ``ref`` is the first log's model (``None`` for the first log itself): inertia and
    gravity moment of log ``i`` are the first log's plus the known difference of the
    loads (:attr:`PreparedLog.dJ`, :attr:`PreparedLog.dG`).
    """
    path = str(log.path)
    log.require("angle_rad", analysis="identification")
    act = session_actuators(log, need_commands)
    p = base
    ts = p.sample_time_s
    edge = edge_ticks(ts)
    theta = np.asarray(log.signals["angle_rad"], dtype=np.float64)
    n = len(theta)
    zero = np.zeros(n)
    # An absent actuator contributes nothing: zeros, not NaN, so its samples count.
    p1 = _signal(log, "p1_bar", n) if act.muscle1 else zero
    p2 = _signal(log, "p2_bar", n) if act.muscle2 else zero
    u1 = _signal(log, "u1_N", n) if act.muscle1 and act.muscle_commands else zero
    u2 = _signal(log, "u2_N", n) if act.muscle2 and act.muscle_commands else zero
    u3 = _signal(log, "u3_Nm", n) if act.motor else zero
    ok = np.isfinite(theta) & np.isfinite(p1) & np.isfinite(p2) & np.isfinite(u1) \
        & np.isfinite(u2) & np.isfinite(u3)
    min_run = 2 * edge + int(1.0 / ts)
    valid_runs = [(a, b) for a, b in runs(ok) if b - a >= min_run]
    # No fixed duration: a short run is used, and the parameters' std say what it
    # supports (core._short_run_warnings). Only a run too short to filter is refused.
    if not valid_runs:
        longest = max((b - a for a, b in runs(ok)), default=0) * ts
        raise LogContentError(
            f"no run of usable samples (angle, pressures and commands all present) of at "
            f"least {min_run * ts:.1f} s (the longest is {longest:.1f} s): identification "
            "drops the filter's edges at each end; record a longer session", path)
    span = float(np.nanmax(theta[ok]) - np.nanmin(theta[ok]))
    if span < MIN_MOTION_RAD:
        raise LogContentError(
            f"no motion: the angle spans {math.degrees(span):.2f}°; identification needs the "
            "joint to move (an excitation run: `exolog simulate excitation` shows one)", path)
    usable = np.zeros(n, dtype=bool)
    theta_f = np.full(n, np.nan)
    cols = np.full((n, N_COLUMNS), np.nan)
    theta_gate = np.full(n, np.nan)
    cutoff, sos = _filter_angle(theta, valid_runs, ts, theta_f, theta_gate)
    if p.joint_geometry == "pulley":
        # no gate: both muscles act at every angle (muscle_geometry), nothing switches
        gate_start, cross_frac = np.ones(n), np.full(n, -1.0)
    else:
        gate_start, cross_frac = gate_schedule(theta, theta_gate, p.theta0_rad)
    width = sign_width(theta_gate, valid_runs, ts)
    for a, b in valid_runs:
        _run_columns(p, sos, width, theta[a:b], theta_gate[a:b],
                     gate_weights(gate_start[a:b], cross_frac[a:b]), p1[a:b], p2[a:b], u3[a:b],
                     cols[a:b], theta_f[a:b], act)
        usable[a + edge:b - edge] = True
    n_train = int(round(n * (1.0 - validate)))
    dJ, dG = _load_differences(p, ref)
    return PreparedLog(path, p, n, n_train, edge, theta, p1, p2, u1, u2, u3, act, usable,
                       theta_f, theta_gate, cols, gate_start,
                       cross_frac, dJ, dG, p.gravity_torque_max_Nm, cutoff_Hz(cutoff, ts))


def _filter_angle(theta: np.ndarray, valid_runs: list[tuple[int, int]], ts: float,
                  theta_f: np.ndarray, theta_gate: np.ndarray) -> tuple[float, np.ndarray]:
    """IDIM's filtered angle into ``theta_f`` and the gates' into ``theta_gate``, on
    each run; returns IDIM's cut-off (:func:`idim_cutoff_Hz`) and its filter.

    The two are independent: the gates' filter runs on a second thread while this
    one finds IDIM's cut-off and filters with it (the kernels release the GIL).
    """
    def idim() -> tuple[float, np.ndarray]:
        cutoff = idim_cutoff_Hz(theta, valid_runs, ts)
        sos = lowpass_sos(4, cutoff, ts)
        for a, b in valid_runs:
            theta_f[a:b] = sosfiltfilt(sos, theta[a:b])
        return cutoff, sos

    def gate() -> None:
        sos_g = lowpass_sos(2, GATE_CUTOFF_HZ, ts)
        for a, b in valid_runs:
            theta_gate[a:b] = sosfiltfilt(sos_g, theta[a:b])

    found, _ = in_threads([idim, gate], SPLIT_THREADS)
    assert found is not None  # idim's result: gate returns None
    return found


def _unfiltered_columns(act: Actuators, g1: np.ndarray, g2: np.ndarray | None = None
                        ) -> set[int]:
    """Columns 2 and on that are zeros or a constant on a run, so are not filtered: the
    offset's, an absent actuator's (its signal is zeros), and a muscle's whose gate
    ``g1`` (M1's; M2's is ``g2``, on a lever ``1 - g1``) stays shut over the run (each
    such column is zeros, each of its sign, NaN nowhere on a valid run)."""
    out = {COL_TAU0}
    if not act.muscle1 or not np.any(g1 != 0.0):
        out |= {COL_K1, COL_M1_X, COL_M1_XX}
    if not act.muscle2 or not (np.any(g1 != 1.0) if g2 is None else np.any(g2 != 0.0)):
        out |= {COL_K2, COL_M2_X, COL_M2_XX}
    if not act.motor:
        out.add(COL_KM)
    return out


def _with_ends(inner: Callable[[int, int], np.ndarray], n: int, a: int, b: int
               ) -> np.ndarray:
    """Rows ``a:b`` of a central difference over ``n`` rows, ``inner(lo, hi)`` on the
    rows ``lo:hi`` that have both neighbours; an end row takes its neighbour's value."""
    lo, hi = max(a, 1), min(b, n - 1)
    parts = [inner(1, 2)] if a == 0 else []
    if hi > lo:
        parts.append(inner(lo, hi))
    if b == n:
        parts.append(inner(n - 2, n - 1))
    return np.concatenate(parts)


def _filtered(sos: np.ndarray, j: int, x: np.ndarray) -> np.ndarray:
    """Column ``j`` made as ``x``, filtered if it carries something (see _run_columns)."""
    return sosfiltfilt(sos, x) if j != COL_TAU0 and np.any(x != 0.0) else x


#: A column for :func:`_store_columns`: the whole run's values, or the values of rows
#: ``a:b`` made when they are stored.
Column = np.ndarray | Callable[[int, int], np.ndarray]


def _run_columns(p: ModelParams, sos: np.ndarray, width: float, th: np.ndarray,
                 tg: np.ndarray,
                 g1: np.ndarray, p1: np.ndarray, p2: np.ndarray, u3: np.ndarray,
                 out: np.ndarray, tf: np.ndarray, act: Actuators) -> None:
    """IDIM columns of one run of valid samples into ``out``, all through the same filter.

    ``tf`` is the filtered angle (:func:`_filter_angle`). The columns to filter are
    made and filtered two at a time, the two filters on two threads, and stored
    together: an 8 h run holds two raw columns at a time, not twelve (and their
    filtered copies), which is what keeps identification of a long log under 1 GB.
    The others (the angle's two derivatives and the columns that need no filter on
    this run, :func:`_unfiltered_columns`) are made block by block as the first pair is
    stored: no log-long array, and no pass of their own over ``out`` (each costs as
    much as storing two columns). The motor command is used as recorded (no
    clipping to a limit the data may not share; :func:`command_limits_warnings`
    reports commands beyond the limits).
    """
    ts = p.sample_time_s
    n = len(tf)
    # The moment arms by the joint's geometry (muscle_geometry): a lever's arms, sin(theta)
    # and IDIM's M1 gate weights ``g1`` (M2's is their complement), a pulley's
    # constant radii with both muscles acting everywhere.
    pulley = p.joint_geometry == "pulley"
    arm1, arm2, s, *_ = muscle_geometry(p.as_vector(), tg)
    s = np.broadcast_to(s, (n,))
    g2 = np.ones(n) if pulley else 1.0 - g1

    # Each column's values on rows a:b, elementwise, so a block's are the whole run's.
    def m1(a: int, b: int) -> np.ndarray:
        return arm1 * s[a:b] * g1[a:b] * p1[a:b]

    def m2(a: int, b: int) -> np.ndarray:
        return -arm2 * s[a:b] * g2[a:b] * p2[a:b]

    # Travel that shortens each muscle (0 at theta0): M1 shortens as the elbow flexes
    # above theta0, M2 as it extends below it. On a lever each muscle works only on
    # its side of theta0; on a pulley both work everywhere, the other side's travel
    # negative (the muscle longer than at theta0).
    lo = -np.inf if pulley else 0.0

    def x1(a: int, b: int) -> np.ndarray:
        return np.maximum(tg[a:b] - p.theta0_rad, lo)

    def x2(a: int, b: int) -> np.ndarray:
        return np.maximum(p.theta0_rad - tg[a:b], lo)

    def zoh(a: int, b: int) -> np.ndarray:  # ZOH: the two ticks around t_k
        return 0.5 * (u3[a:b] + (u3[a - 1:b - 1] if a > 0 else np.r_[u3[0], u3[:b - 1]]))

    # The filtered angle's derivatives, negated, on the rows lo:hi inside the run.
    def acc(lo: int, hi: int) -> np.ndarray:
        return -((tf[lo + 1:hi + 1] - 2 * tf[lo:hi] + tf[lo - 1:hi - 1]) / ts**2)

    def speed(lo: int, hi: int) -> np.ndarray:
        return -((tf[lo + 1:hi + 1] - tf[lo - 1:hi - 1]) / (2 * ts))

    make = {  # columns 2 and on; 0 and 1 are the filtered angle's derivatives
        # (the friction column's gradient is the whole run's: never made by blocks)
        COL_FC: lambda a, b: -np.tanh(np.gradient(tg, ts) / width),
        COL_K1: m1, COL_K2: m2, COL_KM: zoh,
        COL_G: lambda a, b: p.gravity_sign * np.sin(th[a:b]),
        COL_TAU0: lambda a, b: np.full(b - a, -1.0),
        COL_M1_X: lambda a, b: m1(a, b) * x1(a, b),
        COL_M1_XX: lambda a, b: m1(a, b) * x1(a, b)**2,
        COL_M2_X: lambda a, b: m2(a, b) * x2(a, b),
        COL_M2_XX: lambda a, b: m2(a, b) * x2(a, b)**2,
    }
    cheap: list[tuple[int, Column]] = [(COL_J, partial(_with_ends, acc, n)),
                                       (COL_B, partial(_with_ends, speed, n))]
    unfiltered = _unfiltered_columns(act, g1, g2) if pulley else _unfiltered_columns(act, g1)
    cheap += [(j, make[j]) for j in sorted(unfiltered)]
    # Filter only the columns that carry something: the offset's constant passes the
    # filter unchanged, and an absent actuator's columns are zeros (half the work on a
    # motor-only axis); one that turns out zeros here is stored as made. Both columns
    # of a pair are made before either is filtered: two raw columns and two filter
    # buffers at once, as many as one after the other held.
    rest = [j for j in range(COL_FC, N_COLUMNS) if j not in unfiltered]
    for k in range(0, max(len(rest), 1), 2):
        pair = rest[k:k + 2]
        made = [make[j](0, n) for j in pair]
        done = in_threads([partial(_filtered, sos, j, x) for j, x in zip(pair, made)],
                          SPLIT_THREADS)
        del made
        _store_columns(out, list(zip(pair, done)) + (cheap if k == 0 else []))
        del done


#: Rows :func:`_store_columns` writes at a time (a block's rows stay in cache).
_STORE_ROWS = 16384


def _store_columns(out: np.ndarray, cols: list[tuple[int, Column]]) -> None:
    """``out[:, j] = c`` for each ``(j, c)``, block of rows by block of rows.

    A column of the ``(n, 12)`` regressors is strided: storing one moves every cache
    line of the array, so storing several together over the same rows divides that
    traffic (about 5 ms a pass for the hour). A callable ``c`` gives rows ``a:b`` as
    ``c(a, b)``. The two halves of the rows are stored on two threads (numpy's
    copies release the GIL).
    """
    n = len(out)

    def rows(lo: int, hi: int) -> None:
        for a in range(lo, hi, _STORE_ROWS):
            b = min(a + _STORE_ROWS, hi)
            for j, c in cols:
                out[a:b, j] = c[a:b] if isinstance(c, np.ndarray) else c(a, b)

    blocks = -(-n // _STORE_ROWS)
    mid = min(n, (blocks + 1) // 2 * _STORE_ROWS)
    in_threads([partial(rows, 0, mid), partial(rows, mid, n)] if mid < n
               else [partial(rows, 0, n)], SPLIT_THREADS)


def _load_differences(p: ModelParams, ref: ModelParams | None) -> tuple[float, float]:
    """Known inertia and gravity moment of this log's load minus the first log's."""
    if ref is None:
        return 0.0, 0.0
    J0 = p.forearm_mass_kg * p.forearm_com_m**2 + p.load_kg * p.load_arm_m**2
    G0 = (p.load_kg * p.load_arm_m + p.forearm_mass_kg * p.forearm_com_m) * p.gravity_m_s2
    dJ = J0 - (ref.forearm_mass_kg * ref.forearm_com_m**2 + ref.load_kg * ref.load_arm_m**2)
    dG = G0 - (ref.load_kg * ref.load_arm_m
               + ref.forearm_mass_kg * ref.forearm_com_m) * ref.gravity_m_s2
    return dJ, dG


def train_mask(L: PreparedLog, part: str) -> np.ndarray:
    """Usable samples of the training part (``"train"``) or the held-out part."""
    m = L.usable.copy()
    if part == "train":
        m[L.n_train:] = False
    else:
        m[:L.n_train + L.edge] = False
    return m


def excitation_reasons(logs: list[PreparedLog]) -> dict[str, str]:
    """Parameters the training data do not excite, with the reason.

    A muscle or the motor that is not in every session is "not in this session"; a
    muscle that is, but never worked with its gate open, is not identifiable.
    """
    ts = logs[0].ts
    need = MIN_ACTIVE_S / ts
    gate1 = gate2 = act1 = act2 = up = down = 0
    pulley = False
    th0s = set()
    out: dict[str, str] = {}
    vented: dict[str, str] = {}
    for name, key in (("muscle1_gain_N_per_bar", "muscle1"),
                      ("muscle2_gain_N_per_bar", "muscle2"), ("motor_gain", "motor")):
        missing = [L for L in logs if key in L.actuators.absent]
        if len(missing) == len(logs):
            why = logs[0].actuators.absent[key]
            # Logged but never above zero: said after the gate check below, which
            # explains more (a muscle whose gate never opened has nothing to do).
            (vented if "stays below" in why else out)[name] = why
    if all(not L.actuators.muscles for L in logs):
        why = "the muscles are not in this session"
        out["pressure_time_constant_s"] = why
        out["valve_dead_time_s"] = why
        for n in ("muscle_beta", "muscle_contraction_per_rad", "muscle_precontraction"):
            out[n] = why
    for L in logs:
        m = train_mask(L, "train")
        tg = L.theta_gate[m]
        th0 = L.p.theta0_rad
        th0s.add(round(math.degrees(th0), 2))
        g1 = tg >= th0
        g2 = ~g1
        if L.p.joint_geometry == "pulley":  # no gate: both muscles act at every angle
            g1 = g2 = np.ones(len(tg), dtype=bool)
            pulley = True
        gate1 += int(g1.sum())
        gate2 += int(g2.sum())
        act1 += int((g1 & (L.p1[m] > MIN_PRESSURE_BAR)).sum())
        act2 += int((g2 & (L.p2[m] > MIN_PRESSURE_BAR)).sum())
        om = L.omega_f[m]
        up += int((om > MIN_SPEED_RAD_S).sum())
        down += int((om < -MIN_SPEED_RAD_S).sum())
    th0txt = "/".join(f"{t:g}°" for t in sorted(th0s))
    for k, name, gate, act, side in ((1, "muscle1_gain_N_per_bar", gate1, act1, "below"),
                                     (2, "muscle2_gain_N_per_bar", gate2, act2, "above")):
        if name in out:
            continue
        if gate < need:
            out[name] = (f"M{k} never active: theta stayed {side} theta0 ({th0txt}) "
                         "in the data used for the fit")
        elif name in vented:
            out[name] = vented[name]
        elif act < need:
            out[name] = (f"M{k} never active: its pressure stayed below {MIN_PRESSURE_BAR} bar"
                         + ("" if pulley else
                            f" while its gate was open (theta {'above' if k == 1 else 'below'} "
                            f"theta0)"))
    need_dir = MIN_DIRECTION_S / ts
    if up < need_dir or down < need_dir:
        out["coulomb_friction_Nm"] = (
            f"no steady motion in both directions (|omega| > {MIN_SPEED_RAD_S} rad/s for "
            f"{up * ts:.2f} s flexing, {down * ts:.2f} s extending; need "
            f"{MIN_DIRECTION_S:g} s each)")
    return out


def command_limits_warnings(logs: list[PreparedLog]) -> list[str]:
    """Data-quality warnings for recorded commands beyond the device's limits.

    Identification drives the model with the commands as recorded; a command the
    device could not have applied (a motor command above ``motor_torque_max_Nm``, a
    muscle command above the supply pressure's worth) means either the limit given is
    not this device's, or the drive saturated and the model sees a torque that was not
    there. Either way the user is told, with the share of samples.
    """
    out = []
    for L in logs:
        p = L.p
        m = L.usable
        if not m.any():
            continue
        checks = []
        if L.actuators.motor:
            checks.append(("motor command u3_Nm", np.abs(L.u3[m]), p.motor_torque_max_Nm,
                           "N·m", "motor_torque_max_Nm"))
        if L.actuators.muscles and L.actuators.muscle_commands:
            fmax = p.muscle_nominal_gain_N_per_bar * p.supply_pressure_bar
            checks.append(("muscle commands u1_N/u2_N",
                           np.maximum(L.u1[m], L.u2[m]), fmax, "N", "supply_pressure_bar"))
        for what, vals, limit, unit, key in checks:
            share = float(np.mean(vals > limit * (1 + 1e-9)))
            if share > 0:
                out.append(
                    f"{L.path}: the {what} exceeds the device limit {limit:.4g} {unit} on "
                    f"{100 * share:.3g} % of the samples (largest {float(vals.max()):.4g} {unit}); "
                    f"identification uses the commands as recorded: if that limit is not this "
                    f"device's, set {key} in the parameters or device file, or with --fixed")
    return out
