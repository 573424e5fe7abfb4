"""``exolog batch``'s page, and :func:`build_fleet`, which runs the batch that writes it.

The run (finding the logs, the cluster, the table and ``fleet.json``) is
:func:`exolog.app.fleet.run_fleet`; this module draws ``fleet.html``: one
self-contained page, the fleet table of what changed (since when, how fast), then per
device its trends as a table and as figures (each session's estimate with its std as
an error bar over the dates, the fitted line), and the sessions that failed with
their error. Figures are inline SVG drawn on matplotlib ``Figure`` objects (no pyplot
state, safe in any thread).
"""

from __future__ import annotations

import datetime as dt
import html
import io
import math
from pathlib import Path
from typing import Any

from .._version import __version__
from ..app.fleet import FleetOutcome, run_fleet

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


def _import_figure_modules() -> None:
    """matplotlib's figure and SVG back end (imported before forked workers start)."""
    import matplotlib.backends.backend_svg  # noqa: F401
    import matplotlib.figure  # noqa: F401


class _Page:
    """The fleet page, as :func:`exolog.app.fleet.run_fleet` draws it."""

    @staticmethod
    def prepare() -> None:
        _import_figure_modules()

    @staticmethod
    def figures(summary: dict[str, Any], rows: list[dict[str, Any]],
                client: Any = None) -> dict[str, str | None]:
        return trend_figures(summary, rows, client)

    @staticmethod
    def html(summary: dict[str, Any], rows: list[dict[str, Any]],
             figures: dict[str, str | None] | None = None) -> str:
        return fleet_html(summary, rows, figures)


#: The page :func:`build_fleet` writes (an :class:`exolog.app.fleet.FleetPage`).
PAGE = _Page()


def build_fleet(inputs: list[str], out_dir: Path, **options: Any) -> FleetOutcome:
    """Analyse the logs of ``inputs`` and write the fleet's table, trends and page.

    ``options``: those of :func:`exolog.app.fleet.run_fleet` (workers, scheduler,
    params, device, device_source, force, level, progress, local).
    """
    return run_fleet(inputs, out_dir, PAGE, **options)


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
    from ..app.batch.cluster import TaskFailed, run_tasks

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
