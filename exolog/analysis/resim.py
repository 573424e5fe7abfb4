"""Re-simulate a recorded session through the paper's discrete model.

Open loop
    The recorded inputs drive the model: the measured muscle pressures (``F = k p``)
    and the recorded motor command, or the recorded commands through the valves
    when the log has no pressures. A model driven open loop leaves the data within
    seconds even at the true parameters, so the open-loop run restarts
    from the measured state every ``segment_s`` (0.5 s by default) and scores how
    well the model predicts over that horizon. The muscle gates switch on the
    measured angle (switched on the simulated one, an arm resting near
    ``theta0`` flips a muscle on and off that the device really used).
Closed loop
    The recorded reference drives the chosen controller and the model, from the
    first measured state to the end of the session, as if the device had run that
    controller (with proposed settings: ``--settings``). The device's valves hold a
    muscle command that moves by less than ``valve_deadband_bar``; the commands are
    judged steady or chattering while the reference is still, by the report's measure.

Scores: fit % ``100 (1 - ||y - y_sim|| / ||y - mean(y)||)``, RMSE and the
largest error of the angle, over the samples where the angle was measured; and the
paper's control effort ``ts Σ u' R u`` (``R = I``) of the recorded and simulated
commands. A gap in an input is held at its last value, as an actuator holds its
last command, and the ticks it covers are left out of the scores.
"""

from __future__ import annotations

import math
from pathlib import Path
from dataclasses import asdict, dataclass, field
from typing import Any, overload

import numpy as np

from ..dynamics.controllers import CONTROLLERS, controller_params
from ..dynamics.params import ModelParams
from ..dynamics.physics import DeviceParams
from ..dynamics.simulate import Trajectory, closed_loop, open_loop_segments
from ..errors import ConfigError, LogContentError, UsageError
from ..fileio import read_toml
from ..io import SessionLog
from ..dynamics.device import DeviceSettings
from .chatter import CHATTER, SIGNALS, STEADY, command_chatter, full_scales, still_mask
from .resolve import Resolved, recorded_controller
from .session import hold_gaps, session_model

RESIM_CONTROLLERS = ("recorded", *CONTROLLERS)
#: What each run keeps of its trajectory: everything, or the simulated angle only.
RESIM_KEEP = ("all", "angles")


@dataclass
class AngleScore:
    """How well a simulated angle follows the measured one."""

    samples: int
    angle_fit_percent: float
    angle_rmse_deg: float
    angle_max_error_deg: float


@dataclass
class RunResult:
    """One re-simulation: its score, its inputs and its trajectory."""

    kind: str
    source: str
    score: AngleScore
    control_effort: float | None
    trajectory: Trajectory = field(repr=False)
    segment_s: float | None = None
    #: The closed loop's commands while the reference is still: steady or chatter.
    chatter: str | None = None


@dataclass
class ResimResult:
    """Everything ``exolog resim`` reports."""

    log: str
    duration_s: float
    controller: str
    resolved: Resolved
    open_loop: RunResult | None
    closed_loop: RunResult | None
    control_effort_recorded: float | None
    ruled_out: dict[str, str]
    warnings: list[str]
    controller_settings: dict[str, Any] = field(default_factory=dict)
    controller_recorded: dict[str, Any] = field(default_factory=dict)

    @property
    def params(self) -> ModelParams:
        """The model the session was re-simulated with."""
        return self.resolved.model

    def to_dict(self) -> dict:
        def run(r: RunResult | None) -> dict | None:
            if r is None:
                return None
            d = {"source": r.source, **asdict(r.score), "control_effort": r.control_effort}
            if r.segment_s is not None:
                d["segment_s"] = r.segment_s
            if r.kind == "closed loop":
                d["chatter"] = r.chatter
            return d

        return {
            "log": self.log,
            "duration_s": self.duration_s,
            "controller": self.controller,
            "open_loop": run(self.open_loop),
            "closed_loop": run(self.closed_loop),
            "control_effort": {
                "R": [1.0, 1.0, 1.0],
                "recorded": self.control_effort_recorded,
                "simulated": self.closed_loop.control_effort if self.closed_loop else None,
            },
            "inertia_kgm2": self.params.J_kgm2,
            "controller_settings": self.controller_settings,
            "controller_params_recorded": self.controller_recorded,
            "ruled_out": self.ruled_out,
            "warnings": self.warnings,
            **self.resolved.to_dict(),
        }


def angles_only(tr: Trajectory) -> Trajectory:
    """``tr`` with its simulated angle and nothing else per tick (the other arrays empty).

    The report's tracking section reads only the angle; at 8 h the rest of one run
    is 230-320 MB, held while the next run computes.
    """
    @overload
    def none(a: np.ndarray) -> np.ndarray: ...

    @overload
    def none(a: None) -> None: ...

    def none(a: np.ndarray | None) -> np.ndarray | None:
        return None if a is None else np.empty((0, *a.shape[1:]))

    return Trajectory(t_s=none(tr.t_s), theta_rad=tr.theta_rad, omega_rad_s=none(tr.omega_rad_s),
                      p_bar=none(tr.p_bar), u=none(tr.u), motor_work_J=none(tr.motor_work_J),
                      pressure_rise_bar=none(tr.pressure_rise_bar),
                      theta_meas_rad=none(tr.theta_meas_rad),
                      omega_meas_rad_s=none(tr.omega_meas_rad_s), p_meas_bar=none(tr.p_meas_bar),
                      params=tr.params, controller=tr.controller)


def angle_score(measured: np.ndarray, simulated: np.ndarray, mask: np.ndarray) -> AngleScore:
    """Fit %, RMSE and largest error of the angle over ``mask``."""
    y = measured[mask]
    e = y - simulated[mask]
    if len(y) == 0 or not np.all(np.isfinite(e)):
        nan = float("nan")
        return AngleScore(int(len(y)), nan, nan, nan)
    spread = np.linalg.norm(y - y.mean())
    fit = 100.0 * (1.0 - np.linalg.norm(e) / spread) if spread > 0 else float("nan")
    return AngleScore(int(len(y)), float(fit), float(np.degrees(np.sqrt(np.mean(e**2)))),
                      float(np.degrees(np.max(np.abs(e)))))


def control_effort(u: np.ndarray, ts: float, mask: np.ndarray | None = None) -> float:
    """The paper's measure ``ts Σ u' R u`` with ``R = I`` (Fig. 5)."""
    uu = u if mask is None else u[mask]
    return float(ts * np.sum(uu**2))


def _velocity(log: SessionLog) -> np.ndarray:
    """Measured speed if logged, else the central difference of the angle."""
    if log.has("velocity_rad_s") and np.isfinite(log.signals["velocity_rad_s"]).any():
        return log.signals["velocity_rad_s"]
    return np.gradient(log.signals["angle_rad"], log.sample_time_s)


def _open_loop_inputs(log: SessionLog, warnings: list[str]
                      ) -> tuple[np.ndarray, str, np.ndarray] | None:
    """The recorded inputs that exist: ``(inputs, source, held ticks)``, or None.

    The motor's torque is the logged command, or none where the session logged no
    motor command; the muscles are driven by their measured pressures, else by
    their commands through the valve model, else not at all.
    """
    n = len(log.t_s)
    held = np.zeros(n, dtype=bool)
    if log.has("u3_Nm"):
        u3, g3 = hold_gaps(log.signals["u3_Nm"])
        held |= g3
    else:
        u3 = np.zeros(n)
    if log.has("p1_bar") and log.has("p2_bar"):
        p1, g1 = hold_gaps(log.signals["p1_bar"])
        p2, g2 = hold_gaps(log.signals["p2_bar"])
        return np.column_stack([p1, p2, u3]), "pressures", held | g1 | g2
    if log.has("u1_N") and log.has("u2_N"):
        u1, g1 = hold_gaps(log.signals["u1_N"])
        u2, g2 = hold_gaps(log.signals["u2_N"])
        warnings.append(f"{log.path}: no /exo/muscles; open loop driven by the muscle "
                        "commands through the valve model")
        return np.column_stack([u1, u2, u3]), "commands", held | g1 | g2
    if log.has("u3_Nm"):
        return np.column_stack([np.zeros(n), np.zeros(n), u3]), "motor command", held
    return None


def _run_open_loop(log: SessionLog, p: ModelParams, omega: np.ndarray, segment_s: float,
                   warnings: list[str], ruled_out: dict[str, str]) -> RunResult | None:
    got = _open_loop_inputs(log, warnings)
    if got is None:
        ruled_out["open-loop resim"] = ("the log has no actuator input: no /exo/muscles "
                                        "pressures and no /exo/command")
        return None
    inputs, source, filled = got
    theta = log.signals["angle_rad"]
    th_start, _ = hold_gaps(theta)
    om_start, _ = hold_gaps(omega)
    p_start = inputs[:, :2] if source == "pressures" else np.zeros((len(theta), 2))
    every = max(1, int(round(segment_s / p.sample_time_s)))
    tr = open_loop_segments(p, inputs, source == "pressures",
                            np.column_stack([th_start, om_start, p_start]), every,
                            gate_theta_rad=theta)
    if filled.any():
        warnings.append(f"{log.path}: {int(filled.sum())} ticks with a missing input were "
                        "held at the last value and left out of the open-loop score")
    ok = np.isfinite(theta) & ~filled
    return RunResult("open loop", source, angle_score(theta, tr.theta_rad, ok), None, tr,
                     segment_s=every * p.sample_time_s)


def _closed_loop_controller(log: SessionLog, controller: str, warnings: list[str],
                            ruled_out: dict[str, str]) -> tuple[str, dict, dict]:
    """The controller to run, its settings, and what the session recorded."""
    recorded_name = log.info.controller if log.info is not None else ""
    raw = dict(log.info.controller_params) if log.info is not None else {}
    name = recorded_name if controller == "recorded" else controller
    if controller == "recorded":
        if log.info is None:
            ruled_out["closed-loop resim"] = "the log has no /exo/session naming its controller"
            return name, {}, raw
        if name not in CONTROLLERS:
            ruled_out["closed-loop resim"] = (
                f"the session's controller '{name}' is not one exolog knows; pass "
                f"--controller {'|'.join(CONTROLLERS)}")
            return name, {}, raw
    if name != recorded_name:
        return name, {}, raw  # another law than the device ran: its own defaults
    rc = recorded_controller(name, raw, where=str(log.path))
    warnings.extend(rc.warnings)
    return name, rc.settings, raw


def _reference(log: SessionLog, warnings: list[str]
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Reference angle and speed (the speed differentiated when not logged), held gaps."""
    if not log.has("ref_angle_rad"):
        return None
    ref_th, gr = hold_gaps(log.signals["ref_angle_rad"])
    if log.has("ref_velocity_rad_s"):
        ref_om, go = hold_gaps(log.signals["ref_velocity_rad_s"])
    else:
        ref_om, go = np.gradient(ref_th, log.sample_time_s), np.zeros_like(gr)
        warnings.append(f"{log.path}: no reference speed logged; the reference angle is "
                        "differentiated")
    return ref_th, ref_om, gr | go


def recorded_effort(log: SessionLog, ts: float) -> float | None:
    """The logged commands' control effort over the ticks with all three, or None."""
    if not all(log.has(s) for s in ("u1_N", "u2_N", "u3_Nm")):
        return None
    u_rec = np.column_stack([log.signals[s] for s in ("u1_N", "u2_N", "u3_Nm")])
    ok = np.all(np.isfinite(u_rec), axis=1)
    # A log without gaps is summed as it is, not copied (69 MB at 8 h): the same sum.
    return control_effort(u_rec, ts, None if ok.all() else ok)


def _run_closed_loop(log: SessionLog, p: ModelParams, name: str, settings: dict,
                     ref: tuple[np.ndarray, np.ndarray, np.ndarray], omega: np.ndarray,
                     warnings: list[str], device: DeviceSettings | None = None) -> RunResult:
    """The recorded reference through controller ``name``, from the first measured state."""
    ref_th, ref_om, gaps = ref
    theta = log.signals["angle_rad"]
    theta_ok = np.isfinite(theta)
    i0 = int(np.argmax(theta_ok))
    x0 = (float(theta[i0]), float(omega[i0]) if np.isfinite(omega[i0]) else 0.0)
    tr = closed_loop(p, name, ref_th[i0:], ref_om[i0:], x0=x0, settings=settings,
                     device=device or DeviceSettings())
    keep = theta_ok[i0:] & ~gaps[i0:]
    if gaps.any():
        warnings.append(f"{log.path}: {int(gaps.sum())} ticks without a reference were "
                        "held at the last value and left out of the closed-loop score")
    run = RunResult("closed loop", f"reference → {name}",
                    angle_score(theta[i0:], tr.theta_rad, keep),
                    control_effort(tr.u, p.sample_time_s), tr)
    run.chatter = still_chatter(tr.u, ref_om[i0:], p)
    return run


def still_chatter(u: np.ndarray, ref_om: np.ndarray, p: ModelParams) -> str | None:
    """``"steady"`` or ``"chatter"`` of commands ``u`` (n, 3) where the reference is still
    (the report's measure); None when it is never still for long enough.

    A still stretch's last tick is left out: there a law with a feedforward already
    acts for the move that follows (one step of the reference's acceleration, not an
    oscillation).
    """
    still = still_mask(np.nan_to_num(ref_om), p.sample_time_s)
    still[:-1] &= still[1:]
    scales = full_scales(p)
    verdicts = [command_chatter(u[:, i], still, scales[sig], ts=p.sample_time_s)
                for i, sig in enumerate(SIGNALS)]
    judged = [v for v in verdicts if v is not None]
    if not judged:
        return None
    return CHATTER if any(v.chatter for v in judged) else STEADY


def _check_args(controller: str, segment_s: float, keep: str) -> None:
    if controller not in RESIM_CONTROLLERS:
        raise UsageError(f"unknown controller '{controller}'; choose one of: "
                         f"{', '.join(RESIM_CONTROLLERS)}")
    if not (math.isfinite(segment_s) and 0 < segment_s <= 3600.0):
        raise UsageError(f"--segment must be a time in (0, 3600] s, got {segment_s}")
    if keep not in RESIM_KEEP:
        raise UsageError(f"keep must be one of {', '.join(RESIM_KEEP)}, got '{keep}'")


def resimulate(log: SessionLog, params: DeviceParams | None = None,
               device: DeviceSettings | None = None, controller: str | None = None,
               segment_s: float = 0.5, closed: bool = True, keep: str = "all",
               settings: dict[str, Any] | None = None) -> ResimResult:
    """Re-simulate a session open loop and closed loop (see the module docstring).

    Parameters
    ----------
    log : the session, from :func:`exolog.open_log`.
    params : the device's physics (e.g. ``exolog.identify(...).params``); default: nominal.
    device : the device file's settings (its motor limit, supply pressure, nominal gain).
    controller : ``recorded`` (default: the law the session ran, with its recorded
        settings) or a law's name (with its default settings).
    segment_s : open-loop restart interval, s.
    closed : also run the closed loop (the report's run with identified parameters
        scores the open loop only); without it the result has no recorded effort.
    keep : ``all`` (default) keeps each run's whole trajectory; ``angles`` only its
        simulated angle (see :func:`angles_only`), dropped before the next run
        starts: the scores are the same, the peak memory lower.
    settings : proposed settings of the closed loop's law (e.g. ``plan --optimize``'s),
        the others at the law's defaults (not the session's recorded ones); the closed
        loop always has the device's valves (their dead band, ``valve_deadband_bar``).
    """
    controller = controller or "recorded"
    _check_args(controller, segment_s, keep)
    log.require("angle_rad", analysis="re-simulation")
    resolved = session_model(log, params, device)
    p = resolved.model
    if np.isfinite(log.signals["angle_rad"]).sum() < 3:
        raise LogContentError("fewer than 3 valid /exo/joint samples: nothing to re-simulate",
                              log.path)
    cut = angles_only if keep == "angles" else (lambda tr: tr)
    warnings: list[str] = list(resolved.warnings)
    ruled_out: dict[str, str] = {}
    omega = _velocity(log)
    # The recorded effort is the closed loop's yardstick: an open loop alone has none.
    effort_rec = recorded_effort(log, p.sample_time_s) if closed else None
    ol = _run_open_loop(log, p, omega, segment_s, warnings, ruled_out)
    if ol is not None:
        ol.trajectory = cut(ol.trajectory)

    name, run_settings, raw = _closed_loop_controller(log, controller, warnings, ruled_out)
    if settings:
        if name not in CONTROLLERS:
            raise UsageError(f"--settings needs a controller exolog knows; the session ran "
                             f"'{name}': pass --controller")
        # The proposed law: these settings, the others at the law's defaults (a table
        # from plan --optimize is complete so), not over what the session recorded.
        controller_params(name, settings)  # a bad setting: exit 2
        run_settings = dict(settings)
    cl = None
    if closed:
        ref = _reference(log, warnings)
        if ref is None:
            ruled_out.setdefault("closed-loop resim", "the log has no /exo/reference angle")
        if ref is not None and "closed-loop resim" not in ruled_out:
            cl = _run_closed_loop(log, p, name, run_settings, ref, omega, warnings, device)
            cl.trajectory = cut(cl.trajectory)
    return ResimResult(
        log=str(log.path), duration_s=float(log.duration_s), controller=name or controller,
        resolved=resolved, open_loop=ol, closed_loop=cl, control_effort_recorded=effort_rec,
        ruled_out=ruled_out, warnings=warnings, controller_settings=run_settings,
        controller_recorded=raw,
    )


def format_resim(r: ResimResult) -> str:
    """The table ``exolog resim`` prints."""
    lines = [f"{r.log}: {r.duration_s:.1f} s, J = {r.params.J_kgm2:.4f} kg·m², "
             f"ts = {r.params.sample_time_s * 1e3:g} ms"]
    head = f"{'run':<12} {'driven by':<28} {'fit %':>8} {'RMSE °':>8} {'max °':>8} {'effort':>12}"
    lines += [head, "-" * len(head)]
    for run in (r.open_loop, r.closed_loop):
        if run is None:
            continue
        label = run.source + (f" ({run.segment_s:g} s segments)" if run.segment_s else "")
        eff = "" if run.control_effort is None else f"{run.control_effort:12.4g}"
        s = run.score
        lines.append(f"{run.kind:<12} {label:<28} {s.angle_fit_percent:8.2f} "
                     f"{s.angle_rmse_deg:8.3f} {s.angle_max_error_deg:8.3f} {eff:>12}")
    if r.control_effort_recorded is not None:
        lines.append(f"{'recorded':<12} {'the logged commands':<28} {'':>8} {'':>8} {'':>8} "
                     f"{r.control_effort_recorded:12.4g}")
    lines.append("effort: the paper's ts·Σ u'Ru with R = I (N², N²·m² summed, Fig. 5)")
    if r.closed_loop is not None and r.closed_loop.chatter is not None:
        told = ", ".join(f"{k} = {v:g}" if isinstance(v, (int, float)) else f"{k} = {v}"
                         for k, v in r.controller_settings.items())
        lines.append(f"closed loop under {r.controller}"
                     f"{f' ({told})' if told else ''}: commands {r.closed_loop.chatter} "
                     "while the reference is still")
    for analysis, why in r.ruled_out.items():
        lines.append(f"not done: {analysis}: {why}")
    return "\n".join(lines)


def read_settings(path: str | Path, controller: str) -> dict[str, Any]:
    """A law's settings from a TOML file: its ``[controller.NAME]`` table (as in a task
    file, or ``plan --optimize``'s table pasted) or a flat table of settings."""
    path = Path(path)
    doc = read_toml(path, "settings")
    table = doc.get("controller", {}).get(controller) if isinstance(
        doc.get("controller"), dict) else None
    if table is None:
        table = {k: v for k, v in doc.items() if k != "controller"}
    if not isinstance(table, dict) or not table:
        raise ConfigError(f"no settings for '{controller}': give a [controller.{controller}] "
                          "table (as in a task file) or its settings at the top level", path)
    try:
        controller_params(controller, table)
    except UsageError as exc:
        raise ConfigError(f"[controller.{controller}]: {exc.message}", path) from None
    return dict(table)
