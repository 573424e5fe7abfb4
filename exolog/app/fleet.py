"""``exolog batch``'s run: the logs found, the new ones analysed on Dask, the outputs written.

:func:`run_fleet` finds the logs, analyses the new ones (:mod:`exolog.app.batch`) and
writes into the output folder, each output to a temporary file beside it, then renamed
over the old one:

* ``sessions.parquet``: one row per session (:mod:`exolog.app.batch.row`);
* ``fleet.json``: per device its sessions and trends
  (:func:`exolog.app.batch.runner.fleet_summary`);
* ``fleet.html``: the page a :class:`FleetPage` draws. The page is the report
  layer's (:mod:`exolog.report.fleet`), above this one: it is passed in, so that the
  cluster's idle forked workers can draw its figures before the cluster closes.
"""

from __future__ import annotations

import json
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Protocol

from .. import errors
from .batch.cluster import Cluster, prepare_local_workers
from .batch.local import local_backend, local_start_method, process_stats
from .batch.inputs import default_workers, find_logs
from .batch.table import TABLE_NAME, frame, read_table, records, write_table
from ..dynamics.device import DeviceSettings
from ..dynamics.physics import DeviceParams
from ..errors import ExologError, UsageError
from ..extras import require
from ..fileio import atomic_write, json_safe, protect_inputs, refuse_inputs

__all__ = ["FleetOutcome", "FleetPage", "run_fleet"]


class FleetPage(Protocol):
    """What draws the fleet's page: :data:`exolog.report.fleet.PAGE`."""

    def prepare(self) -> None:
        """Import what drawing needs (before local workers are forked)."""

    def figures(self, summary: dict[str, Any], rows: list[dict[str, Any]],
                client: Any = None) -> dict[str, str | None]:
        """Each device's trend figure, drawn on ``client``'s workers if given."""

    def html(self, summary: dict[str, Any], rows: list[dict[str, Any]],
             figures: dict[str, str | None] | None = None) -> str:
        """The page's text."""


@dataclass
class FleetOutcome:
    """What ``exolog batch`` did: the counts of its summary line and the files written."""

    analysed: int
    skipped: int
    failed: int
    sessions: int
    files: dict[str, Path]
    summary: dict[str, Any] = field(repr=False, default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    #: Where the time went (wall seconds of each step, the CPU of the driver and of
    #: each worker, the workers' peak memory): ``bench/bench_batch.py`` prints it.
    timings: dict[str, Any] = field(repr=False, default_factory=dict)

    def summary_line(self) -> str:
        return (f"{self.analysed} analysed, {self.skipped} skipped (unchanged), "
                f"{self.failed} failed; {self.sessions} sessions in the table")

    def to_dict(self) -> dict[str, Any]:
        return {"analysed": self.analysed, "skipped": self.skipped, "failed": self.failed,
                "sessions": self.sessions, "files": {k: str(v) for k, v in self.files.items()},
                "model": self.summary.get("model"), "device": self.summary.get("device"),
                "warnings": self.warnings}


def _fail_all(rows: list[dict[str, Any]]) -> ExologError:
    """The error to exit with when no session at all could be analysed."""
    failed = [r for r in rows if r.get("error")]
    first = failed[0] if failed else {}
    cls = getattr(errors, str(first.get("error_class")), None)
    if not (isinstance(cls, type) and issubclass(cls, ExologError)):
        cls = errors.LogError
    return cls(f"no session could be analysed ({len(failed)} failed; each row of "
               f"sessions.parquet says why); the first: {first.get('error')}")


def run_fleet(inputs: list[str], out_dir: Path, page: FleetPage, workers: int | None = None,
                scheduler: str | None = None, params: DeviceParams | None = None,
                device: DeviceSettings | None = None, device_source: str | None = None,
                force: bool = False, level: float = 0.05,
                progress: Callable[[int, int], None] | None = None,
                local: str | None = None) -> FleetOutcome:
    """Analyse the logs of ``inputs`` and write the fleet's table, trends and page.

    Parameters
    ----------
    inputs : files, folders (every ``*.mcap`` below) and globs.
    out_dir : the output folder (created if missing).
    page : draws the trends' figures and writes ``fleet.html`` (the report layer's
        :data:`exolog.report.fleet.PAGE`).
    workers : local worker processes (default: the machine's cores); 1 runs in this
        process.
    scheduler : address of an existing Dask scheduler (``tcp://host:port``).
    params : the device physics every session is analysed with (a parameters file's).
    device, device_source : the device file's settings, and its name for the outputs.
    force : analyse every session again, ignoring the existing table.
    level : significance level of the trends (Holm-corrected per device).
    progress : called with ``(done, total)`` as sessions finish.
    local : how more than one local worker runs (without ``scheduler``):
        ``"processes"`` (Dask's multiprocessing scheduler) or ``"distributed"`` (a
        ``distributed.LocalCluster``); default
        :data:`~exolog.app.batch.local.DEFAULT_LOCAL`.

    Raises
    ------
    UsageError
        No log found, bad options, an unreachable scheduler.
    ExologError
        Every session failed (the table is still written): the class of the first
        failure, so that the exit code says what kind of failure it was.
    """
    t0 = time.perf_counter()
    clock = _Clock()
    for module in ("dask", "distributed", "pyarrow"):  # before any log is analysed
        require(module, "fleet", "exolog batch")
    if not 0.0 < level < 1.0:
        raise UsageError(f"--level must be in (0, 1), got {level:g}")
    if workers is not None and workers < 1:
        raise UsageError(f"--workers must be at least 1, got {workers}")
    local = local_backend(local)
    logs = find_logs(inputs)
    out_dir = Path(out_dir)
    table_path = out_dir / TABLE_NAME
    outputs = [table_path, out_dir / "fleet.json", out_dir / "fleet.html"]
    if out_dir.exists() and not out_dir.is_dir():
        raise UsageError(f"-o {out_dir}: a file, not a folder; give a folder to write into")
    n = workers or default_workers()
    if scheduler is None:
        n = min(n, len(logs))
    from .batch.runner import make_settings  # lazy: timed as the imports lap

    clock.lap("imports")
    settings = make_settings(params, device, device_source)
    old = [] if force or not table_path.exists() else records(read_table(table_path))
    clock.lap("start")
    here = scheduler is None and n > 1
    if here:
        # forked workers inherit the analyses imported here (this thread imports
        # nothing more while the cluster forks: it hashes the logs meanwhile)
        prepare_local_workers(local)
        if local_start_method() == "fork":
            page.prepare()  # the forked workers draw the figures at the end
        clock.lap("imports_for_workers")
    with ThreadPoolExecutor(1) as pool:
        # a LocalCluster starts while this thread hashes; a process pool forks in
        # a few hundredths of a second and hashes on its workers
        starting = (pool.submit(Cluster, n, None, local) if here and local == "distributed"
                    else None)
        try:
            with protect_inputs(logs):
                refuse_inputs(outputs, option="-o")
                done, rows, summary, worker_stats = _run_batch(
                    logs, outputs, starting, n, scheduler, local, settings, old, force,
                    level, progress, clock, page)
        except BaseException:
            if starting is not None:
                _discard(starting)
            raise
    clock.lap("close_wait")
    clock.laps.pop("analyse", None)  # its parts are "hash" and "sessions"
    timings: dict[str, Any] = {f"{k}_s": v for k, v in clock.laps.items()}
    timings["driver_cpu_s"] = clock.cpu
    timings.update(total_s=time.perf_counter() - t0, driver=process_stats(),
                   workers=worker_stats)
    if not any(not r.get("error") for r in rows):
        raise _fail_all(rows)
    warnings = [f"{a}: the same bytes as {b}; one row for both" for a, b in done.duplicates]
    if done.other_settings:
        warnings.append(f"{table_path}: {done.other_settings} rows were analysed with other "
                        "parameters, device or exolog version and their logs are not among "
                        "the inputs; the trends mix them in (give those logs again, or "
                        "--force with all of them, to redo them)")
    return FleetOutcome(done.analysed, done.skipped, done.failed, len(rows),
                        {"table": outputs[0], "trends": outputs[1], "page": outputs[2]},
                        summary, warnings, timings)


def _run_batch(logs: list[Path], outputs: list[Path], starting: Any, n: int,
               scheduler: str | None, local: str, settings: Any, old: list[dict[str, Any]], force: bool,
               level: float, progress: Callable[[int, int], None] | None,
               clock: _Clock, page: FleetPage
               ) -> tuple[Any, list[dict[str, Any]], dict[str, Any], dict]:
    """Analyse, then write the table, ``fleet.json`` and ``fleet.html``.

    ``starting`` is the future of a local cluster being started (else the work runs
    in this process or on ``scheduler``); ``old`` the rows of the existing table.
    """
    from .batch.runner import analyse, fleet_summary, hash_logs  # lazy: timed as the imports lap

    table_path = outputs[0]
    hashes = None
    if starting is not None:
        # a local cluster's workers read this disk: hash here while they start
        hashes = hash_logs(None, logs)
        clock.lap("hash_while_starting")
        cluster = starting.result()
    else:
        cluster = Cluster(n, scheduler, local)
    with cluster:
        clock.laps.update(cluster_start=cluster.start_s, warm_up=cluster.warm_up_s)
        clock.lap("waiting_for_cluster")
        before = cluster.worker_stats()
        prefetch = _prefetch_page_modules(page) if cluster.client is not None else None
        done = analyse(logs, old, cluster.client, settings, force=force,
                       progress=progress, timings=clock.laps, hashes=hashes)
        worker_stats = cluster.worker_stats()
        for addr, st in worker_stats.items():
            # the CPU a worker spent on the sessions (its start and warm-up left out)
            st["sessions_cpu_s"] = st["cpu_s"] - before.get(addr, {}).get("cpu_s", 0.0)
        clock.lap("analyse")
        if prefetch is not None:
            prefetch.join()
        df = frame(done.rows)
        table_path.parent.mkdir(parents=True, exist_ok=True)
        write_table(table_path, df)
        rows = records(df)
        clock.lap("table")
        summary = fleet_summary(rows, settings, level)
        atomic_write(outputs[1], lambda fh: fh.write(
            json.dumps(json_safe(summary), indent=2, ensure_ascii=False).encode()))
        clock.lap("trends")
        # forked workers, idle now and with matplotlib imported, draw the figures
        figures = page.figures(summary, rows, cluster.client if cluster.forked else None)
        # the cluster closes while the page is written: nothing below needs it
        cluster.close_in_background()
        atomic_write(outputs[2], lambda fh: fh.write(page.html(summary, rows,
                                                               figures).encode()))
        clock.lap("page")
    return done, rows, summary, worker_stats


def _discard(starting: Any) -> None:
    """Close a local cluster whose batch failed, once it has started."""
    try:
        starting.result().close()
    except Exception:  # noqa: BLE001 - the batch's own error is the one to report
        pass


class _Clock:
    """Wall seconds between laps, by name, and this process's CPU seconds in each."""

    def __init__(self) -> None:
        self.laps: dict[str, float] = {}
        self.cpu: dict[str, float] = {}
        self._t = time.perf_counter()
        self._c = time.process_time()

    def lap(self, name: str | None = None) -> None:
        t, c = time.perf_counter(), time.process_time()
        if name is not None:
            self.laps[name] = self.laps.get(name, 0.0) + t - self._t
            self.cpu[name] = self.cpu.get(name, 0.0) + c - self._c
        self._t, self._c = t, c


def _prefetch_page_modules(page: FleetPage) -> threading.Thread:
    """Import what the table and the page need while the workers analyse.

    The driver is idle then; afterwards, with every row in, its work is serial.
    """
    def load() -> None:
        page.prepare()  # already done if the workers were forked
        import pandas  # noqa: F401  # lazy: pandas, prefetched
        import pyarrow.parquet  # noqa: F401  # lazy: pyarrow (fleet extra), prefetched

    thread = threading.Thread(target=load, name="exolog-batch-prefetch", daemon=True)
    thread.start()
    return thread
