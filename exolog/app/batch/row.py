"""One session, one row: every analysis of ``report`` on a log, flattened.

:func:`session_row` is the unit of work of ``exolog batch``: it reads one log, runs
data quality, identification, energy and autonomy on it and returns one plain dict
(numbers, strings, booleans, a list of warnings), which is what a Dask task sends
back. It never raises: a log that cannot be read gives a row with ``error`` (the
one-line message) and ``error_class`` (the :class:`~exolog.errors.ExologError`
subclass, or ``"internal"`` for anything else); a stage that fails on a log that
reads leaves its own columns empty and names itself in ``error``.

Columns (besides the facts of the session)
    Quality counts summed over the topics; each identified parameter with
    ``_std`` and ``_identifiable`` (identification names; ``NaN`` where the data do not
    identify it) and the load-independent ``forearm_inertia_kgm2`` (the session's
    ``J`` minus ``load Lm²``); fit % of both methods; air per cycle (mean over the
    complete cycles, with the std of that mean) and per minute; battery energy per
    cycle; operating time and its limiting resource; the leak indicator; the state
    of charge at the start and the end and the pack's identified resistance
    (:func:`battery_columns`: a pack ages as its resistance grows).

Leak indicator
    ``leak_NL_per_min`` and its std: the tank's drop minus the muscles' air, per
    minute, as the time left reads it (:func:`exolog.analysis.tank.leak_estimate`:
    one line over every stretch between tank swaps, its std a block jackknife in
    quadrature with the muscles' air model's uncertainty).
"""

from __future__ import annotations

import datetime as dt
import hashlib
import math
import time
import traceback
from pathlib import Path
from typing import Any

import numpy as np

from ... import api
from ...analysis.blas import one_thread
from ...analysis.session import session_model
from ...analysis.tank import session_tank_state
from ...dynamics.physics import DeviceParams
from ...errors import ExologError
from ...io import SessionLog
from ...dynamics.device import DeviceSettings

#: Identified parameters that depend on the session's load, not only on the device:
#: the trend uses ``forearm_inertia_kgm2`` instead; the gravity moment is fixed by the
#: load and geometry (it sets the scale, docs/model.md).
LOAD_DEPENDENT = ("inertia_kgm2", "gravity_moment_Nm")
HASH_CHUNK = 1 << 20


def file_sha256(path: str | Path) -> str:
    """SHA-256 of a file's bytes, hex."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(HASH_CHUNK), b""):
            h.update(block)
    return h.hexdigest()


def hash_file(path: str) -> tuple[str | None, str | None]:
    """``(sha256, error)`` of a file (``sha256`` None where it cannot be read)."""
    try:
        return file_sha256(path), None
    except OSError as exc:
        return None, f"{path}: cannot read ({exc.strerror or exc})"


def warm_up() -> float:
    """Import every module a session's analysis uses; the CPU seconds it took.

    A batch's workers call it once when they start (:mod:`.worker`), or the batch
    calls it before a local cluster forks them (:mod:`.cluster`), so the first task
    does not pay the import. The analyses import scipy's optimisers where a fit runs
    (half a second that commands without a fit do not pay): a session always fits.
    """
    start = time.process_time()
    import scipy.linalg  # noqa: F401  # lazy: timed by warm_up
    import scipy.special  # noqa: F401  # lazy: timed by warm_up
    from scipy import optimize  # noqa: F401  # lazy: timed by warm_up

    from ...analysis import autonomy, energy, resim  # noqa: F401  # lazy: timed by warm_up
    from ...analysis.identify import core  # noqa: F401  # lazy: timed by warm_up

    return time.process_time() - start


def error_fields(exc: BaseException, stage: str | None = None) -> dict[str, str]:
    """``error`` and ``error_class`` of an exception: its class if exolog's, else internal."""
    if isinstance(exc, ExologError):
        cls = type(exc).__name__
        msg = str(exc)
    else:
        cls = "internal"
        where = traceback.extract_tb(exc.__traceback__)[-1] if exc.__traceback__ else None
        at = f" at {Path(where.filename).name}:{where.lineno}" if where else ""
        msg = f"{type(exc).__name__}: {exc}{at} (a bug in exolog; please report it)"
    msg = " ".join(msg.split())  # one line
    return {"error": f"{stage}: {msg}" if stage else msg, "error_class": cls}


def _utc(ns: int) -> dt.datetime:
    return dt.datetime.fromtimestamp(ns / 1e9, tz=dt.timezone.utc)


def _quality(log: SessionLog) -> dict[str, Any]:
    q = list(log.topics.values())
    return {
        "truncated": bool(log.truncated), "bytes_lost": int(log.bytes_lost),
        "quality_gap_slots": sum(t.gap_slots for t in q),
        "quality_gap_runs": sum(t.gap_runs for t in q),
        "quality_longest_gap_s": max((t.longest_gap_s for t in q), default=0.0),
        "quality_duplicates": sum(t.duplicates for t in q),
        "quality_out_of_order": sum(t.out_of_order for t in q),
        "quality_outside_grid": sum(t.outside_grid for t in q),
        "quality_nan": sum(sum(t.nan.values()) for t in q),
        "quality_out_of_range": sum(sum(t.out_of_range.values()) for t in q),
        "quality_saturated": sum(sum(t.saturated.values()) for t in q),
        "missing_topics": ",".join(log.missing_topics),
    }


def _nan(x: float | None) -> float:
    return math.nan if x is None or not math.isfinite(x) else float(x)


def identification_columns(result: Any) -> dict[str, Any]:
    """The row's columns of an :class:`~exolog.analysis.identify.IdentificationResult`.

    A parameter the data did not identify (held, or fixed to set the scale) has NaN
    as value and std, so a trend or a plot never takes a prior for an estimate.
    """
    row: dict[str, Any] = {}
    params = result.parameters
    for name, est in params.items():
        estimated = est.identifiable and not est.fixed and est.std is not None
        row[name] = float(est.value) if estimated else math.nan
        row[f"{name}_std"] = _nan(est.std) if estimated else math.nan
        row[f"{name}_identifiable"] = bool(est.identifiable)
    base = result.base_params
    if math.isfinite(row.get("inertia_kgm2", math.nan)):
        # The forearm's own inertia: the session's J less the load's point mass.
        row["forearm_inertia_kgm2"] = row["inertia_kgm2"] - base.load_kg * base.load_arm_m ** 2
        row["forearm_inertia_kgm2_std"] = row["inertia_kgm2_std"]
    else:
        row["forearm_inertia_kgm2"] = math.nan
        row["forearm_inertia_kgm2_std"] = math.nan
    for key, value in result.fit_percent.items():
        row[f"fit_percent_{key}"] = _nan(value)
    row["identify_reported_from"] = result.chosen
    chosen = getattr(result, "muscle_model", None)
    if chosen:
        # the force model the gains belong to (at zero contraction for McKibben)
        row["muscle_model"] = chosen
        row["muscle_model_reason"] = getattr(result, "muscle_model_reason", "")
    row["condition_number"] = _nan(result.condition_number)
    return row


def _mean_std(values: list[float]) -> tuple[float, float]:
    """Mean and the std of the mean (NaN with fewer than two values)."""
    if not values:
        return math.nan, math.nan
    a = np.asarray(values, dtype=np.float64)
    if len(a) < 2:
        return float(a.mean()), math.nan
    return float(a.mean()), float(a.std(ddof=1) / math.sqrt(len(a)))


def leak_rate(log: SessionLog, energy: Any, autonomy: Any | None) -> tuple[float, float] | None:
    """Leak upstream of the muscles, NL/min, and its std (see the module docstring).

    The autonomy's end state holds it where autonomy ran (the same estimate, from the
    same energy); otherwise it is read here. ``None`` when the log has no tank pressure
    (or too few samples of it).
    """
    state = getattr(autonomy, "end_state", None)
    if state is not None:
        tank = state.tank
    else:
        tank = session_tank_state(log, energy.ticks.air_NL.sum(axis=1), energy.device)
    if tank is None:
        return None
    return tank.leak_NL_per_min.value, tank.leak_NL_per_min.std


def energy_columns(energy: Any, autonomy: Any | None, log: SessionLog) -> dict[str, Any]:
    """The row's columns of an energy report and (if it ran) an autonomy report."""
    row: dict[str, Any] = {}
    t = energy.totals
    minutes = energy.duration_s / 60.0
    has_air = "air consumption" not in energy.ruled_out
    row["air_NL"] = float(t.air_total_NL) if has_air else math.nan
    row["air_NL_per_min"] = float(t.air_total_NL / minutes) if has_air and minutes > 0 else math.nan
    cycles = energy.complete_cycles()
    row["cycles_complete"] = len(cycles)
    air_c = _mean_std([c.totals.air_total_NL for c in cycles]) if has_air else (math.nan,) * 2
    row["air_NL_per_cycle"], row["air_NL_per_cycle_std"] = air_c
    row["battery_J_per_cycle"], row["battery_J_per_cycle_std"] = _mean_std(
        [c.totals.battery_J for c in cycles])
    row["battery_J"] = float(t.battery_J)
    row["battery_W"] = float(t.battery_J / energy.duration_s) if energy.duration_s > 0 else math.nan
    row["motor_energy_source"] = energy.motor.source
    tank = energy.tank
    row["tank_NL"] = float(tank.tank_NL) if tank is not None else math.nan
    leak = None
    if has_air and energy.ticks is not None:
        leak = leak_rate(log, energy, autonomy)
    row["leak_NL_per_min"], row["leak_NL_per_min_std"] = leak if leak else (math.nan, math.nan)
    if autonomy is not None:
        a = autonomy.result
        row["battery_h"] = _nan(a.battery_h)
        row["air_h"] = _nan(a.air_h)
        row["operating_h"] = _nan(a.operating_h)
        row["limiting_resource"] = a.limiting
        row["cycles_that_fit"] = a.cycles if a.cycles is not None else -1
        row.update(battery_columns(autonomy))
    return row


def battery_columns(autonomy: Any) -> dict[str, Any]:
    """The pack as the session shows it: state of charge at start and end, resistance.

    ``battery_internal_resistance_ohm`` is NaN unless the session identified it (a
    prior is no measurement: a trend must not take it for one); its source is in
    ``battery_internal_resistance_source``. ``remaining_operating_h`` is the time
    left's P50 from the session's end.
    """
    nan = math.nan
    row: dict[str, Any] = {k: nan for k in (
        "state_of_charge_start", "state_of_charge_start_std", "state_of_charge_end",
        "state_of_charge_end_std", "battery_internal_resistance_ohm",
        "battery_internal_resistance_ohm_std", "remaining_operating_h")}
    row["battery_internal_resistance_source"] = ""
    state = getattr(autonomy, "end_state", None)
    fit = state.battery if state is not None else None
    if fit is not None:
        row["state_of_charge_start"] = fit.soc_start.value
        row["state_of_charge_start_std"] = fit.soc_start.std
        row["state_of_charge_end"] = fit.soc_end.value
        row["state_of_charge_end_std"] = fit.soc_end.std
        row["battery_internal_resistance_source"] = fit.r0_ohm.source
        if fit.r0_ohm.source == "identified":
            row["battery_internal_resistance_ohm"] = fit.r0_ohm.value
            row["battery_internal_resistance_ohm_std"] = fit.r0_ohm.std
    rem = getattr(autonomy, "remaining", None)
    if rem is not None:
        row["remaining_operating_h"] = _nan(rem.operating_h.p50)
    return row


def session_row(path: str, sha256: str | None = None, params: DeviceParams | None = None,
                device: DeviceSettings | None = None) -> dict[str, Any]:
    """Analyse one session log into one row (a plain dict); never raises.

    Parameters
    ----------
    path : the log (format v1 MCAP).
    sha256 : its hash if already known (else it is computed here).
    params : the device physics every session is analysed with (default: the paper's).
    device : the device file's settings (default: the default device).

    Returns
    -------
    dict
        ``file``, ``sha256``, the session's facts, quality counts, identified
        parameters, energy and autonomy columns, ``warnings`` (a list of lines),
        ``error`` and ``error_class`` (``None`` when every stage ran).
    """
    row: dict[str, Any] = {"file": str(path), "sha256": sha256}
    warnings: list[str] = []
    try:
        if sha256 is None:
            row["sha256"] = file_sha256(path)
        # One thread, as Dask gives its workers: a batch is parallel over sessions, so
        # a session's own threads (BLAS's spin on its small matrices, DIDIM's segments)
        # would only compete with the other workers, and every back end computes alike
        # (in process too: one worker is one core).
        with one_thread():
            row.update(_analyse(Path(path), params, device, warnings))
    except Exception as exc:  # noqa: BLE001 - a batch must survive anything one log does
        row.update(error_fields(exc))
    except RecursionError as exc:  # pragma: no cover - a pathological log
        row.update(error_fields(exc))
    row.setdefault("error", None)
    row.setdefault("error_class", None)
    row["warnings"] = warnings
    return row


def _analyse(path: Path, params: DeviceParams | None, device: DeviceSettings | None,
             warnings: list[str]) -> dict[str, Any]:
    log = api.open_log(path)
    warnings.extend(log.warnings)
    resolved = session_model(log, params, device)
    p = resolved.model
    info = log.info
    row: dict[str, Any] = {
        "device_id": info.device_id if info is not None else "",
        "start_time_utc": _utc(log.start_ns),
        "duration_s": float(log.duration_s),
        "load_kg": float(p.load_kg),
        "controller": info.controller if info is not None else "",
        "muscle_model": p.muscle_model,
        "size_bytes": int(log.size_bytes),
    }
    if info is None:
        warnings.append(f"{path}: no /exo/session: no device id, and the load and geometry "
                        "are the defaults")
    row.update(_quality(log))
    errors: list[dict[str, str]] = []
    row.update(_stage(log, "identify", errors, warnings, _identify, params, device))
    row.update(_stage(log, "energy", errors, warnings, _energy, params, device))
    if errors:
        row["error"] = "; ".join(e["error"] for e in errors)
        row["error_class"] = errors[0]["error_class"]
    return row


def _stage(log: SessionLog, name: str, errors: list[dict[str, str]], warnings: list[str],
           run: Any, *args: Any) -> dict[str, Any]:
    try:
        cols, more = run(log, *args)
    except Exception as exc:  # noqa: BLE001 - the stage's columns stay empty, the row says why
        errors.append(error_fields(exc, name))
        return {}
    warnings.extend(w if w.startswith(str(log.path)) else f"{log.path}: {name}: {w}"
                    for w in more)
    return cols


def _identify(log: SessionLog, params: DeviceParams | None,
              device: DeviceSettings | None) -> tuple[dict[str, Any], list[str]]:
    # a force model the parameters state holds for every session (gains comparable
    # across sessions); without one, identify picks per session and the row says which
    stated = params.values.get("muscle_model") if params is not None else None
    result = api.identify([log], method="both", params=params, device=device,
                          muscle_model=stated or "auto")
    return identification_columns(result), result.warnings


def _energy(log: SessionLog, params: DeviceParams | None,
            device: DeviceSettings | None) -> tuple[dict[str, Any], list[str]]:
    en = api.energy(log, params=params, device=device)
    try:
        aut = api.autonomy(log, params=params, device=device, energy=en)
    except ExologError as exc:
        # autonomy needs more than energy (a tank above the minimum supply): keep the energy
        return energy_columns(en, None, log), en.warnings + [f"autonomy: {exc}"]
    return energy_columns(en, aut, log), aut.warnings
