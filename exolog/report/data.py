"""The report's content: every analysis of one or more sessions gathered into typed results.

:func:`analyse_session` runs each analysis of :mod:`exolog.analysis` on one log —
data quality, re-simulation at nominal and at identified parameters, the human's
torque, the identification, energy, autonomy, command chatter
(:mod:`~exolog.analysis.chatter`), the device's ratings and a planned task — and
keeps each result as a typed section. :func:`across_sessions` puts several sessions
in time order and fits the fleet's trend (:mod:`exolog.analysis.trends`) to each
quantity that shows wear or a leak.
:class:`Report` holds all of it; ``Report.to_dict()`` is ``report.json``.

A section an analysis cannot fill is an :class:`Unavailable` that says why. The
series kept for the figures (``repr=False`` fields) are not in the JSON and hold
only the ticks the time plots show (:class:`Shown`, a minute of a long session);
every number is computed on the full data. Nothing here imports matplotlib.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from types import SimpleNamespace
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Sequence, overload

import numpy as np

from .._version import __version__
from .._malloc import trim
from ..analysis.assist import ASSIST_SIGNALS, assist_torques
from ..analysis.autonomy import session_autonomy
from ..analysis.chatter import SessionChatter, session_chatter
from ..analysis.energy.session import session_energy
from ..analysis.identify import UNITS, identify_logs
from ..analysis.identify.data import SIGNALS_READ
from ..analysis.identify.names import DIDIM_ONLY
from ..analysis.ratings import rating_warnings
from ..analysis.resim import resimulate
from ..analysis.resolve import Resolved, recorded_controller
from ..analysis.session import session_model
from ..analysis.trends import DAY_S, device_trends
from ..dynamics.device import DeviceSettings
from ..dynamics.controllers import CONTROLLERS
from ..dynamics.params import ModelParams
from ..dynamics.physics import DeviceParams
from ..errors import ExologError
from ..io import SessionLog, open_log, read_log
from ..io.logformat import SIGNAL_NAMES

if TYPE_CHECKING:  # the planner is imported only when a task is planned
    from ..analysis.energy.phases import Segment
    from ..analysis.plan import Task

PHASES = ("lift", "hold", "lower", "rest")

#: Names a person reads, for the parameters and the quantities across sessions.
LABELS = {
    "inertia_kgm2": "inertia J", "forearm_inertia_kgm2": "forearm inertia",
    "viscous_friction_Nms": "viscous friction b", "coulomb_friction_Nm": "Coulomb friction",
    "muscle1_gain_N_per_bar": "muscle 1 gain k1", "muscle2_gain_N_per_bar": "muscle 2 gain k2",
    "motor_gain": "motor gain", "gravity_moment_Nm": "gravity moment",
    "pressure_time_constant_s": "valve lag τp", "valve_dead_time_s": "valve dead time",
    "torque_offset_Nm": "torque offset", "muscle_beta": "muscle β (McKibben)",
    "muscle_contraction_per_rad": "contraction per rad", "muscle_precontraction":
    "precontraction",
    "air_NL_per_cycle": "air per cycle", "air_NL_per_min": "air per minute",
    "leak_NL_per_min": "leak (tank − muscles)",
}
#: A planned task is done when the arm stays within this of the reference, degrees.
TASK_TOLERANCE_DEG = 5.0
#: A session longer than this shows a window of :data:`WINDOW_S` in the time plots, s.
WHOLE_MAX_S = 120.0
WINDOW_S = 60.0


# -- sections ------------------------------------------------------------------------
@dataclass
class Unavailable:
    """A section its analysis could not fill, and why."""

    reason: str
    available: bool = field(default=False, init=False)

    def to_dict(self) -> dict[str, Any]:
        return {"available": False, "reason": self.reason}


@dataclass
class SessionFacts:
    """Who, when, what, and the data-quality verdict."""

    name: str
    path: str
    device_id: str | None
    controller: str | None
    load_kg: float | None
    duration_s: float
    start_time_utc: str
    data_quality: dict[str, Any]
    verdict: str
    clean: bool
    available: bool = field(default=True, init=False)

    def to_dict(self) -> dict[str, Any]:
        return {"available": True, **{k: v for k, v in asdict(self).items()
                                      if k != "available"}}


@dataclass
class Phase:
    """One stretch of a phase kind, in seconds from the log's start."""

    phase: str
    start_s: float
    stop_s: float


def window(t: np.ndarray, phases: list[Phase]) -> tuple[int, int]:
    """Ticks ``[a, b)`` the time plots show: all of a short session, else one minute
    from the first lift."""
    n = len(t)
    if n == 0 or t[-1] - t[0] <= WHOLE_MAX_S:
        return 0, n
    start = next((p.start_s for p in phases if p.phase == "lift"), float(t[0]))
    start = max(float(t[0]), start - 1.0)
    a = int(np.searchsorted(t, start))
    b = int(np.searchsorted(t, start + WINDOW_S))
    return a, max(b, a + 2)


@dataclass
class Shown:
    """The ticks the time plots draw (:func:`window`), and what their caption says.

    The figures' series hold these ticks only, copied out of the session's: an 8 h
    session's whole series were 23 MB each, for a figure that draws one minute.
    """

    start: int
    stop: int
    t_s: np.ndarray          # the shown ticks' times, s
    session_ticks: int
    session_end_s: float     # the session's last tick, s
    tick_s: float            # the grid's first step, s (NaN for a one-tick session)

    @classmethod
    def of(cls, t: np.ndarray, phases: list[Phase]) -> Shown:
        a, b = window(t, phases)
        b = min(b, len(t))
        return cls(a, b, np.array(t[a:b]), len(t), float(t[-1]) if len(t) else math.nan,
                   float(t[1] - t[0]) if len(t) > 1 else math.nan)

    @property
    def whole(self) -> bool:
        return self.start == 0 and self.stop >= self.session_ticks

    @overload
    def cut(self, x: np.ndarray) -> np.ndarray: ...

    @overload
    def cut(self, x: None) -> None: ...

    def cut(self, x: np.ndarray | None) -> np.ndarray | None:
        """The shown ticks of a session-long series, as a copy (a view would hold it all)."""
        return None if x is None else np.array(x[self.start:self.stop])

    def note(self) -> str:
        """The caption's words on the window, or "" when the figure shows it all."""
        if self.whole:
            return ""
        return (f"{self.t_s[0]:.0f}–{self.t_s[-1]:.0f} s of {self.session_end_s:.0f} s shown; "
                "numbers are over the whole session")


@dataclass
class TrackingSeries:
    """Angles for the tracking figures, degrees, over the shown ticks."""

    shown: Shown
    reference_deg: np.ndarray | None
    measured_deg: np.ndarray
    closed_loop_deg: np.ndarray | None
    open_nominal_deg: np.ndarray | None
    open_identified_deg: np.ndarray | None


@dataclass
class Tracking:
    """Measured against reference, and the model's re-simulations."""

    controller: str
    tracking_rmse_deg: float | None
    tracking_max_error_deg: float | None
    closed_loop: dict[str, float] | None
    open_loop_nominal: dict[str, float] | None
    open_loop_identified: dict[str, float] | None
    segment_s: float | None
    control_effort_recorded: float | None
    control_effort_simulated: float | None
    not_done: dict[str, str]
    series: TrackingSeries = field(repr=False)
    available: bool = field(default=True, init=False)

    @property
    def angle_fit_percent(self) -> float | None:
        return None if self.closed_loop is None else self.closed_loop["angle_fit_percent"]

    def to_dict(self) -> dict[str, Any]:
        return {"available": True, "controller": self.controller,
                "tracking_rmse_deg": self.tracking_rmse_deg,
                "tracking_max_error_deg": self.tracking_max_error_deg,
                "closed_loop": self.closed_loop,
                "angle_fit_percent": self.angle_fit_percent,
                "open_loop": {"segment_s": self.segment_s,
                              "nominal": self.open_loop_nominal,
                              "identified": self.open_loop_identified},
                "control_effort": {"recorded": self.control_effort_recorded,
                                   "simulated": self.control_effort_simulated},
                "not_done": self.not_done}


@dataclass
class Control:
    """Commands and pressures (the paper's Fig. 7)."""

    motor_torque_rms_Nm: float | None
    motor_torque_max_Nm: float | None
    highest_pressure_bar: float | None
    pressure_error_rms_bar: list[float | None]
    shown: Shown = field(repr=False)   # the series below hold the shown ticks
    u: dict[str, np.ndarray] = field(repr=False)
    p_measured: dict[str, np.ndarray] = field(repr=False)
    p_commanded: dict[str, np.ndarray] = field(repr=False)
    available: bool = field(default=True, init=False)

    def to_dict(self) -> dict[str, Any]:
        return {"available": True, "motor_torque_rms_Nm": self.motor_torque_rms_Nm,
                "motor_torque_max_Nm": self.motor_torque_max_Nm,
                "highest_pressure_bar": self.highest_pressure_bar,
                "pressure_error_rms_bar": {"muscle1": self.pressure_error_rms_bar[0],
                                           "muscle2": self.pressure_error_rms_bar[1]}}


@dataclass
class Human:
    """The user's torque on the joystick against the actuators' torque on the joint."""

    human_torque_max_Nm: float
    joint_torque_max_Nm: float
    amplification: float
    shown: Shown = field(repr=False)   # the series below hold the shown ticks
    human_Nm: np.ndarray = field(repr=False)
    joint_Nm: np.ndarray = field(repr=False)
    available: bool = field(default=True, init=False)

    def to_dict(self) -> dict[str, Any]:
        return {"available": True, "human_torque_max_Nm": self.human_torque_max_Nm,
                "joint_torque_max_Nm": self.joint_torque_max_Nm,
                "amplification": self.amplification}


@dataclass
class ParameterRow:
    """One identified parameter beside its nominal value."""

    name: str
    unit: str
    value: float
    std: float | None
    nominal: float | None
    status: str          # estimated | fixed | not identifiable | not fitted by this method
    reason: str = ""

    @property
    def change_percent(self) -> float | None:
        if self.nominal in (None, 0) or self.status != "estimated":
            return None
        return 100.0 * (self.value - self.nominal) / self.nominal

    def change_text(self) -> str:
        """The change from nominal as a person reads it: a percentage, or both values."""
        ch = self.change_percent
        if ch is not None:
            return "0 %" if abs(ch) < 0.5 else f"{ch:+.0f} %"
        return f"{self.value:.3g} {self.unit} against a nominal {self.nominal:g}"

    @property
    def beyond_3sigma(self) -> bool:
        """The nominal value lies outside the estimate's 3-std interval."""
        return (self.status == "estimated" and self.std is not None and self.nominal is not None
                and abs(self.value - self.nominal) > 3.0 * self.std)

    def to_dict(self) -> dict[str, Any]:
        return {"value": self.value, "std": self.std, "unit": self.unit,
                "nominal": self.nominal, "status": self.status, "reason": self.reason,
                "change_percent": self.change_percent, "beyond_3sigma": self.beyond_3sigma}


@dataclass
class Identification:
    """Identified parameters, their correlations and the residuals' whiteness."""

    method: str
    reported_from: str
    parameters: list[ParameterRow]
    correlation_names: list[str]
    correlation: list[list[float]]
    whiteness: list[dict[str, Any]]
    fit_percent: dict[str, float]
    condition_number: float
    result: Any = field(repr=False, default=None)
    available: bool = field(default=True, init=False)

    def moved(self) -> list[ParameterRow]:
        return [r for r in self.parameters if r.beyond_3sigma]

    def to_dict(self) -> dict[str, Any]:
        return {"available": True, "method": self.method, "reported_from": self.reported_from,
                "parameters": {r.name: r.to_dict() for r in self.parameters},
                "moved_beyond_3sigma": [r.name for r in self.moved()],
                "correlations": {"names": self.correlation_names, "matrix": self.correlation},
                "whiteness": self.whiteness, "fit_percent": self.fit_percent,
                "condition_number": self.condition_number}


@dataclass
class PhaseRate:
    """Energy and air of one phase kind, in total and per second of it."""

    phase: str
    count: int
    duration_s: float
    battery_J: dict[str, float]       # motor, valves, electronics
    air_NL: dict[str, float]          # muscle1, muscle2

    def per_s(self, x: float) -> float:
        return x / self.duration_s if self.duration_s > 0 else math.nan

    def to_dict(self) -> dict[str, Any]:
        return {"phase": self.phase, "count": self.count, "duration_s": self.duration_s,
                "battery_J": self.battery_J, "air_NL": self.air_NL,
                "battery_W": {k: self.per_s(v) for k, v in self.battery_J.items()},
                "air_NL_per_min": {k: 60.0 * self.per_s(v) for k, v in self.air_NL.items()}}


@dataclass
class Energy:
    """Energy by actuator, by phase (per second) and per task cycle; the tank check."""

    battery_J: float
    battery_W: float
    air_NL: float
    air_NL_per_min: float
    actuators: dict[str, Any]
    phases: list[PhaseRate]
    cycles: list[dict[str, Any]]
    tank_check: dict[str, Any] | None
    highest_pressure_bar: float | None
    phase_spans: list[Phase] = field(repr=False, default_factory=list)
    available: bool = field(default=True, init=False)

    def complete_cycles(self) -> list[dict[str, Any]]:
        return [c for c in self.cycles if c["complete"]]

    def to_dict(self) -> dict[str, Any]:
        return {"available": True, "battery_J": self.battery_J, "battery_W": self.battery_W,
                "air_NL": self.air_NL, "air_NL_per_min": self.air_NL_per_min,
                "actuators": self.actuators, "phases": [p.to_dict() for p in self.phases],
                "cycles": self.cycles, "tank_check": self.tank_check,
                "highest_pressure_bar": self.highest_pressure_bar,
                # Not asdict, which deep-copies: 10,000 spans in 8 h.
                "phase_spans": [{"phase": p.phase, "start_s": p.start_s, "stop_s": p.stop_s}
                                for p in self.phase_spans]}


@dataclass
class Autonomy:
    """Operating time on battery and air, with what it assumes."""

    operating_h: float
    battery_h: float
    air_h: float | None
    limiting: str
    cycles: int | None
    battery_W: float
    air_NL_per_min: float | None
    assumptions: dict[str, Any]
    #: The motor's heat: hours from cold to its rating (inf: never), the largest RMS
    #: torque over its thermal time constant (None: no motor command in the log).
    motor_heat_h: float | None = None
    motor_rms_torque_Nm: float | None = None
    #: The time left from the session's end (``autonomy --json``'s ``remaining``).
    remaining: dict[str, Any] | None = None
    #: The leak the time left reads from the tank (NL/min; None without a tank
    #: pressure): the column across sessions (not in the JSON: ``remaining`` has it).
    leak_NL_per_min: float | None = field(default=None, repr=False)
    available: bool = field(default=True, init=False)

    def to_dict(self) -> dict[str, Any]:
        return {"available": True, "remaining": self.remaining,
                "operating_h": self.operating_h,
                "operating_min": 60.0 * self.operating_h, "battery_h": self.battery_h,
                "air_h": self.air_h, "limiting": self.limiting, "cycles": self.cycles,
                "battery_W": self.battery_W, "air_NL_per_min": self.air_NL_per_min,
                "motor_heat_h": self.motor_heat_h,
                "motor_rms_torque_Nm": self.motor_rms_torque_Nm,
                "assumptions": self.assumptions}


@dataclass
class Chatter(SessionChatter):
    """Command chatter at hold and rest, and what it costs (:func:`session_chatter`)."""

    available: bool = field(default=True, init=False)

    def to_dict(self) -> dict[str, Any]:
        return {"available": True, **super().to_dict()}


@dataclass
class PlanRow:
    """The planned task under one controller."""

    controller: str
    tracking_rms_deg: float
    tracking_max_deg: float
    passes: bool
    battery_J_per_cycle: float
    air_NL_per_cycle: float
    operating_h: float
    limiting: str
    cycles: int | None
    percentiles: dict[str, dict[str, float]]
    rank: int | None = None
    motor_rms_torque_Nm: float | None = None
    chatter: dict[str, str | None] = field(default_factory=dict)


@dataclass
class Plan:
    """A planned task: energy per cycle, operating time with percentiles, controllers."""

    task: str
    tolerance_deg: float
    samples: int
    rows: list[PlanRow]
    uncertainty_source: str
    available: bool = field(default=True, init=False)
    #: ``plan --optimize``'s search on the task (a small budget), or None.
    optimized: dict[str, Any] | None = None
    optimize: dict[str, Any] = field(default_factory=dict)
    #: The law the session ran, its operating time on the task (p50) and the gain of the
    #: optimized settings over it.
    own_law: str = ""
    own_law_settings: dict[str, Any] = field(default_factory=dict)
    own_law_h: float | None = None
    own_law_rms_deg: float | None = None
    gain_over_own: float | None = None

    def to_dict(self) -> dict[str, Any]:
        return {"available": True, "task": self.task, "tolerance_deg": self.tolerance_deg,
                "samples": self.samples, "uncertainty_source": self.uncertainty_source,
                "controllers": [asdict(r) for r in self.rows],
                "optimized": self.optimized, "optimize": self.optimize,
                "own_law": {"controller": self.own_law, "settings": self.own_law_settings,
                            "operating_h_p50": self.own_law_h,
                            "tracking_rms_deg": self.own_law_rms_deg,
                            "gain_of_optimized": self.gain_over_own}}


Section = Any  # one of the dataclasses above, or Unavailable


@dataclass
class SummaryLine:
    """One line of the summary: what, the sentence, where to read more, how urgent."""

    key: str
    text: str
    href: str
    level: str = "info"     # info | warn | bad

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def on_page(warning: str, path: Path | str | None) -> str:
    """A warning as the page shows it: without the leading ``path: ``.

    On stderr and in the JSON a warning names its log; on the page of that log's
    own report the name is already in the header, and repeating it is noise.
    """
    prefix = f"{path}: "
    return warning[len(prefix):] if path is not None and warning.startswith(prefix) else warning


@dataclass
class SessionReport:
    """Every section of one log, and the lines of its summary."""

    path: Path
    facts: SessionFacts
    sections: dict[str, Section]
    warnings: list[str]
    resolved: Resolved
    summary: list[SummaryLine] = field(default_factory=list)

    @property
    def model(self) -> ModelParams:
        return self.resolved.model

    def to_dict(self) -> dict[str, Any]:
        return {"file": str(self.path), "session": self.facts.to_dict(),
                **{k: s.to_dict() for k, s in self.sections.items()},
                "summary": [s.to_dict() for s in self.summary],
                "warnings": self.warnings, **resolved_dict(self.resolved)}


def resolved_dict(r: Resolved) -> dict[str, Any]:
    """The model and the device a session ran with (the default device where none was
    given: energy and autonomy use it)."""
    out = r.to_dict()
    out.setdefault("device", DeviceSettings().to_dict())
    return out


# -- helpers --------------------------------------------------------------------------
def _finite_max(x: np.ndarray) -> float | None:
    x = np.asarray(x, dtype=np.float64)
    ok = np.isfinite(x)
    return float(np.max(x[ok])) if ok.any() else None


def _rms(x: np.ndarray) -> float | None:
    x = np.asarray(x, dtype=np.float64)
    ok = np.isfinite(x)
    return float(np.sqrt(np.mean(x[ok] ** 2))) if ok.any() else None


def _score_dict(run: Any) -> dict[str, float] | None:
    return None if run is None else {k: float(v) for k, v in asdict(run.score).items()}


def _session_facts(log: SessionLog) -> SessionFacts:
    info = log.info
    q: dict[str, Any] = {
        "gap_slots": int(sum(t.gap_slots for t in log.topics.values())),
        "nan_samples": int(sum(sum(t.nan.values()) for t in log.topics.values())),
        "saturated_samples": int(sum(sum(t.saturated.values()) for t in log.topics.values())),
        "out_of_range_samples": int(sum(sum(t.out_of_range.values())
                                        for t in log.topics.values())),
        "truncated": bool(log.truncated),
        "missing_topics": list(log.missing_topics),
    }
    problems = [f"{q['gap_slots']} gap slots" if q["gap_slots"] else "",
                f"{q['nan_samples']} NaN samples" if q["nan_samples"] else "",
                f"{q['saturated_samples']} saturated samples" if q["saturated_samples"] else "",
                f"{q['out_of_range_samples']} out-of-range samples"
                if q["out_of_range_samples"] else "",
                "truncated" if q["truncated"] else "",
                f"missing {', '.join(q['missing_topics'])}" if q["missing_topics"] else ""]
    problems = [p for p in problems if p]
    verdict = "clean: no gaps, NaN, saturation or missing topics" if not problems \
        else "; ".join(problems)
    start = datetime.fromtimestamp(log.start_ns / 1e9, timezone.utc).isoformat(timespec="seconds")
    return SessionFacts(
        name=Path(log.path).stem, path=str(log.path),
        device_id=info.device_id if info else None, controller=info.controller if info else None,
        load_kg=info.load_kg if info else None, duration_s=float(log.duration_s),
        start_time_utc=start, data_quality=q, verdict=verdict, clean=not problems)


def _scores_only(run: Any) -> Any:
    """What the tracking section reads of a re-simulation (scores, settings, warnings and
    the simulated angles), without the rest of its per-tick arrays; None stays None."""
    if run is None:
        return None

    def part(r: Any, *keep: str) -> Any:
        if r is None:
            return None
        return SimpleNamespace(theta_rad=r.trajectory.theta_rad,
                               **{k: getattr(r, k) for k in keep})

    return SimpleNamespace(
        controller=run.controller, ruled_out=run.ruled_out, warnings=run.warnings,
        control_effort_recorded=run.control_effort_recorded,
        closed_loop=part(run.closed_loop, "score", "control_effort"),
        open_loop=part(run.open_loop, "score", "segment_s"))


def _tracking(log: SessionLog, nominal: Any, shown: Shown) -> Tracking:
    """The section from the re-simulation at nominal parameters; the identified
    parameters' open loop joins it later (:func:`_add_identified`)."""
    meas = np.degrees(log.signals["angle_rad"])
    ref = np.degrees(log.signals["ref_angle_rad"]) if log.has("ref_angle_rad") else None
    err = meas - ref if ref is not None else None
    cl, ol = nominal.closed_loop, nominal.open_loop
    cl_deg = None
    if cl is not None:
        # The closed loop starts at the first valid angle (tick ``off``): NaN before it.
        off = len(meas) - len(cl.theta_rad)
        cl_deg = np.full(shown.stop - shown.start, np.nan)
        a = max(shown.start, off)
        if a < shown.stop:
            cl_deg[a - shown.start:] = np.degrees(cl.theta_rad[a - off:shown.stop - off])
    return Tracking(
        controller=nominal.controller,
        tracking_rmse_deg=_rms(err) if err is not None else None,
        tracking_max_error_deg=_finite_max(np.abs(err)) if err is not None else None,
        closed_loop=_score_dict(cl),
        open_loop_nominal=_score_dict(ol),
        open_loop_identified=None,
        segment_s=ol.segment_s if ol is not None else None,
        control_effort_recorded=nominal.control_effort_recorded,
        control_effort_simulated=cl.control_effort if cl is not None else None,
        not_done=dict(nominal.ruled_out),
        series=TrackingSeries(
            shown, shown.cut(ref), shown.cut(meas), cl_deg,
            np.degrees(shown.cut(ol.theta_rad)) if ol is not None else None, None))


def _add_identified(tr: Tracking, identified: Any) -> None:
    """The open loop at the identified parameters into the tracking section."""
    oli = identified.open_loop if identified is not None else None
    tr.open_loop_identified = _score_dict(oli)
    if oli is not None:
        tr.series.open_identified_deg = np.degrees(tr.series.shown.cut(oli.theta_rad))


def _control(log: SessionLog, p: ModelParams, highest_bar: float | None,
             shown: Shown) -> Section:
    have_u = all(log.has(s) for s in ("u1_N", "u2_N", "u3_Nm"))
    have_p = all(log.has(s) for s in ("p1_bar", "p2_bar"))
    if not (have_u or have_p):
        return Unavailable("the log has neither /exo/command nor /exo/muscles")
    u = {s: log.signals[s] for s in ("u1_N", "u2_N", "u3_Nm") if have_u}
    pm = {s: log.signals[s] for s in ("p1_bar", "p2_bar") if have_p}
    err: list[float | None] = [None, None]
    pc = {}
    if have_u:
        for i, s in ((1, "u1_N"), (2, "u2_N")):
            # The valve's pressure command: the force command over the nominal gain.
            k = f"p{i}_bar"
            c = np.clip(log.signals[s] / p.muscle_nominal_gain_N_per_bar, 0.0,
                        p.supply_pressure_bar)
            if k in pm:
                err[i - 1] = _rms(pm[k] - c)
            pc[k] = shown.cut(c)
            del c  # log-long: gone before the next muscle's
    if highest_bar is None and have_p:
        highest_bar = _finite_max(np.fmax(pm["p1_bar"], pm["p2_bar"]))
    return Control(
        motor_torque_rms_Nm=_rms(u["u3_Nm"]) if have_u else None,
        motor_torque_max_Nm=_finite_max(np.abs(u["u3_Nm"])) if have_u else None,
        highest_pressure_bar=highest_bar, pressure_error_rms_bar=err, shown=shown,
        u={k: shown.cut(v) for k, v in u.items()},
        p_measured={k: shown.cut(v) for k, v in pm.items()}, p_commanded=pc)


def _human(log: SessionLog, p: ModelParams, shown: Shown) -> Section:
    """The human section: the user's and the device's torques (:mod:`exolog.analysis.assist`)."""
    missing = [s for s in ASSIST_SIGNALS if not log.has(s)]
    if missing:
        return Unavailable(f"the log lacks {', '.join(missing)}")
    human, joint = assist_torques(log, p)
    h = _finite_max(np.abs(human))
    j = _finite_max(np.abs(joint))
    if h is None or j is None:
        return Unavailable("no valid joystick or joint samples")
    return Human(h, j, j / h if h > 0 else math.nan, shown, shown.cut(human), shown.cut(joint))


def _nominal_values(p: ModelParams) -> dict[str, float]:
    return {"inertia_kgm2": p.J_kgm2, "viscous_friction_Nms": p.viscous_friction_Nms,
            "coulomb_friction_Nm": p.coulomb_friction_Nm,
            "muscle1_gain_N_per_bar": p.muscle1_gain_N_per_bar,
            "muscle2_gain_N_per_bar": p.muscle2_gain_N_per_bar, "motor_gain": p.motor_gain,
            "gravity_moment_Nm": p.gravity_torque_max_Nm,
            "pressure_time_constant_s": p.pressure_time_constant_s}


def _identification(res: Any, p: ModelParams) -> Identification:
    nominal = _nominal_values(p)
    rows = []
    for name, est in res.parameters.items():
        if est.fixed:
            status = "fixed"
        elif not est.identifiable and name in DIDIM_ONLY and res.method == "idim":
            status = "not fitted by this method"
        elif not est.identifiable:
            status = "not identifiable"
        else:
            status = "estimated"
        nom = nominal.get(name, getattr(p, name, None))
        rows.append(ParameterRow(name, UNITS.get(name, ""), float(est.value),
                                 None if est.std is None else float(est.std),
                                 float(nom) if isinstance(nom, (int, float)) else None, status,
                                 est.reason or ""))
    white = []
    for key, w in res.whiteness.items():
        d = {k: v for k, v in vars(w).items() if k != "white"}
        d["key"] = key
        # White only when the test cannot reject it at the 5 % level.
        d["white"] = bool(w.ljung_box_p >= 0.05)
        white.append(d)
    corr = res.correlations
    return Identification(
        method=res.method, reported_from=res.chosen, parameters=rows,
        correlation_names=list(corr.get("names", [])), correlation=corr.get("matrix", []),
        whiteness=white, fit_percent=dict(res.fit_percent),
        condition_number=float(res.condition_number), result=res)


def _energy(rep: Any) -> Energy:
    ts = rep.sample_time_s
    phases = []
    for ph in rep.phases:
        t = ph.totals
        phases.append(PhaseRate(
            ph.phase, ph.count, t.duration_s,
            {"motor": t.motor_electrical_J, "valves": t.valves_electrical_J,
             "electronics": t.electronics_electrical_J},
            {"muscle1": t.air_NL[0], "muscle2": t.air_NL[1]}))
    phases.sort(key=lambda r: PHASES.index(r.phase) if r.phase in PHASES else 99)
    d = rep.to_dict()
    dur = rep.duration_s
    return Energy(
        battery_J=rep.totals.battery_J, battery_W=rep.totals.battery_J / dur if dur else math.nan,
        air_NL=rep.totals.air_total_NL,
        air_NL_per_min=60.0 * rep.totals.air_total_NL / dur if dur else math.nan,
        actuators=d["actuators"], phases=phases, cycles=d["cycles"],
        tank_check=d["tank_check"], highest_pressure_bar=rep.highest_pressure_bar,
        phase_spans=[Phase(s.phase, s.start * ts, s.stop * ts) for s in rep.segments])


def _tank_leak(ar: Any) -> float | None:
    """The leak of the autonomy's end state (:func:`exolog.analysis.tank.leak_estimate`)."""
    state = getattr(ar, "end_state", None)
    tank = state.tank if state is not None else None
    return tank.leak_NL_per_min.value if tank is not None else None


def _autonomy(ar: Any) -> Autonomy:
    r, d = ar.result, ar.device
    return Autonomy(
        operating_h=r.operating_h, battery_h=r.battery_h, air_h=r.air_h, limiting=r.limiting,
        cycles=r.cycles, battery_W=r.battery_W,
        air_NL_per_min=None if r.air_NL_per_h is None else r.air_NL_per_h / 60.0,
        motor_heat_h=r.motor_heat_h, motor_rms_torque_Nm=r.motor_rms_torque_Nm,
        remaining=ar.remaining.to_dict() if getattr(ar, "remaining", None) else None,
        leak_NL_per_min=_tank_leak(ar),
        assumptions={
            "battery_capacity_Ah": d.battery_capacity_Ah, "battery_voltage_V": d.battery_voltage_V,
            "battery_usable_fraction": d.battery_usable_fraction,
            "battery_usable_J": r.battery_usable_J,
            "tank_volume_L": d.tank_volume_L, "tank_count": d.tank_count,
            "tank_start_pressure_bar": d.tank_start_pressure_bar,
            "motor_continuous_torque_Nm": d.motor_continuous_torque_Nm,
            "motor_thermal_time_constant_s": d.motor_thermal_time_constant_s,
            "min_supply_bar": r.min_supply_bar,
            "min_supply_source": r.min_supply_source,
            "air_usable_NL": r.air_usable_NL, "motor_source": ar.motor_source,
            "consumption": "the session's mean draw, held constant",
            "cycle_s": r.cycle_s, "cycle_battery_J": r.cycle_battery_J,
            "cycle_air_NL": r.cycle_air_NL,
            "tank_air_NL_per_min": None if ar.tank_air_NL_per_h is None
            else ar.tank_air_NL_per_h / 60.0})


def _chatter(log: SessionLog, p: ModelParams, d: DeviceSettings,
             segments: list[Segment] | None, air_ticks: np.ndarray | None) -> Section:
    """The chatter section: the session's command chatter (:mod:`exolog.analysis.chatter`)."""
    c = session_chatter(log, p, d, segments, air_ticks)
    return Unavailable(c.ruled_out) if c.ruled_out is not None else Chatter(c.rows, c.costs)


#: The report's search of the law's settings on its task: a small budget (about 100
#: settings of one cycle each); ``plan --optimize`` searches wider.
REPORT_POPSIZE, REPORT_MAXITER = 4, 4


def _own_law(log: SessionLog) -> tuple[str, dict[str, Any]] | None:
    """The law the session ran and its settings as exolog runs them, or None."""
    if log.info is None or log.info.controller not in CONTROLLERS:
        return None
    rc = recorded_controller(log.info.controller, log.info.controller_params,
                             where=str(log.path))
    return rc.name, dict(rc.settings)


def _optimize_plan(pl: Plan, rep: Any, task: Task, params: DeviceParams | None,
                   device: DeviceSettings | None, samples: int,
                   own: tuple[str, dict[str, Any]] | None) -> None:
    """The law's settings searched on the task, and their gain over the session's law."""
    from ..analysis.optimize import optimize_plan, percentiles_h, with_settings  # lazy: a task only
    from ..analysis.plan import run_plan  # lazy: only with a task

    # In this process (a report may run in a batch's worker thread: no fork there).
    _, found = optimize_plan(task, params=params, device=device, samples=samples,
                             popsize=REPORT_POPSIZE, maxiter=REPORT_MAXITER, report=rep,
                             workers=1)
    pl.optimized = found.to_dict()
    pl.optimize = found.search_dict()
    if own is None:
        return
    name, settings = own
    run = run_plan(with_settings(task, settings, name), params=params, device=device,
                   controller=name, samples=samples).runs[0]
    pl.own_law, pl.own_law_settings = name, settings
    pl.own_law_h = percentiles_h(run)["p50"]
    pl.own_law_rms_deg = run.cycle.tracking_rms_deg
    if pl.optimized is not None and pl.own_law_h > 0:
        pl.gain_over_own = pl.optimized["operating_h"]["p50"] / pl.own_law_h


def _plan(task: Task, params: DeviceParams | None, device: DeviceSettings | None,
          ident: Identification | None, samples: int,
          own: tuple[str, dict[str, Any]] | None = None) -> Plan:
    from ..analysis.plan import plan_uncertainty, run_plan  # lazy: only with a task

    tol = float(getattr(task, "tolerance_deg", None) or TASK_TOLERANCE_DEG)
    src = "none (no uncertainty given)"
    use = params
    if params is not None and plan_uncertainty(params):
        src = f"{Path(params.source).name if params.source else 'the parameters'}' std"
    elif ident is not None and ident.result is not None:
        # The session's own identification gives the parameters and their spread.
        use = ident.result.params
        src = "this session's identification"
    rep = run_plan(task, params=use, device=device, controller="all", samples=samples,
                   progress=None)
    rows = []
    for run in rep.runs:
        c, a = run.cycle, run.autonomy
        rows.append(PlanRow(run.controller, c.tracking_rms_deg, c.tracking_max_deg,
                            bool(c.tracking_max_deg <= tol), c.totals.battery_J,
                            c.totals.air_total_NL, a.operating_h, a.limiting, a.cycles,
                            run.percentiles, motor_rms_torque_Nm=c.motor_rms_torque_Nm,
                            chatter=dict(c.chatter)))
    # Rank only the controllers that do the task: the longest operating time first.
    ok = sorted((r for r in rows if r.passes), key=lambda r: -r.operating_h)
    for i, r in enumerate(ok, start=1):
        r.rank = i
    pl = Plan(task.name, tol, max((r.samples for r in rep.runs), default=0), rows, src)
    _optimize_plan(pl, rep, task, use, device, samples, own)
    return pl


def _guard(fn: Callable[[], Section]) -> Section:
    """Run one analysis; its error becomes the section's reason."""
    try:
        return fn()
    except ExologError as exc:
        return Unavailable(exc.message)


#: Signals no section reads on the grid: energy and the tank check take /exo/power's
#: raw 10 Hz samples (``SessionLog.power_raw``). Not held: 69 MB of an 8 h log.
UNREAD_SIGNALS = tuple(SIGNAL_NAMES["/exo/power"].values())


def _read(path: Path | SessionLog, progress: Callable[[int, int], None] | None,
          mapping: Path | None, facts: dict[str, Any] | None) -> SessionLog:
    if isinstance(path, SessionLog):  # a session already read (the library's flow)
        return path
    if mapping is None and not facts:
        log = read_log(path, progress=progress)
    else:
        log = open_log(path, mapping=mapping, facts=facts, progress=progress)
    # Without the writers' joint stamps (23 MB for 8 h) and the signals no section reads.
    return log.keeping([s for s in log.signals if s not in UNREAD_SIGNALS])


def analyse_session(path: Path | SessionLog, params: DeviceParams | None = None,
                    device: DeviceSettings | None = None, task: Task | None = None,
                    progress: Callable[[int, int], None] | None = None,
                    mapping: Path | None = None, facts: dict[str, Any] | None = None,
                    stage: Callable[[str], None] | None = None,
                    plan_samples: int = 100) -> SessionReport:
    """Run every analysis on one log and gather the sections (module docstring).

    The analyses that read the whole log run first, each section keeping only
    numbers and the shown ticks of its figures (:class:`Shown`); identification and
    the re-simulation at its parameters then run on the signals they read, the rest
    of the log let go: at 8 h each signal is 23 MB, and identification's own arrays
    are the report's largest.
    """
    say = stage or (lambda _msg: None)
    name = Path(path.path if isinstance(path, SessionLog) else path).name
    say(f"{name}: reading")
    log = _read(path, progress, mapping, facts)
    path = Path(log.path)
    session = _session_facts(log)
    resolved = session_model(log, params, device)
    # In the order a reader follows: the log, its model, the re-simulation, autonomy,
    # the device's limits, identification.
    warnings = [*log.warnings, *resolved.warnings]
    p = resolved.model
    d = device if device is not None else DeviceSettings()
    say(f"{name}: re-simulating")
    tracking: Section
    try:
        # Cut down to its scores and angles at once: a whole 8 h run is 0.6 GB.
        nominal = _scores_only(resimulate(log, params=params, device=device, keep="angles"))
        warnings += nominal.warnings
    except ExologError as exc:
        nominal, tracking = None, Unavailable(exc.message)
    trim()  # each analysis's temporaries are freed: give the heap's pages back (_malloc)
    say(f"{name}: energy and autonomy")
    energy, autonomy, more, air_ticks, segments = _energy_autonomy(log, params, device)
    warnings += more
    shown = Shown.of(log.t_s, energy.phase_spans if energy.available else [])
    if nominal is not None:
        tracking = _tracking(log, nominal, shown)
        del nominal  # its angles are in the section, over the shown ticks
    control = _control(log, p, energy.highest_pressure_bar if energy.available else None, shown)
    human = _human(log, p, shown)
    chatter = _chatter(log, p, d, segments, air_ticks)
    del air_ticks, segments
    warnings += rating_warnings(log, p, d)
    trim()
    say(f"{name}: identifying")
    # Identification and the open loop at its parameters (which starts from the measured
    # speed) read only these: the reference and the joystick go.
    log = log.keeping((*SIGNALS_READ, "velocity_rad_s"))
    ident = _guard(lambda: _identification(
        identify_logs([log], free=None, fixed={}, method="both", validate=0.3,
                      params=params, progress=None, device=device), p))
    if tracking.available and ident.available:
        say(f"{name}: re-simulating at the identified parameters")
        _add_identified(tracking, _guard_value(lambda: _scores_only(resimulate(
            log, params=ident.result.params, device=device, closed=False, keep="angles"))))
    trim()
    sections: dict[str, Section] = {
        "tracking": tracking, "energy": energy, "autonomy": autonomy, "control": control,
        "human": human, "identification": ident, "chatter": chatter}
    if task is not None:
        say(f"{name}: planned task")
        own = _own_law(log)
        sections["plan"] = _guard(lambda: _plan(task, params, device,
                                                ident if ident.available else None,
                                                plan_samples, own))
    if ident.available:
        warnings += [f"{path}: identification: {w}" for w in ident.result.warnings]
    warnings = list(dict.fromkeys(warnings))
    rep = SessionReport(path, session, sections, warnings, resolved)
    rep.summary = summarise(rep)
    return rep


def _energy_autonomy(log: SessionLog, params: DeviceParams | None,
                     device: DeviceSettings | None
                     ) -> tuple[Section, Section, list[str], np.ndarray | None,
                                list[Segment] | None]:
    """The energy and autonomy sections, autonomy's warnings, and the air per tick and
    muscle (NL) and the phases the chatter reads; the rest of the energy's per-tick
    arrays die on return (at 8 h six of 23 MB)."""
    try:
        en_rep = session_energy(log, params=params, device=device)
        auton = session_autonomy(log, params=params, device=device, energy=en_rep)
    except ExologError as exc:
        return Unavailable(exc.message), Unavailable(exc.message), [], None, None
    air = en_rep.ticks.air_NL if en_rep.ticks is not None else None
    return _energy(en_rep), _autonomy(auton), list(auton.warnings), air, en_rep.segments


def _guard_value(fn: Callable[[], Any]) -> Any:
    try:
        return fn()
    except ExologError:
        return None


# -- the summary ----------------------------------------------------------------------
def duration_text(hours: float | None) -> str:
    """``0.393`` → ``24 min``; ``11.64`` → ``11 h 38 min``; what a person reads."""
    if hours is None or not math.isfinite(hours):
        return "unlimited" if hours is not None else "–"
    minutes = hours * 60.0
    if minutes < 1.0:
        return f"{minutes * 60:.0f} s"
    if minutes < 60.0:
        return f"{minutes:.0f} min"
    h, m = divmod(int(round(minutes)), 60)
    return f"{h} h {m:02d} min"


def summarise(r: SessionReport) -> list[SummaryLine]:
    """The summary's lines, most important first."""
    s = r.sections
    out = []
    a = s.get("autonomy")
    if a is not None and a.available:
        rem = a.remaining
        if rem is not None:
            op = rem["operating_h"]
            soc = (rem.get("state_of_charge") or {}).get("end")
            charge = (f"; the pack at {100 * soc['value']:.0f} ± {100 * soc['std']:.0f} %"
                      if soc else "")
            out.append(SummaryLine(
                "time_left",
                f"Time left from the session's end: {duration_text(op['p50'])} (P10–P90 "
                f"{duration_text(op['p10'])} to {duration_text(op['p90'])}): the "
                f"{rem['limiting']} runs out first{charge}", "#autonomy",
                "warn" if op["p10"] < 1.0 else "info"))
        other = "air" if a.limiting == "battery" else "battery"
        other_h = a.air_h if other == "air" else a.battery_h
        out.append(SummaryLine(
            "operating_time",
            f"On a full charge and full tanks: operating time {duration_text(a.operating_h)} "
            f"({a.operating_h:.2f} h), the {a.limiting} runs out first ({other} would last "
            f"{duration_text(other_h)})",
            "#autonomy", "warn" if a.operating_h < 1.0 else "info"))
        if a.cycles is not None:
            out.append(SummaryLine("cycles_left", f"{a.cycles} task cycles fit on a full "
                                   f"{a.limiting}", "#autonomy"))
    f = r.facts
    out.append(SummaryLine("data_quality", f"Data quality: {f.verdict}", "#session",
                           "info" if f.clean else "warn"))
    t = s.get("tracking")
    if t is not None and t.available:
        parts = []
        if t.tracking_rmse_deg is not None:
            parts.append(f"RMS error against the reference {t.tracking_rmse_deg:.2f}° "
                         f"(largest {t.tracking_max_error_deg:.2f}°)")
        if t.closed_loop is not None:
            parts.append(f"closed-loop re-simulation fit {t.closed_loop['angle_fit_percent']:.1f} %")
        if t.open_loop_nominal is not None:
            ol = f"open-loop fit {t.open_loop_nominal['angle_fit_percent']:.1f} % nominal"
            if t.open_loop_identified is not None:
                ol += f", {t.open_loop_identified['angle_fit_percent']:.1f} % identified"
            parts.append(ol)
        out.append(SummaryLine("tracking", "Tracking: " + "; ".join(parts), "#tracking"))
    i = s.get("identification")
    if i is not None and i.available:
        moved = i.moved()
        if moved:
            txt = "; ".join(f"{LABELS.get(m.name, m.name)} {m.change_text()}" for m in moved)
            out.append(SummaryLine("moved", f"Moved from nominal beyond 3σ: {txt}",
                                   "#identification", "warn"))
        else:
            out.append(SummaryLine("moved", "No parameter moved from nominal beyond 3σ",
                                   "#identification"))
    c = s.get("chatter")
    if c is not None and c.available and c.detected:
        for ph in c.flagged_phases():
            acts = ", ".join(f"{row.signal} {row.range_low:.3g}–{row.range_high:.3g} {row.unit}"
                             for row in c.rows if row.chatter and row.phase == ph)
            cost = next(k for k in c.costs if k.phase == ph)
            out.append(SummaryLine(
                "chatter", f"Command chatter at {ph} ({acts}): {cost.air_NL_per_min:.2g} NL/min "
                f"of air ({cost.air_share_percent:.0f} % of the session's) and "
                f"{cost.motor_extra_W:.2g} W of motor power", "#chatter", "warn"))
    pl = s.get("plan")
    if pl is not None and pl.available:
        best = next((row for row in pl.rows if row.rank == 1), None)
        failing = [row.controller for row in pl.rows if not row.passes]
        txt = (f"Planned task: best {best.controller}, {duration_text(best.operating_h)}"
               if best else "Planned task: no controller does it within "
               f"{pl.tolerance_deg:g}°")
        if failing:
            txt += f"; failing the {pl.tolerance_deg:g}° tolerance: {', '.join(failing)}"
        out.append(SummaryLine("plan", txt, "#plan", "warn" if failing else "info"))
    if r.warnings:
        out.append(SummaryLine("warnings", f"{len(r.warnings)} warning"
                               f"{'s' if len(r.warnings) != 1 else ''}: "
                               f"{on_page(r.warnings[0], r.path)}"
                               + (" …" if len(r.warnings) > 1 else ""), "#warnings", "warn"))
    return out


# -- across sessions ------------------------------------------------------------------
#: Parameters that do not depend on the load: what wear changes.
DEVICE_PARAMS = ("forearm_inertia_kgm2", "viscous_friction_Nms", "coulomb_friction_Nm",
                 "muscle1_gain_N_per_bar", "muscle2_gain_N_per_bar", "pressure_time_constant_s")
#: The air's quantities trended across sessions, and their units.
AIR_TRENDS = (("air_NL_per_cycle", "NL"), ("air_NL_per_min", "NL/min"),
              ("leak_NL_per_min", "NL/min"))
#: Significance level of the trends (Holm-adjusted over the quantities).
TREND_LEVEL = 0.05


@dataclass
class Trend:
    """A straight line through one quantity over the days (:mod:`exolog.analysis.trends`).

    ``significant``: the p-value Holm-adjusted over the quantities tested on that
    device (``p_value_adjusted``) is below 5 %, as in the fleet's trends. ``device``:
    the device whose sessions the line goes through (a trend never mixes devices).
    """

    quantity: str
    unit: str
    slope_per_day: float
    slope_std_per_day: float
    p_value: float
    significant: bool
    sessions: int
    p_value_adjusted: float
    weighted: bool
    device: str | None = None


@dataclass
class AcrossSessions:
    """Sessions in time order, with what shows wear or a leak."""

    sessions: list[dict[str, Any]]
    trends: list[Trend]

    def to_dict(self) -> dict[str, Any]:
        return {"sessions": self.sessions, "trends": [asdict(t) for t in self.trends]}


def _session_row(r: SessionReport) -> dict[str, Any]:
    f = r.facts
    row: dict[str, Any] = {"name": f.name, "file": f.path, "device_id": f.device_id,
                           "start_time_utc": f.start_time_utc, "load_kg": f.load_kg,
                           "duration_s": f.duration_s}
    s = r.sections
    t = s.get("tracking")
    row["tracking_rmse_deg"] = t.tracking_rmse_deg if t is not None and t.available else None
    params: dict[str, dict[str, float | None]] = {}
    i = s.get("identification")
    if i is not None and i.available:
        by = {p.name: p for p in i.parameters}
        for n in DEVICE_PARAMS:
            src = "inertia_kgm2" if n == "forearm_inertia_kgm2" else n
            pr = by.get(src)
            if pr is None or pr.status != "estimated":
                continue
            v = pr.value
            if n == "forearm_inertia_kgm2":
                v -= (f.load_kg or 0.0) * r.model.load_arm_m ** 2
            params[n] = {"value": v, "std": pr.std}
    row["parameters"] = params
    e = s.get("energy")
    if e is not None and e.available:
        cyc = e.complete_cycles()
        row["cycles"] = len(cyc)
        row["air_NL_per_cycle"] = (sum(c["air_NL"] for c in cyc) / len(cyc)) if cyc else None
        row["air_NL_per_min"] = e.air_NL_per_min
        # the time left's leak (every tank stretch, the muscles' air taken out)
        a = s.get("autonomy")
        row["leak_NL_per_min"] = a.leak_NL_per_min if isinstance(a, Autonomy) else None
    return row


def across_sessions(reports: list[SessionReport]) -> tuple[AcrossSessions, list[SessionReport]]:
    """The sessions in time order, and a trend for each quantity of :data:`DEVICE_PARAMS`
    and the air per cycle, per minute and the leak, for each device: the fleet's trend
    fit and test (:func:`exolog.analysis.trends.device_trends`, Holm over each device's
    quantities), the parameters weighted by their identified stds, the air (which has
    none) unweighted. A trend goes through one device's sessions only: two devices'
    wear is no line."""
    ordered = sorted(reports, key=lambda r: (r.facts.start_time_utc, r.facts.name))
    rows = [_session_row(r) for r in ordered]
    times = [datetime.fromisoformat(row["start_time_utc"]) for row in rows]
    for row, t in zip(rows, times):
        row["days"] = (t - times[0]).total_seconds() / DAY_S
    trends: list[Trend] = []
    for dev in dict.fromkeys(row["device_id"] for row in rows):  # first-seen order
        mine = [i for i, row in enumerate(rows) if row["device_id"] == dev]
        trends += _device_trends([rows[i] for i in mine], [times[i] for i in mine], dev)
    return AcrossSessions(rows, trends), ordered


def _device_trends(rows: list[dict[str, Any]], times: list[datetime],
                   device: str | None) -> list[Trend]:
    """The trends of one device's session rows (see :func:`across_sessions`)."""
    units = {**UNITS, "forearm_inertia_kgm2": "kg·m²", **dict(AIR_TRENDS)}
    nan = math.nan
    columns: dict[str, tuple[list[float], list[float]]] = {}
    for n in DEVICE_PARAMS:
        est = [row["parameters"].get(n, {}) for row in rows]
        columns[n] = ([e.get("value", nan) for e in est],
                      [e.get("std") if e.get("std") is not None else nan for e in est])
    for k, _ in AIR_TRENDS:
        columns[k] = ([float(row[k]) if row.get(k) is not None else nan for row in rows],
                      [nan] * len(rows))
    return [Trend(k, units.get(k, ""), tr["slope_per_day"], tr["std"], tr["p_value"],
                  tr["significant"], tr["n"], tr["p_value_adjusted"], tr["weighted"], device)
            for k, tr in device_trends(times, columns, TREND_LEVEL).items()
            if tr.get("p_value") is not None]


@dataclass
class Report:
    """Everything the report shows: ``to_dict()`` is ``report.json``."""

    sessions: list[SessionReport]
    across: AcrossSessions | None
    created_utc: str = field(default_factory=lambda: datetime.now(timezone.utc)
                             .isoformat(timespec="seconds"))
    files: dict[str, str] = field(default_factory=dict)

    @property
    def warnings(self) -> list[str]:
        return [w for r in self.sessions for w in r.warnings]

    def to_dict(self) -> dict[str, Any]:
        first = self.sessions[0] if self.sessions else None
        # No creation time: the same logs give the same report.json, byte for byte.
        return {"exolog_version": __version__,
                **(resolved_dict(first.resolved) if first else {}),
                "sessions": [r.to_dict() for r in self.sessions],
                "across_sessions": self.across.to_dict() if self.across else None,
                "files": self.files}


def build(logs: Sequence[str | Path | SessionLog], params: DeviceParams | None = None,
          device: DeviceSettings | None = None, task: Task | None = None,
          progress: Callable[[int, int], None] | None = None, mapping: Path | None = None,
          facts: dict[str, Any] | None = None, stage: Callable[[str], None] | None = None
          ) -> Report:
    """Analyse every log; several logs are ordered by start time and compared."""
    reports = [analyse_session(p if isinstance(p, SessionLog) else Path(p), params, device,
                               task, progress, mapping=mapping, facts=facts, stage=stage)
               for p in logs]
    if len(reports) > 1:
        across, ordered = across_sessions(reports)
        return Report(ordered, across)
    return Report(reports, None)
