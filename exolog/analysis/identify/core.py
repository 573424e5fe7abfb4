"""The identification pipeline: options, free set, valve, both force models, DIDIM, report."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Any, Callable

import numpy as np

from ..._malloc import trim
from ...errors import LogContentError, UsageError
from ...model.limits import MODEL as MODEL_RANGES
from ...io import SessionLog
from ...io.mapping import defaulted_facts
from ...dynamics.params import MUSCLE_MODELS, ModelParams
from ...dynamics.physics import DeviceParams
from ..blas import one_blas_thread
from ...dynamics.device import GEOMETRY, DeviceSettings
from ..session import session_model
from .checks import (correlation, lag1_autocorrelation, pick_method, whiteness_test,
                     widen_std)
from .data import PreparedLog, command_limits_warnings, excitation_reasons, prepare_log
from .didim import (DidimProblem, StartNotFinite, TooFewSegments, fit_didim, didim_score, make_segments, pressure_commands,
                    segment_length, segment_starts)
from .idim import IdimData, fit_idim, idim_score
from .names import (DIDIM_ONLY, IDX, LIMIT_NAMES, LINEAR_NAMES, LOWER, METHODS,
                    MIN_PRESSURE_BAR, MUSCLE_MODEL_CHOICES, MUSCLE_PARAMS, PARAM_NAMES,
                    SCALE_PARAMS, SHAPE_FREE_DEFAULT, SHAPE_NAMES, SHORT_RUN_REL_STD,
                    SHORT_RUN_S, TYPICAL, UPPER)
from .results import (IdentificationResult, LogInfo, MethodResult, ParameterEstimate)
from .valve import ValveEstimate, estimate_valve

#: ``auto`` prefers McKibben when its information criterion is lower by this much
#: (Kass and Raftery's "very strong" evidence) and its held-out fit is not worse.
IC_MARGIN = 10.0


@dataclass
class Options:
    """Checked options of one identification."""

    free: list[str] | None
    fixed: dict[str, float]
    limits: dict[str, float]
    method: str
    validate: float
    muscle_model: str


@dataclass
class ModelFit:
    """IDIM of one force model, for the comparison."""

    model: str
    result: MethodResult
    validation_fit_percent: float
    whiteness_p: float | None

    def to_dict(self) -> dict[str, object]:
        r = self.result
        return {"parameters": {n: {"value": r.values[n], "std": r.stds[n]} for n in r.free},
                "idim_torque_validation_fit_percent": self.validation_fit_percent,
                "ljung_box_p": self.whiteness_p,
                "white": None if self.whiteness_p is None else self.whiteness_p > 0.01,
                "bic": r.information_criterion}


@dataclass
class _State:
    """What the stages hand each other."""

    opts: Options
    logs: list[PreparedLog]
    bases: list[ModelParams]
    values: dict[str, float]
    reasons: dict[str, str]
    warnings: list[str] = field(default_factory=list)
    valve: ValveEstimate | None = None
    dead_ticks: int = 0
    device: DeviceSettings | None = None
    #: Shape parameters the device file fixes: name -> why (held, never fitted).
    device_fixed: dict[str, str] = field(default_factory=dict)
    #: Scale parameters freed by default (a gravity moment from a defaulted geometry).
    free_scale: list[str] = field(default_factory=list)


# -- options ----------------------------------------------------------------------------
def check_options(free: list[str] | None, fixed: dict[str, float] | None, method: str,
                  validate: float, muscle_model: str) -> Options:
    """Validate the command-line options (:class:`UsageError`, exit 2)."""
    fixed = dict(fixed or {})
    if method not in METHODS:
        raise UsageError(f"unknown method '{method}'; choose one of: {', '.join(METHODS)}")
    if muscle_model not in MUSCLE_MODEL_CHOICES:
        raise UsageError(f"unknown muscle model '{muscle_model}'; choose one of: "
                         f"{', '.join(MUSCLE_MODEL_CHOICES)}")
    if not (isinstance(validate, (int, float)) and 0.0 < validate < 1.0):
        raise UsageError(f"--validate must be a fraction in (0, 1), got {validate}")
    limits = {n: fixed.pop(n) for n in list(fixed) if n in LIMIT_NAMES}
    _check_names(list(fixed), "--fixed")
    if free is not None:
        _check_names(free, "--free")
        both = sorted(set(free) & set(fixed))
        if both:
            raise UsageError(f"{', '.join(both)} is both fixed and free; drop it from "
                             "--free or from --fixed")
    for n, v in fixed.items():
        lo = LOWER.get(n, 0.0)
        if not math.isfinite(v) or (math.isfinite(lo) and v < max(lo, 0.0) and n != "inertia_kgm2") \
                or (n == "inertia_kgm2" and v <= 0) or v > UPPER.get(n, math.inf):
            rng = "> 0" if n == "inertia_kgm2" else (
                "a finite number" if not math.isfinite(lo) else
                f"within [{max(lo, 0.0):g}, {UPPER.get(n, math.inf):g}]")
            raise UsageError(f"--fixed {n}={v}: must be {rng}")
    for n, v in limits.items():
        if not (math.isfinite(v) and v > 0):
            raise UsageError(f"--fixed {n}={v}: a device limit must be a positive number")
    return Options(free, fixed, limits, method, float(validate), muscle_model)


def _check_names(names: list[str], what: str) -> None:
    for n in names:
        if n not in IDX:
            raise UsageError(f"{what}: unknown parameter '{n}'; valid names: "
                             f"{', '.join(PARAM_NAMES + LIMIT_NAMES)}")


def prior(p: ModelParams) -> dict[str, float]:
    """Every parameter's value in ``p`` (the starting point and the held values)."""
    return {
        "inertia_kgm2": p.J_kgm2, "viscous_friction_Nms": p.viscous_friction_Nms,
        "coulomb_friction_Nm": p.coulomb_friction_Nm,
        "muscle1_gain_N_per_bar": p.muscle1_gain_N_per_bar,
        "muscle2_gain_N_per_bar": p.muscle2_gain_N_per_bar, "motor_gain": p.motor_gain,
        "gravity_moment_Nm": p.gravity_torque_max_Nm, "torque_offset_Nm": p.torque_offset_Nm,
        "pressure_time_constant_s": p.pressure_time_constant_s,
        "muscle_beta": p.muscle_beta, "muscle_contraction_per_rad": p.muscle_contraction_per_rad,
        "muscle_precontraction": p.muscle_precontraction,
        "valve_dead_time_s": p.valve_dead_time_s,
    }


def hold_device_shape(opts: Options, device: DeviceSettings | None,
                      bases: list[ModelParams], warnings: list[str]) -> dict[str, str]:
    """Hold the McKibben shape values the device file fixes: into ``opts.fixed``.

    The values are the resolved models' (``"geometry"`` derived from the first log's
    lever arms). ``--fixed`` wins over the device file, with a warning where they
    differ; ``--free`` naming a value the device fixes is a :class:`UsageError`.
    Returns ``{name: why}`` for the values held because of the device file.
    """
    if device is None or not device.fixed_shape:
        return {}
    where = device.source or "the device file"
    out = {}
    for n in device.fixed_shape:
        value = getattr(bases[0], n)
        if opts.free is not None and n in opts.free:
            raise UsageError(f"--free names {n}, which the device file {where} fixes at "
                             f"{value:g}; drop it from --free, or write {n} = \"identify\" in "
                             "the device file")
        if n in opts.fixed:
            if not math.isclose(opts.fixed[n], value, rel_tol=1e-9):
                warnings.append(f"--fixed {n}={opts.fixed[n]:g} overrides the device file "
                                f"{where}, which fixes it at {value:g}")
            continue
        derived = n == "muscle_contraction_per_rad" and \
            device.muscle_contraction_per_rad == GEOMETRY
        out[n] = f"fixed by the device file {where}" + (
            f" ({'pulley radius' if bases[0].joint_geometry == 'pulley' else 'lever arm'} / "
            f"rest length {device.muscle_rest_length_m:g} m)" if derived else "")
        opts.fixed[n] = value
        if any(not math.isclose(getattr(b, n), value, rel_tol=1e-9) for b in bases[1:]):
            warnings.append(f"{where}: {n} differs between the logs (their lever arms differ); "
                            f"the first log's {value:.4g} is held for all")
    return out


# -- stages ---------------------------------------------------------------------------
def _session_bases(sessions: list[SessionLog], params: DeviceParams | None,
                   device: DeviceSettings | None, limits: dict[str, float],
                   warnings: list[str]) -> list[ModelParams]:
    """Each session's model: its facts, the device physics and file, ``--fixed`` limits."""
    bases = []
    for s in sessions:
        resolved = session_model(s, params, device)
        b = resolved.model.replace(**limits) if limits else resolved.model
        bases.append(b)
        warnings.extend(resolved.warnings)
        if s.info is None:
            warnings.append(f"{s.path}: no /exo/session; load and geometry are the defaults "
                            f"({b.load_kg:g} kg)")
    return bases


def _zero_pressure_warnings(sessions: list[SessionLog], logs: list[PreparedLog]) -> list[str]:
    """A muscle commanded to work whose pressure never moved: a sensor to check."""
    out = []
    for s, L in zip(sessions, logs):
        for i in (1, 2):
            if f"muscle{i}" not in L.actuators.absent or not s.has(f"u{i}_N") \
                    or not s.has(f"p{i}_bar"):
                continue
            u = np.asarray(s.signals[f"u{i}_N"], dtype=np.float64)
            pc = np.nan_to_num(u) / L.p.muscle_nominal_gain_N_per_bar
            if float(np.max(pc, initial=0.0)) > 4 * MIN_PRESSURE_BAR:
                out.append(f"{L.path}: muscle {i} is commanded up to {float(pc.max()):.2g} bar "
                           f"but its pressure stays below {MIN_PRESSURE_BAR} bar; identified "
                           "without it: check its pressure sensor and valve")
    return out


def _estimate_valve(st: _State) -> None:
    """Dead time (whole ticks) and a start for ``tau_p`` from the valves' data."""
    ts = st.logs[0].ts
    fixed = st.opts.fixed
    if "valve_dead_time_s" in fixed:
        st.dead_ticks = int(round(fixed["valve_dead_time_s"] / ts))
    else:
        st.dead_ticks = int(round(st.values["valve_dead_time_s"] / ts))
    if "pressure_time_constant_s" in st.reasons:
        return
    series = []
    for L in st.logs:
        if not L.actuators.muscle_commands:
            continue
        pcs = pressure_commands(L)
        m = L.usable
        for i, (pm, on) in enumerate(((L.p1, L.actuators.muscle1), (L.p2, L.actuators.muscle2))):
            if on:
                series.append((np.where(m, pm, np.nan), pcs[i]))
    st.valve = estimate_valve(series, ts) if series else None
    if st.valve is not None and "valve_dead_time_s" not in fixed:
        st.dead_ticks = st.valve.dead_time_ticks
        st.values["valve_dead_time_s"] = st.dead_ticks * ts


def _free_default_gravity(st: _State, sessions: list[SessionLog]) -> None:
    """Fit the gravity moment when every session's geometry is exolog's default (a
    mapping gave none, or no /exo/session) and a motor sets the scale: a pendulum's
    3.7 N·m is not the paper's forearm's 0.35 N·m."""
    if st.opts.free is not None or "gravity_moment_Nm" in st.opts.fixed \
            or "motor_gain" in st.opts.fixed and st.opts.fixed["motor_gain"] == 0:
        return
    if not all(L.actuators.motor for L in st.logs):
        return
    if not all(s.info is None or "geometry" in defaulted_facts(s.warnings) for s in sessions):
        return
    st.free_scale.append("gravity_moment_Nm")
    st.warnings.append("gravity_moment_Nm is fitted, not held: the session's geometry is "
                       "exolog's default, not this device's (the motor gain sets the scale; "
                       "give the geometry, or --fixed gravity_moment_Nm=..., to hold it)")


def default_shape_free(fixed: dict[str, float]) -> tuple[str, ...]:
    """The McKibben shape parameters free by default, given the fixed ones.

    ``beta`` and ``c`` (:data:`SHAPE_FREE_DEFAULT`) unless fixed. With both fixed
    (by the device file or ``--fixed``) the force's quadratic in the travel leaves
    the gain and ``eps0`` to fit, and both are identifiable, so ``eps0`` is freed
    unless it is fixed too. With one of them fixed, ``eps0`` stays held: freeing it
    with ``c`` (or ``beta``) is identifiable on paper, but on the simulated McKibben
    plant the gain, ``c`` and ``eps0`` then correlate at 1.000.
    """
    shape = tuple(n for n in SHAPE_FREE_DEFAULT if n not in fixed)
    if not shape and "muscle_precontraction" not in fixed:
        shape = ("muscle_precontraction",)
    return shape


def _free_names(st: _State) -> tuple[list[str], list[str]]:
    """Free parameters requested and free parameters left (the data excite them)."""
    opts, reasons, values = st.opts, st.reasons, st.values
    fixed = opts.fixed
    if opts.free is None:
        req = [n for n in LINEAR_NAMES + DIDIM_ONLY + default_shape_free(fixed)
               if n not in fixed and (n not in SCALE_PARAMS or n in st.free_scale)]
        if opts.method == "idim":
            req = [n for n in req if n not in DIDIM_ONLY]
        free_names = [n for n in req if n not in reasons]
    else:
        req = list(dict.fromkeys(opts.free))
        free_names = [n for n in req if n not in reasons]
        for n in req:
            if n in reasons:
                st.warnings.append(f"{n} is not identifiable from these logs ({reasons[n]}); "
                                   f"held at {values[n]:g}")
        if "valve_dead_time_s" in free_names:
            free_names.remove("valve_dead_time_s")  # estimated from the valves, in ticks
        if opts.method == "idim" and any(n in DIDIM_ONLY for n in free_names):
            st.warnings.append("pressure_time_constant_s is fitted by DIDIM only; IDIM uses the "
                               "measured pressures")
            free_names = [n for n in free_names if n not in DIDIM_ONLY]
    shape = [n for n in free_names if n in SHAPE_NAMES]
    if len(shape) == 3 and any(n in free_names for n in ("muscle1_gain_N_per_bar",
                                                        "muscle2_gain_N_per_bar")):
        raise UsageError("muscle_beta, muscle_contraction_per_rad and muscle_precontraction "
                         "are all free: with the muscle gains free the McKibben force fixes "
                         "only three of the four (it is quadratic in the travel); fix one, "
                         "e.g. --fixed muscle_precontraction=0.02")
    if not any(n in free_names for n in ("muscle1_gain_N_per_bar", "muscle2_gain_N_per_bar")):
        free_names = [n for n in free_names if n not in SHAPE_NAMES]
    lin = [n for n in free_names if n in LINEAR_NAMES]
    # The scale needs one known nonzero term: a fixed zero (a horizontal axis's gravity
    # moment, a friction held at 0) sets none.
    if all(n in lin or n in reasons or values[n] == 0 for n in LINEAR_NAMES):
        raise UsageError("all of inertia, friction, muscle and motor gains and gravity moment "
                         "are free: the data fix them only up to a common scale; "
                         "fix one, e.g. --fixed motor_gain=1")
    if not free_names:
        raise UsageError("no free parameter left to identify (all fixed or not identifiable)")
    return req, free_names


def _models(st: _State, free_names: list[str]) -> list[str]:
    """Force models to fit: both for ``auto`` when the muscles work, else the one asked."""
    if not any(n in free_names for n in ("muscle1_gain_N_per_bar", "muscle2_gain_N_per_bar")):
        choice = st.opts.muscle_model
        return [st.bases[0].muscle_model if choice == "auto" else choice]
    if st.opts.muscle_model == "auto":
        return list(MUSCLE_MODELS)
    return [st.opts.muscle_model]


def _fit_models(st: _State, data: IdimData, motion: list[str], models: list[str]
                ) -> dict[str, ModelFit]:
    fits = {}
    for model in models:
        free = [n for n in motion if model == "mckibben" or n not in SHAPE_NAMES]
        r = fit_idim(data, free, st.values, model)
        v_all, per, r_val = idim_score(st.logs, r.values, "validation", model)
        r.fit_percent_validation = v_all
        r.per_log_fit_percent = per
        r.whiteness = whiteness_test(
            "idim torque residual, one per filter period (at least 0.1 s)", r_val)
        r.residual_rho = lag1_autocorrelation(r_val)
        fits[model] = ModelFit(model, r, v_all, r.whiteness.ljung_box_p if r.whiteness else None)
    return fits


def choose_model(fits: dict[str, ModelFit], requested: str) -> tuple[str, str]:
    """The force model reported, and why.

    ``auto`` takes ``mckibben`` when its information criterion is lower than the
    linear model's by :data:`IC_MARGIN` and its held-out fit is not worse; otherwise
    the linear model (fewer parameters, the paper's).
    """
    if len(fits) == 1:
        model = next(iter(fits))
        why = ("--muscle-model " + model) if requested != "auto" else \
            "the muscles are not identified in this session; the force model is not fitted"
        return model, why
    lin, mck = fits["linear"], fits["mckibben"]
    d_ic = lin.result.information_criterion - mck.result.information_criterion
    d_fit = mck.validation_fit_percent - lin.validation_fit_percent
    if d_ic > IC_MARGIN and not d_fit < 0:
        return "mckibben", (f"McKibben: its information criterion is lower by {d_ic:.1f} "
                            f"(> {IC_MARGIN:g}) and its held-out torque fit is "
                            f"{d_fit:+.2f} points better")
    if d_ic > IC_MARGIN:
        return "linear", (f"linear: McKibben's information criterion is lower by {d_ic:.1f} "
                          f"(> {IC_MARGIN:g}) but its held-out torque fit is "
                          f"{-d_fit:.2f} points worse; the simpler model is kept")
    ic = (f"lower by only {d_ic:.1f}" if d_ic > 0 else f"higher by {-d_ic:.1f}")
    return "linear", (f"linear: McKibben's information criterion is {ic} "
                      f"(needs to be lower by > {IC_MARGIN:g}); the simpler model is kept")


#: Below this an inertia is no joint's (the parameters files' range, exolog/model/limits.py).
INERTIA_MIN_KGM2 = MODEL_RANGES["inertia_kgm2"].lo


def _scale_source(n: str, st: _State) -> str:
    if n in st.opts.fixed:
        return "given with --fixed"
    if n == "motor_gain":
        return "the default"
    return "from the session's load and geometry"


def _explain_unphysical(st: _State, data: IdimData, motion: list[str], model: str,
                        r: MethodResult | None, path: str) -> str | None:
    """A non-physical inertia (negative, or below any joint's): which fixed value the
    data contradict, found by freeing each fixed scale value in turn.

    The gravity moment is tried first (a session fact a mapping often lacks), then
    the motor gain. A contradicted value that is only a default is returned, to be
    freed (with a warning); one given with ``--fixed``, or no value that explains it,
    is a :class:`LogContentError` quoting the estimate.
    """
    if r is None or "inertia_kgm2" not in r.free:
        return None
    J = r.values["inertia_kgm2"]
    if math.isfinite(J) and J >= INERTIA_MIN_KGM2:
        return None
    said = f"inertia_kgm2 comes out {J:.4g} kg·m² (IDIM), which no joint has"
    for n in ("gravity_moment_Nm", "motor_gain"):
        if n in motion or not _sets_scale([m for m in SCALE_PARAMS if m != n], motion,
                                          st.values, data):
            continue
        if n == "motor_gain" and not any(L.actuators.motor for L in data.logs):
            continue
        try:
            t = fit_idim(data, motion + [n], st.values, model, score=False)
        except (LogContentError, np.linalg.LinAlgError):
            continue
        Jt, est, sd = t.values["inertia_kgm2"], t.values[n], t.stds[n]
        if not (math.isfinite(Jt) and Jt >= INERTIA_MIN_KGM2 and math.isfinite(est)):
            continue
        why = (f"{said}: the data contradict the fixed {n} = {st.values[n]:.5g} "
               f"({_scale_source(n, st)}); freed, it comes out {est:.5g} ± {sd:.2g} "
               f"and the inertia {Jt:.5g} kg·m²")
        if n in st.opts.fixed:
            raise LogContentError(why + f"; drop --fixed {n}, or check the value", path)
        st.warnings.append(why + "; identified with it free (give the session's geometry "
                           "and load, or --fixed the right value)" if n == "gravity_moment_Nm"
                           else why + "; identified with it free (check the command's units)")
        return n
    raise LogContentError(
        f"{said}, and freeing the gravity moment or the motor gain does not explain it: "
        "the recorded torque does not explain the motion (check the signs and units of the "
        "angle and the commands in the mapping, or a force that was not recorded moved the "
        "joint)", path)


def _run_didim(st: _State, free_names: list[str], model: str, idim_res: MethodResult | None,
               prior_tau: float, progress) -> MethodResult:
    start = dict(st.values)
    start["pressure_time_constant_s"] = (st.values["pressure_time_constant_s"]
                                         if "pressure_time_constant_s" not in free_names
                                         else prior_tau)
    if idim_res is not None:
        for n in idim_res.free:
            v = idim_res.values[n]
            if math.isfinite(v):
                lo_n = LOWER.get(n, 0.0)
                start[n] = max(v, lo_n * 1.01 + 1e-9) if math.isfinite(lo_n) else v
    free = [n for n in free_names if model == "mckibben" or n not in SHAPE_NAMES]
    try:
        res, prob, _ = fit_didim(st.logs, free, st.values, start, model, st.dead_ticks,
                                 progress)
    except StartNotFinite as exc:
        # IDIM's estimate makes a segment diverge: start from the prior values instead
        # (the parameters file's, or exolog's defaults), checked the same way.
        fallback = dict(st.values)
        fallback["pressure_time_constant_s"] = start["pressure_time_constant_s"]
        try:
            res, prob, _ = fit_didim(st.logs, free, st.values, fallback, model,
                                     st.dead_ticks, progress)
        except StartNotFinite:
            raise LogContentError(
                f"DIDIM cannot start: {exc.args[0]}, and from the prior values too; "
                "use --method idim, or check the fixed values against the data",
                st.logs[0].path) from None
        st.warnings.append(f"DIDIM started from the prior values: {exc.args[0]}")
    seg_len = prob.seg_len
    vsegs = [make_segments(L, seg_len, "validation", st.dead_ticks) for L in st.logs]
    v_all, per, _ = didim_score(vsegs, res.values, seg_len, model)
    res.fit_percent_validation = v_all
    res.per_log_fit_percent = per
    ends = projected_end_errors(vsegs, res, st.values, seg_len, model)
    res.whiteness = whiteness_test("didim segment end error, start state projected out",
                                   ends)
    res.residual_rho = lag1_autocorrelation(ends)
    return res


def projected_end_errors(vsegs: list, res: MethodResult, values: dict[str, float],
                         seg_len: int, model: str) -> np.ndarray:
    """Each held-out segment's end error with its start angle and speed projected out,
    as the fit does.

    The plain end error carries the error of the start speed, which is a filtered
    encoder difference: it varies slowly, so consecutive segments share it and the
    end errors of a model that matches the plant exactly are correlated (the bundled
    lift failed the whiteness test, p = 0.047, and passes it projected, p = 0.32).
    Projected, what is left over a segment is what the model does not explain.
    """
    if sum(len(sg.starts) for sg in vsegs) == 0:
        return np.zeros(0)
    prob = DidimProblem(vsegs, list(res.free), values, seg_len, model)
    x = np.array([res.values[n] for n in res.free], dtype=np.float64)
    # Off [1, t] (no basis of simulated start responses): one simulation, not three,
    # and over 0.4 s the start state's effect is nearly that line.
    return np.concatenate([ra[:, -1] for ra, _ in prob.parts(x) if len(ra)])


def identify_logs(sessions: list[SessionLog], free: list[str] | None = None,
                  fixed: dict[str, float] | None = None, method: str = "both",
                  validate: float = 0.3, params: DeviceParams | None = None,
                  progress: Callable[[int, int], None] | None = None,
                  muscle_model: str = "auto", device: DeviceSettings | None = None
                  ) -> IdentificationResult:
    """Identify the physical parameters from one or more session logs.

    Parameters
    ----------
    sessions : logs read by :func:`exolog.io.read_log`; they share the physical
        parameters, each with its own load (see :mod:`exolog.analysis.identify`).
    free : names to estimate; ``None``: every parameter the data excite, except the
        scale parameters ``motor_gain`` and ``gravity_moment_Nm``.
    fixed : ``{name: value}`` held fixed (the value of the first log's load for
        ``inertia_kgm2`` and ``gravity_moment_Nm``); the device limits
        ``motor_torque_max_Nm`` and ``supply_pressure_bar`` may be set here too.
    method : ``idim``, ``didim`` or ``both`` (IDIM, then DIDIM started from it).
    validate : fraction at the end of each log held out for validation, in (0, 1).
    params : device physics with the known values (and the starting point).
    progress : called with ``(done, total)`` now and then.
    muscle_model : ``auto`` (fit both force models, report both, pick one),
        ``linear`` or ``mckibben``.
    device : device settings whose limits (motor torque, supply) apply, and whose
        fixed McKibben shape (beta, c, eps0) is held (:func:`hold_device_shape`).

    Returns
    -------
    IdentificationResult
    """
    if not sessions:
        raise UsageError("no log given")
    opts = check_options(free, fixed, method, validate, muscle_model)
    with one_blas_thread():
        return _identify(sessions, opts, params, progress, device)


def _identify(sessions: list[SessionLog], opts: Options, params: DeviceParams | None,
              progress: Callable[[int, int], None] | None, device: DeviceSettings | None
              ) -> IdentificationResult:
    """:func:`identify_logs` once its options are checked."""
    method = opts.method
    clock = [time.perf_counter()]
    timings: dict[str, float] = {}

    def lap(stage: str) -> None:
        now = time.perf_counter()
        timings[stage] = now - clock[0]
        clock[0] = now
        trim()  # a stage's temporaries are freed: give the heap's pages back (_malloc)

    warnings: list[str] = []
    bases = _session_bases(sessions, params, device, opts.limits, warnings)
    device_fixed = hold_device_shape(opts, device, bases, warnings)
    need_cmd = method in ("didim", "both")
    logs = [prepare_log(s, b, bases[0] if i else None, opts.validate, need_cmd)
            for i, (s, b) in enumerate(zip(sessions, bases))]
    warnings += _zero_pressure_warnings(sessions, logs)
    warnings += command_limits_warnings(logs)
    lap("prepare")
    if progress is not None:
        progress(1, 10)
    values = prior(bases[0])
    values.update(opts.fixed)
    st = _State(opts, logs, bases, values, excitation_reasons(logs), warnings, device=device,
                device_fixed=device_fixed)
    _estimate_valve(st)
    lap("valve")
    _free_default_gravity(st, sessions)
    req, free_names = _free_names(st)
    no_cmd = [L.path for L in logs if L.actuators.muscles and not L.actuators.muscle_commands]
    if need_cmd and no_cmd:
        why = ("the muscles worked but the log has no muscle commands (u1_N, u2_N), which "
               "DIDIM needs to re-simulate the valves")
        if method == "didim":
            raise LogContentError(why + "; use --method idim, or record /exo/command", no_cmd[0])
        st.warnings.append(f"{no_cmd[0]}: {why}; IDIM only")
        need_cmd = False
        free_names = [n for n in free_names if n not in DIDIM_ONLY]
    prior_tau = values["pressure_time_constant_s"]
    if prior_tau <= 0:
        prior_tau = st.valve.time_constant_s if st.valve and st.valve.time_constant_s > 0 \
            else 0.02  # a start for the fit, not a prior value
    motion = [n for n in free_names if n not in DIDIM_ONLY]
    data = IdimData(logs)
    models = _models(st, free_names)
    fits = _fit_models(st, data, motion, models) if motion else {}
    model, why_model = choose_model(fits, opts.muscle_model) if fits else (models[0], "")
    idim_res = fits[model].result if model in fits else None
    freed = _explain_unphysical(st, data, motion, model, idim_res, logs[0].path)
    if freed:  # a default scale value the data contradict: freed, and fitted again
        motion.append(freed)
        free_names.append(freed)
        fits = _fit_models(st, data, motion, models)
        model, why_model = choose_model(fits, opts.muscle_model)
        idim_res = fits[model].result
    lap("idim")
    if progress is not None:
        progress(3, 10)
    try:
        didim_res = _run_didim(st, free_names, model, idim_res, prior_tau, progress) \
            if need_cmd else None
    except TooFewSegments as exc:
        if method == "didim" or idim_res is None:
            raise
        st.warnings.append(f"{exc.args[0].split(';')[0]} ({logs[0].path}): IDIM only")
        didim_res = None
    if didim_res is not None and "inertia_kgm2" in didim_res.free \
            and not didim_res.values["inertia_kgm2"] >= INERTIA_MIN_KGM2:
        why = (f"DIDIM's inertia_kgm2 comes out {didim_res.values['inertia_kgm2']:.4g} kg·m², "
               "at its bound: the re-simulation does not follow these data")
        if method == "didim" or idim_res is None:
            raise LogContentError(why + "; try --method idim", logs[0].path)
        st.warnings.append(why + "; IDIM's estimate is reported")
        didim_res = None
    lap("didim")
    if progress is not None:
        progress(9, 10)
    result = _report(st, sessions, req, free_names, fits, model, why_model, idim_res,
                     didim_res, data)
    lap("report")
    result.timings_s = timings
    return result


# -- the report ---------------------------------------------------------------------------
def _report(st: _State, sessions, req, free_names, fits, model, why_model,
            idim_res: MethodResult | None, didim_res: MethodResult | None,
            data: IdimData) -> IdentificationResult:
    opts, values, logs = st.opts, st.values, st.logs
    method = opts.method
    estimates: dict[str, MethodResult] = {}
    fit: dict[str, float] = {}
    whiteness = {}
    if idim_res is not None and method in ("idim", "both"):
        estimates["idim"] = idim_res
        fit["idim_torque_train"] = idim_res.fit_percent_train
        fit["idim_torque_validation"] = idim_res.fit_percent_validation
        if idim_res.whiteness:
            whiteness["idim"] = idim_res.whiteness
    if didim_res is not None:
        estimates["didim"] = didim_res
        fit["didim_angle_train"] = didim_res.fit_percent_train
        fit["didim_angle_validation"] = didim_res.fit_percent_validation
        if didim_res.whiteness:
            whiteness["didim"] = didim_res.whiteness
    final = didim_res if didim_res is not None else idim_res
    if final is None:
        raise UsageError("nothing was fitted: --method idim needs a free motion parameter")
    chosen = final.method
    if method == "both" and idim_res is not None and didim_res is not None:
        final, chosen = pick_method(idim_res, didim_res)
    final = replace(final, stds=dict(final.stds))  # widened below; the methods' own stay
    widening = _widen(final, idim_res, didim_res)
    params = _parameters(st, final, model, widening, didim_res is not None)
    warnings = st.warnings
    warnings += _quality_warnings(final, idim_res, didim_res, whiteness, widening, logs[0].ts)
    warnings += _short_run_warnings(final, logs)
    confirm = _didim_confirm(st, final, model) if final.method == "didim" else None
    warnings += check_fixed(data, [n for n in final.free if n in LINEAR_NAMES + SHAPE_NAMES],
                            values, opts.fixed, model, confirm)
    corr = correlation(final.covariance) if len(final.free) else np.zeros((0, 0))
    correlations = {"names": list(final.free), "matrix": corr.round(4).tolist()}
    for i, a in enumerate(final.free):
        for j in range(i + 1, len(final.free)):
            if abs(corr[i, j]) > 0.95:
                warnings.append(f"{a} and {final.free[j]} are strongly correlated "
                                f"(r = {corr[i, j]:+.3f}): the data hardly tell them apart")
    ts = logs[0].ts
    seg_len = segment_length(ts)
    infos = []
    for i, L in enumerate(logs):
        fp = {}
        if "idim" in estimates:
            fp["idim_torque_validation"] = estimates["idim"].per_log_fit_percent[i]
        if didim_res is not None:
            fp["didim_angle_validation"] = didim_res.per_log_fit_percent[i]
        infos.append(LogInfo(
            L.path, float(L.n * ts), L.p.load_kg, float(L.usable.sum() * ts),
            int(L.usable[:L.n_train].sum()), int(L.usable[L.n_train:].sum()),
            len(segment_starts(L, seg_len, "train")) if didim_res is not None else 0,
            len(segment_starts(L, seg_len, "validation")) if didim_res is not None else 0,
            float(final.values["inertia_kgm2"] + L.dJ),
            float(final.values["gravity_moment_Nm"] + L.dG), fp))
    return IdentificationResult(
        method=method, chosen=chosen, parameters=params, fit_percent=fit,
        condition_number=final.condition_number, correlations=correlations,
        warnings=warnings, logs=infos, estimates=estimates, whiteness=whiteness,
        base_params=st.bases[0], validate=opts.validate,
        filter=(f"zero-phase Butterworth low-pass, order 4 at "
                f"{', '.join(f'{L.idim_cutoff_Hz:.2g}' for L in logs)} Hz (sosfiltfilt; "
                "five times the motion's 90 % bandwidth, within 3-10 Hz at 10 ms, "
                "times (10 ms / ts)^(1/5) faster), "
                "applied to every IDIM column; central differences"),
        muscle_model=model, muscle_model_reason=why_model,
        model_comparison={m: f.to_dict() for m, f in fits.items()},
        valve=st.valve, std_widening=widening,
        actuators=[L.actuators.to_dict() for L in logs], limits=dict(opts.limits),
        device=st.device, device_fixed=dict(st.device_fixed),
    )


def _widen(final: MethodResult, idim: MethodResult | None, didim: MethodResult | None
           ) -> dict[str, dict[str, Any]]:
    """Apply :func:`checks.widen_std` to the reported stds (in place); what changed."""
    out: dict[str, dict[str, Any]] = {}
    white = final.whiteness
    rho = final.residual_rho if white is not None and not white.white else None
    other_res = didim if final.method.startswith("idim") else idim
    for n in final.free:
        other = None
        if idim is not None and didim is not None and n in idim.free and n in didim.free:
            assert other_res is not None  # one of the two, both not None here
            other = (final.values[n], other_res.values[n], other_res.stds[n])
        sd, why = widen_std(final.stds[n], rho, other)
        if why:
            out[n] = {"from": final.stds[n], "to": sd, "why": why}
            final.stds[n] = sd
    return out


def _parameters(st: _State, final: MethodResult, model: str,
                widening: dict[str, dict[str, Any]], didim_ran: bool
                ) -> dict[str, ParameterEstimate]:
    opts, values, reasons = st.opts, st.values, st.reasons
    fixed = opts.fixed
    params: dict[str, ParameterEstimate] = {}
    for n in PARAM_NAMES:
        if n in final.free:
            params[n] = ParameterEstimate(n, final.values[n], final.stds[n], True, False,
                                          reason=("std widened: " + "; ".join(widening[n]["why"]))
                                          if n in widening else None)
        elif n == "valve_dead_time_s" and n not in fixed and n not in reasons:
            est = st.valve is not None
            params[n] = ParameterEstimate(
                n, st.dead_ticks * st.logs[0].ts, None, est, False,
                reason=("whole ticks, from commanded against measured pressure" if est else
                        "no muscle commands to estimate it from; held"))
        elif n in reasons and n not in fixed:
            params[n] = ParameterEstimate(n, values[n], None, False, False,
                                          reason=reasons[n] + f"; held at {values[n]:g}")
        elif n in SHAPE_NAMES and model == "linear" and n not in fixed:
            params[n] = ParameterEstimate(n, values[n], None, True, True,
                                          reason="not in the linear force model")
        elif n in DIDIM_ONLY and not didim_ran and n not in fixed:
            params[n] = ParameterEstimate(n, values[n], None, False, False,
                                          reason="fitted by DIDIM only (--method didim|both)")
        elif n in st.device_fixed:
            params[n] = ParameterEstimate(n, values[n], None, True, True,
                                          reason=st.device_fixed[n])
        else:
            why = "given with --fixed" if n in fixed else (
                "fixed to set the scale" if n in SCALE_PARAMS and opts.free is None
                else "fixed: not identifiable together with the muscle gains, beta and c "
                     "(the force is quadratic in the travel); from the parameters file"
                if n == "muscle_precontraction" else "not in --free")
            params[n] = ParameterEstimate(n, values[n], None, True, True, reason=why)
    return params


def _short_run_warnings(final: MethodResult, logs: list[PreparedLog]) -> list[str]:
    """A short run is used; each parameter it leaves loosely determined is named."""
    used_s = sum(float(L.usable.sum()) * L.ts for L in logs)
    if used_s >= SHORT_RUN_S:
        return []
    loose = [f"{n} {final.values[n]:.4g} ± {final.stds[n]:.2g}" for n in final.free
             if final.stds.get(n) is not None and abs(final.values[n]) > 0
             and final.stds[n] > SHORT_RUN_REL_STD * abs(final.values[n])]
    if not loose:
        return []
    return [f"only {used_s:.1f} s of usable samples: too short to pin down "
            f"{', '.join(loose)} (std above {100 * SHORT_RUN_REL_STD:g} %); a longer run, or "
            "one that excites them more, would"]


def _quality_warnings(final: MethodResult, idim_res: MethodResult | None,
                      didim_res: MethodResult | None, whiteness, widening,
                      final_ts: float) -> list[str]:
    warnings = []
    if final.condition_number > 1e4:
        warnings.append(f"condition number {final.condition_number:.3g} is high: the excitation "
                        "is poor for the free parameters")
    for n in final.free:
        lo, hi = LOWER.get(n, 0.0), UPPER.get(n, math.inf)
        v = final.values[n]
        tol = 1e-6 * max(abs(v), TYPICAL[n])
        if (math.isfinite(lo) and v <= lo + tol) or (math.isfinite(hi) and v >= hi - tol):
            where = ("at its bound" if lo - tol <= v <= hi + tol
                     else "outside its physical bounds (IDIM's least squares is unbounded)")
            warnings.append(f"{n} = {v:.4g} is {where} [{lo:g}, {hi:g}]: the data do not "
                            "pin it down")
    ts = final_ts
    for n in final.free:
        sd = final.stds[n]
        v = final.values[n]
        if n == "pressure_time_constant_s" and v < 0.1 * ts:
            # exp(-ts/tau) is 0 to many digits: any lag this short fits alike
            warnings.append(f"{n} comes out {v:.2g} s, under a tenth of the sample time "
                            f"({ts:g} s): the pressures follow their commands within a tick, "
                            "so no lag is measurable here")
            continue
        if sd is not None and abs(v) > 0 and sd > 0.5 * abs(v) and \
                n not in ("coulomb_friction_Nm", "torque_offset_Nm"):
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
    if widening:
        warnings.append("standard deviations widened for model error (" + ", ".join(
            f"{n} {w['from']:.2g} -> {w['to']:.2g}" for n, w in widening.items())
            + "): see 'std_widening' in the JSON")
    return warnings


def _sets_scale(names: list[str], motion: list[str], values: dict[str, float],
                data: IdimData) -> bool:
    """Whether the held ``names`` set the scale: each fixed, nonzero, and (the motor
    gain) with a motor in some log to act through."""
    for o in names:
        if o in motion or values[o] == 0:
            return False
        if o == "motor_gain" and not any(L.actuators.motor for L in data.logs):
            return False
    return True


def _didim_confirm(st: _State, final: MethodResult, model: str
                   ) -> Callable[[str], tuple[float, float] | None]:
    """DIDIM with one more parameter freed, from the reported estimate: a fixed value
    IDIM finds contradicted is confirmed (or not) by the method reported, since IDIM's
    measured-pressure regressors bias it where the muscles barely work (noise against
    0.06 bar steps): on such a session it put the true motor gain 1 at 0.77 ± 0.02."""
    def run(n: str) -> tuple[float, float] | None:
        start = dict(st.values)
        start.update(final.values)
        try:
            r, _, _ = fit_didim(st.logs, list(final.free) + [n], st.values, start, model,
                                st.dead_ticks)
        except (LogContentError, np.linalg.LinAlgError):
            return None
        return r.values[n], r.stds[n]
    return run


def check_fixed(data: IdimData, motion: list[str], values: dict[str, float],
                fixed: dict[str, float], model: str,
                confirm: Callable[[str], tuple[float, float] | None] | None = None
                ) -> list[str]:
    """Free each fixed scale parameter in turn (IDIM): warn where the data contradict it.

    ``confirm(name)`` (the reported method with ``name`` freed too: ``(estimate, std)``)
    has the last word on a contradiction IDIM finds; its estimate is the one quoted.
    """
    out = []
    for n in SCALE_PARAMS:
        if n in motion or n in MUSCLE_PARAMS:
            continue
        if not _sets_scale([m for m in SCALE_PARAMS if m != n], motion, values, data):
            continue  # the other scale parameter is free, zero or absent: no scale left
        if n == "motor_gain" and not any(L.actuators.motor for L in data.logs):
            continue
        # The offset is held at its value: on a lift (sin(theta) from 0.3 to 0.9) a free
        # offset and a free gravity moment trade off, and the check would see nothing.
        test = [m for m in motion if m != "torque_offset_Nm"] + [n]
        try:
            r = fit_idim(data, test, values, model, score=False)
        except (LogContentError, np.linalg.LinAlgError):
            continue
        est, sd, val = r.values[n], r.stds[n], values[n]
        contradicted = abs(est - val) > max(4.0 * sd, 0.03 * abs(val))
        if contradicted and "torque_offset_Nm" in motion:
            # Held at its prior value, the offset pushes its own share into the freed
            # value: a contradiction must also stand with the offset free (its std
            # then carries the two's correlation).
            try:
                r2 = fit_idim(data, motion + [n], values, model, score=False)
                contradicted = abs(r2.values[n] - val) > 2.0 * r2.stds[n]
            except (LogContentError, np.linalg.LinAlgError):
                pass
        if contradicted and confirm is not None:
            got = confirm(n)
            if got is not None:
                est, sd = got
                contradicted = abs(est - val) > max(4.0 * sd, 0.03 * abs(val))
        if contradicted:
            src = "given with --fixed" if n in fixed else (
                "the default" if n == "motor_gain" else "from the session's load and geometry")
            out.append(f"the data contradict the fixed {n} = {val:.5g} ({src}): freed, it "
                       f"comes out {est:.5g} ± {sd:.2g}; check the load or the value "
                       f"(--fixed {n}={est:.4g})")
    return out
