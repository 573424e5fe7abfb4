"""The ``suboptimal`` law's settings that make a task last longest: ``plan --optimize``.

The search is over the three actuator weights, the position gain and the weight on
the rise of the muscles' commands (:class:`~exolog.dynamics.controllers.SuboptimalParams`),
in log space, by SciPy's differential evolution (a global search: the operating time
is not smooth in the weights, a lift's air jumps where a muscle's gate or the
valve's dead band switches). Each candidate runs the task's cycle through the same
closed loop as ``exolog plan`` and is scored by its operating time, subject to:

* tracking RMS <= E and the largest error <= 3 E (``--max-error-deg E``);
* the motor within its thermal rating (:func:`motor_heat_ok`);
* commands within the device's limits (the motor's command within ``tau_max``);
* no chatter in hold and rest (:func:`phase_chatter`, the report's measure).

A candidate that breaks a constraint scores below every one that meets them, by how
far it misses, so the search is led back to the feasible set. The candidates of one
generation run in worker processes, one a core (:func:`search` says why not threads). The winner is then re-run through :func:`run_plan` with the task's
parameter samples, so its operating time is the plan's own (p10, p50, p90).
"""

from __future__ import annotations

import math
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from ..dynamics.controllers import controller_params
from ..dynamics.params import ModelParams
from ..errors import UsageError
from .autonomy import resolve_min_supply
from ..dynamics.device import DeviceSettings

#: The settings searched: name, lower and upper bound (log10 space for all).
SPACE = (("r_muscle1", 0.03, 30.0), ("r_muscle2", 0.03, 30.0), ("r_motor", 0.03, 30.0),
         ("position_gain_1_s", 0.5, 20.0), ("r_muscle_rise", 1e-3, 30.0))
DEFAULT_MAX_ERROR_DEG = 1.0


# -- what a closed loop did ---------------------------------------------------------------
def motor_heat_ok(rms_Nm: float, d: DeviceSettings) -> bool:
    """The motor within its thermal rating: RMS torque over its thermal time constant
    (:mod:`exolog.analysis.heat`) at most its continuous torque."""
    return rms_Nm <= d.motor_continuous_torque_Nm


# -- one candidate -------------------------------------------------------------------
@dataclass
class Evaluation:
    """One setting of the law on the task's cycle."""

    settings: dict[str, float]
    operating_h: float
    limiting: str
    tracking_rms_deg: float
    tracking_max_deg: float
    motor_rms_torque_Nm: float
    chatter: dict[str, str | None]
    motor_saturated: bool
    air_NL_per_cycle: float
    feasible: bool = False
    violation: float = 0.0
    #: The motor's continuous rating it was checked against, N·m.
    motor_rating_Nm: float = math.inf

    def to_dict(self) -> dict[str, Any]:
        return {"settings": self.settings, "operating_h": self.operating_h,
                "limiting": self.limiting, "tracking_rms_deg": self.tracking_rms_deg,
                "tracking_max_deg": self.tracking_max_deg,
                "motor_rms_torque_Nm": self.motor_rms_torque_Nm, "chatter": self.chatter,
                "air_NL_per_cycle": self.air_NL_per_cycle, "feasible": self.feasible}


def evaluate(task: Any, p: ModelParams, d: DeviceSettings, settings: dict,
             max_error_deg: float, setup: Any = None, controller: str = "suboptimal"
             ) -> Evaluation:
    """Simulate the task's cycle under ``settings`` and check the constraints."""
    from .plan import _project, _setup, cycle_energy, simulate_trajectory

    setup = setup if setup is not None else _setup(task, p.sample_time_s)
    tr = simulate_trajectory(p, controller, setup, d, settings)
    c = cycle_energy(tr, setup, d)
    ms, src = resolve_min_supply(d, c.highest_pressure_bar, task.min_supply_bar)
    ms = min(ms, d.tank_start_pressure_bar - 1e-6)
    a = _project(d, task, c, ms, src)
    sat = bool(np.any(np.abs(tr.u[setup.first:, 2]) > p.motor_torque_max_Nm * (1 + 1e-9)))
    ev = Evaluation(dict(settings), float(a.operating_h), a.limiting, c.tracking_rms_deg,
                    c.tracking_max_deg, c.motor_rms_torque_Nm, dict(c.chatter), sat,
                    c.totals.air_total_NL)
    ev.motor_rating_Nm = d.motor_continuous_torque_Nm
    ev.violation = _violation(ev, d, max_error_deg)
    ev.feasible = ev.violation == 0.0
    return ev


def _violation(ev: Evaluation, d: DeviceSettings, e: float) -> float:
    """How far ``ev`` misses the constraints (0: it meets them), in shares of each limit."""
    v = 0.0
    if not math.isfinite(ev.tracking_rms_deg):
        return math.inf
    v += max(0.0, ev.tracking_rms_deg / e - 1.0)
    v += max(0.0, ev.tracking_max_deg / (3.0 * e) - 1.0)
    v += max(0.0, ev.motor_rms_torque_Nm / d.motor_continuous_torque_Nm - 1.0)
    v += 0.5 * sum(1 for ph in ("hold", "rest") if ev.chatter.get(ph) == "chatter")
    v += 0.5 if ev.motor_saturated else 0.0
    return v


# -- the search ----------------------------------------------------------------------
#: Differential evolution's budget: population per dimension and generations. About
#: 500 closed loops of one cycle; the 5 kg lift takes well under a minute on two cores.
POPSIZE = 8
MAXITER = 12
#: Significant digits the settings are given with (the table to paste).
DIGITS = 4


@dataclass
class Optimized:
    """The longest-lasting settings found, and the front of the search."""

    max_error_deg: float
    evaluated: int
    default: Evaluation
    best: Evaluation | None
    best_error_deg: float
    front: list[dict[str, float]]
    operating_h: dict[str, float] = field(default_factory=dict)
    gain_over_default: float | None = None
    gain_over_pdg: float | None = None
    message: str = ""

    def to_dict(self) -> dict[str, Any] | None:
        """The JSON ``optimized`` block, or None when no setting meets the constraints."""
        if self.best is None:
            return None
        b = self.best
        return {"settings": b.settings, "operating_h": self.operating_h,
                "limiting": b.limiting, "tracking_rms_deg": b.tracking_rms_deg,
                "tracking_max_deg": b.tracking_max_deg,
                "motor_rms_torque_Nm": b.motor_rms_torque_Nm, "chatter": b.chatter,
                "air_NL_per_cycle": b.air_NL_per_cycle,
                "gain_over_default": self.gain_over_default,
                "gain_over_pdg": self.gain_over_pdg,
                "evaluated": self.evaluated, "front": self.front}

    def search_dict(self) -> dict[str, Any]:
        """What the search did, also when it found nothing."""
        return {"max_error_deg": self.max_error_deg, "evaluated": self.evaluated,
                "best_error_deg": self.best_error_deg, "message": self.message,
                "default": self.default.to_dict()}


def check_max_error(max_error_deg: float) -> float:
    """``--max-error-deg``: a finite angle > 0, else a :class:`UsageError` (exit 2)."""
    e = float(max_error_deg)
    if not (math.isfinite(e) and 0.0 < e <= 90.0):
        raise UsageError(f"--max-error-deg must be an angle in (0, 90] degrees, got "
                         f"{max_error_deg!r}")
    return e


def _rounded(x: np.ndarray) -> dict[str, float]:
    return {name: float(f"{10.0 ** v:.{DIGITS}g}") for (name, _, _), v in zip(SPACE, x)}


#: The front goes up to this many times the error allowed (beyond, the arm hardly
#: does the task).
FRONT_SPAN = 5.0


def pareto_front(evals: list[Evaluation], max_error_deg: float = math.inf
                 ) -> list[dict[str, Any]]:
    """The longest operating time against the tracking error: the settings that meet
    every constraint but the error's, none of them beaten on both, up to
    :data:`FRONT_SPAN` times ``max_error_deg``."""
    ok = [e for e in evals if e.tracking_rms_deg <= FRONT_SPAN * max_error_deg
          and math.isfinite(e.tracking_rms_deg) and not e.motor_saturated
          and e.motor_rms_torque_Nm <= e.motor_rating_Nm
          and all(e.chatter.get(ph) != "chatter" for ph in ("hold", "rest"))]
    ok.sort(key=lambda e: (e.tracking_rms_deg, -e.operating_h))
    front, best_h = [], -math.inf
    for e in ok:
        if e.operating_h > best_h:
            front.append({"tracking_rms_deg": e.tracking_rms_deg,
                          "tracking_max_deg": e.tracking_max_deg,
                          "operating_h": e.operating_h, "settings": e.settings})
            best_h = e.operating_h
    return front


@dataclass(frozen=True)
class _Candidate:
    """One setting to evaluate: picklable, so that a worker process can run it."""

    task: Any
    p: ModelParams
    d: DeviceSettings
    base: dict
    max_error_deg: float
    setup: Any

    def __call__(self, settings: dict[str, float]) -> Evaluation:
        ev = evaluate(self.task, self.p, self.d, {**self.base, **settings},
                      self.max_error_deg, self.setup)
        ev.settings = dict(settings)
        return ev


def _score(ev: Evaluation) -> float:
    """What differential evolution minimises: ``-log(hours)`` when the constraints are met,
    else above every such score by how far they are missed."""
    if ev.feasible:
        return -math.log(max(ev.operating_h, 1e-9))
    return 100.0 + min(ev.violation, 1e6)


def search(task: Any, p: ModelParams, d: DeviceSettings, max_error_deg: float,
           workers: int | None = None, seed: int = 0,
           progress: Callable[[int, int], None] | None = None,
           popsize: int = POPSIZE, maxiter: int = MAXITER) -> tuple[list[Evaluation],
                                                                    Evaluation]:
    """Differential evolution over :data:`SPACE`; every evaluation and the default's.

    A generation's candidates run in worker processes, one a core: the closed loop is
    compiled, but the energy, heat and chatter measures after it are numpy on short
    arrays and hold the GIL most of the time, so threads would share one core.
    """
    from concurrent.futures import ProcessPoolExecutor
    import multiprocessing

    from scipy.optimize import differential_evolution

    from .plan import _setup

    setup = _setup(task, p.sample_time_s)
    base = dict(task.controller_settings.get("suboptimal", {}))
    one = _Candidate(task, p, d, base, max_error_deg, setup)
    evals: list[Evaluation] = []
    total = popsize * len(SPACE) * (maxiter + 1)
    n = workers or max(1, min(os.cpu_count() or 1, 8))

    def generation(pool: Any) -> Callable:
        def run(_objective: Callable, xs: Any) -> list[float]:
            settings = [_rounded(np.asarray(x)) for x in xs]
            got = list(pool.map(one, settings, chunksize=max(1, len(settings) // (4 * n))))
            evals.extend(got)
            if progress is not None:
                progress(min(len(evals), total), total)
            return [_score(ev) for ev in got]
        return run

    default = one(base)
    default.settings = dict(base)
    cp = controller_params("suboptimal", base)
    x0 = np.array([math.log10(min(max(getattr(cp, k), lo), hi)) for k, lo, hi in SPACE[:-1]]
                  + [math.log10(SPACE[-1][1])])
    bounds = [(math.log10(lo), math.log10(hi)) for _, lo, hi in SPACE]
    if n > 1 and "fork" in multiprocessing.get_all_start_methods():
        # fork: the workers start with the task and exolog already loaded, in milliseconds
        pool: Any = ProcessPoolExecutor(max_workers=n,
                                        mp_context=multiprocessing.get_context("fork"))
    else:
        pool = ThreadPoolExecutor(max_workers=n)

    def objective(x: np.ndarray) -> float:  # a def: mypy infers no lambda for scipy's stub
        return _score(one(_rounded(x)))

    with pool:
        # scipy takes (min, max) pairs; scipy-stubs list only Bounds or two arrays.
        differential_evolution(objective, bounds,  # type: ignore[arg-type]
                               x0=x0,
                               popsize=popsize, maxiter=maxiter, seed=seed, polish=False,
                               tol=1e-3, updating="deferred", workers=generation(pool),
                               init="sobol")
    return evals, default


def optimize_plan(task: Any, params: Any = None, device: DeviceSettings | None = None,
                  max_error_deg: float = DEFAULT_MAX_ERROR_DEG, samples: int = 200,
                  seed: int = 0, progress: Callable[[int, int], None] | None = None,
                  workers: int | None = None, popsize: int = POPSIZE,
                  maxiter: int = MAXITER, report: Any = None) -> tuple[Any, Optimized]:
    """``plan --optimize``: the plan of every controller and the longest-lasting settings.

    Returns the :class:`~exolog.analysis.plan.PlanReport` of the task as it stands
    (``--controller all``) and the :class:`Optimized` search. The winner's operating
    time is its own plan's (the parameter samples' p10/p50/p90 where the parameters
    carry an uncertainty), so pasting its settings into the task gives that time.
    ``report``: the task's plan of every controller when already made (same
    parameters, device and samples).
    """
    from .plan import run_plan
    from .resolve import resolve_model

    e = check_max_error(max_error_deg)
    d = device if device is not None else DeviceSettings()
    if task.tank_start_bar is not None:
        d = d.replace(tank_start_pressure_bar=task.tank_start_bar)
    if report is None:
        report = run_plan(task, params=params, device=device, controller="all",
                          samples=samples, seed=seed)
    p = resolve_model(task.session_facts(), params, d, where=task.path).model
    evals, default = search(task, p, d, e, workers=workers, seed=seed, progress=progress,
                            popsize=popsize, maxiter=maxiter)
    feasible = [v for v in evals if v.feasible]
    errs = [v.tracking_rms_deg for v in evals if math.isfinite(v.tracking_rms_deg)]
    best_err = min(errs) if errs else math.nan
    out = Optimized(e, len(evals), default, None, best_err, pareto_front(evals, e))
    if not feasible:
        out.message = (f"no setting of the suboptimal law tracks {task.name} within "
                       f"{e:g}° RMS ({3 * e:g}° at most) with the motor within its rating "
                       f"and no chatter; the best tracking error found is {best_err:.3g}° "
                       f"RMS over {len(evals)} settings: raise --max-error-deg")
        return report, out
    best = max(feasible, key=lambda v: v.operating_h)
    t_best = with_settings(task, best.settings)
    plan_best = run_plan(t_best, params=params, device=device, controller="suboptimal",
                         samples=samples, seed=seed).runs[0]
    out.best = best
    out.operating_h = percentiles_h(plan_best)
    runs = {r.controller: r for r in report.runs}
    base_h = percentiles_h(runs["suboptimal"])["p50"]
    pdg_h = percentiles_h(runs["pdg"])["p50"]
    out.gain_over_default = out.operating_h["p50"] / base_h if base_h > 0 else None
    out.gain_over_pdg = out.operating_h["p50"] / pdg_h if pdg_h > 0 else None
    return report, out


def with_settings(task: Any, settings: dict[str, Any], controller: str = "suboptimal") -> Any:
    """``task`` with ``settings`` over its ``[controller.NAME]`` table."""
    import dataclasses

    table = {**task.controller_settings.get(controller, {}), **settings}
    return dataclasses.replace(task, controller_settings={**task.controller_settings,
                                                          controller: table})


def percentiles_h(run: Any) -> dict[str, float]:
    """A plan run's operating time: its samples' p10/p50/p90, or its one run's."""
    q = run.percentiles.get("operating_h")
    if q:
        return dict(q)
    h = float(run.autonomy.operating_h)
    return {"p10": h, "p50": h, "p90": h}


def format_optimized(o: Optimized, air_model: str) -> str:
    """The closing note of ``plan --optimize``."""
    if o.best is None:
        return o.message
    b = o.best
    lines = [f"optimized suboptimal ({o.evaluated} settings tried, tracking RMS <= "
             f"{o.max_error_deg:g}°, max <= {3 * o.max_error_deg:g}°, motor within its rating, "
             "no chatter):",
             f"  operating time p50 {o.operating_h['p50']:.2f} h (p10 {o.operating_h['p10']:.2f},"
             f" p90 {o.operating_h['p90']:.2f}), limited by {b.limiting}; tracking RMS "
             f"{b.tracking_rms_deg:.2f}°, max {b.tracking_max_deg:.2f}°; motor RMS "
             f"{b.motor_rms_torque_Nm:.1f} N·m; air {b.air_NL_per_cycle:.3f} NL a cycle",
             f"  gain over the default law x{o.gain_over_default:.2f}, over PD+G "
             f"x{o.gain_over_pdg:.2f} ({air_model})",
             "  paste into the task:", "  [controller.suboptimal]"]
    lines += [f"  {k} = {v:g}" for k, v in b.settings.items()]
    return "\n".join(lines)
