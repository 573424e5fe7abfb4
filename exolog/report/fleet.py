"""``exolog batch``: the fleet's table, trends and page, written whole.

:func:`build_fleet` finds the logs, analyses the new ones on Dask
(:mod:`exolog.analysis.batch`), and writes into the output folder

* ``sessions.parquet``: one row per session (:mod:`exolog.analysis.batch.row`);
* ``fleet.json``: per device its sessions and trends
  (:func:`exolog.analysis.batch.runner.fleet_summary`);
* ``fleet.html``: one self-contained page: the fleet table of what changed (since
  when, how fast), then per device its trends as a table and as figures (each
  session's estimate with its std as an error bar over the dates, the fitted line),
  and the sessions that failed with their error. Figures are inline SVG drawn on
  matplotlib ``Figure`` objects (no pyplot state, safe in any thread).

Each output goes to a temporary file beside it, then is renamed over the old one.
"""

from __future__ import annotations

import datetime as dt
import html
import io
import json
import math
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from .._version import __version__
from ..dynamics.device import DeviceSettings
from ..dynamics.physics import DeviceParams
from ..errors import ExologError, UsageError
from ..extras import require
from ..fileio import atomic_write, json_safe, protect_inputs, refuse_inputs

TITLE = "exolog fleet"
UNITS = {
    "forearm_inertia_kgm2": "kg·m²", "viscous_friction_Nms": "N·m·s/rad",
    "coulomb_friction_Nm": "N·m", "muscle1_gain_N_per_bar": "N/bar",
    "muscle2_gain_N_per_bar": "N/bar", "motor_gain": "1",
    "pressure_time_constant_s": "s", "valve_dead_time_s": "s", "muscle_beta": "1",
    "muscle_contraction_per_rad": "1/rad", "air_NL_per_cycle": "NL",
    "leak_NL_per_min": "NL/min", "battery_internal_resistance_ohm": "Ω",
}
CSS = """body{font-family:system-ui,sans-serif;margin:2em;max-width:70em;color:#222}
table{border-collapse:collapse;margin:0.5em 0 1.5em}th,td{border:1px solid #ccc;
padding:0.25em 0.6em;text-align:left;font-variant-numeric:tabular-nums}
th{background:#f3f3f3}.sig{background:#fff1d6}.err{color:#a00}.na{color:#777}
svg{max-width:100%;height:auto}"""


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
    from .. import errors

    failed = [r for r in rows if r.get("error")]
    first = failed[0] if failed else {}
    cls = getattr(errors, str(first.get("error_class")), None)
    if not (isinstance(cls, type) and issubclass(cls, ExologError)):
        cls = errors.LogError
    return cls(f"no session could be analysed ({len(failed)} failed; each row of "
               f"sessions.parquet says why); the first: {first.get('error')}")


def build_fleet(inputs: list[str], out_dir: Path, workers: int | None = None,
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
        :data:`~exolog.analysis.batch.cluster.DEFAULT_LOCAL`.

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
    from ..analysis.batch.cluster import (Cluster, local_backend, local_start_method,
                                          prepare_local_workers, process_stats)
    from ..analysis.batch.inputs import default_workers, find_logs
    from ..analysis.batch.table import TABLE_NAME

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
    from ..analysis.batch.runner import make_settings
    from ..analysis.batch.table import read_table, records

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
            _import_figure_modules()  # the forked workers draw the figures at the end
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
                    level, progress, clock)
        except BaseException:
            if starting is not None:
                _discard(starting)
            raise
    clock.lap("close_wait")
    clock.laps.pop("analyse", None)  # its parts are "hash" and "sessions"
    timings = {f"{k}_s": v for k, v in clock.laps.items()}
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
               clock: _Clock) -> tuple[Any, list[dict[str, Any]], dict[str, Any], dict]:
    """Analyse, then write the table, ``fleet.json`` and ``fleet.html``.

    ``starting`` is the future of a local cluster being started (else the work runs
    in this process or on ``scheduler``); ``old`` the rows of the existing table.
    """
    from ..analysis.batch.cluster import Cluster
    from ..analysis.batch.runner import analyse, fleet_summary, hash_logs
    from ..analysis.batch.table import frame, records, write_table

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
        prefetch = _prefetch_page_modules() if cluster.client is not None else None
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
        figures = trend_figures(summary, rows, cluster.client if cluster.forked else None)
        # the cluster closes while the page is written: nothing below needs it
        cluster.close_in_background()
        atomic_write(outputs[2], lambda fh: fh.write(fleet_html(summary, rows,
                                                                figures).encode()))
        clock.lap("page")
    return done, rows, summary, worker_stats


def _import_batch_modules(read_old: bool) -> None:
    """What :func:`_run_batch` imports before its sessions, imported now.

    ``read_old``: the old table will be read (pandas and pyarrow). See
    :func:`build_fleet`: this thread must not import while a local cluster forks.
    """
    from ..analysis.batch import runner, table  # noqa: F401

    if read_old:
        import pandas  # noqa: F401
        import pyarrow.parquet  # noqa: F401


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


def _import_figure_modules() -> None:
    """matplotlib's figure and SVG back end (imported before forked workers start)."""
    import matplotlib.backends.backend_svg  # noqa: F401
    import matplotlib.figure  # noqa: F401


def _prefetch_page_modules() -> threading.Thread:
    """Import what the table and the page need while the workers analyse.

    The driver is idle then; afterwards, with every row in, its work is serial.
    """
    def load() -> None:
        _import_figure_modules()  # already there if the workers were forked
        import pandas  # noqa: F401
        import pyarrow.parquet  # noqa: F401

    thread = threading.Thread(target=load, name="exolog-batch-prefetch", daemon=True)
    thread.start()
    return thread


# -- the page ----------------------------------------------------------------------------
def _fmt(x: Any, digits: int = 4) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "–"
    if isinstance(x, float):
        return f"{x:.{digits}g}"
    return str(x)


def _date(iso: str | None) -> str:
    return "–" if not iso else iso[:10]


#: Quantities near zero by nature: their change is given as an amount, never a percentage.
NO_PERCENT = ("leak_NL_per_min", "coulomb_friction_Nm")


def _per_30_days(q: str, tr: dict[str, Any]) -> str:
    """The change over 30 days, and as a percentage of the first fitted value."""
    b, a = tr.get("slope_per_day"), tr.get("intercept")
    if b is None:
        return "–"
    text = f"{30 * b:+.4g} {UNITS.get(q, '')}".rstrip()
    if a is not None and a > 0 and q not in NO_PERCENT:
        text += f" ({100 * 30 * b / a:+.1f} %)"
    return html.escape(text)


def _changes_table(summary: dict[str, Any]) -> list[str]:
    out = ["<h2>What changed</h2>"]
    rows = [(dev, q, tr) for dev, d in summary["devices"].items()
            for q, tr in d["trends"].items() if tr.get("significant")]
    if not rows:
        out.append(f'<p class="na">No trend is significant at level '
                   f'{summary["significance"]["level"]:g} (Holm-corrected per device).</p>')
        return out
    out.append("<table><tr><th>device</th><th>quantity</th><th>since</th><th>slope a day</th>"
               "<th>per 30 days</th><th>first</th><th>last</th><th>p (Holm)</th><th>n</th></tr>")
    for dev, q, tr in rows:
        unit = UNITS.get(q, "")
        out.append(
            f"<tr><td>{html.escape(dev)}</td><td>{html.escape(q)}</td>"
            f"<td>{_date(tr.get('since'))}</td>"
            f"<td>{_fmt(tr['slope_per_day'])} ± {_fmt(tr['std'], 2)} {html.escape(unit)}</td>"
            f"<td>{_per_30_days(q, tr)}</td>"
            f"<td>{_fmt(tr['first']['value'])} ({_date(tr['first']['time_utc'])})</td>"
            f"<td>{_fmt(tr['last']['value'])} ({_date(tr['last']['time_utc'])})</td>"
            f"<td>{_fmt(tr.get('p_value_adjusted'), 2)}</td><td>{tr['n']}</td></tr>")
    out.append("</table>")
    return out


def _device_table(d: dict[str, Any]) -> list[str]:
    out = ["<table><tr><th>quantity</th><th>n</th><th>slope a day</th><th>per 30 days</th>"
           "<th>p</th><th>p (Holm)</th><th>significant</th><th>since</th></tr>"]
    for q, tr in d["trends"].items():
        cls = ' class="sig"' if tr.get("significant") else ""
        out.append(
            f"<tr{cls}><td>{html.escape(q)}</td><td>{tr['n']}</td>"
            f"<td>{_fmt(tr.get('slope_per_day'))} ± {_fmt(tr.get('std'), 2)}</td>"
            f"<td>{_per_30_days(q, tr)}</td><td>{_fmt(tr.get('p_value'), 2)}</td>"
            f"<td>{_fmt(tr.get('p_value_adjusted'), 2)}</td>"
            f"<td>{'yes' if tr.get('significant') else 'no'}</td>"
            f"<td>{_date(tr.get('since')) if tr.get('significant') else '–'}</td></tr>")
    out.append("</table>")
    return out


def _svg(fig: Any) -> str:
    import matplotlib

    from .style import RC

    buf = io.StringIO()
    # no date in the picture and the report's fixed salt of the SVG ids: the same
    # fleet gives the same page, whichever process drew it; text stays text (as in
    # the report, and quicker to write than every glyph as a path)
    with matplotlib.rc_context({k: RC[k] for k in ("svg.hashsalt", "svg.fonttype")}):
        fig.savefig(buf, format="svg", metadata={"Date": None})
    text = buf.getvalue()
    return text[text.index("<svg"):]


#: Layout of a device's trend figure, inches: fixed margins instead of a layout engine
#: (constrained layout and tight bounding boxes re-measured every label several
#: times, a second and a half a device), room for two-line axis labels at 7 pt.
PANEL_IN, TOP_IN, BOTTOM_IN, LEFT, RIGHT = 1.45, 0.8, 0.75, 0.15, 0.98
#: Date ticks on the time axis, and its margin beyond the sessions (matplotlib's default).
DATE_TICKS = 6
X_MARGIN = 0.05


def _date_ticks(times: list[dt.datetime]) -> list[float]:
    """A few whole days spread over ``times`` (matplotlib date numbers)."""
    import numpy as np
    from matplotlib.dates import date2num

    lo, hi = date2num(min(times)), date2num(max(times))
    return [float(x) for x in np.unique(np.round(np.linspace(lo, hi, DATE_TICKS)))]


def _trend_figure(dev: str, d: dict[str, Any], rows: list[dict[str, Any]]) -> str | None:
    """Each quantity's estimates with error bars over the dates, and the fitted line."""
    from matplotlib.dates import DateFormatter, date2num
    from matplotlib.figure import Figure
    from matplotlib.ticker import NullLocator

    qs = [q for q, tr in d["trends"].items() if tr["n"] >= 2]
    if not qs:
        return None
    mine = sorted((r for r in rows if r.get("device_id") == dev
                   and r.get("start_time_utc") is not None), key=lambda r: r["start_time_utc"])
    height = PANEL_IN * len(qs) + TOP_IN + BOTTOM_IN
    fig = Figure(figsize=(8.0, height))
    fig.subplots_adjust(left=LEFT, right=RIGHT, top=1.0 - TOP_IN / height,
                        bottom=BOTTOM_IN / height, hspace=0.6)
    # one time axis for all, set by hand rather than shared: a shared axis would draw
    # the date ticks of every panel (half the figure's time is making tick objects)
    axes = fig.subplots(len(qs), 1, squeeze=False)[:, 0]
    every: list[dt.datetime] = []
    for ax, q in zip(axes, qs):
        pts = [(r["start_time_utc"], float(r[q]), r.get(f"{q}_std")) for r in mine
               if isinstance(r.get(q), (int, float)) and math.isfinite(r[q])]
        t = [p[0].to_pydatetime() if hasattr(p[0], "to_pydatetime") else p[0] for p in pts]
        every += t
        y = [p[1] for p in pts]
        e = [float(p[2]) if isinstance(p[2], (int, float)) and math.isfinite(p[2]) else 0.0
             for p in pts]
        ax.errorbar(t, y, yerr=e, fmt="o", ms=3, capsize=2, color="#1f4e8c")
        tr = d["trends"][q]
        if tr.get("slope_per_day") is not None and t:
            t0 = dt.datetime.fromisoformat(tr["first"]["time_utc"].replace("Z", "+00:00"))
            days = [(x - t0).total_seconds() / 86400.0 for x in (t[0], t[-1])]
            ax.plot([t[0], t[-1]], [tr["intercept"] + tr["slope_per_day"] * x for x in days],
                    "-", color="#c0392b" if tr.get("significant") else "#999999", lw=1.2)
        unit = UNITS.get(q, "")
        ax.set_ylabel(f"{q}\n[{unit}]" if unit else q, fontsize=7)
        ax.tick_params(labelsize=7)
        mark = "significant" if tr.get("significant") else "not significant"
        # a fixed title height: matplotlib would otherwise measure every tick label
        # of the axes to place it (a third of the figure's time)
        ax.set_title(f"{q}: {_fmt(tr.get('slope_per_day'))} a day ({mark})", fontsize=8,
                     y=1.0, pad=4)
    if every:
        lo, hi = date2num(min(every)), date2num(max(every))
        pad = X_MARGIN * (hi - lo) if hi > lo else 0.5
        for ax in axes:
            ax.set_xlim(lo - pad, hi + pad)
        for ax in axes[:-1]:
            ax.xaxis.set_major_locator(NullLocator())
        # fixed ticks: matplotlib's automatic date locator is slow
        axes[-1].set_xticks(_date_ticks(every))
        axes[-1].xaxis.set_major_formatter(DateFormatter("%Y-%m-%d"))
    for label in axes[-1].get_xticklabels():
        label.set_rotation(30)
        label.set_horizontalalignment("right")
    fig.suptitle(f"{dev}: trends over calendar time", fontsize=10, y=1.0 - 0.2 / height)
    return _svg(fig)


def trend_figures(summary: dict[str, Any], rows: list[dict[str, Any]],
                  client: Any = None) -> dict[str, str | None]:
    """Each device's trend figure (SVG, or None without a trend to draw), by device.

    With a Dask ``client`` the figures are tasks, one a device, each given only its
    device's rows. A figure whose worker was lost is drawn here.
    """
    from ..analysis.batch.cluster import TaskFailed, run_tasks

    by_device: dict[str, list[dict[str, Any]]] = {dev: [] for dev in summary["devices"]}
    for r in rows:
        if r.get("device_id") in by_device:
            by_device[r["device_id"]].append(r)
    args = [(dev, d, by_device[dev]) for dev, d in summary["devices"].items()]
    out: dict[str, str | None] = {}
    for (dev, d, mine), svg in run_tasks(client, _trend_figure, args, most=1):
        out[dev] = _trend_figure(dev, d, mine) if isinstance(svg, TaskFailed) else svg
    return out


def fleet_html(summary: dict[str, Any], rows: list[dict[str, Any]],
               figures: dict[str, str | None] | None = None) -> str:
    """The fleet page: what changed, then per device its trends and failed sessions.

    ``figures``: those of :func:`trend_figures` (drawn here if not given).
    """
    if figures is None:
        figures = trend_figures(summary, rows)
    model, device = summary["model"], summary["device"]
    now = dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds")
    out = ["<!DOCTYPE html><html lang=en><head><meta charset=utf-8>",
           f"<title>{TITLE}</title><style>{CSS}</style></head><body>",
           f"<h1>{TITLE}</h1>",
           f"<p>exolog {__version__}, {now}. {summary['sessions']['total']} sessions of "
           f"{len(summary['devices'])} devices, {summary['sessions']['failed']} failed. "
           f"Model: {html.escape(str(model.get('params_file') or 'defaults'))} "
           f"({html.escape(str(model.get('muscle_model')))} muscles); device: "
           f"{html.escape(str(device.get('device_file') or 'defaults'))}.</p>",
           f"<p>{html.escape(summary['significance']['fit'])}; significant at level "
           f"{summary['significance']['level']:g} after Holm's correction over the "
           f"quantities of each device.</p>"]
    out += _changes_table(summary)
    for dev, d in summary["devices"].items():
        out.append(f"<h2>{html.escape(dev)}</h2><p>{d['sessions']} sessions "
                   f"({d['failed']} failed), {_date(d['first_session_utc'])} to "
                   f"{_date(d['last_session_utc'])}.</p>")
        out += _device_table(d)
        svg = figures.get(dev)
        if svg:
            out.append(svg)
    failed = [r for r in rows if r.get("error")]
    if failed:
        out.append("<h2>Sessions that failed</h2><table><tr><th>file</th><th>class</th>"
                   "<th>error</th></tr>")
        for r in failed:
            out.append(f"<tr><td>{html.escape(str(r.get('file')))}</td>"
                       f"<td>{html.escape(str(r.get('error_class')))}</td>"
                       f'<td class="err">{html.escape(str(r.get("error")))}</td></tr>')
        out.append("</table>")
    out.append("</body></html>")
    return "\n".join(out)
