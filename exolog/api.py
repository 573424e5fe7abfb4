"""exolog as a library: objects in, typed results out.

The flow of a notebook::

    import exolog
    s5 = exolog.open_log("sample_logs/lift_5kg.mcap")
    ident = exolog.identify([s5])
    s2 = exolog.open_log("sample_logs/joystick_2kg.mcap")
    exolog.resimulate(s2, params=ident.params).to_dict()
    exolog.energy(s2, params=ident.params).to_dict()
    exolog.plan(exolog.load_task("examples/tasks/lift_5kg.toml"), params=ident.params)

Only :func:`open_log`, :func:`load_params`, :func:`load_device` and :func:`load_task`
take paths. The report, which writes files, is :func:`exolog.report.report` (also
``exolog.report(...)``): it sits above this module. Every result has ``.to_dict()``,
equal to the command line's ``--json``, and says which ``model`` and ``device`` it
was computed with. Nothing here touches matplotlib's global state.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Iterable, Mapping, Sequence

if TYPE_CHECKING:  # the analyses import numpy/scipy; only the callers pay for them
    from .analysis.autonomy import AutonomyReport
    from .dynamics.device import DeviceSettings
    from .analysis.energy.session import EnergyReport
    from .analysis.identify import IdentificationResult
    from .analysis.plan import PlanReport, Task
    from .analysis.resim import ResimResult
    from .dynamics.physics import DeviceParams
    from .io import SessionLog

__all__ = ["open_log", "load_params", "load_device", "load_task", "identify", "resimulate",
           "energy", "autonomy", "plan"]


def open_log(path: str | Path, mapping: str | Path | None = None,
             facts: Mapping[str, Any] | None = None, strict: bool = False) -> "SessionLog":
    """Read a session log (MCAP v1, or another logger's file through a mapping).

    Parameters
    ----------
    path : the log.
    mapping : a channel mapping file (TOML) for a log that is not format v1.
    facts : session facts the log lacks, e.g. ``{"load_kg": 2.0}``.
    strict : raise :class:`~exolog.errors.DataQualityError` on data-quality problems.
    """
    from .io import open_log as _open  # lazy: on first call

    return _open(Path(path), mapping=None if mapping is None else Path(mapping),
                 facts=dict(facts or {}), strict=strict)


def load_params(path: str | Path) -> "DeviceParams":
    """A parameters file's device physics (for example from ``exolog identify -o``)."""
    from .dynamics.physics import load_device_params  # lazy: on first call

    return load_device_params(path)


def load_device(path: str | Path) -> "DeviceSettings":
    """A device file's settings (battery, tanks, motor, valves)."""
    from .dynamics.device import load_device as _load  # lazy: on first call

    return _load(path)


def load_task(path: str | Path) -> "Task":
    """A planned task (TOML: load, cycle of moves, repetitions)."""
    from .analysis.plan import load_task as _load  # lazy: on first call

    return _load(path)


def identify(sessions: "SessionLog | Sequence[SessionLog]", free: Iterable[str] | None = None,
             fixed: Mapping[str, float] | None = None, method: str = "both",
             params: "DeviceParams | None" = None, device: "DeviceSettings | None" = None,
             validate: float = 0.3,
             progress: Callable[[int, int], None] | None = None,
             muscle_model: str = "auto") -> "IdentificationResult":
    """Identify the device's physics from one or more sessions.

    Parameters
    ----------
    sessions : sessions of one device (each with its own load).
    free : parameters to estimate (default: every one the data excite).
    fixed : parameters held at a value.
    method : ``idim``, ``didim`` or ``both``.
    params : known physics to start from.
    device : the device file's settings (motor limit, supply pressure, nominal gain,
        and the muscles' force curve where it fixes it: held, not fitted).
    validate : fraction at the end of each session held out for the fit %.
    muscle_model : ``auto`` (fit both force models, keep the one the data support),
        ``linear`` or ``mckibben``.

    Returns
    -------
    IdentificationResult
        ``.params`` is a :class:`~exolog.dynamics.physics.DeviceParams` to pass on.
    """
    from .analysis.identify import identify_logs  # lazy: on first call

    logs = list(sessions) if isinstance(sessions, Sequence) else [sessions]
    return identify_logs(logs, free=None if free is None else list(free),
                         fixed=dict(fixed or {}), method=method, validate=validate,
                         params=params, device=device, progress=progress,
                         muscle_model=muscle_model)


def resimulate(session: "SessionLog", params: "DeviceParams | None" = None,
               device: "DeviceSettings | None" = None, controller: str | None = None,
               segment_s: float = 0.5, keep: str = "all") -> "ResimResult":
    """Re-simulate a session open loop and closed loop through the model.

    ``keep="angles"`` keeps only each run's simulated angle (less memory)."""
    from .analysis.resim import resimulate as _resim  # lazy: on first call

    return _resim(session, params=params, device=device, controller=controller,
                  segment_s=segment_s, keep=keep)


def energy(session: "SessionLog", params: "DeviceParams | None" = None,
           device: "DeviceSettings | None" = None) -> "EnergyReport":
    """Energy of each actuator over a session: air, exergy, electrical energy."""
    from .analysis.energy.session import session_energy  # lazy: on first call

    return session_energy(session, params=params, device=device)


def autonomy(session: "SessionLog", params: "DeviceParams | None" = None,
             device: "DeviceSettings | None" = None, min_supply_bar: float | None = None,
             energy: "EnergyReport | None" = None) -> "AutonomyReport":
    """How long the battery and the air last at the session's consumption."""
    from .analysis.autonomy import session_autonomy  # lazy: on first call

    return session_autonomy(session, params=params, device=device,
                            min_supply_bar=min_supply_bar, energy=energy)


def plan(task: "Task", params: "DeviceParams | None" = None,
         device: "DeviceSettings | None" = None, samples: int = 200,
         controller: str | None = None, seed: int = 0,
         progress: Callable[[int, int], None] | None = None,
         start_from: "SessionLog | None" = None, shift_h: float | None = None
         ) -> "PlanReport":
    """Simulate a planned task and project its operating time, with percentiles.

    ``start_from``: a session whose end state the task starts from (its charge, pack,
    tank and leak); ``shift_h``: size the battery and the tanks for a shift of hours.
    """
    from .analysis.plan import run_plan  # lazy: on first call

    if start_from is not None:
        from .analysis.planstate import start_from_log  # lazy: on first call

        task = start_from_log(task, start_from, device, params)
    return run_plan(task, params=params, device=device, controller=controller or "suboptimal",
                    samples=samples, seed=seed, progress=progress, shift_h=shift_h)

