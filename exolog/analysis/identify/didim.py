"""DIDIM: output error by multiple shooting through the compiled plant step.

The session is re-simulated in segments of :data:`SEGMENT_S` (0.4 s), each started
from the measured state, all segments in one compiled pass (cost linear in the
number of segments). The valves follow the recorded commands (delayed by the valve
dead time, in whole ticks) through the first-order lag ``tau_p``, solved exactly
within each tick; the motion is integrated with RK4, the M1 gate switching where the
measured angle crossed ``theta0`` (the step split there). Each segment's start angle
and speed are nuisance parameters, projected out in closed form (variable
projection on their simulated sensitivities). Solved by
``scipy.optimize.least_squares`` (trust-region reflective, bounds) with the
Jacobian of forward sensitivities (:mod:`.sensitivity`: the simulation
differentiated, every column in one pass, about the cost of two simulations where
forward differences cost one a column), its segments split among threads.

Determinism: every evaluation allocates its own start states and outputs, and each
thread writes its own segments' rows, so the result is the same bit for bit
whatever the number of threads.

Speed: a segment's start pressures come from the valve model run over a warm-up
window before it (:func:`start_pressures`), not over the whole log, so an evaluation
costs in proportion to the segments fitted, whatever the log's length.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import partial
from typing import Callable

import numpy as np

from ..._native import F64, F64A, I64, I64A, native
from ...dynamics import params as P
from ...errors import LogContentError
from ..blas import in_threads, kernel_threads
from .checks import fit_percent, jackknife_cov
from .data import COL_B, PreparedLog, runs
from .names import (JACK_BLOCK_S, LOWER, MAX_DIDIM_SEGMENTS, RK4_STEPS_PER_TICK, SEGMENT_S,
                    SIGN_SMOOTH_RAD_S, THREADS, UPPER)
from .results import MethodResult
from .sensitivity import PV_INDEX, segments_tangent_kernel

#: Warm-up of the valve model before a segment, in time constants: the start
#: pressure's error is then below exp(-25) of the measured one's noise.
WARMUP_TIME_CONSTANTS = 25.0


# -- the start pressures -----------------------------------------------------------------
# The segments' simulation is one kernel for the residual and the Jacobian
# (:func:`.sensitivity.segments_tangent_kernel`, called with no directions here).
@native("exo_start_pressures", None, [F64A, F64A, F64, F64, I64A, I64, I64, F64A, F64A])
def _start_pressure_kernel(pc: np.ndarray, pm: np.ndarray, e: float, de: float,
                           starts: np.ndarray, nstarts: int, warm: int, out: np.ndarray,
                           dout: np.ndarray) -> None:
    """Each start's pressure into ``out``, its d/d(tau_p) into ``dout``, in Python floats.

    The valve model ``p(k+1) = pc(k) + (p(k) - pc(k)) e`` runs from ``warm`` ticks
    before each start (from the measured pressure there), or on from the previous
    start when that is nearer: ``starts`` is non-decreasing. ``dout`` is the same
    recursion differentiated (``de = de/dtau_p``; 0 when not wanted): one loop serves
    the residual and the Jacobian, and ``p`` does not depend on it. The C twin is
    ``exo_start_pressures`` (exolog/_native/identify.c).
    """
    pcl = pc.tolist()
    pml = pm.tolist()
    k = -1
    p = 0.0
    dp = 0.0
    res = []
    dres = []
    for t in starts[:nstarts].tolist():
        if k < 0 or t - warm > k:
            k = t - warm if t - warm > 0 else 0
            p = pml[k] if math.isfinite(pml[k]) else pcl[k]
            dp = 0.0
        while k < t:
            dp = dp * e + (p - pcl[k]) * de
            p = pcl[k] + (p - pcl[k]) * e
            k += 1
        res.append(p)
        dres.append(dp)
    out[:nstarts] = res
    dout[:nstarts] = dres


def _run_start_pressures(pc: np.ndarray, pm: np.ndarray, e: float, de: float,
                         starts: np.ndarray, warm: int) -> tuple[np.ndarray, np.ndarray]:
    """The start pressures and their d/d(tau_p) (:func:`_start_pressure_kernel`), the
    arrays checked first (the C kernel indexes them unchecked)."""
    pc = np.ascontiguousarray(pc, dtype=np.float64)
    pm = np.ascontiguousarray(pm, dtype=np.float64)
    starts = np.ascontiguousarray(starts, dtype=np.int64)
    n = len(starts)
    if pm.shape != pc.shape or pc.ndim != 1:
        raise ValueError(f"pc and pm must be one series each of the same length, got "
                         f"{pc.shape} and {pm.shape}")
    if n and (starts[0] < 0 or starts[-1] >= len(pc) or (np.diff(starts) < 0).any()):
        raise ValueError(f"starts must be non-decreasing ticks within the {len(pc)} of "
                         "the series")
    out, dout = np.empty(n), np.empty(n)
    _start_pressure_kernel(pc, pm, float(e), float(de), starts, n, int(warm), out, dout)
    return out, dout


def coulomb_smoothing(ts: float) -> float:
    """Width (rad/s) of the Coulomb friction's ``tanh``: ``5 ts`` within 5–10 mrad/s.

    Fast logs get the simulated plant's 5 mrad/s (at 1 kHz the speed is resolved well
    enough for the width to matter: 10 mrad/s took 7 % off the viscous friction);
    10 ms logs keep 10 mrad/s, which one RK4 step a tick integrates stably for a
    light arm with real Coulomb friction.
    """
    return min(max(5.0 * ts, 0.005), SIGN_SMOOTH_RAD_S)


def start_pressures(pc: np.ndarray, pm: np.ndarray, starts: np.ndarray, tau_p_s: float,
                    ts: float) -> np.ndarray:
    """Each segment's start pressure from the valve model driven by its command.

    The pressure is a stable first-order lag of its command, so it is simulated
    rather than restarted from a measured sample, whose 0.01 bar of noise would give
    a light arm a speed error of 0.1 rad/s at each segment's start. The simulation
    starts :data:`WARMUP_TIME_CONSTANTS` time constants before the segment (from the
    measured pressure there): the start's memory is then gone, and the cost does not
    grow with the log's length.
    """
    e = math.exp(-ts / tau_p_s) if tau_p_s > 0 else 0.0
    warm = int(math.ceil(WARMUP_TIME_CONSTANTS * max(tau_p_s, 0.0) / ts)) + 2
    return _run_start_pressures(pc, pm, e, 0.0, starts, warm)[0]


# -- segments ----------------------------------------------------------------------------
@dataclass(frozen=True)
class Segments:
    """Segments of one log, ready for the kernel (read-only while fitting)."""

    log: PreparedLog
    starts: np.ndarray
    x0: np.ndarray          # (nseg, 2) measured start angle and speed
    theta_meas: np.ndarray  # (nseg, L+1)
    p_meas: np.ndarray      # (nseg, L+1, 2)
    pc1: np.ndarray         # pressure commands, delayed by the dead time
    pc2: np.ndarray
    u3: np.ndarray


def delayed(x: np.ndarray, ticks: int) -> np.ndarray:
    """``x`` delayed by whole ``ticks`` (the first value held before it starts)."""
    if ticks <= 0:
        return x
    out = np.empty_like(x)
    out[:ticks] = x[0]
    out[ticks:] = x[:-ticks]
    return out


def pressure_commands(L: PreparedLog) -> tuple[np.ndarray, np.ndarray]:
    """The valves' pressure commands ``clip(u / k_nom, 0, p_supply)`` (zeros: no muscle)."""
    p = L.p
    return tuple(np.clip(np.nan_to_num(u) / p.muscle_nominal_gain_N_per_bar, 0.0,
                         p.supply_pressure_bar) for u in (L.u1, L.u2))


def segment_starts(L: PreparedLog, seg_len: int, part: str) -> np.ndarray:
    """First tick of each segment of ``seg_len`` ticks inside the usable runs of ``part``."""
    u = L.usable
    lo, hi = (0, L.n_train) if part == "train" else (L.n_train, L.n)
    starts: list[int] = []
    for a, b in runs(u[lo:hi]):
        starts.extend(range(a + lo, b + lo - seg_len, seg_len))
    return np.asarray(starts, dtype=np.int64)


def _drive(L: PreparedLog, dead_ticks: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Delayed pressure commands and the motor command of ``L``, made once per dead time.

    The training and validation segments share them (three log-long arrays, 69 MB
    for 8 h, instead of three per set of segments).
    """
    key = ("drive", dead_ticks)
    if key not in L.derived:
        pc1, pc2 = pressure_commands(L)
        L.derived[key] = (np.ascontiguousarray(delayed(pc1, dead_ticks)),
                          np.ascontiguousarray(delayed(pc2, dead_ticks)),
                          L.u3 if np.isfinite(L.u3).all() else np.nan_to_num(L.u3))
    return L.derived[key]


def make_segments(L: PreparedLog, seg_len: int, part: str, dead_ticks: int = 0,
                  stride: int = 1) -> Segments:
    """Consecutive segments of ``seg_len`` ticks inside the usable runs of ``part``
    (every ``stride``-th of them, the others not built)."""
    st = np.ascontiguousarray(segment_starts(L, seg_len, part)[::stride])
    idx = st[:, None] + np.arange(seg_len + 1)[None, :]
    x0 = (np.column_stack([L.theta_f[st], -L.columns[st, COL_B]]) if len(st)
          else np.zeros((0, 2)))  # the filtered speed at the starts (PreparedLog.omega_f)
    pc1, pc2, u3 = _drive(L, dead_ticks)
    return Segments(L, st, np.ascontiguousarray(x0), L.theta[idx],
                    np.stack([L.p1[idx], L.p2[idx]], axis=-1), pc1, pc2, u3)


def kernel_vector(vals: dict[str, float], L: PreparedLog, model: str) -> np.ndarray:
    """The plant's parameter vector (named layout of :mod:`exolog.dynamics.params`)."""
    pv = L.p.as_vector()
    pv[P.J] = vals["inertia_kgm2"] + L.dJ
    pv[P.B] = vals["viscous_friction_Nms"]
    pv[P.FC] = vals["coulomb_friction_Nm"]
    pv[P.K1] = vals["muscle1_gain_N_per_bar"]
    pv[P.K2] = vals["muscle2_gain_N_per_bar"]
    pv[P.KM] = vals["motor_gain"]
    pv[P.TAUG] = L.p.gravity_sign * (vals["gravity_moment_Nm"] + L.dG)
    pv[P.TAU0] = vals["torque_offset_Nm"]
    pv[P.TAUP] = vals["pressure_time_constant_s"]
    pv[P.MUSCLE_MODEL] = P.MUSCLE_MODELS.index(model)
    pv[P.BETA] = vals["muscle_beta"]
    pv[P.CPR] = vals["muscle_contraction_per_rad"]
    pv[P.EPS0] = vals["muscle_precontraction"]
    return pv


#: No directions: the segments kernel then simulates only.
_NO_CODES = np.empty(0, dtype=np.int64)
_NO_SCALES = np.empty(0)


def simulate(sg: Segments, pv: np.ndarray, seg_len: int, x0: np.ndarray | None = None
             ) -> tuple[np.ndarray, np.ndarray]:
    """Angle ``(nseg, L+1)`` and pressures ``(nseg, L+1, 2)`` of every segment.

    ``x0`` (default: the measured start angle and speed) may be perturbed by the
    caller, and may hold several sets of starts, ``(k nseg, 2)``: the segments are
    then simulated from each set in one pass, the outputs ``(k nseg, ...)`` in the
    same order. The start pressures always come from the valve model.
    """
    x0 = sg.x0 if x0 is None else x0
    ns = len(sg.starts)
    reps = len(x0) // ns if ns else 1
    xs = np.empty((len(x0), 4))
    xs[:, :2] = x0
    xs[:, 2:] = np.tile(_start_states(sg, pv), (reps, 1))
    starts = sg.starts if reps == 1 else np.tile(sg.starts, reps)
    th, pp, _, _ = _run_segments(sg, pv, seg_len, starts, xs, np.empty((len(xs), 4, 0)),
                                 _NO_CODES, _NO_SCALES)
    return th, pp


def _start_states(sg: Segments, pv: np.ndarray) -> np.ndarray:
    """``(nseg, 2)``: each segment's start pressures (:func:`start_pressures`)."""
    L = sg.log
    tau_p = float(pv[P.TAUP])
    return np.column_stack([start_pressures(sg.pc1, L.p1, sg.starts, tau_p, L.ts),
                            start_pressures(sg.pc2, L.p2, sg.starts, tau_p, L.ts)])


def _run_segments(sg: Segments, pv: np.ndarray, seg_len: int, starts: np.ndarray,
                  xs: np.ndarray, dx0: np.ndarray, codes: np.ndarray, scales: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The segments kernel over ``starts`` from the states ``xs``: angle, pressures and
    their tangents along ``codes`` (:func:`.sensitivity.segments_tangent_kernel`).

    The segments are split among threads (the kernel releases the GIL), the first
    part in the calling thread; each writes its own rows, so the numbers are the same
    whatever the number of threads.
    """
    ns, nd, L1 = len(starts), len(codes), seg_len + 1
    L = sg.log
    th, pp = np.empty((ns, L1)), np.empty((ns, L1, 2))
    dth, dp = np.empty((ns, L1, nd)), np.empty((ns, L1, 2, nd))
    smooth = coulomb_smoothing(L.ts)
    threads = kernel_threads(THREADS)  # one inside a batch's session
    chunks = threads if ns >= 2 * threads else 1
    cuts = np.linspace(0, ns, chunks + 1).astype(np.int64)

    def run(a: int, b: int) -> None:
        segments_tangent_kernel(pv, starts[a:b], seg_len, xs[a:b], dx0[a:b], L.gate_start,
                                L.cross_frac, sg.pc1, sg.pc2, sg.u3, RK4_STEPS_PER_TICK,
                                smooth, codes, scales, th[a:b], pp[a:b], dth[a:b], dp[a:b])

    in_threads([partial(run, cuts[c], cuts[c + 1]) for c in range(chunks)], chunks)
    return th, pp, dth, dp


def _projector(seg_len: int, step: int) -> tuple[np.ndarray, np.ndarray]:
    """Ticks of a segment that enter the residual, and the projector off ``[1, t]``."""
    j = np.arange(step, seg_len + 1, step)
    A = np.column_stack([np.ones(len(j)), j / seg_len])
    Pm = np.eye(len(j)) - A @ np.linalg.solve(A.T @ A, A.T)
    return j, Pm


class DidimProblem:
    """Residuals of the multiple-shooting output error, for ``least_squares``."""

    def __init__(self, segs: list[Segments], free: list[str], values: dict[str, float],
                 seg_len: int, model: str, step: int = 2) -> None:
        self.segs = segs
        self.free = free
        self.values = dict(values)
        self.seg_len = seg_len
        self.model = model
        self.j, self.P = _projector(seg_len, max(step, int(round(step * 0.01 / segs[0].log.ts))))
        # ``j`` as a slice: the same ticks, read in place where no copy is needed.
        self._ticks = slice(int(self.j[0]), int(self.j[-1]) + 1, int(self.j[1] - self.j[0])) \
            if len(self.j) > 1 else self.j
        self.w_theta = 1.0
        self.w_p = 1.0
        self.basis: list[np.ndarray | None] = [None] * len(segs)
        # The measured ticks the residual compares, taken out once (not every evaluation).
        self._meas = [(sg.theta_meas[:, self.j], sg.p_meas[:, self.j]) for sg in segs]
        self._codes = np.array([PV_INDEX[n] for n in free], dtype=np.int64)
        # The last simulations kept by the main thread, by ``x``: the start is simulated
        # for the basis, the weights and the first residual, the solution for the
        # residual and the score; each is one pass over every segment.
        self._kept: dict[bytes, list[_Simulated]] = {}

    def _scales(self, sg: Segments) -> np.ndarray:
        """d(kernel entry)/d(parameter) of each free parameter (the gravity sign)."""
        return np.array([sg.log.p.gravity_sign if n == "gravity_moment_Nm" else 1.0
                         for n in self.free])

    def _simulate_all(self, x: np.ndarray, tangents: bool) -> list[_Simulated]:
        v = self.vals(x)
        nd, L1 = len(self.free), self.seg_len + 1
        out = []
        for sg in self.segs:
            if len(sg.starts) == 0:
                out.append(_Simulated(np.zeros((0, L1)), np.zeros((0, L1, 2)),
                                      *((np.zeros((0, L1, nd)), np.zeros((0, L1, 2, nd)))
                                        if tangents else ())))
                continue
            pv = kernel_vector(v, sg.log, self.model)
            if tangents:
                out.append(_Simulated(*sensitivities(sg, pv, self.seg_len, self._codes,
                                                     self._scales(sg), states=True)))
            else:
                out.append(_Simulated(*simulate(sg, pv, self.seg_len)))
        return out

    def simulations(self, x: np.ndarray, keep: bool = False, tangents: bool = False
                    ) -> list[_Simulated]:
        """Per log, angle and pressures of every segment at ``x`` (:func:`simulate`).

        ``keep``: remember them (the two latest), for the next call at the same ``x``;
        only the main thread keeps, the Jacobian's threads read. ``tangents``: with
        their derivatives along the free parameters (:func:`sensitivities`), from the
        same kernel pass, whose states are the same bit for bit. ``least_squares``
        asks for the Jacobian at every point whose residual it accepts, so the
        residual's pass serves the Jacobian too: the tangents cost about a fifth of a
        simulation more, a second pass for the Jacobian a whole simulation.
        """
        key = x.tobytes()
        hit = self._kept.get(key)
        if hit is not None and (not tangents or all(s.dth is not None for s in hit)):
            return hit
        if keep:  # only the latest keeps its tangents (the Jacobian is asked for there)
            self._kept = {k: [s.states() for s in sims]
                          for k, sims in list(self._kept.items())[-1:] if k != key}
        sims = self._simulate_all(x, tangents)
        if keep:
            self._kept[key] = sims
        return sims

    def set_basis(self, x: np.ndarray) -> None:
        """Per segment, an orthonormal basis of the angle's response to its start state.

        Variable projection: each segment's start angle and speed are nuisance
        parameters; the residual is projected off their sensitivities (found by
        perturbing the start state at ``x``), which a gravity-loaded arm bends well
        away from ``[1, t]`` within 0.4 s.
        """
        v = self.vals(x)
        # With the tangents: least_squares's first Jacobian is at this start.
        sims = self.simulations(x, keep=True, tangents=True)
        for i, sg in enumerate(self.segs):
            if len(sg.starts) == 0:
                continue
            pv = kernel_vector(v, sg.log, self.model)
            base = sims[i].th
            steps = ((0, 1e-4), (1, 1e-3))
            x0 = np.concatenate([sg.x0] * len(steps))  # both perturbations in one pass
            ns = len(sg.starts)
            for k, (c, d) in enumerate(steps):
                x0[k * ns:(k + 1) * ns, c] += d
            th = simulate(sg, pv, self.seg_len, x0)[0]
            cols = [(th[k * ns:(k + 1) * ns, self.j] - base[:, self.j]) / d
                    for k, (_, d) in enumerate(steps)]
            self.basis[i] = np.linalg.qr(np.stack(cols, axis=-1))[0]

    def vals(self, x: np.ndarray) -> dict[str, float]:
        v = dict(self.values)
        for n, xi in zip(self.free, x):
            v[n] = float(xi)
        return v

    def parts(self, x: np.ndarray, keep: bool = False, tangents: bool = False
              ) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per log: projected angle residuals ``(nseg, m)`` and pressure ``(nseg, m, 2)``."""
        out = []
        for (th_m, p_m), Q, sim in zip(self._meas, self.basis,
                                       self.simulations(x, keep, tangents)):
            ra = sim.th[:, self.j] - th_m
            if Q is None:
                ra = ra @ self.P
            else:
                ra = ra - np.einsum("smi,si->sm", Q, np.einsum("smi,sm->si", Q, ra))
            rp = sim.pp[:, self._ticks] - p_m
            out.append((ra, rp))
        return out

    def residual(self, x: np.ndarray, keep: bool = False) -> np.ndarray:
        """The weighted residuals, angle then pressure of each log, in one new array.

        ``keep``: as :meth:`simulations`, with the tangents (the Jacobian at ``x``
        is then a hit: see there).
        """
        parts = self.parts(x, keep, tangents=keep)
        out = np.empty(sum(ra.size + rp.size for ra, rp in parts))
        pos = 0
        for ra, rp in parts:
            np.multiply(self.w_theta, ra.reshape(-1), out=out[pos:pos + ra.size])
            pos += ra.size
            np.multiply(self.w_p, rp.reshape(-1), out=out[pos:pos + rp.size])
            pos += rp.size
        return out

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        """The residual's Jacobian by forward sensitivities (:mod:`.sensitivity`).

        The segments are split among threads (the kernel releases the GIL), each
        writing its own rows: the same numbers whatever the number of threads. The
        blocks are written into the one array returned.
        """
        sims = self.simulations(x, keep=True, tangents=True)
        m, nd = len(self.j), len(self.free)
        rows = sum(3 * len(sg.starts) * m for sg in self.segs)
        out = np.empty((rows, nd))
        pos = 0
        for sg, Q, sim in zip(self.segs, self.basis, sims):
            ns = len(sg.starts)
            if ns == 0:
                continue
            assert sim.dth is not None and sim.dp is not None  # tangents=True above
            da = sim.dth[:, self.j]
            if Q is None:
                da = self.P.T @ da
            else:  # batched matmul: a quarter of einsum's time here
                da -= Q @ (np.swapaxes(Q, 1, 2) @ da)
            np.multiply(self.w_theta, da.reshape(-1, nd), out=out[pos:pos + ns * m])
            pos += ns * m
            np.multiply(self.w_p, sim.dp[:, self._ticks],
                        out=out[pos:pos + 2 * ns * m].reshape(ns, m, 2, nd))
            pos += 2 * ns * m
        return out


@dataclass
class _Simulated:
    """One log's segments simulated: angle, pressures and, if asked, their tangents."""

    th: np.ndarray
    pp: np.ndarray
    dth: np.ndarray | None = None
    dp: np.ndarray | None = None

    def __iter__(self):  # ``th, pp = sim``, as the plain simulation's pair
        return iter((self.th, self.pp))

    def states(self) -> _Simulated:
        """The states alone (the tangents let go)."""
        return _Simulated(self.th, self.pp)


def sensitivities(sg: Segments, pv: np.ndarray, seg_len: int, codes: np.ndarray,
                  scales: np.ndarray, states: bool = False) -> tuple[np.ndarray, ...]:
    """d(angle) ``(nseg, L+1, ndir)`` and d(pressures) ``(nseg, L+1, 2, ndir)`` of every
    segment along the kernel-vector entries ``codes`` (times ``scales``).

    ``states``: the angle and pressures first (as :func:`simulate`'s, bit for bit).
    """
    ns, nd = len(sg.starts), len(codes)
    L = sg.log
    tau_p = float(pv[P.TAUP])
    xs = np.empty((ns, 4))
    xs[:, :2] = sg.x0
    xs[:, 2:] = _start_states(sg, pv)
    dx0 = np.zeros((ns, 4, nd))
    for d in np.flatnonzero(codes == P.TAUP):
        dx0[:, 2, d] = start_pressures_tangent(sg.pc1, L.p1, sg.starts, tau_p, L.ts)
        dx0[:, 3, d] = start_pressures_tangent(sg.pc2, L.p2, sg.starts, tau_p, L.ts)
    th, pp, dth, dp = _run_segments(sg, pv, seg_len, sg.starts, xs, dx0, codes, scales)
    return (th, pp, dth, dp) if states else (dth, dp)


def start_pressures_tangent(pc: np.ndarray, pm: np.ndarray, starts: np.ndarray,
                            tau_p_s: float, ts: float) -> np.ndarray:
    """d(start pressure)/d(tau_p) of each segment (:func:`start_pressures` differentiated)."""
    e = math.exp(-ts / tau_p_s) if tau_p_s > 0 else 0.0
    de = e * ts / tau_p_s**2 if tau_p_s > 0 else 0.0
    warm = int(math.ceil(WARMUP_TIME_CONSTANTS * max(tau_p_s, 0.0) / ts)) + 2
    return _run_start_pressures(pc, pm, e, de, starts, warm)[1]


def segment_length(ts: float) -> int:
    return max(4, int(round(SEGMENT_S / ts)))


class TooFewSegments(LogContentError):
    """Fewer than four 0.4 s segments in the training part: DIDIM has nothing to fit."""


class StartNotFinite(LogContentError):
    """The segments' simulation is not finite at the starting point (it diverged)."""


def fit_didim(logs: list[PreparedLog], free: list[str], values: dict[str, float],
              start: dict[str, float], model: str = "linear", dead_ticks: int = 0,
              progress: Callable[[int, int], None] | None = None
              ) -> tuple[MethodResult, DidimProblem, list[Segments]]:
    """Fit ``free`` by multiple-shooting output error from ``start``."""
    ts = logs[0].ts
    seg_len = segment_length(ts)
    total = sum(len(segment_starts(L, seg_len, "train")) for L in logs)
    stride = 1
    if total > MAX_DIDIM_SEGMENTS:
        # Past MAX_DIDIM_SEGMENTS the estimate is far more precise than the model is
        # right: fit a subset spread evenly over the logs (only it is built: the
        # segments of 8 h would be 100 MB).
        stride = int(math.ceil(total / MAX_DIDIM_SEGMENTS))
    segs = [make_segments(L, seg_len, "train", dead_ticks, stride) for L in logs]
    if sum(len(s.starts) for s in segs) < 4:
        raise TooFewSegments("too few usable 0.4 s segments for DIDIM; record a longer "
                             "session", logs[0].path)
    prob = DidimProblem(segs, free, values, seg_len, model)
    lo = np.array([LOWER.get(n, 0.0) for n in free])
    hi = np.array([UPPER.get(n, np.inf) for n in free])
    x0 = np.array([start[n] for n in free], dtype=np.float64)
    inside_lo = np.where(np.isfinite(lo), lo + 1e-12 + 1e-9 * np.abs(np.nan_to_num(lo)), -np.inf)
    x0 = np.clip(x0, inside_lo, np.where(np.isfinite(hi), hi * 0.999, np.inf))
    prob.set_basis(x0)
    # Weights: inverse RMS of each kind of residual at the start (only relative
    # weights matter; the jackknife covariance does not rely on them).
    parts = prob.parts(x0)
    ra = np.concatenate([a.ravel() for a, _ in parts])
    rp = np.concatenate([b.ravel() for _, b in parts])
    if not (np.all(np.isfinite(ra)) and np.all(np.isfinite(rp))):
        raise StartNotFinite(
            "the segments' simulation diverges at the start (" + ", ".join(
                f"{n} = {v:.4g}" for n, v in zip(free, x0)) + ")", logs[0].path)
    prob.w_theta = 1.0 / max(float(np.sqrt(np.mean(ra**2))), 1e-5)
    prob.w_p = 1.0 / max(float(np.sqrt(np.mean(rp**2))), 1e-3)
    evals = [0]

    def fun(x: np.ndarray) -> np.ndarray:
        evals[0] += 1
        return prob.residual(x, keep=True)

    def jac(x: np.ndarray) -> np.ndarray:
        if progress is not None:
            progress(evals[0], evals[0] + len(x) + 1)
        evals[0] += len(x)
        return prob.jacobian(x)

    from scipy import optimize  # 0.5 s to import: only where a fit runs

    sol = optimize.least_squares(fun, x0, jac=jac, bounds=(lo, hi), method="trf",
                                 x_scale="jac", xtol=1e-8, ftol=1e-8, gtol=1e-8,
                                 max_nfev=30)
    res = _didim_result(prob, segs, sol, free, seg_len, ts)
    return res, prob, segs


def _didim_result(prob: DidimProblem, segs: list[Segments], sol, free: list[str],
                  seg_len: int, ts: float) -> MethodResult:
    """Estimate, jackknife covariance over blocks of consecutive segments, fit."""
    x = sol.x
    Jm = np.asarray(sol.jac)   # the Jacobian at the solution
    r = np.asarray(sol.fun)
    k = len(x)
    H = Jm.T @ Jm
    pos = 0
    m = len(prob.j)
    per_blk = max(1, int(round(JACK_BLOCK_S / (seg_len * ts))))
    Hb, gb = [], []
    for sg in segs:
        ns = len(sg.starts)
        na = ns * m
        npr = ns * m * 2
        Ja = Jm[pos:pos + na].reshape(ns, m, k)
        Jp = Jm[pos + na:pos + na + npr].reshape(ns, 2 * m, k)
        ra = r[pos:pos + na].reshape(ns, m)
        rp = r[pos + na:pos + na + npr].reshape(ns, 2 * m)
        pos += na + npr
        Js = np.concatenate([Ja, Jp], axis=1)
        rs = np.concatenate([ra, rp], axis=1)
        Hs = np.swapaxes(Js, 1, 2) @ Js  # batched matmul: einsum takes 6 times as long
        gs = (rs[:, None, :] @ Js)[:, 0, :]
        ids = np.arange(ns) // per_blk
        nb = int(ids.max()) + 1 if ns else 0
        Hl = np.zeros((nb, k, k))
        G = np.zeros((nb, k))
        np.add.at(Hl, ids, Hs)
        np.add.at(G, ids, gs)
        Hb.append(Hl)
        gb.append(G)
    cov = jackknife_cov(np.concatenate(Hb), np.concatenate(gb))
    naive = float(r @ r) / max(len(r) - k, 1) * np.linalg.pinv(H)
    sc = np.sqrt(np.clip(np.diag(H), 1e-300, None))
    sv = np.linalg.svd(Jm / sc, compute_uv=False)
    cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")
    vals = prob.vals(x)
    res = MethodResult("didim", vals, {n: float(math.sqrt(max(cov[i, i], 0.0)))
                                       for i, n in enumerate(free)}, cov, list(free), cond,
                       {n: float(math.sqrt(max(naive[i, i], 0.0))) for i, n in enumerate(free)},
                       iterations=int(sol.nfev), muscle_model=prob.model)
    res.fit_percent_train = didim_score(segs, vals, seg_len, prob.model,
                                        [th for th, _ in prob.simulations(x)])[0]
    return res


def didim_score(segs: list[Segments], vals: dict[str, float], seg_len: int, model: str,
                angles: list[np.ndarray] | None = None
                ) -> tuple[float, list[float], np.ndarray]:
    """Angle fit % of the segments (unprojected, as resim scores), and end errors.

    ``angles``: the segments' simulated angles at ``vals`` when already at hand.
    """
    ys, ps, per, ends = [], [], [], []
    for i, sg in enumerate(segs):
        if len(sg.starts) == 0:
            per.append(float("nan"))
            continue
        th = angles[i] if angles is not None else \
            simulate(sg, kernel_vector(vals, sg.log, model), seg_len)[0]
        y = sg.theta_meas[:, 1:].ravel()
        yh = th[:, 1:].ravel()
        ys.append(y)
        ps.append(yh)
        per.append(fit_percent(y, yh))
        ends.append(th[:, -1] - sg.theta_meas[:, -1])
    if not ys:
        return float("nan"), per, np.zeros(0)
    return fit_percent(np.concatenate(ys), np.concatenate(ps)), per, np.concatenate(ends)
