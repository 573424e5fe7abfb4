"""The post-session report: one HTML page a person reads, a PDF of it, a JSON summary.

Every analysis of exolog runs on each log — data quality, re-simulation, the
human's torque against the joint's (Fig. 10), identification, energy, autonomy,
and a planned task if one is given — and each fills one section. A section an
analysis cannot fill (a topic missing, too little motion) says why instead. The
figures are drawn from series decimated for display (a min/max envelope of at
most :data:`MAX_POINTS` points, so peaks survive); every number is computed on the
full data. This is the only module that imports matplotlib, and only when a figure is
drawn: a section holds functions that draw its figures, called for HTML and PDF only,
so ``--format json`` neither loads matplotlib nor draws.
"""

from __future__ import annotations

import base64
import html
import io
import json
import math
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .. import __version__
from ..dynamics.controllers import JoystickParams, joystick_torque_Nm
from ..analysis.device import DeviceSettings
from ..errors import ExologError, UsageError
from ..fileio import atomic_write, json_safe, output_folder
from ..io import SessionLog, read_log
from ..dynamics.params import ModelParams
from ..dynamics.plant import joint_torque_Nm, muscle_forces_N
from ..analysis.resim import resimulate, session_model

MAX_POINTS = 2000
FORMATS = ("html", "pdf", "json")

@dataclass
class Section:
    """One part of a session's report."""

    key: str
    title: str
    available: bool
    reason: str = ""
    data: dict[str, Any] = field(default_factory=dict)
    rows: list[tuple[str, str]] = field(default_factory=list)
    #: Functions that draw the section's figures, each a list (called for HTML and PDF only).
    drawers: list[Callable[[], list[Any]]] = field(default_factory=list)
    #: The drawn figures, filled by :func:`build_report` from :attr:`drawers`.
    figures: list[Any] = field(default_factory=list)


@dataclass
class SessionReport:
    """All sections of one log."""

    path: Path
    sections: list[Section]
    warnings: list[str]
    resolved: Any = None

    def summary(self) -> dict[str, Any]:
        return {"file": str(self.path),
                **{s.key: ({"available": True, **s.data} if s.available
                           else {"available": False, "reason": s.reason})
                   for s in self.sections},
                "warnings": self.warnings,
                **(self.resolved.to_dict() if self.resolved is not None else {})}


@dataclass
class ReportOutcome:
    """What ``exolog report`` wrote."""

    files: dict[str, Path]
    summary: dict[str, Any]
    warnings: list[str]


# -- helpers ---------------------------------------------------------------------------
def envelope(t: np.ndarray, y: np.ndarray, max_points: int = MAX_POINTS
             ) -> tuple[np.ndarray, np.ndarray]:
    """A min/max envelope of ``y`` in at most ``max_points`` points, for display only.

    Each bucket keeps its smallest and largest value (in time order), so a peak
    that one sample long still shows; NaN buckets stay NaN, so gaps show as gaps.
    """
    n = len(y)
    if n <= max_points:
        return t, y
    buckets = max_points // 2
    edges = np.linspace(0, n, buckets + 1).astype(int)
    tt = np.empty(2 * buckets)
    yy = np.empty(2 * buckets)
    for i in range(buckets):
        seg = y[edges[i]:edges[i + 1]]
        ts = t[edges[i]:edges[i + 1]]
        if not np.isfinite(seg).any():
            tt[2 * i:2 * i + 2] = ts[0], ts[-1]
            yy[2 * i:2 * i + 2] = np.nan
            continue
        lo, hi = int(np.nanargmin(seg)), int(np.nanargmax(seg))
        a, b = sorted((lo, hi))
        tt[2 * i], tt[2 * i + 1] = ts[a], ts[b]
        yy[2 * i], yy[2 * i + 1] = seg[a], seg[b]
    return tt, yy


def _fmt(x: Any, digits: int = 3) -> str:
    if x is None:
        return "–"
    if isinstance(x, float):
        if not math.isfinite(x):
            return "–"
        return f"{x:.{digits}g}" if abs(x) >= 1e4 or (x != 0 and abs(x) < 1e-3) else f"{x:.{digits}f}"
    return str(x)


def _pyplot() -> Any:
    """``matplotlib.pyplot`` on the file-only Agg backend, imported on first use (1 s)."""
    import matplotlib

    matplotlib.use("Agg")  # no screen: draw to files only
    import matplotlib.pyplot as plt

    return plt


def _figure(title: str, rows: int = 1, height: float = 3.0):
    fig, axes = _pyplot().subplots(rows, 1, figsize=(9.0, height * rows), sharex=True, squeeze=False)
    fig.suptitle(title, fontsize=11)
    return fig, axes[:, 0]


# -- sections ----------------------------------------------------------------------------
def _session_section(log: SessionLog) -> Section:
    info = log.info
    quality = {
        "gap_slots": int(sum(q.gap_slots for q in log.topics.values())),
        "nan_samples": int(sum(sum(q.nan.values()) for q in log.topics.values())),
        "saturated_samples": int(sum(sum(q.saturated.values()) for q in log.topics.values())),
        "out_of_range_samples": int(sum(sum(q.out_of_range.values()) for q in log.topics.values())),
        "truncated": bool(log.truncated),
        "missing_topics": list(log.missing_topics),
    }
    data = {
        "device_id": info.device_id if info else None,
        "controller": info.controller if info else None,
        "load_kg": info.load_kg if info else None,
        "duration_s": float(log.duration_s),
        "start_time_utc": datetime.fromtimestamp(log.start_ns / 1e9, timezone.utc)
        .isoformat(timespec="seconds"),
        "data_quality": quality,
    }
    rows = [("device", str(data["device_id"])), ("controller", str(data["controller"])),
            ("load", f"{_fmt(data['load_kg'])} kg"), ("duration", f"{log.duration_s:.1f} s"),
            ("start", data["start_time_utc"]), ("gaps (slots)", str(quality["gap_slots"])),
            ("NaN samples", str(quality["nan_samples"])),
            ("saturated samples", str(quality["saturated_samples"])),
            ("truncated", "yes" if log.truncated else "no"),
            ("missing topics", ", ".join(log.missing_topics) or "none")]
    return Section("session", "Session and data quality", True, data=data, rows=rows)


def _tracking_sections(log: SessionLog, params: Any, device: Any) -> tuple[Section, Section]:
    t = log.t_s
    try:
        r = resimulate(log, params=params, device=device)
    except ExologError as exc:
        why = exc.message
        return (Section("tracking", "Tracking", False, reason=why),
                Section("control", "Control signals and pressures", False, reason=why))

    def draw_tracking() -> list[Any]:
        fig, (ax,) = _figure("Tracking (Fig. 6): reference, measured, re-simulated")
        if log.has("ref_angle_rad"):
            ax.plot(*envelope(t, np.degrees(log.signals["ref_angle_rad"])), lw=1.0,
                    label="reference")
        ax.plot(*envelope(t, np.degrees(log.signals["angle_rad"])), lw=1.0, label="measured")
        if r.closed_loop is not None:
            i0 = len(t) - len(r.closed_loop.trajectory.theta_rad)
            ax.plot(*envelope(t[i0:], np.degrees(r.closed_loop.trajectory.theta_rad)), lw=1.0,
                    ls="--", label=f"re-simulated ({r.controller})")
        ax.set_ylabel("angle [°]")
        ax.set_xlabel("time [s]")
        ax.legend(loc="best", fontsize=8)
        return [fig]

    data: dict[str, Any] = {}
    rows = []
    if r.closed_loop is not None:
        s = r.closed_loop.score
        data.update(controller=r.controller, angle_fit_percent=s.angle_fit_percent,
                    angle_rmse_deg=s.angle_rmse_deg, angle_max_error_deg=s.angle_max_error_deg,
                    control_effort_simulated=r.closed_loop.control_effort)
        rows += [("closed-loop fit", f"{s.angle_fit_percent:.2f} %"),
                 ("angle RMSE", f"{s.angle_rmse_deg:.3f}°"),
                 ("largest angle error", f"{s.angle_max_error_deg:.3f}°")]
    if log.has("ref_angle_rad"):
        err = np.degrees(log.signals["angle_rad"] - log.signals["ref_angle_rad"])
        ok = np.isfinite(err)
        if ok.any():
            data["tracking_rmse_deg"] = float(np.sqrt(np.mean(err[ok] ** 2)))
            rows.append(("measured vs reference RMSE", f"{data['tracking_rmse_deg']:.3f}°"))
    if r.open_loop is not None:
        data["open_loop_fit_percent"] = r.open_loop.score.angle_fit_percent
        rows.append((f"open-loop fit ({r.open_loop.segment_s:g} s segments)",
                     f"{r.open_loop.score.angle_fit_percent:.2f} %"))
    data["control_effort_recorded"] = r.control_effort_recorded
    tracking = Section("tracking", "Tracking", True, data=data, rows=rows,
                       drawers=[draw_tracking])
    for why in r.ruled_out.values():
        tracking.rows.append(("not done", why))

    have_u = all(log.has(s) for s in ("u1_N", "u2_N", "u3_Nm"))
    have_p = all(log.has(s) for s in ("p1_bar", "p2_bar"))
    if not (have_u or have_p):
        return tracking, Section("control", "Control signals and pressures", False,
                                 reason="the log has neither /exo/command nor /exo/muscles")

    def draw_control() -> list[Any]:
        fig, axes = _figure("Control signals and muscle pressures (Fig. 7)", rows=3, height=2.2)
        if have_u:
            for name, lab in (("u1_N", "u1 (M1)"), ("u2_N", "u2 (M2)")):
                axes[0].plot(*envelope(t, log.signals[name]), lw=0.8, label=lab)
            axes[1].plot(*envelope(t, log.signals["u3_Nm"]), lw=0.8, color="C2",
                         label="u3 (motor)")
        if have_p:
            for name, lab in (("p1_bar", "p1"), ("p2_bar", "p2")):
                axes[2].plot(*envelope(t, log.signals[name]), lw=0.8, label=lab)
        for ax, lab in zip(axes, ("force [N]", "torque [N·m]", "pressure [bar]")):
            ax.set_ylabel(lab)
            ax.legend(loc="upper right", fontsize=8)
        axes[-1].set_xlabel("time [s]")
        return [fig]

    cdata: dict[str, Any] = {}
    if have_u:
        u3 = log.signals["u3_Nm"]
        cdata["motor_torque_rms_Nm"] = float(np.sqrt(np.nanmean(u3**2)))
        cdata["motor_torque_max_Nm"] = float(np.nanmax(np.abs(u3)))
    if have_p:
        cdata["muscle_pressure_max_bar"] = float(np.nanmax([np.nanmax(log.signals["p1_bar"]),
                                                            np.nanmax(log.signals["p2_bar"])]))
    rows = [(k.replace("_", " "), _fmt(v)) for k, v in cdata.items()]
    return tracking, Section("control", "Control signals and pressures", True, data=cdata,
                             rows=rows, drawers=[draw_control])


def _human_section(log: SessionLog, p: ModelParams) -> Section:
    need = ("joystick_rad", "angle_rad", "p1_bar", "p2_bar", "u3_Nm")
    missing = [s for s in need if not log.has(s)]
    if missing:
        return Section("human", "Human torque and joint torque (Fig. 10)", False,
                       reason=f"the log lacks {', '.join(missing)}")
    jp = JoystickParams()
    human = joystick_torque_Nm(log.signals["joystick_rad"], jp)
    theta = log.signals["angle_rad"]
    F1, F2 = muscle_forces_N(theta, log.signals["p1_bar"], log.signals["p2_bar"], p)
    joint = joint_torque_Nm(theta, F1, F2,
                            p.motor_gain * np.clip(log.signals["u3_Nm"], -p.motor_torque_max_Nm,
                                                   p.motor_torque_max_Nm), p)
    h_max = float(np.nanmax(np.abs(human))) if np.isfinite(human).any() else float("nan")
    j_max = float(np.nanmax(np.abs(joint))) if np.isfinite(joint).any() else float("nan")
    amp = j_max / h_max if h_max > 0 else float("nan")

    def draw() -> list[Any]:
        fig, (ax,) = _figure("Human torque on the joystick (eq. 1) and joint torque")
        ax.plot(*envelope(log.t_s, human), lw=0.8, label="human (joystick)")
        ax.plot(*envelope(log.t_s, joint), lw=0.8, label="joint (actuators)")
        ax.set_ylabel("torque [N·m]")
        ax.set_xlabel("time [s]")
        ax.legend(loc="best", fontsize=8)
        return [fig]

    data = {"human_torque_max_Nm": h_max, "joint_torque_max_Nm": j_max, "amplification": amp}
    rows = [("largest human torque", f"{_fmt(h_max)} N·m"),
            ("largest joint torque", f"{_fmt(j_max)} N·m"),
            ("amplification", _fmt(amp, 1) + "×")]
    return Section("human", "Human torque and joint torque (Fig. 10)", True, data=data,
                   rows=rows, drawers=[draw])


def _optional(key: str, title: str, run: Callable[[], dict[str, Any]],
              rows_of: Callable[[dict[str, Any]], list[tuple[str, str]]],
              figures_of: Callable[[dict[str, Any]], list[Any]] | None = None) -> Section:
    """A section from a later stage's ``to_dict()``; its errors become the reason."""
    try:
        d = run()
    except ExologError as exc:
        return Section(key, title, False, reason=exc.message)
    except ImportError as exc:  # a stage this version does not have
        return Section(key, title, False, reason=f"not available in this version ({exc.name})")
    return Section(key, title, True, data=d, rows=rows_of(d),
                   drawers=[lambda: figures_of(d)] if figures_of else [])


#: The parameters' nominal values, as :class:`ModelParams` resolves them.
def _nominal(p: ModelParams) -> dict[str, float]:
    return {"inertia_kgm2": p.J_kgm2, "viscous_friction_Nms": p.viscous_friction_Nms,
            "coulomb_friction_Nm": p.coulomb_friction_Nm,
            "muscle1_gain_N_per_bar": p.muscle1_gain_N_per_bar,
            "muscle2_gain_N_per_bar": p.muscle2_gain_N_per_bar, "motor_gain": p.motor_gain,
            "gravity_moment_Nm": p.gravity_torque_max_Nm,
            "pressure_time_constant_s": p.pressure_time_constant_s}


def _identification_rows_for(p: ModelParams) -> Callable[[dict[str, Any]], list[tuple[str, str]]]:
    """Rows of identified values with their 3-std interval against the nominal ones."""
    nominal = _nominal(p)

    def rows_of(d: dict[str, Any]) -> list[tuple[str, str]]:
        rows = []
        for name, v in d.get("parameters", {}).items():
            nom = f"nominal {_fmt(nominal.get(name), 4)}"
            if v.get("fixed"):
                rows.append((name, f"{_fmt(v.get('value'))} (fixed)"))
            elif not v.get("identifiable", True):
                rows.append((name, f"not identifiable: {v.get('reason', '')}"))
            else:
                val, sd = v.get("value"), v.get("std")
                interval = (f" [{_fmt(val - 3 * sd, 4)}, {_fmt(val + 3 * sd, 4)}]"
                            if isinstance(val, float) and isinstance(sd, float) else "")
                rows.append((name, f"{_fmt(val, 4)} ± {_fmt(sd, 2)}{interval}; {nom}"))
        for k, v in (d.get("fit_percent") or {}).items():
            rows.append((f"fit % ({k})", _fmt(v)))
        return rows

    return rows_of


def _energy_figures(d: dict[str, Any]) -> list[Any]:
    """Battery energy per consumer and air per muscle, over the session and by phase."""
    act = d.get("actuators", {})
    phases = d.get("phases") or []
    fig, axes = _pyplot().subplots(1, 2, figsize=(9.0, 3.0))
    fig.suptitle("Energy per actuator and per phase", fontsize=11)
    consumers = [("motor", "motor"), ("valves", "valves"), ("electronics", "board")]
    if phases:
        names = [f"{ph['phase']} ({ph.get('count', '')})" for ph in phases]
        bottom = np.zeros(len(phases))
        for key, label in consumers:
            vals = np.array([ph.get(key, {}).get("electrical_J", 0.0) or 0.0 for ph in phases])
            axes[0].bar(names, vals, bottom=bottom, label=label)
            bottom += vals
        air = np.array([ph.get("air_NL", 0.0) or 0.0 for ph in phases])
        axes[1].bar(names, air, color="C4")
    else:
        vals = [act.get(k, {}).get("electrical_J", 0.0) or 0.0 for k, _ in consumers]
        axes[0].bar([lab for _, lab in consumers], vals)
        axes[1].bar(["muscle 1", "muscle 2"],
                    [act.get(m, {}).get("air_NL", 0.0) or 0.0 for m in ("muscle1", "muscle2")],
                    color="C4")
    axes[0].set_ylabel("battery energy [J]")
    axes[1].set_ylabel("air drawn [NL]")
    if phases:
        axes[0].legend(fontsize=8)
    for ax in axes:
        ax.tick_params(axis="x", labelsize=8)
    return [fig]


def _autonomy_figures(d: dict[str, Any]) -> list[Any]:
    """Battery and air time side by side; the one that runs out first in red."""
    b, a = d.get("battery_h"), d.get("air_h")
    if not all(isinstance(x, (int, float)) and math.isfinite(x) for x in (b, a)):
        return []
    fig, ax = _pyplot().subplots(figsize=(9.0, 1.8))
    limiting = d.get("limiting")
    colors = ["C3" if limiting == "battery" else "C0", "C3" if limiting == "air" else "C0"]
    ax.barh(["battery", "air"], [b, a], color=colors)
    ax.set_xlabel("operating time [h]")
    ax.set_title(f"Autonomy: {_fmt(d.get('operating_h'))} h, limited by {limiting}; "
                 f"{_fmt(d.get('cycles'))} task cycles", fontsize=10)
    return [fig]


def _energy_rows(d: dict[str, Any]) -> list[tuple[str, str]]:
    rows = []
    for name, v in d.get("actuators", {}).items():
        parts = [f"{k.replace('_', ' ')} {_fmt(x)}" for k, x in v.items()
                 if isinstance(x, (int, float))]
        rows.append((name, ", ".join(parts)))
    return rows


def _autonomy_rows(d: dict[str, Any]) -> list[tuple[str, str]]:
    return [(k.replace("_", " "), _fmt(d.get(k))) for k in
            ("battery_h", "air_h", "operating_h", "limiting", "cycles") if k in d]


def _limits_warnings(log: SessionLog, p: ModelParams, d: DeviceSettings) -> list[str]:
    """Where the session passed a datasheet limit of the device file (SPEC §6 settings)."""
    out = []
    ts = log.sample_time_s
    if log.has("u3_Nm"):
        tau = np.clip(log.signals["u3_Nm"], -p.motor_torque_max_Nm, p.motor_torque_max_Nm)
        rms = float(np.sqrt(np.nanmean(tau**2))) if np.isfinite(tau).any() else 0.0
        if rms > d.motor_continuous_torque_Nm:
            out.append(f"{log.path}: motor RMS torque {rms:.1f} N·m exceeds the continuous "
                       f"rating {d.motor_continuous_torque_Nm:g} N·m (the drive will overheat)")
        sat = int(np.count_nonzero(np.abs(log.signals["u3_Nm"]) >= p.motor_torque_max_Nm))
        if sat:
            out.append(f"{log.path}: motor command at its {p.motor_torque_max_Nm:g} N·m limit "
                       f"for {sat * ts:.2f} s")
    for name in ("p1_bar", "p2_bar"):
        if log.has(name):
            over = int(np.count_nonzero(log.signals[name] > d.muscle_max_pressure_bar))
            if over:
                out.append(f"{log.path}: {name} above the muscle's {d.muscle_max_pressure_bar:g} "
                           f"bar rating for {over * ts:.2f} s")
    if log.has("angle_rad"):
        for i, arm in ((1, p.muscle1_arm_m), (2, p.muscle2_arm_m)):
            c = d.muscle_contraction(log.signals["angle_rad"], arm, i)
            over = int(np.count_nonzero(c > d.muscle_max_contraction))
            if over:
                out.append(f"{log.path}: muscle {i} contracted beyond "
                           f"{100 * d.muscle_max_contraction:g} % of its "
                           f"{d.muscle_rest_length_m:g} m rest length (up to "
                           f"{100 * float(np.nanmax(c)):.0f} %) for {over * ts:.2f} s")
    return out


def analyse_session(path: Path, params: Any = None, device: Any = None, task: Any = None,
                    progress: Callable[[int, int], None] | None = None,
                    mapping: Path | None = None,
                    facts: dict[str, Any] | None = None,
                    stage: Callable[[str], None] | None = None) -> SessionReport:
    """Run every analysis on one log and gather the sections.

    ``mapping``/``facts`` read a log of another logger (:func:`exolog.io.open_log`).
    ``stage`` is told the name of each analysis as it starts (progress for a person).
    """
    say = stage or (lambda _msg: None)
    if isinstance(path, SessionLog):  # a session already read (the library's flow)
        log, path = path, Path(path.path)
    else:
        say(f"{Path(path).name}: reading")
        if mapping is None and not facts:
            log = read_log(path, progress=progress)
        else:
            from ..io import open_log

            log = open_log(path, mapping=mapping, facts=facts, progress=progress)
    warnings = list(log.warnings)
    resolved = session_model(log, params, device)
    p = resolved.model
    sections = [_session_section(log)]
    say(f"{Path(path).name}: re-simulating")
    sections += list(_tracking_sections(log, params, device))
    sections.append(_human_section(log, p))
    say(f"{Path(path).name}: identifying")

    def ident() -> dict[str, Any]:
        from ..analysis.identify import identify_logs
        return identify_logs([log], free=None, fixed={}, method="both", validate=0.3,
                             params=params, device=device, progress=None).to_dict()

    energy_result: list[Any] = []

    def energy() -> dict[str, Any]:
        from ..analysis.energy import session_energy
        energy_result.append(session_energy(log, params=params, device=device))
        return energy_result[-1].to_dict()

    def autonomy() -> dict[str, Any]:
        from ..analysis.autonomy import session_autonomy
        return session_autonomy(log, params=params, device=device,
                                energy=energy_result[-1] if energy_result else None).to_dict()

    sections.append(_optional("identification", "Identified parameters", ident,
                              _identification_rows_for(p)))
    say(f"{Path(path).name}: energy and autonomy")
    sections.append(_optional("energy", "Energy per actuator", energy, _energy_rows,
                              _energy_figures))
    sections.append(_optional("autonomy", "Autonomy", autonomy, _autonomy_rows,
                              _autonomy_figures))
    if task is not None:
        def planned() -> dict[str, Any]:
            from ..analysis.plan import run_plan
            return run_plan(task, params=params, device=device,
                            controller="suboptimal", samples=100, progress=None).to_dict()
        sections.append(_optional("plan", f"Planned task {Path(task.path).name}", planned,
                                  _autonomy_rows))
    warnings += list(resolved.warnings)
    warnings += _limits_warnings(log, p, device if device is not None else DeviceSettings())
    for s in sections:
        for w in s.data.get("warnings", []) if isinstance(s.data.get("warnings"), list) else []:
            # Several logs go into one report: say which one a warning is about.
            warnings.append(w if w.startswith(str(path)) else f"{path}: {s.key}: {w}")
    return SessionReport(Path(path), sections, warnings, resolved)


# -- across sessions --------------------------------------------------------------------
def _across(reports: list[SessionReport]) -> tuple[dict[str, Any], list[Callable[[], list[Any]]]]:
    rows = []
    for r in reports:
        s = r.summary()
        row = {"file": s["file"], "duration_s": s["session"].get("duration_s"),
               "load_kg": s["session"].get("load_kg"),
               "angle_rmse_deg": s.get("tracking", {}).get("angle_rmse_deg")}
        ident = s.get("identification", {})
        for name, v in (ident.get("parameters") or {}).items():
            if not v.get("fixed") and v.get("identifiable", True):
                row[name] = v.get("value")
        en = s.get("energy", {})
        for name, v in (en.get("actuators") or {}).items():
            if "air_NL" in v:
                row[f"{name}_air_NL"] = v["air_NL"]
        cycles = en.get("cycles") or []
        if cycles:
            row["cycles"] = len(cycles)
        rows.append(row)
    keys = [k for k in ("angle_rmse_deg", "inertia_kgm2", "muscle1_gain_N_per_bar",
                        "muscle1_air_NL")
            if sum(1 for r in rows if r.get(k) is not None) >= 2]

    def draw() -> list[Any]:
        fig, axes = _figure("Across sessions: drift from wear or a leak", rows=len(keys), height=2.2)
        for ax, k in zip(axes, keys):
            ax.plot(range(1, len(rows) + 1), [r.get(k, np.nan) for r in rows], "o-")
            ax.set_ylabel(k)
        axes[-1].set_xlabel("session")
        return [fig]

    return {"sessions": rows}, [draw] if keys else []


# -- output ------------------------------------------------------------------------------
def _png(fig: Any) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, bbox_inches="tight")
    return base64.b64encode(buf.getvalue()).decode("ascii")


CSS = """
body{font-family:system-ui,sans-serif;max-width:60rem;margin:2rem auto;padding:0 1rem;color:#222}
h1{font-size:1.5rem}h2{font-size:1.2rem;border-bottom:1px solid #ccc;margin-top:2rem}
table{border-collapse:collapse;margin:.5rem 0}td,th{padding:.2rem .8rem;border-bottom:1px solid #eee;
text-align:left}img{max-width:100%}.values{font-size:.8em;color:#666}.na{color:#a00}.warn{color:#a60}
@media print{h2{page-break-after:avoid}img{page-break-inside:avoid}}
"""


def _headline(key: str, value: Any) -> str:
    return f'<span class="headline" data-key="{html.escape(key)}">{html.escape(_fmt(value))}</span>'


def _html(reports: list[SessionReport], across: dict[str, Any], across_figs: list[Any],
          pngs: dict[int, str]) -> str:
    out = ["<!DOCTYPE html><html lang=en><head><meta charset=utf-8>",
           f"<title>exolog report</title><style>{CSS}</style></head><body>",
           f"<h1>exolog report</h1><p>exolog {__version__}, "
           f"{datetime.now(timezone.utc).isoformat(timespec='seconds')}</p>"]
    for i, r in enumerate(reports):
        out.append(f"<h1>{html.escape(str(r.path))}</h1>")
        for s in r.sections:
            out.append(f"<h2>{html.escape(s.title)}</h2>")
            if not s.available:
                out.append(f'<p class="na">Not available: {html.escape(s.reason)}</p>')
                continue
            out.append("<table>")
            for k, v in s.rows:
                out.append(f"<tr><th>{html.escape(k)}</th><td>{html.escape(v)}</td></tr>")
            out.append("</table>")
            heads = {k: v for k, v in s.data.items() if isinstance(v, (int, float))
                     and not isinstance(v, bool)}
            if heads:
                out.append('<p class="values">' + " · ".join(
                    f"{html.escape(k)} = {_headline(f'{i}.{s.key}.{k}', v)}"
                    for k, v in heads.items()) + "</p>")
            for fig in s.figures:
                out.append(f'<img alt="{html.escape(s.title)}" '
                           f'src="data:image/png;base64,{pngs[id(fig)]}">')
        if r.warnings:
            out.append("<h2>Warnings</h2><ul>")
            out += [f'<li class="warn">{html.escape(w)}</li>' for w in r.warnings]
            out.append("</ul>")
    if len(reports) > 1:
        out.append("<h1>Across sessions</h1><table>")
        cols = sorted({k for row in across["sessions"] for k in row})
        out.append("<tr>" + "".join(f"<th>{html.escape(c)}</th>" for c in cols) + "</tr>")
        for row in across["sessions"]:
            out.append("<tr>" + "".join(f"<td>{html.escape(_fmt(row.get(c)))}</td>"
                                        for c in cols) + "</tr>")
        out.append("</table>")
        for fig in across_figs:
            out.append(f'<img alt="across sessions" src="data:image/png;base64,{pngs[id(fig)]}">')
    out.append("</body></html>")
    return "\n".join(out)


def _pdf(path: Any, reports: list[SessionReport], across_figs: list[Any]) -> None:
    plt = _pyplot()
    from matplotlib.backends.backend_pdf import PdfPages

    with PdfPages(path) as pdf:
        for r in reports:
            page = plt.figure(figsize=(8.27, 11.69))
            y = 0.96
            page.text(0.05, y, str(r.path), fontsize=12, weight="bold")
            for s in r.sections:
                y -= 0.035
                page.text(0.05, y, s.title, fontsize=10, weight="bold")
                lines = s.rows if s.available else [("not available", s.reason)]
                for k, v in lines[:8]:
                    y -= 0.022
                    page.text(0.07, y, f"{k}: {v}"[:110], fontsize=7.5)
                if y < 0.08:
                    break
            pdf.savefig(page)
            plt.close(page)
            for s in r.sections:
                for fig in s.figures:
                    pdf.savefig(fig)
        for fig in across_figs:
            pdf.savefig(fig)


def build_report(logs: list[Path], out_dir: Path, formats: tuple[str, ...] = FORMATS,
                 params: Any = None, device: Any = None, task: Any = None,
                 progress: Callable[[int, int], None] | None = None,
                 mapping: Path | None = None,
                 facts: dict[str, Any] | None = None,
                 stage: Callable[[str], None] | None = None) -> ReportOutcome:
    """Analyse ``logs`` and write ``report.html``, ``report.pdf``, ``report.json`` in ``out_dir``."""
    bad = [f for f in formats if f not in FORMATS]
    if bad or not formats:
        raise UsageError(f"unknown format {', '.join(bad) or '(none)'}; choose from "
                         f"{', '.join(FORMATS)}")
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise UsageError(f"-o {out_dir} is a file; give a directory")
    reports = [analyse_session(p if isinstance(p, SessionLog) else Path(p), params, device,
                               task, progress,
                               mapping=mapping, facts=facts, stage=stage) for p in logs]
    if stage is not None:
        stage("drawing and writing")
    across, across_drawers = _across(reports)
    summary = json_safe({"exolog_version": __version__,
                       **(reports[0].resolved.to_dict() if reports[0].resolved else {}),
                       "sessions": [r.summary() for r in reports],
                       "across_sessions": across})
    across_figs: list[Any] = []
    if "html" in formats or "pdf" in formats:  # JSON alone draws nothing
        for r in reports:
            for s in r.sections:
                s.figures = [f for draw in s.drawers for f in draw()]
        across_figs = [f for draw in across_drawers for f in draw()]
    figs = [f for r in reports for s in r.sections for f in s.figures] + across_figs
    # Every document is rendered before the first is written, so a failure while
    # drawing leaves none; a failed write leaves no folder it made.
    blobs: dict[str, bytes] = {}
    try:
        if "html" in formats:
            pngs = {id(f): _png(f) for f in figs}
            blobs["html"] = _html(reports, summary["across_sessions"], across_figs,
                                  pngs).encode("utf-8")
        if "pdf" in formats:
            buf = io.BytesIO()
            _pdf(buf, reports, across_figs)
            blobs["pdf"] = buf.getvalue()
        if "json" in formats:
            blobs["json"] = (json.dumps(summary, indent=2, ensure_ascii=False)
                             + "\n").encode("utf-8")
    finally:
        if figs:
            plt = _pyplot()
            for f in figs:
                plt.close(f)
    files: dict[str, Path] = {}
    with output_folder(out_dir):
        for fmt, blob in blobs.items():
            files[fmt] = atomic_write(out_dir / f"report.{fmt}",
                                      lambda fh, b=blob: fh.write(b))
    return ReportOutcome(files, summary, [w for r in reports for w in r.warnings])
