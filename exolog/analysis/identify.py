"""Identify the joint's physical parameters from session logs (SPEC §5).

Two methods, after Gautier and Janot:

IDIM-LS (inverse dynamic model, least squares)
    The model of SPEC §2 is linear in its parameters,
    ``J acc + b omega + f_c sgn(omega) = k1 X1 - k2 X2 + k_m u3 + tau_g``,
    so one linear least-squares solve fits them. Signals: the measured angle through a
    zero-phase 4th-order Butterworth low-pass (``sosfiltfilt``) whose cut-off follows
    the motion (:func:`idim_cutoff_Hz`: 3–10 Hz, at most 0.4 of the sampling rate),
    so 8th order in effect and no phase lag), differentiated by central differences
    (``omega``) and the second difference (``acc``). *Every* column is built from the
    raw samples first and then passed through the same filter ("parallel filtering"):
    the equation holds sample by sample, filtering both sides with one linear filter
    keeps it exact, and a muscle's torque, which jumps where the gate switches, is
    smoothed exactly as ``acc`` is. The motor command is held over a tick (zero-order
    hold), so the second difference of the angle sees the mean of the commands of the
    two ticks around a sample (exact for piecewise-constant torque); the regressor is
    that mean. The gates ``s(theta - theta0)`` switch on the measured angle, at the
    crossing of ``theta0`` timed to a fraction of a tick (:func:`_gate_schedule`),
    weighted by the share of each sample's triangular window past it.
DIDIM / output error by multiple shooting
    The session is re-simulated through the model in segments of
    :data:`SEGMENT_S` (0.4 s), each started from the measured state, all segments in
    one compiled pass (:func:`_segments_kernel`, cost linear in log length). The
    valves follow the recorded commands through the first-order lag ``tau_p`` (solved
    exactly within each tick, simulated over the whole log), so the fit uses the
    recorded motion *and* the measured pressures: ``tau_p`` is fitted from commanded
    against measured pressure. The motion is integrated with RK4 (one step a tick:
    two gave the same estimates to four digits at twice the cost);
    the gates switch where the measured angle crossed ``theta0``, the step split there
    (continuous in the parameters: a gradient solver does not stall). Each segment's
    start angle and speed are nuisance parameters, projected out in closed form
    (variable projection on their simulated sensitivities), because a speed
    differentiated from an encoder is off by about 0.01 rad/s and would otherwise
    dominate the residual. Long logs: at most 3000 segments (20 min), spread evenly,
    enter the fit. Solved by
    ``scipy.optimize.least_squares`` (trust-region reflective, bounds) from the IDIM
    estimate, with a forward-difference Jacobian whose columns run in parallel threads.

    This is the closed-loop *data* fitted open loop over short horizons, not a
    re-simulation through the controller: the recorded commands are what the
    controller output, and reproducing the device's observer and nominal model over
    0.4 s would add nothing but their mismatch.

Several logs share the physical parameters (``b, f_c, k1, k2, k_m, tau_p``). Inertia
and gravity moment depend on the load: the estimated ``inertia_kgm2`` and
``gravity_moment_Nm`` are those of the *first* log, and log ``i`` uses
``J_i = J + (Mp_i Lm_i^2 + m_i l_i^2) - (Mp_1 Lm_1^2 + m_1 l_1^2)`` (and the same for
``(Mp Lm + m l) g``): the forearm's ``I_cm`` is what is shared, so this is SPEC §2's
``J = I_cm + m l^2 + Mp Lm^2`` with ``I_cm`` common. Per-log values are reported.

Scale (SPEC §5): the equation fixes the parameters only up to a common factor, so one
must be known; by default ``motor_gain = 1`` and the gravity moment from the session's
load and geometry. Each fixed value is then tested against the data (IDIM with it
freed): a fixed value the data contradict is a warning.

Uncertainty: residuals of filtered 100 Hz data, and of segments started from filtered
states, are correlated, so ``sigma^2 (X'X)^-1`` understates the error. Both methods
use a delete-one-block jackknife (linearised; blocks of 0.8 s of rows or of two
segments), :func:`_jackknife_cov`. A Newey-West sandwich was tried first and gave
standard deviations 1.5–2 times too small on 15 s logs. ``tests/test_identify.py``
checks coverage on 24 simulated logs. The standard deviations cover noise, not model
error: on long logs (an hour) a small model mismatch dominates (see the whiteness
check, which then fails).

``--method both`` reports, for the motion parameters, the method with the smaller
relative standard deviations (:func:`_pick`; ``tau_p`` always from DIDIM), and both
methods' estimates under ``estimates``.

Fit % (SPEC §5) is measured on the last ``validate`` fraction of each log, not used for
the fit; the residual whiteness check is a Ljung-Box test on the validation residuals
(IDIM: the equation residual every 0.1 s; DIDIM: each segment's end error).
"""

from __future__ import annotations

import math
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
from scipy import interpolate, optimize, signal, stats

from .._jit import njit
from ..errors import LogContentError, UsageError
from ..filters import cutoff_Hz, lowpass_sos
from ..io import SessionLog
from ..dynamics.params import ModelParams
from ..dynamics.physics import DeviceParams
from ..fileio import atomic_write
from .device import DeviceSettings
from .resim import session_model
from .resolve import model_dict

#: Parameters by SPEC §5's names, in the order of the internal vectors.
PARAM_NAMES: tuple[str, ...] = (
    "inertia_kgm2", "viscous_friction_Nms", "coulomb_friction_Nm",
    "muscle1_gain_N_per_bar", "muscle2_gain_N_per_bar", "motor_gain",
    "gravity_moment_Nm", "pressure_time_constant_s",
)
UNITS = {
    "inertia_kgm2": "kg·m²", "viscous_friction_Nms": "N·m·s/rad",
    "coulomb_friction_Nm": "N·m", "muscle1_gain_N_per_bar": "N/bar",
    "muscle2_gain_N_per_bar": "N/bar", "motor_gain": "1", "gravity_moment_Nm": "N·m",
    "pressure_time_constant_s": "s",
}
_IDX = {n: i for i, n in enumerate(PARAM_NAMES)}
#: Parameters whose default is fixed, to set the scale (SPEC §5).
SCALE_PARAMS = ("motor_gain", "gravity_moment_Nm")
#: Parameters fitted by DIDIM only (IDIM uses the measured pressures).
DIDIM_ONLY = ("pressure_time_constant_s",)
METHODS = ("idim", "didim", "both")

IDIM_CUTOFF_HZ = 10.0
#: The IDIM cut-off follows the motion: IDIM_BANDWIDTH_FACTOR times the frequency
#: below which 90 % of the speed's power lies, within [IDIM_CUTOFF_MIN_HZ, IDIM_CUTOFF_HZ].
IDIM_CUTOFF_MIN_HZ = 3.0
IDIM_BANDWIDTH_FACTOR = 5.0

GATE_CUTOFF_HZ = 20.0
SEGMENT_S = 0.4
#: Ticks dropped at each end of a run of valid samples (filter transients, and a
#: gap's neighbourhood).
EDGE_TICKS = 30
MIN_VALID_S = 5.0
MIN_MOTION_RAD = math.radians(2.0)
MIN_PRESSURE_BAR = 0.05
#: A muscle or a direction of motion must be seen this long to identify its parameter.
MIN_ACTIVE_S = 1.0
MIN_SPEED_RAD_S = 0.1
SIGN_SMOOTH_RAD_S = 0.01
#: Block length of the jackknife (IDIM rows, DIDIM segments).
JACK_BLOCK_S = 0.8
#: DIDIM fits at most this many segments (20 min of 0.4 s), spread evenly over the logs.
MAX_DIDIM_SEGMENTS = 3000
IDIM_BLOCK_TICKS = 10
RK4_STEPS_PER_TICK = 1
THREADS = max(1, min(4, os.cpu_count() or 1))

# Coulomb friction is left unbounded below: with a true value of 0 a bound at 0 would
# bias it upwards, and b and J with it; a negative estimate is reported as it is.
_LOWER = {"inertia_kgm2": 1e-5, "pressure_time_constant_s": 1e-4,
          "coulomb_friction_Nm": -math.inf}
_UPPER = {"pressure_time_constant_s": 1.0}


# -- results ---------------------------------------------------------------------------
@dataclass
class ParameterEstimate:
    """One parameter as reported: value, standard deviation and status."""

    name: str
    value: float
    std: float | None
    identifiable: bool
    fixed: bool
    reason: str | None = None

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"value": self.value, "std": self.std,
                             "identifiable": self.identifiable, "fixed": self.fixed}
        if self.reason:
            d["reason"] = self.reason
        return d


@dataclass
class Whiteness:
    """Ljung-Box test of residual autocorrelation at lags ``1..lags``."""

    residual: str
    samples: int
    lags: int
    max_abs_autocorrelation: float
    bound_99: float
    ljung_box_p: float
    white: bool


@dataclass
class MethodResult:
    """Estimate of one method."""

    method: str
    values: dict[str, float]
    stds: dict[str, float]
    covariance: np.ndarray = field(repr=False)
    free: list[str] = field(default_factory=list)
    condition_number: float = float("nan")
    naive_stds: dict[str, float] = field(default_factory=dict)
    fit_percent_train: float = float("nan")
    fit_percent_validation: float = float("nan")
    per_log_fit_percent: list[float] = field(default_factory=list)
    whiteness: Whiteness | None = None
    iterations: int = 0


@dataclass
class LogInfo:
    """What one log contributed."""

    path: str
    duration_s: float
    load_kg: float
    used_s: float
    train_rows: int
    validation_rows: int
    segments_train: int
    segments_validation: int
    inertia_kgm2: float
    gravity_moment_Nm: float
    fit_percent: dict[str, float]


@dataclass
class IdentificationResult:
    """Everything ``exolog identify`` reports."""

    method: str
    chosen: str
    parameters: dict[str, ParameterEstimate]
    fit_percent: dict[str, float]
    condition_number: float
    correlations: dict[str, Any]
    warnings: list[str]
    logs: list[LogInfo]
    estimates: dict[str, MethodResult]
    whiteness: dict[str, Whiteness]
    base_params: ModelParams
    validate: float
    filter: str
    device: DeviceSettings | None = None

    def to_dict(self) -> dict[str, Any]:
        """The ``--json`` document (shape fixed by issue 3)."""
        est = {}
        for m, r in self.estimates.items():
            est[m] = {n: {"value": r.values[n], "std": r.stds.get(n),
                          "naive_std": r.naive_stds.get(n)} for n in r.free}
            est[m]["_fit_percent_validation"] = r.fit_percent_validation
        return {
            "parameters": {n: p.to_dict() for n, p in self.parameters.items()},
            "fit_percent": self.fit_percent,
            "method": self.method,
            "reported_from": self.chosen,
            "condition_number": self.condition_number,
            "correlations": self.correlations,
            "warnings": self.warnings,
            "estimates": est,
            "whiteness": {k: vars(w) for k, w in self.whiteness.items()},
            "logs": [vars(li) for li in self.logs],
            "validate_fraction": self.validate,
            "filter": self.filter,
            "model": model_dict(self.model_params()),
            **({"device": self.device.to_dict()} if self.device is not None else {}),
            "device_params": self.params.to_dict(),
        }

    @property
    def params(self) -> DeviceParams:
        """The identified device physics, for any session: pass it on to the analyses.

        The inertia and gravity moment become the forearm's own (the first log's
        totals less its load), so that each session adds its own load again. The
        device file's settings (nominal gain, supply pressure, motor limit) and the
        session facts are not part of it.
        """
        m = self.model_params()
        b = self.base_params
        values = {n: getattr(m, n) for n in IDENTIFIED_PHYSICS}
        values["forearm_inertia_kgm2"] = m.J_kgm2 - b.load_kg * b.load_arm_m**2
        gp = self.parameters["gravity_moment_Nm"]
        g_default = b.gravity_torque_max_Nm
        if not gp.fixed or abs(gp.value - g_default) > 1e-9 * max(1.0, g_default):
            values["forearm_gravity_moment_Nm"] = (gp.value
                                                   - b.load_kg * b.load_arm_m * b.gravity_m_s2)
        std = {n: p.std for n, p in self.parameters.items()
               if p.std is not None and math.isfinite(p.std)}
        prov: dict[str, Any] = {
            "method": self.method, "validate_fraction": self.validate,
            "logs": [li.path for li in self.logs], "loads_kg": [li.load_kg for li in self.logs],
            "inertia_kgm2": [li.inertia_kgm2 for li in self.logs],
            "free": [n for n, p in self.parameters.items() if not p.fixed and p.identifiable],
            "not_identifiable": [n for n, p in self.parameters.items() if not p.identifiable],
            "fixed": [n for n, p in self.parameters.items() if p.fixed],
        }
        for k, val in self.fit_percent.items():
            if math.isfinite(val):
                prov[f"fit_percent_{k}"] = val
        if math.isfinite(self.condition_number):
            prov["condition_number"] = self.condition_number
        prov["warnings"] = len(self.warnings)
        return DeviceParams(values=values, std=std, provenance=prov)

    def model_params(self) -> ModelParams:
        """The first log's model with the identified values (``inertia_kgm2`` fixed)."""
        v = {n: p.value for n, p in self.parameters.items()}
        return self.base_params.replace(
            viscous_friction_Nms=max(v["viscous_friction_Nms"], 0.0),
            coulomb_friction_Nm=max(v["coulomb_friction_Nm"], 0.0),
            muscle1_gain_N_per_bar=max(v["muscle1_gain_N_per_bar"], 0.0),
            muscle2_gain_N_per_bar=max(v["muscle2_gain_N_per_bar"], 0.0),
            motor_gain=max(v["motor_gain"], 0.0),
            pressure_time_constant_s=max(v["pressure_time_constant_s"], 0.0),
            inertia_kgm2=v["inertia_kgm2"], gravity_moment_Nm=v["gravity_moment_Nm"])


#: The physics an identification estimates (the inertia and gravity moment aside).
IDENTIFIED_PHYSICS = ("viscous_friction_Nms", "coulomb_friction_Nm", "muscle1_gain_N_per_bar",
                      "muscle2_gain_N_per_bar", "motor_gain", "pressure_time_constant_s")


# -- one log, prepared ---------------------------------------------------------------
@dataclass
class _Log:
    path: str
    p: ModelParams
    n: int
    n_train: int
    theta: np.ndarray
    p1: np.ndarray
    p2: np.ndarray
    u1: np.ndarray
    u2: np.ndarray
    u3: np.ndarray
    usable: np.ndarray      # inside a valid run, EDGE_TICKS from its ends
    theta_f: np.ndarray     # IDIM-filtered angle and its derivatives (NaN off runs)
    omega_f: np.ndarray
    acc_f: np.ndarray
    theta_gate: np.ndarray  # lightly filtered angle the gates switch on
    columns: np.ndarray     # (n, 7) IDIM regressors, filtered, one per PARAM_NAMES[:7]
    gate_start: np.ndarray  # DIDIM's M1 gate schedule (see _gate_schedule)
    cross_frac: np.ndarray
    dJ: float               # J of this log minus J of the first log (known masses)
    dG: float
    G_session: float
    idim_cutoff_Hz: float   # the IDIM filter's cut-off for this log (idim_cutoff_Hz)


def _runs(ok: np.ndarray) -> list[tuple[int, int]]:
    """``[start, stop)`` of each run of True in ``ok``."""
    d = np.diff(np.r_[0, ok.astype(np.int8), 0])
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def _gate_weights(gate_start: np.ndarray, cross_frac: np.ndarray) -> np.ndarray:
    """M1 gate as IDIM sees it: its mean over each sample's triangular window.

    The second difference of the angle at ``t_k`` weighs the torque over
    ``[t_k - ts, t_k + ts]`` with a triangle; a gate that flips at ``tc`` inside that
    window (timed by :func:`_gate_schedule`) counts with the triangle's share past it.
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


def _prepare(log: SessionLog, base: ModelParams, ref: ModelParams | None,
             validate: float, need_cmd: bool) -> _Log:
    path = str(log.path)
    log.require("angle_rad", analysis="identification")
    log.require("p1_bar", "p2_bar", analysis="identification (the muscle forces)")
    log.require("u1_N", "u2_N", "u3_Nm",
                analysis=("DIDIM identification (the commands drive the re-simulation)"
                          if need_cmd else "IDIM identification (the motor torque)"))
    p = base
    ts = p.sample_time_s
    S = log.signals
    theta = np.asarray(S["angle_rad"], dtype=np.float64)
    p1 = np.asarray(S["p1_bar"], dtype=np.float64)
    p2 = np.asarray(S["p2_bar"], dtype=np.float64)
    u1 = np.asarray(S["u1_N"], dtype=np.float64)
    u2 = np.asarray(S["u2_N"], dtype=np.float64)
    u3 = np.asarray(S["u3_Nm"], dtype=np.float64)
    n = len(theta)
    ok = np.isfinite(theta) & np.isfinite(p1) & np.isfinite(p2) & np.isfinite(u1) \
        & np.isfinite(u2) & np.isfinite(u3)
    min_run = 2 * EDGE_TICKS + int(1.0 / ts)
    runs = [(a, b) for a, b in _runs(ok) if b - a >= min_run]
    valid_s = sum(b - a - 2 * EDGE_TICKS for a, b in runs) * ts
    if valid_s < MIN_VALID_S:
        raise LogContentError(
            f"only {max(valid_s, 0.0):.1f} s of usable samples (angle, pressures and commands "
            f"all present, in runs of at least 1 s); identification needs at least "
            f"{MIN_VALID_S:g} s: record a longer session", path)
    span = float(np.nanmax(theta[ok]) - np.nanmin(theta[ok]))
    if span < MIN_MOTION_RAD:
        raise LogContentError(
            f"no motion: the angle spans {math.degrees(span):.2f}°; identification needs the "
            "joint to move (an excitation run: `exolog simulate excitation` shows one)", path)
    if np.nanmax(np.abs(p1[ok])) < MIN_PRESSURE_BAR and np.nanmax(np.abs(p2[ok])) < \
            MIN_PRESSURE_BAR:
        raise LogContentError(
            f"all muscle pressures are zero (below {MIN_PRESSURE_BAR} bar): the muscle gains "
            "cannot be identified; check the pressure sensors or record a session that uses "
            "the muscles", path)
    cutoff = idim_cutoff_Hz(theta, runs, ts)
    sos = lowpass_sos(4, cutoff, ts)
    sos_g = lowpass_sos(2, GATE_CUTOFF_HZ, ts)
    usable = np.zeros(n, dtype=bool)
    nanv = np.full(n, np.nan)
    theta_f, omega_f, acc_f, theta_gate = nanv.copy(), nanv.copy(), nanv.copy(), nanv.copy()
    cols = np.full((n, 7), np.nan)
    sgn_g = p.gravity_sign
    tmax = p.motor_torque_max_Nm
    theta_gate_all = np.full(n, np.nan)
    for a, b in runs:
        theta_gate_all[a:b] = signal.sosfiltfilt(sos_g, theta[a:b])
    gate_start, cross_frac = _gate_schedule(theta, theta_gate_all, p.theta0_rad)
    for a, b in runs:
        th = theta[a:b]
        tf = signal.sosfiltfilt(sos, th)
        tg = theta_gate_all[a:b]
        om = np.empty_like(tf)
        om[1:-1] = (tf[2:] - tf[:-2]) / (2 * ts)
        om[0], om[-1] = om[1], om[-2]
        ac = np.empty_like(tf)
        ac[1:-1] = (tf[2:] - 2 * tf[1:-1] + tf[:-2]) / ts**2
        ac[0], ac[-1] = ac[1], ac[-2]
        om_g = np.gradient(tg, ts)
        g1 = _gate_weights(gate_start[a:b], cross_frac[a:b])
        s = np.sin(tg)
        u3c = np.clip(u3[a:b], -tmax, tmax)
        u3h = 0.5 * (u3c + np.r_[u3c[0], u3c[:-1]])  # ZOH: the two ticks around t_k
        raw = np.column_stack([
            np.zeros_like(tf), np.zeros_like(tf),
            -np.tanh(om_g / SIGN_SMOOTH_RAD_S),
            p.muscle1_arm_m * s * g1 * p1[a:b],
            -p.muscle2_arm_m * s * (1.0 - g1) * p2[a:b],
            u3h,
            sgn_g * np.sin(th),
        ])
        f = signal.sosfiltfilt(sos, raw, axis=0)
        f[:, 0] = -ac
        f[:, 1] = -om
        cols[a:b] = f
        theta_f[a:b], omega_f[a:b], acc_f[a:b], theta_gate[a:b] = tf, om, ac, tg
        usable[a + EDGE_TICKS:b - EDGE_TICKS] = True
    n_train = int(round(n * (1.0 - validate)))
    J0 = p.forearm_mass_kg * p.forearm_com_m**2 + p.load_kg * p.load_arm_m**2
    G0 = (p.load_kg * p.load_arm_m + p.forearm_mass_kg * p.forearm_com_m) * p.gravity_m_s2
    if ref is None:
        dJ = dG = 0.0
    else:
        dJ = J0 - (ref.forearm_mass_kg * ref.forearm_com_m**2 + ref.load_kg * ref.load_arm_m**2)
        dG = G0 - (ref.load_kg * ref.load_arm_m
                   + ref.forearm_mass_kg * ref.forearm_com_m) * ref.gravity_m_s2
    return _Log(path, p, n, n_train, theta, p1, p2, u1, u2, u3, usable, theta_f, omega_f,
                acc_f, theta_gate, cols, gate_start, cross_frac, dJ, dG,
                p.gravity_torque_max_Nm, cutoff_Hz(cutoff, ts))


def idim_cutoff_Hz(theta: np.ndarray, runs: list[tuple[int, int]], ts: float) -> float:
    """IDIM's low-pass cut-off for this log's motion.

    The acceleration is a regressor measured with noise (the encoder's quantisation,
    differentiated twice), and least squares shrinks the inertia in proportion to
    the noise it lets through (errors in variables): with a fixed 10 Hz cut-off the
    slow 5 kg lifts came out 4 % light. The cut-off is set to five times the
    frequency below which 90 % of the speed's power lies (0.6 Hz on a lift, about
    3 Hz on an excitation run), kept within 3–10 Hz.
    """
    power = None
    for a, b in runs:
        if b - a < 16:
            continue
        v = np.diff(theta[a:b])
        spec = np.abs(np.fft.rfft(v - v.mean())) ** 2
        f = np.fft.rfftfreq(len(v), ts)
        # Runs differ in length: add their power on one frequency grid.
        grid = np.linspace(0.0, 0.5 / ts, 4096)
        part = np.interp(grid, f, np.cumsum(spec))
        power = part if power is None else power + part
    if power is None or power[-1] <= 0:
        return IDIM_CUTOFF_HZ
    f90 = float(grid[np.searchsorted(power / power[-1], 0.9)])
    return float(np.clip(IDIM_BANDWIDTH_FACTOR * f90, IDIM_CUTOFF_MIN_HZ, IDIM_CUTOFF_HZ))


# -- identifiability from the data ----------------------------------------------------
def _excitation_reasons(logs: list[_Log]) -> dict[str, str]:
    """Parameters the training data do not excite, with the reason."""
    ts = logs[0].p.sample_time_s
    need = MIN_ACTIVE_S / ts
    gate1 = gate2 = act1 = act2 = up = down = 0
    th0s = set()
    for L in logs:
        m = L.usable.copy()
        m[L.n_train:] = False
        tg = L.theta_gate[m]
        th0 = L.p.theta0_rad
        th0s.add(round(math.degrees(th0), 2))
        g1 = tg >= th0
        gate1 += int(g1.sum())
        gate2 += int((~g1).sum())
        act1 += int((g1 & (L.p1[m] > MIN_PRESSURE_BAR)).sum())
        act2 += int((~g1 & (L.p2[m] > MIN_PRESSURE_BAR)).sum())
        om = L.omega_f[m]
        up += int((om > MIN_SPEED_RAD_S).sum())
        down += int((om < -MIN_SPEED_RAD_S).sum())
    th0txt = "/".join(f"{t:g}°" for t in sorted(th0s))
    out: dict[str, str] = {}
    for k, name, gate, act, side in ((1, "muscle1_gain_N_per_bar", gate1, act1, "below"),
                                     (2, "muscle2_gain_N_per_bar", gate2, act2, "above")):
        if gate < need:
            out[name] = (f"M{k} never active: theta stayed {side} theta0 ({th0txt}) "
                         "in the data used for the fit")
        elif act < need:
            out[name] = (f"M{k} never active: its pressure stayed below {MIN_PRESSURE_BAR} bar "
                         f"while its gate was open (theta {'above' if k == 1 else 'below'} "
                         f"theta0)")
    if up < need or down < need:
        out["coulomb_friction_Nm"] = (
            f"no steady motion in both directions (|omega| > {MIN_SPEED_RAD_S} rad/s for "
            f"{up * ts:.1f} s flexing, {down * ts:.1f} s extending; need {MIN_ACTIVE_S:g} s each)")
    return out


# -- covariance --------------------------------------------------------------------------
def _jackknife_cov(Hb: np.ndarray, gb: np.ndarray) -> np.ndarray:
    """Delete-one-block jackknife covariance of a least-squares estimate, linearised.

    ``Hb[b] = X_b' X_b`` and ``gb[b] = X_b' r_b`` per block of consecutive rows (or
    segments). Leaving block ``b`` out moves the estimate by ``(H - H_b)^-1 g_b``
    (exact for a linear problem, one Gauss-Newton step for a nonlinear one); the
    spread of those moves, times ``(B - 1)/B``, is the covariance. Unlike the plain
    sandwich (which it resembles, with each block's own leverage taken out) it does
    not shrink when a few blocks carry most of the information, and it makes no
    assumption about the correlation *within* a block.
    """
    H = Hb.sum(axis=0)
    B = len(gb)
    d = np.empty_like(gb)
    for b in range(B):
        try:
            d[b] = np.linalg.solve(H - Hb[b], gb[b])
        except np.linalg.LinAlgError:
            d[b] = np.linalg.lstsq(H - Hb[b], gb[b], rcond=None)[0]
    d -= d.mean(axis=0)
    return (B - 1) / B * (d.T @ d)


def _corr(cov: np.ndarray) -> np.ndarray:
    d = np.sqrt(np.clip(np.diag(cov), 1e-300, None))
    return cov / np.outer(d, d)


def _whiteness(name: str, r: np.ndarray, max_lags: int = 10) -> Whiteness | None:
    r = r[np.isfinite(r)]
    n = len(r)
    if n < 20:
        return None
    m = int(min(max_lags, n // 5))
    r = r - r.mean()
    c0 = float(r @ r)
    if c0 <= 0:
        return None
    rho = np.array([float(r[:-l] @ r[l:]) / c0 for l in range(1, m + 1)])
    Q = n * (n + 2) * float(np.sum(rho**2 / (n - np.arange(1, m + 1))))
    pval = float(stats.chi2.sf(Q, m))
    return Whiteness(name, n, m, float(np.max(np.abs(rho))), 2.576 / math.sqrt(n), pval,
                     pval > 0.01)


def _fit_percent(y: np.ndarray, yhat: np.ndarray) -> float:
    spread = float(np.linalg.norm(y - y.mean())) if len(y) else 0.0
    if spread <= 0:
        return float("nan")
    return 100.0 * (1.0 - float(np.linalg.norm(y - yhat)) / spread)


# -- IDIM -------------------------------------------------------------------------------
def _idim(logs: list[_Log], free: list[str], values: dict[str, float],
          part: str = "train") -> MethodResult:
    """Least squares on the filtered inverse model; HAC sandwich covariance."""
    names7 = PARAM_NAMES[:7]
    fidx = [_IDX[n] for n in free if n in names7]
    fnames = [PARAM_NAMES[i] for i in fidx]
    rows_X, rows_y, blocks, per_log = [], [], [], []
    ts = logs[0].p.sample_time_s
    for L in logs:
        m = L.usable.copy()
        if part == "train":
            m[L.n_train:] = False
        else:
            m[:L.n_train + EDGE_TICKS] = False
        C = L.columns[m]
        q = np.array([values[n] for n in names7])
        # Known per-log offsets: J_i = J + dJ, G_i = G + dG.
        offset = C[:, 0] * L.dJ + C[:, 6] * L.dG
        fixed_mask = np.ones(7, dtype=bool)
        fixed_mask[fidx] = False
        y = -(C[:, fixed_mask] @ q[fixed_mask] + offset)
        rows_X.append(C[:, fidx])
        rows_y.append(y)
        idx = np.flatnonzero(m)
        blocks.append(idx // IDIM_BLOCK_TICKS)
        per_log.append(len(y))
    X = np.concatenate(rows_X)
    y = np.concatenate(rows_y)
    k = len(fidx)
    if k == 0 or len(y) <= k:
        raise LogContentError("nothing to fit: no free parameter or too few samples")
    scale = np.sqrt(np.sum(X**2, axis=0))
    scale[scale == 0] = 1.0
    Xs = X / scale
    theta_s, *_ = np.linalg.lstsq(Xs, y, rcond=None)
    est = theta_s / scale
    r = y - X @ est
    sv = np.linalg.svd(Xs, compute_uv=False)
    cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")
    H = X.T @ X
    g = X * r[:, None]
    # Blocks of JACK_BLOCK_S of each log: delete-one-block jackknife.
    blk_len = max(1, int(round(JACK_BLOCK_S / ts)))
    Hb, gb = [], []
    start = 0
    for ln, blk in zip(per_log, blocks):
        Xl = X[start:start + ln]
        gl = g[start:start + ln]
        start += ln
        if ln == 0:
            continue
        ids = (blk * IDIM_BLOCK_TICKS) // blk_len   # non-decreasing
        first = np.flatnonzero(np.r_[True, ids[1:] != ids[:-1]])
        G = np.add.reduceat(gl, first, axis=0)
        Hl = np.add.reduceat(Xl[:, :, None] * Xl[:, None, :], first, axis=0)
        Hb.append(Hl)
        gb.append(G)
    cov = _jackknife_cov(np.concatenate(Hb), np.concatenate(gb))
    naive = float(r @ r) / max(len(y) - k, 1) * np.linalg.pinv(H)
    vals = dict(values)
    for i, n in enumerate(fnames):
        vals[n] = float(est[i])
    res = MethodResult("idim", vals, {n: float(math.sqrt(max(cov[i, i], 0.0)))
                                      for i, n in enumerate(fnames)}, cov, fnames, cond,
                       {n: float(math.sqrt(max(naive[i, i], 0.0))) for i, n in enumerate(fnames)})
    res.fit_percent_train = _idim_score(logs, vals, "train")[0]
    return res


def _idim_residuals(L: _Log, vals: dict[str, float], part: str) -> tuple[np.ndarray, np.ndarray]:
    """Inertial torque ``J acc`` and its model prediction over ``part`` of one log."""
    m = L.usable.copy()
    if part == "train":
        m[L.n_train:] = False
    else:
        m[:L.n_train + EDGE_TICKS] = False
    C = L.columns[m]
    q = np.array([vals[n] for n in PARAM_NAMES[:7]])
    q = q.copy()
    q[0] += L.dJ
    q[6] += L.dG
    inertial = -C[:, 0] * q[0]
    pred = C[:, 1:] @ q[1:]
    return inertial, pred


def _idim_score(logs: list[_Log], vals: dict[str, float], part: str
                ) -> tuple[float, list[float], np.ndarray]:
    ys, ps, per, res = [], [], [], []
    for L in logs:
        y, pr = _idim_residuals(L, vals, part)
        ys.append(y)
        ps.append(pr)
        per.append(_fit_percent(y, pr))
        # One residual per filter period: the low-pass correlates neighbours, and the
        # whiteness check must not mistake the filter's memory for a model error.
        step = max(IDIM_BLOCK_TICKS, int(round(1.0 / (L.idim_cutoff_Hz * L.p.sample_time_s))))
        res.append((y - pr)[::step])
    y = np.concatenate(ys)
    pr = np.concatenate(ps)
    return _fit_percent(y, pr), per, np.concatenate(res) if res else np.zeros(0)


# -- DIDIM: the compiled multiple-shooting simulator ---------------------------------
@njit
def _accel(th: float, om: float, p1: float, p2: float, tau3: float, g1: float,
           q: np.ndarray, c: np.ndarray) -> float:
    # q = [J, b, fc, k1, k2, km, Gs, tau_p]; c = [L1, L2, theta0, tmax, ts, eps]
    s = math.sin(th)
    torque = (q[3] * p1 * g1 * c[0] - q[4] * p2 * (1.0 - g1) * c[1]) * s + tau3 \
        + q[6] * s - q[1] * om - q[2] * math.tanh(om / c[5])
    return torque / q[0]


@njit
def _rk4(th: float, om: float, ea: float, em: float, eb: float, h: float, a1: float,
         d1: float, a2: float, d2: float, tau3: float, g1: float, q: np.ndarray,
         c: np.ndarray) -> tuple[float, float]:
    """One RK4 step of the motion, the gate held at ``g1``.

    The pressures are the exact lag response within the tick, ``a + d exp(-t/tau_p)``;
    ``ea, em, eb`` are that exponential at the step's start, middle and end.
    """
    k1t = om
    k1o = _accel(th, om, a1 + d1 * ea, a2 + d2 * ea, tau3, g1, q, c)
    k2t = om + 0.5 * h * k1o
    k2o = _accel(th + 0.5 * h * k1t, k2t, a1 + d1 * em, a2 + d2 * em, tau3, g1, q, c)
    k3t = om + 0.5 * h * k2o
    k3o = _accel(th + 0.5 * h * k2t, k3t, a1 + d1 * em, a2 + d2 * em, tau3, g1, q, c)
    k4t = om + h * k3o
    k4o = _accel(th + h * k3t, k4t, a1 + d1 * eb, a2 + d2 * eb, tau3, g1, q, c)
    return (th + h * (k1t + 2.0 * k2t + 2.0 * k3t + k4t) / 6.0,
            om + h * (k1o + 2.0 * k2o + 2.0 * k3o + k4o) / 6.0)


@njit
def _lag(t: float, tau_p: float) -> float:
    return math.exp(-t / tau_p) if tau_p > 0.0 else 0.0


@njit
def _segments_kernel(q: np.ndarray, c: np.ndarray, starts: np.ndarray, seg_len: int,
                     x0: np.ndarray, gate_start: np.ndarray, cross_frac: np.ndarray,
                     pc1: np.ndarray, pc2: np.ndarray, u3: np.ndarray, nsub: int,
                     th_out: np.ndarray, p_out: np.ndarray) -> None:
    """Simulate every segment from its start state; write angle and pressures per tick.

    ``x0[s] = [theta, omega, p1, p2]`` at tick ``starts[s]``. The pressure follows its
    command exactly within a tick (``p = pc + (p_k - pc) exp(-t/tau_p)``); the motion
    is RK4 with ``nsub`` steps a tick. The M1 gate is ``gate_start[k]`` at the start of
    tick ``k`` and flips at the fraction ``cross_frac[k]`` of the tick (negative: no
    crossing), where the *measured* angle crossed ``theta0`` (see
    :func:`_gate_schedule`); the step is split there. Switched on the simulated angle
    instead, the gate would repel the simulation from the data (M1 pushes the arm up
    above ``theta0``, M2 down below it); switched at grid points, a 5 ms timing error
    of a 12 N·m jump moves a light arm's speed by tenths of a rad/s.
    """
    ts = c[4]
    tmax = c[3]
    tau_p = q[7]
    h = ts / nsub
    # The lag's exponential at every half step of a tick: the same for all ticks.
    E = np.empty(2 * nsub + 1)
    for m in range(2 * nsub + 1):
        E[m] = _lag(m * 0.5 * h, tau_p)
    e_tick = E[2 * nsub]
    for s in range(starts.shape[0]):
        k0 = starts[s]
        th = x0[s, 0]
        om = x0[s, 1]
        p1 = x0[s, 2]
        p2 = x0[s, 3]
        th_out[s, 0] = th
        p_out[s, 0, 0] = p1
        p_out[s, 0, 1] = p2
        for j in range(seg_len):
            k = k0 + j
            a1 = pc1[k]
            a2 = pc2[k]
            tau3 = q[5] * min(max(u3[k], -tmax), tmax)
            d1 = p1 - a1
            d2 = p2 - a2
            g1 = gate_start[k]
            fc = cross_frac[k]
            for i in range(nsub):
                t0 = i * h
                f0 = i / nsub
                f1 = (i + 1.0) / nsub
                if fc >= f0 and fc < f1:
                    hs = (fc - f0) * ts
                    tc = t0 + hs
                    th, om = _rk4(th, om, E[2 * i], _lag(t0 + 0.5 * hs, tau_p),
                                  _lag(tc, tau_p), hs, a1, d1, a2, d2, tau3, g1, q, c)
                    g1 = 1.0 - g1
                    th, om = _rk4(th, om, _lag(tc, tau_p), _lag(0.5 * (tc + t0 + h), tau_p),
                                  E[2 * i + 2], h - hs, a1, d1, a2, d2, tau3, g1, q, c)
                else:
                    th, om = _rk4(th, om, E[2 * i], E[2 * i + 1], E[2 * i + 2], h, a1, d1,
                                  a2, d2, tau3, g1, q, c)
            p1 = a1 + d1 * e_tick
            p2 = a2 + d2 * e_tick
            th_out[s, j + 1] = th
            p_out[s, j + 1, 0] = p1
            p_out[s, j + 1, 1] = p2


def _gate_schedule(theta: np.ndarray, theta_gate: np.ndarray, theta0: float
                   ) -> tuple[np.ndarray, np.ndarray]:
    """M1 gate at each tick's start and the fraction of the tick where it flips.

    A crossing of ``theta0`` is found on the lightly filtered angle, then timed on
    the raw samples around it (eight) by the root of a cubic spline through them:
    on simulated data it times a crossing to 0.2 ms rms, against 0.7 ms for a
    straight line between two samples (a light arm's speed moves by 0.01 rad/s for
    each 0.1 ms a 12 N·m gate jump is mistimed).
    """
    n = len(theta)
    tg = np.where(np.isfinite(theta_gate), theta_gate, theta0 + 1.0)
    above = tg >= theta0
    gate_start = above.astype(np.float64)
    frac = np.full(n, -1.0)
    ks = np.flatnonzero(above[1:] != above[:-1])
    for k in ks:
        lo, hi = k - 3, k + 5
        tc = k + 0.5
        if lo >= 0 and hi <= n and np.all(np.isfinite(theta[lo:hi])):
            y = theta[lo:hi] - theta0
            roots = [float(r) for r in interpolate.CubicSpline(np.arange(-3, 5), y).roots()
                     if -1.0 <= r < 2.0]
            if roots:
                tc = k + min(roots, key=lambda r: abs(r - 0.5))
        kk = int(math.floor(tc))
        old = gate_start[k]
        for j in range(max(k - 1, 0), min(k + 3, n)):
            gate_start[j] = old if j <= tc else 1.0 - old
        if 0 <= kk < n:
            frac[kk] = tc - kk
    return gate_start, frac


@dataclass
class _Segs:
    """Segments of one log, ready for the kernel."""

    log: _Log
    starts: np.ndarray
    x0: np.ndarray
    theta_meas: np.ndarray  # (nseg, L+1)
    p_meas: np.ndarray      # (nseg, L+1, 2)
    pc1: np.ndarray
    pc2: np.ndarray
    u3: np.ndarray
    gate_start: np.ndarray
    cross_frac: np.ndarray
    consts: np.ndarray


def _segments(L: _Log, seg_len: int, part: str) -> _Segs:
    u = L.usable
    n = L.n
    lo, hi = (0, L.n_train) if part == "train" else (L.n_train, n)
    starts = []
    for a, b in _runs(u[lo:hi]):
        a += lo
        b += lo
        starts.extend(range(a, b - seg_len, seg_len))
    st = np.asarray(starts, dtype=np.int64)
    p = L.p
    idx = st[:, None] + np.arange(seg_len + 1)[None, :]
    x0 = np.column_stack([L.theta_f[st], L.omega_f[st], L.p1[st], L.p2[st]]) if len(st) \
        else np.zeros((0, 4))
    pc1 = np.clip(np.nan_to_num(L.u1) / p.muscle_nominal_gain_N_per_bar, 0.0,
                  p.supply_pressure_bar)
    pc2 = np.clip(np.nan_to_num(L.u2) / p.muscle_nominal_gain_N_per_bar, 0.0,
                  p.supply_pressure_bar)
    consts = np.array([p.muscle1_arm_m, p.muscle2_arm_m, p.theta0_rad, p.motor_torque_max_Nm,
                       p.sample_time_s, SIGN_SMOOTH_RAD_S])
    return _Segs(L, st, np.ascontiguousarray(x0), L.theta[idx],
                 np.stack([L.p1[idx], L.p2[idx]], axis=-1), pc1, pc2,
                 np.nan_to_num(L.u3), L.gate_start, L.cross_frac, consts)


def _subset(sg: _Segs, stride: int) -> _Segs:
    """Every ``stride``-th segment of ``sg``."""
    return _Segs(sg.log, np.ascontiguousarray(sg.starts[::stride]),
                 np.ascontiguousarray(sg.x0[::stride]), sg.theta_meas[::stride],
                 sg.p_meas[::stride], sg.pc1, sg.pc2, sg.u3, sg.gate_start, sg.cross_frac,
                 sg.consts)


def _start_pressures(sg: _Segs, tau_p_s: float) -> None:
    """Set each segment's start pressures from the whole log's valve simulation.

    The pressure is a stable first-order lag of its command, so it is simulated over
    the whole log (exactly per tick: ``p(k+1) = pc(k) + (p(k) - pc(k)) e^(-ts/tau_p)``)
    rather than restarted from a measured sample, whose 0.01 bar of noise would give
    a light arm a speed error of 0.1 rad/s at each segment's start.
    """
    L = sg.log
    e = math.exp(-L.p.sample_time_s / tau_p_s) if tau_p_s > 0 else 0.0
    if len(sg.starts) == 0:
        return
    for i, (pc, pm) in enumerate(((sg.pc1, L.p1), (sg.pc2, L.p2))):
        p0 = float(pm[0]) if math.isfinite(pm[0]) else float(pc[0])
        ps, _ = signal.lfilter([0.0, 1.0 - e], [1.0, -e], pc, zi=np.array([p0]))
        sg.x0[:, 2 + i] = ps[sg.starts]


def _log_q(vals: dict[str, float], L: _Log) -> np.ndarray:
    return np.array([vals["inertia_kgm2"] + L.dJ, vals["viscous_friction_Nms"],
                     vals["coulomb_friction_Nm"], vals["muscle1_gain_N_per_bar"],
                     vals["muscle2_gain_N_per_bar"], vals["motor_gain"],
                     L.p.gravity_sign * (vals["gravity_moment_Nm"] + L.dG),
                     vals["pressure_time_constant_s"]])


def _simulate(sg: _Segs, q: np.ndarray, seg_len: int) -> tuple[np.ndarray, np.ndarray]:
    ns = len(sg.starts)
    th = np.empty((ns, seg_len + 1))
    pp = np.empty((ns, seg_len + 1, 2))
    _segments_kernel(q, sg.consts, sg.starts, seg_len, sg.x0, sg.gate_start, sg.cross_frac,
                     sg.pc1, sg.pc2, sg.u3, RK4_STEPS_PER_TICK, th, pp)
    return th, pp


def _projector(seg_len: int, step: int) -> tuple[np.ndarray, np.ndarray]:
    """Ticks of a segment that enter the residual, and the projector off ``[1, t]``."""
    j = np.arange(step, seg_len + 1, step)
    A = np.column_stack([np.ones(len(j)), j / seg_len])
    P = np.eye(len(j)) - A @ np.linalg.solve(A.T @ A, A.T)
    return j, P


class _Didim:
    """Residuals of the multiple-shooting output error, for ``least_squares``."""

    def __init__(self, segs: list[_Segs], free: list[str], values: dict[str, float],
                 seg_len: int, step: int = 2) -> None:
        self.segs = segs
        self.free = free
        self.values = dict(values)
        self.seg_len = seg_len
        self.j, self.P = _projector(seg_len, step)
        self.w_theta = 1.0
        self.w_p = 1.0
        self.evals = 0
        self.basis: dict[int, np.ndarray] = {}

    def set_basis(self, x: np.ndarray) -> None:
        """Per segment, an orthonormal basis of the angle's response to its start state.

        Variable projection: each segment's start angle and speed are nuisance
        parameters; the residual is projected off their sensitivities (found by
        perturbing the start state at ``x``), which a gravity-loaded arm bends well
        away from ``[1, t]`` within 0.4 s.
        """
        v = self._vals(x)
        for sg in self.segs:
            if len(sg.starts) == 0:
                continue
            _start_pressures(sg, v["pressure_time_constant_s"])
            q = _log_q(v, sg.log)
            base, _ = _simulate(sg, q, self.seg_len)
            cols = []
            for i, d in ((0, 1e-4), (1, 1e-3)):
                keep = sg.x0.copy()
                sg.x0[:, i] += d
                th, _ = _simulate(sg, q, self.seg_len)
                sg.x0[:] = keep
                cols.append((th[:, self.j] - base[:, self.j]) / d)
            S = np.stack(cols, axis=-1)
            self.basis[id(sg)] = np.linalg.qr(S)[0]

    def _vals(self, x: np.ndarray) -> dict[str, float]:
        v = dict(self.values)
        for n, xi in zip(self.free, x):
            v[n] = float(xi)
        return v

    def parts(self, x: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per log: projected angle residuals ``(nseg, m)`` and pressure ``(nseg, m, 2)``."""
        v = self._vals(x)
        out = []
        for sg in self.segs:
            _start_pressures(sg, v["pressure_time_constant_s"])
            th, pp = _simulate(sg, _log_q(v, sg.log), self.seg_len)
            ra = th[:, self.j] - sg.theta_meas[:, self.j]
            Q = self.basis.get(id(sg))
            if Q is None:
                ra = ra @ self.P
            else:
                ra = ra - np.einsum("smi,si->sm", Q, np.einsum("smi,sm->si", Q, ra))
            rp = pp[:, self.j] - sg.p_meas[:, self.j]
            out.append((ra, rp))
        self.evals += 1
        return out

    def seg_scores_layout(self) -> list[int]:
        return [len(sg.starts) for sg in self.segs]

    def residual(self, x: np.ndarray) -> np.ndarray:
        parts = self.parts(x)
        return np.concatenate([np.concatenate([self.w_theta * ra.ravel(), self.w_p * rp.ravel()])
                               for ra, rp in parts])

    def steps(self, x: np.ndarray) -> np.ndarray:
        return np.maximum(np.abs(x), np.array([_TYPICAL[n] for n in self.free])) * 1e-6

    def jacobian(self, x: np.ndarray, r0: np.ndarray | None = None) -> np.ndarray:
        if r0 is None:
            r0 = self.residual(x)
        h = self.steps(x)

        def col(i: int) -> np.ndarray:
            xp = x.copy()
            xp[i] += h[i]
            return (self.residual(xp) - r0) / h[i]

        with ThreadPoolExecutor(THREADS) as ex:
            cols = list(ex.map(col, range(len(x))))
        return np.column_stack(cols)


_TYPICAL = {"inertia_kgm2": 0.01, "viscous_friction_Nms": 0.01, "coulomb_friction_Nm": 0.01,
            "muscle1_gain_N_per_bar": 10.0, "muscle2_gain_N_per_bar": 10.0, "motor_gain": 0.01,
            "gravity_moment_Nm": 0.1, "pressure_time_constant_s": 0.001}


def _didim(logs: list[_Log], free: list[str], values: dict[str, float], start: dict[str, float],
           progress: Callable[[int, int], None] | None = None) -> tuple[MethodResult, _Didim,
                                                                        list[_Segs]]:
    ts = logs[0].p.sample_time_s
    seg_len = max(4, int(round(SEGMENT_S / ts)))
    segs = [_segments(L, seg_len, "train") for L in logs]
    total = sum(len(s.starts) for s in segs)
    if total > MAX_DIDIM_SEGMENTS:
        # Past MAX_DIDIM_SEGMENTS the estimate is far more precise than the model is
        # right (see the module docstring): fit a subset spread evenly over the logs.
        stride = int(math.ceil(total / MAX_DIDIM_SEGMENTS))
        segs = [_subset(s, stride) for s in segs]
    if sum(len(s.starts) for s in segs) < 4:
        raise LogContentError("too few usable 0.4 s segments for DIDIM; record a longer session",
                              logs[0].path)
    prob = _Didim(segs, free, values, seg_len)
    lo = np.array([_LOWER.get(n, 0.0) for n in free])
    hi = np.array([_UPPER.get(n, np.inf) for n in free])
    x0 = np.array([start[n] for n in free], dtype=np.float64)
    inside_lo = np.where(np.isfinite(lo), lo + 1e-12 + 1e-9 * np.abs(np.nan_to_num(lo)), -np.inf)
    x0 = np.clip(x0, inside_lo, np.where(np.isfinite(hi), hi * 0.999, np.inf))
    prob.set_basis(x0)
    # Weights: inverse RMS of each kind of residual at the start (only relative
    # weights matter; the sandwich covariance does not rely on them).
    parts = prob.parts(x0)
    ra = np.concatenate([a.ravel() for a, _ in parts])
    rp = np.concatenate([b.ravel() for _, b in parts])
    prob.w_theta = 1.0 / max(float(np.sqrt(np.mean(ra**2))), 1e-5)
    prob.w_p = 1.0 / max(float(np.sqrt(np.mean(rp**2))), 1e-3)
    cache: dict[bytes, np.ndarray] = {}

    def fun(x: np.ndarray) -> np.ndarray:
        r = prob.residual(x)
        cache.clear()
        cache[x.tobytes()] = r
        return r

    def jac(x: np.ndarray) -> np.ndarray:
        r0 = cache.get(x.tobytes())
        if progress is not None:
            progress(prob.evals, prob.evals + len(x) + 1)
        return prob.jacobian(x, r0)

    sol = optimize.least_squares(fun, x0, jac=jac, bounds=(lo, hi), method="trf",
                                 x_scale="jac", xtol=1e-8, ftol=1e-8, gtol=1e-8,
                                 max_nfev=30)
    x = sol.x
    Jm = np.asarray(sol.jac)   # the Jacobian at the solution
    r = np.asarray(sol.fun)
    # Jackknife over blocks of consecutive segments of each log.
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
        Hs = np.einsum("sik,sil->skl", Js, Js)
        gs = np.einsum("sik,si->sk", Js, rs)
        ids = np.arange(ns) // per_blk
        nb = int(ids.max()) + 1 if ns else 0
        Hl = np.zeros((nb, k, k))
        G = np.zeros((nb, k))
        np.add.at(Hl, ids, Hs)
        np.add.at(G, ids, gs)
        Hb.append(Hl)
        gb.append(G)
    cov = _jackknife_cov(np.concatenate(Hb), np.concatenate(gb))
    naive = float(r @ r) / max(len(r) - k, 1) * np.linalg.pinv(H)
    sc = np.sqrt(np.clip(np.diag(H), 1e-300, None))
    sv = np.linalg.svd(Jm / sc, compute_uv=False)
    cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")
    vals = prob._vals(x)
    res = MethodResult("didim", vals, {n: float(math.sqrt(max(cov[i, i], 0.0)))
                                       for i, n in enumerate(free)}, cov, list(free), cond,
                       {n: float(math.sqrt(max(naive[i, i], 0.0))) for i, n in enumerate(free)},
                       iterations=int(sol.nfev))
    res.fit_percent_train = _didim_score(segs, vals, seg_len)[0]
    return res, prob, segs


def _didim_score(segs: list[_Segs], vals: dict[str, float], seg_len: int
                 ) -> tuple[float, list[float], np.ndarray]:
    """Angle fit % of the segments (unprojected, as resim scores), and end errors."""
    ys, ps, per, ends = [], [], [], []
    for sg in segs:
        if len(sg.starts) == 0:
            per.append(float("nan"))
            continue
        _start_pressures(sg, vals["pressure_time_constant_s"])
        th, _ = _simulate(sg, _log_q(vals, sg.log), seg_len)
        y = sg.theta_meas[:, 1:].ravel()
        yh = th[:, 1:].ravel()
        ys.append(y)
        ps.append(yh)
        per.append(_fit_percent(y, yh))
        ends.append(th[:, -1] - sg.theta_meas[:, -1])
    if not ys:
        return float("nan"), per, np.zeros(0)
    return _fit_percent(np.concatenate(ys), np.concatenate(ps)), per, np.concatenate(ends)


# -- the public entry point ------------------------------------------------------------
def _check_names(names: list[str], what: str) -> None:
    for n in names:
        if n not in _IDX:
            raise UsageError(f"{what}: unknown parameter '{n}'; valid names: "
                             f"{', '.join(PARAM_NAMES)}")


def _prior(p: ModelParams) -> dict[str, float]:
    return {
        "inertia_kgm2": p.J_kgm2, "viscous_friction_Nms": p.viscous_friction_Nms,
        "coulomb_friction_Nm": p.coulomb_friction_Nm,
        "muscle1_gain_N_per_bar": p.muscle1_gain_N_per_bar,
        "muscle2_gain_N_per_bar": p.muscle2_gain_N_per_bar, "motor_gain": p.motor_gain,
        "gravity_moment_Nm": p.gravity_torque_max_Nm,
        "pressure_time_constant_s": p.pressure_time_constant_s,
    }


def identify_logs(sessions: list[SessionLog], free: list[str] | None = None,
                  fixed: dict[str, float] | None = None, method: str = "both",
                  validate: float = 0.3, params: DeviceParams | None = None,
                  device: DeviceSettings | None = None,
                  progress: Callable[[int, int], None] | None = None) -> IdentificationResult:
    """Identify the physical parameters of SPEC §5 from one or more session logs.

    Parameters
    ----------
    sessions : logs read by :func:`exolog.io.read_log`; they share the physical
        parameters, each with its own load (see the module docstring).
    free : names to estimate; ``None``: every parameter the data excite, except the
        scale parameters ``motor_gain`` and ``gravity_moment_Nm``.
    fixed : ``{name: value}`` held fixed (the value of the first log's load for
        ``inertia_kgm2`` and ``gravity_moment_Nm``).
    method : ``idim``, ``didim`` or ``both`` (IDIM, then DIDIM started from it).
    validate : fraction at the end of each log held out for validation, in (0, 1).
    params : device physics with the known values (and the starting point).
    device : the device file's settings (its motor limit, supply pressure, nominal gain).
    progress : called with ``(done, total)`` now and then.

    Returns
    -------
    IdentificationResult
    """
    fixed = dict(fixed or {})
    if method not in METHODS:
        raise UsageError(f"unknown method '{method}'; choose one of: {', '.join(METHODS)}")
    if not (isinstance(validate, (int, float)) and 0.0 < validate < 1.0):
        raise UsageError(f"--validate must be a fraction in (0, 1), got {validate}")
    if not sessions:
        raise UsageError("no log given")
    _check_names(list(fixed), "--fixed")
    if free is not None:
        _check_names(free, "--free")
        both = sorted(set(free) & set(fixed))
        if both:
            raise UsageError(f"{', '.join(both)} is both fixed and free; drop it from "
                             "--free or from --fixed")
    for n, v in fixed.items():
        if not math.isfinite(v) or v < 0 or (n == "inertia_kgm2" and v <= 0):
            raise UsageError(f"--fixed {n}={v}: must be a finite number >= 0"
                             + (" (> 0 for inertia)" if n == "inertia_kgm2" else ""))
    warnings: list[str] = []
    bases = []
    for s in sessions:
        resolved = session_model(s, params, device)
        bases.append(resolved.model)
        warnings.extend(resolved.warnings)
        if s.info is None:
            warnings.append(f"{s.path}: no /exo/session; load and geometry are the defaults "
                            f"({bases[-1].load_kg:g} kg)")
    need_cmd = method in ("didim", "both")
    logs = [_prepare(s, b, bases[0] if i else None, validate, need_cmd)
            for i, (s, b) in enumerate(zip(sessions, bases))]
    if progress is not None:
        progress(1, 10)
    prior = _prior(bases[0])
    if prior["pressure_time_constant_s"] <= 0:
        prior_tau_start = 0.02  # a start for the fit, not a prior value
    else:
        prior_tau_start = prior["pressure_time_constant_s"]
    values = dict(prior)
    values.update(fixed)

    # -- which parameters are free -------------------------------------------------
    reasons = _excitation_reasons(logs)
    if free is None:
        free_req = [n for n in PARAM_NAMES if n not in fixed and n not in SCALE_PARAMS]
        if method == "idim":
            free_req = [n for n in free_req if n not in DIDIM_ONLY]
        free_names = [n for n in free_req if n not in reasons]
    else:
        free_req = list(dict.fromkeys(free))
        free_names = [n for n in free_req if n not in reasons]
        for n in free_req:
            if n in reasons:
                warnings.append(f"{n} is not identifiable from these logs ({reasons[n]}); "
                                f"held at {values[n]:g}")
        if method == "idim" and any(n in DIDIM_ONLY for n in free_names):
            warnings.append("pressure_time_constant_s is fitted by DIDIM only; IDIM uses the "
                            "measured pressures")
            free_names = [n for n in free_names if n not in DIDIM_ONLY]
    motion = [n for n in free_names if n not in DIDIM_ONLY]
    scale_free = [n for n in PARAM_NAMES[:7] if n in motion]
    if len(scale_free) == 7:
        raise UsageError("all of inertia, friction, muscle and motor gains and gravity moment "
                         "are free: the data fix them only up to a common scale (SPEC §5); "
                         "fix one, e.g. --fixed motor_gain=1")
    if not free_names:
        raise UsageError("no free parameter left to identify (all fixed or not identifiable)")

    estimates: dict[str, MethodResult] = {}
    whiteness: dict[str, Whiteness] = {}
    fit: dict[str, float] = {}
    idim_res = didim_res = None
    if motion or method == "idim":
        idim_res = _idim(logs, motion, values) if motion else None
    if idim_res is not None:
        v_all, per, r_val = _idim_score(logs, idim_res.values, "validation")
        idim_res.fit_percent_validation = v_all
        idim_res.per_log_fit_percent = per
        idim_res.whiteness = _whiteness("idim torque residual, one per filter period (at least 0.1 s)",
                                        r_val)
        if method in ("idim", "both"):
            estimates["idim"] = idim_res
            fit["idim_torque_train"] = idim_res.fit_percent_train
            fit["idim_torque_validation"] = v_all
            if idim_res.whiteness:
                whiteness["idim"] = idim_res.whiteness
    if progress is not None:
        progress(3, 10)
    if method in ("didim", "both"):
        start = dict(values)
        start["pressure_time_constant_s"] = (values["pressure_time_constant_s"]
                                             if "pressure_time_constant_s" not in free_names
                                             else prior_tau_start)
        if idim_res is not None:
            for n in idim_res.free:
                v = idim_res.values[n]
                if math.isfinite(v):
                    lo_n = _LOWER.get(n, 0.0)
                    start[n] = max(v, lo_n * 1.01 + 1e-9) if math.isfinite(lo_n) else v
        didim_res, prob, segs = _didim(logs, free_names, values, start, progress)
        seg_len = prob.seg_len
        vsegs = [_segments(L, seg_len, "validation") for L in logs]
        v_all, per, ends = _didim_score(vsegs, didim_res.values, seg_len)
        didim_res.fit_percent_validation = v_all
        didim_res.per_log_fit_percent = per
        didim_res.whiteness = _whiteness("didim segment end error", ends)
        estimates["didim"] = didim_res
        fit["didim_angle_train"] = didim_res.fit_percent_train
        fit["didim_angle_validation"] = v_all
        if didim_res.whiteness:
            whiteness["didim"] = didim_res.whiteness
    if progress is not None:
        progress(9, 10)
    final = didim_res if didim_res is not None else idim_res
    assert final is not None
    chosen = final.method
    if method == "both" and idim_res is not None and didim_res is not None:
        final, chosen = _pick(idim_res, didim_res)

    # -- report ---------------------------------------------------------------------
    params: dict[str, ParameterEstimate] = {}
    for n in PARAM_NAMES:
        if n in final.free:
            params[n] = ParameterEstimate(n, final.values[n], final.stds[n], True, False)
        elif n in reasons and n not in fixed:
            params[n] = ParameterEstimate(n, values[n], None, False, False,
                                          reason=reasons[n] + f"; held at {values[n]:g}")
        elif n in DIDIM_ONLY and method == "idim" and n not in fixed:
            params[n] = ParameterEstimate(n, values[n], None, False, False,
                                          reason="fitted by DIDIM only (--method didim|both)")
        else:
            why = "given with --fixed" if n in fixed else (
                "fixed to set the scale (SPEC §5)" if n in SCALE_PARAMS and free is None
                else "not in --free")
            params[n] = ParameterEstimate(n, values[n], None, True, True, reason=why)
    corr = _corr(final.covariance) if len(final.free) else np.zeros((0, 0))
    correlations = {"names": list(final.free), "matrix": corr.round(4).tolist()}
    for i, a in enumerate(final.free):
        for j in range(i + 1, len(final.free)):
            if abs(corr[i, j]) > 0.95:
                warnings.append(f"{a} and {final.free[j]} are strongly correlated "
                                f"(r = {corr[i, j]:+.3f}): the data hardly tell them apart")
    if final.condition_number > 1e4:
        warnings.append(f"condition number {final.condition_number:.3g} is high: the excitation "
                        "is poor for the free parameters")
    for n in final.free:
        lo, hi = _LOWER.get(n, 0.0), _UPPER.get(n, math.inf)
        v = final.values[n]
        tol = 1e-6 * max(abs(v), _TYPICAL[n])
        if (math.isfinite(lo) and v <= lo + tol) or (math.isfinite(hi) and v >= hi - tol):
            where = ("at its bound" if lo - tol <= v <= hi + tol
                     else "outside its physical bounds (IDIM's least squares is unbounded)")
            warnings.append(f"{n} = {v:.4g} is {where} [{lo:g}, {hi:g}]: the data do not "
                            "pin it down")
    for n in final.free:
        sd = final.stds[n]
        v = final.values[n]
        if sd is not None and abs(v) > 0 and sd > 0.5 * abs(v) and n != "coulomb_friction_Nm":
            warnings.append(f"{n} is poorly determined: {v:.4g} ± {sd:.2g}")
    if idim_res is not None and didim_res is not None:
        for n in idim_res.free:
            if n not in didim_res.free:
                continue
            a, b = idim_res.values[n], didim_res.values[n]
            s = math.hypot(idim_res.stds[n], didim_res.stds[n])
            if abs(a - b) > 3 * s and abs(a - b) > 1e-9:
                warnings.append(f"IDIM and DIDIM disagree on {n}: {a:.5g} ± {idim_res.stds[n]:.2g}"
                                f" against {b:.5g} ± {didim_res.stds[n]:.2g}")
    for key, w in whiteness.items():
        if not w.white:
            warnings.append(f"{key.upper()} validation residuals are not white (Ljung-Box p = "
                            f"{w.ljung_box_p:.2g}, largest autocorrelation {w.max_abs_autocorrelation:.2f}"
                            "): the model misses something (a wrong fixed value, unmodelled "
                            "dynamics)")
    warnings += _check_fixed(logs, motion, values, fixed, free)
    infos = []
    ts = logs[0].p.sample_time_s
    seg_len = max(4, int(round(SEGMENT_S / ts)))
    for i, L in enumerate(logs):
        fp = {}
        if idim_res is not None and "idim" in estimates:
            fp["idim_torque_validation"] = idim_res.per_log_fit_percent[i]
        if didim_res is not None:
            fp["didim_angle_validation"] = didim_res.per_log_fit_percent[i]
        ntr = int(L.usable[:L.n_train].sum())
        nva = int(L.usable[L.n_train:].sum())
        infos.append(LogInfo(
            L.path, float(L.n * ts), L.p.load_kg, float(L.usable.sum() * ts), ntr, nva,
            len(_segments(L, seg_len, "train").starts) if didim_res is not None else 0,
            len(_segments(L, seg_len, "validation").starts) if didim_res is not None else 0,
            float(final.values["inertia_kgm2"] + L.dJ),
            float(final.values["gravity_moment_Nm"] + L.dG), fp))
    if progress is not None:
        progress(10, 10)
    return IdentificationResult(
        method=method, chosen=chosen, parameters=params, fit_percent=fit,
        condition_number=final.condition_number, correlations=correlations,
        warnings=warnings, logs=infos, estimates=estimates, whiteness=whiteness,
        base_params=bases[0], validate=float(validate), device=device,
        filter=(f"zero-phase Butterworth low-pass, order 4 at "
                f"{', '.join(f'{L.idim_cutoff_Hz:.2g}' for L in logs)} Hz (sosfiltfilt; "
                "five times the motion's 90 % bandwidth, within 3-10 Hz), "
                "applied to every IDIM column; central differences"),
    )


def _pick(idim: MethodResult, didim: MethodResult) -> tuple[MethodResult, str]:
    """``both``: the method with the smaller mean relative std on the shared parameters.

    Which is the more precise depends on the session: on a light excitation run IDIM
    (filtered, 100 Hz) pins the inertia to 0.5 % and DIDIM, whose 0.4 s segments lose
    their start state to the projection, to 2–5 %; on a 5 kg lift it is the other way
    round. ``tau_p`` comes from DIDIM either way (IDIM does not see it).
    """
    shared = [n for n in idim.free if n in didim.free]

    def score(r: MethodResult) -> float:
        rel = [r.stds[n] / max(abs(r.values[n]), _TYPICAL[n]) for n in shared]
        return float(np.mean(rel)) if rel else math.inf

    if score(idim) >= score(didim):
        return didim, "didim"
    k = len(didim.free)
    vals = dict(didim.values)
    vals.update({n: idim.values[n] for n in idim.free})
    free = list(idim.free) + [n for n in didim.free if n not in idim.free]
    stds = {n: (idim.stds[n] if n in idim.free else didim.stds[n]) for n in free}
    cov = np.zeros((len(free), len(free)))
    ni = len(idim.free)
    cov[:ni, :ni] = idim.covariance
    for a, n in enumerate(free[ni:], start=ni):
        j = didim.free.index(n)
        cov[a, a] = didim.covariance[j, j]
    del k
    merged = MethodResult("idim (tau_p from didim)", vals, stds, cov, free,
                          idim.condition_number, {})
    return merged, "idim"


def _check_fixed(logs: list[_Log], motion: list[str], values: dict[str, float],
                 fixed: dict[str, float], free: list[str] | None) -> list[str]:
    """Free each fixed scale parameter in turn (IDIM): warn where the data contradict it."""
    out = []
    for n in SCALE_PARAMS:
        if n in motion:
            continue
        others = [m for m in SCALE_PARAMS if m != n]
        if any(o in motion for o in others):
            continue  # the other scale parameter is free: freeing this one loses the scale
        try:
            r = _idim(logs, motion + [n], values)
        except (LogContentError, np.linalg.LinAlgError):
            continue
        est, sd, val = r.values[n], r.stds[n], values[n]
        if abs(est - val) > max(4.0 * sd, 0.03 * abs(val)):
            src = "given with --fixed" if n in fixed else "from the session's load and geometry"
            out.append(f"the data contradict the fixed {n} = {val:.5g} ({src}): freed, it "
                       f"comes out {est:.5g} ± {sd:.2g}; check the load or the value")
    return out


# -- output ---------------------------------------------------------------------------
def format_identification(result: IdentificationResult) -> str:
    """A readable table of the estimates, fit and checks."""
    r = result
    lines = [f"identification ({r.method}; values from {r.chosen}) from {len(r.logs)} log(s), last "
             f"{100 * r.validate:g} % of each held out"]
    head = f"{'parameter':<26} {'value':>12} {'std':>10} {'unit':<10} status"
    lines += [head, "-" * len(head)]
    for n, p in r.parameters.items():
        sd = "" if p.std is None else f"{p.std:10.3g}"
        status = "fixed" if p.fixed else ("estimated" if p.identifiable else "NOT identifiable")
        if p.reason and not (p.identifiable and not p.fixed):
            status += f" ({p.reason})"
        lines.append(f"{n:<26} {p.value:12.6g} {sd:>10} {UNITS[n]:<10} {status}")
    if len(r.estimates) > 1:
        lines.append("")
        lines.append(f"{'by method':<26} " + " ".join(f"{m:>22}" for m in r.estimates))
        names = list(dict.fromkeys(n for m in r.estimates.values() for n in m.free))
        for n in names:
            cells = []
            for m in r.estimates.values():
                cells.append(f"{m.values[n]:12.6g} ± {m.stds[n]:<7.2g}" if n in m.free
                             else f"{'':>22}")
            lines.append(f"{n:<26} " + " ".join(f"{c:>22}" for c in cells))
    lines.append("")
    for k, v in r.fit_percent.items():
        lines.append(f"fit % {k:<28} {v:8.2f}")
    lines.append(f"condition number {r.condition_number:.3g}")
    for k, w in r.whiteness.items():
        lines.append(f"whiteness {k}: Ljung-Box p = {w.ljung_box_p:.3g} over {w.lags} lags "
                     f"({'white' if w.white else 'NOT white'})")
    for li in r.logs:
        fp = ", ".join(f"{k} {v:.1f} %" for k, v in li.fit_percent.items())
        lines.append(f"{li.path}: {li.duration_s:.1f} s, {li.load_kg:g} kg, J = "
                     f"{li.inertia_kgm2:.5g} kg·m², gravity moment {li.gravity_moment_Nm:.5g} N·m"
                     + (f"; {fp}" if fp else ""))
    return "\n".join(lines)


def write_params(result: IdentificationResult, path: str | Path) -> None:
    """Write the identified device physics as a parameters file.

    ``[model]`` holds the device's physics only (no load, geometry or sample time:
    those are each session's), ``[uncertainty]`` the standard deviations and
    ``[identification]`` the provenance: which logs and loads, which method.
    Written whole or not at all.
    """
    header = ("written by exolog identify: the device's physics, for any session; "
              "[uncertainty] holds standard deviations (block jackknife over 0.8 s blocks), "
              "[identification] where they came from")
    text = result.params.to_toml(header)
    atomic_write(path, lambda fh: fh.write(text.encode("utf-8")))


def _toml_str(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'
