"""``exolog batch``'s work: find the logs, analyse the new ones on Dask, fit the trends.

:func:`find_logs` expands files, folders (every ``*.mcap`` below) and globs;
:func:`analyse` hashes every log (as Dask tasks too: reading 100,000 files is work),
keeps the rows of the existing table whose ``sha256`` and settings are unchanged,
and runs :func:`~exolog.app.batch.row.session_row` for the rest;
:func:`fleet_summary` fits each device's trends
(:mod:`exolog.analysis.trends`). :func:`exolog.app.fleet.run_fleet`
ties them together and writes the outputs.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from ..._version import __version__
from .cluster import TaskFailed, run_tasks
from .inputs import LOG_SUFFIXES, default_workers, find_logs  # noqa: F401 - re-exported
from ...dynamics.physics import DeviceParams
from ...dynamics.device import DeviceSettings
from .row import LOAD_DEPENDENT, hash_file, session_row
from ...analysis.trends import DEFAULT_LEVEL, FIT, device_trends

#: Files a hashing task reads (fewer, larger tasks: a hash is quick).
HASH_BATCH = 64
#: Quantities besides the identified parameters that get a trend.
EXTRA_TRENDS = ("forearm_inertia_kgm2", "air_NL_per_cycle", "leak_NL_per_min",
                "battery_internal_resistance_ohm")


@dataclass
class Settings:
    """What every session is analysed with; rows of other settings are recomputed.

    The physics and the device settings travel to the workers as objects, so a
    cluster's workers need to see the logs but not the parameters or device files.
    """

    params: DeviceParams | None = None
    device: DeviceSettings | None = None
    digest: str = ""

    def to_model(self) -> dict[str, Any]:
        """The model every session ran with: the parameters file's physics, or defaults."""
        p = self.params
        return {"params_file": p.source if p is not None else None,
                "physics": dict(p.values) if p is not None else {},
                "muscle_model": (p.values.get("muscle_model", "linear")
                                 if p is not None else "linear"),
                "settings_sha256": self.digest}

    def to_device(self) -> dict[str, Any]:
        d = self.device if self.device is not None else DeviceSettings()
        return {"device_file": self.device_source, **d.to_dict()}

    device_source: str | None = None


def make_settings(params: DeviceParams | None, device: DeviceSettings | None,
                  device_source: str | None = None) -> Settings:
    """The settings of a batch; the digest covers exolog's version and both objects."""
    doc = {"exolog": __version__,
           "params": None if params is None else {k: repr(v) for k, v in
                                                  sorted(params.values.items())},
           "device": None if device is None else {k: repr(v) for k, v in
                                                  sorted(device.to_dict().items())}}
    digest = hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()
    return Settings(params, device, digest, device_source)


@dataclass
class Analysed:
    """What :func:`analyse` did: the table's rows and the counts of the summary line."""

    rows: list[dict[str, Any]]
    analysed: int = 0
    skipped: int = 0
    failed: int = 0
    duplicates: list[tuple[str, str]] = field(default_factory=list)
    #: Rows kept from earlier runs with other settings (their logs were not among the inputs).
    other_settings: int = 0


def hash_logs(client: Any, paths: list[Path]) -> list[tuple[str, str | None, str | None, str]]:
    """``(path, sha256, error, error_class)`` of every path, hashed as tasks.

    With ``client`` None the hashes are computed here: a local cluster's workers read
    the same disk, and the driver hashes while they start.
    """
    out: list[tuple[str, str | None, str | None, str]] = []
    for (p,), result in run_tasks(client, hash_file, [(str(p),) for p in paths],
                                  most=HASH_BATCH):
        if isinstance(result, TaskFailed):
            out.append((p, None, f"{p}: {result}", "internal"))
        else:
            out.append((p, result[0], result[1], "LogError"))
    return sorted(out, key=lambda x: x[0])


def _reusable(row: dict[str, Any], settings: Settings) -> bool:
    """Whether an old row stands: same settings, and not a failure of exolog itself."""
    return row.get("settings_sha256") == settings.digest and row.get("error_class") != "internal"


def analyse(paths: list[Path], old_rows: list[dict[str, Any]], client: Any,
            settings: Settings, force: bool = False,
            progress: Callable[[int, int], None] | None = None,
            timings: dict[str, float] | None = None,
            hashes: list[tuple[str, str | None, str | None, str]] | None = None) -> Analysed:
    """Rows for every log in ``paths``, old rows kept where they still stand.

    Rows of the old table whose sha256 is not among ``paths`` stay in the table
    (the fleet's history outlives a folder's contents). A file with the same bytes
    as another is one session: the first path keeps the row. ``timings``, if given,
    receives the wall seconds of the hashing (``hash``) and of the sessions
    (``sessions``). ``hashes`` are those of :func:`hash_logs` if already known.
    """
    t = time.perf_counter()
    old = {r["sha256"]: r for r in old_rows if r.get("sha256")}
    keep: dict[str, dict[str, Any]] = {} if force else dict(old)
    todo: list[tuple] = []
    res = Analysed([])
    unreadable: list[dict[str, Any]] = []
    by_sha: dict[str, list[str]] = {}
    for path, sha, err, cls in (hashes if hashes is not None else hash_logs(client, paths)):
        if sha is None:
            unreadable.append({"file": path, "sha256": None, "settings_sha256": settings.digest,
                               "error": err, "error_class": cls, "warnings": []})
        else:
            by_sha.setdefault(sha, []).append(path)
    for sha, same in sorted(by_sha.items(), key=lambda kv: kv[1][0]):
        prev = keep.get(sha)
        # copies of one log are one session: the path of its existing row, else the first
        path = prev["file"] if prev is not None and prev.get("file") in same else same[0]
        res.duplicates += [(p, path) for p in same if p != path]
        if prev is not None and _reusable(prev, settings):
            prev = dict(prev)
            prev["file"] = path  # the same bytes may have moved
            keep[sha] = prev
            res.skipped += 1
            continue
        keep.pop(sha, None)
        todo.append((path, sha))
    t_hashed = time.perf_counter()
    new_rows = []
    for (path, sha), row in run_tasks(client, session_row, todo, progress,
                                      shared=(settings.params, settings.device)):
        if isinstance(row, TaskFailed):
            row = {"file": path, "sha256": sha, "error": f"{path}: {row}",
                   "error_class": "internal", "warnings": []}
        row["settings_sha256"] = settings.digest
        new_rows.append(row)
        if row.get("error"):
            res.failed += 1
        else:
            res.analysed += 1
    res.failed += len(unreadable)
    if timings is not None:
        timings["hash"] = t_hashed - t
        timings["sessions"] = time.perf_counter() - t_hashed
    res.rows = list(keep.values()) + new_rows + unreadable
    res.other_settings = sum(1 for r in res.rows if r.get("settings_sha256") != settings.digest)
    return res


def trend_quantities(columns: list[str]) -> list[str]:
    """The quantities with a trend: identified load-independent parameters, and the rest.

    Every column ``X`` with ``X_std`` and ``X_identifiable`` is an identified parameter;
    those in :data:`~exolog.app.batch.row.LOAD_DEPENDENT` are left out
    (``forearm_inertia_kgm2`` stands for the inertia).
    """
    cols = set(columns)
    params = [c for c in columns if f"{c}_std" in cols and f"{c}_identifiable" in cols
              and c not in LOAD_DEPENDENT]
    return params + [c for c in EXTRA_TRENDS if c in cols and c not in params]


def _finite(x: Any) -> float:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return math.nan
    return v if math.isfinite(v) else math.nan


def _dominant_model(rows: list[dict[str, Any]]) -> str | None:
    """The muscle force model most of a device's sessions were identified with."""
    counts: dict[str, int] = {}
    for r in rows:
        m = r.get("muscle_model")
        if isinstance(m, str) and m:
            counts[m] = counts.get(m, 0) + 1
    return max(sorted(counts), key=lambda m: counts[m]) if counts else None


def _comparable(quantity: str, row: dict[str, Any], model: str | None) -> bool:
    """Muscle parameters enter a trend only from sessions of the device's force model.

    A linear gain is an average over the angles a session visited, a McKibben gain
    the gain at zero contraction: mixed, their difference would read as wear.
    """
    return not quantity.startswith("muscle") or model is None or row.get("muscle_model") == model


def fleet_summary(rows: list[dict[str, Any]], settings: Settings,
                  level: float = DEFAULT_LEVEL) -> dict[str, Any]:
    """``fleet.json``: per device its sessions and the trend of every quantity."""
    columns: list[str] = []
    for r in rows:
        columns += [c for c in r if c not in columns]
    quantities = trend_quantities(columns)
    by_device: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        dev = r.get("device_id")
        if isinstance(dev, str) and dev:
            by_device.setdefault(dev, []).append(r)
    devices: dict[str, Any] = {}
    for dev in sorted(by_device):
        rs = [r for r in by_device[dev] if r.get("start_time_utc") is not None]
        rs.sort(key=lambda r: r["start_time_utc"])
        times = [r["start_time_utc"] for r in rs]
        model = _dominant_model(rs)
        cols = {q: ([_finite(r.get(q)) if _comparable(q, r, model) else math.nan for r in rs],
                    [_finite(r.get(f"{q}_std")) for r in rs])
                for q in quantities}
        failed = sum(1 for r in by_device[dev] if r.get("error"))
        models = sorted({m for r in rs if isinstance(m := r.get("muscle_model"), str)})
        devices[dev] = {
            "sessions": len(by_device[dev]), "analysed": len(by_device[dev]) - failed,
            "failed": failed, "muscle_models": models, "muscle_model_of_trends": model,
            "first_session_utc": times[0].isoformat() if times else None,
            "last_session_utc": times[-1].isoformat() if times else None,
            "trends": device_trends(times, cols, level),
        }
    unattributed = [r for r in rows if not isinstance(r.get("device_id"), str) or not r.get("device_id")]
    return {
        "model": settings.to_model(),
        "device": settings.to_device(),
        "exolog_version": __version__,
        "significance": {
            "level": level, "correction": "holm",
            "family": "the quantities tested for one device",
            "fit": FIT,
        },
        "quantities": quantities,
        "sessions": {"total": len(rows), "failed": sum(1 for r in rows if r.get("error")),
                     "without_device": len(unattributed)},
        "devices": devices,
    }
