"""The report's figures, drawn as inline SVG in the one style of :mod:`.style`.

Every function takes a section of :mod:`.data` and returns one ``<svg>`` element
as text. Figures are :class:`matplotlib.figure.Figure` objects, never pyplot's:
drawing leaves matplotlib's global backend and figure list alone (a notebook
that imports exolog keeps its own), and matplotlib is imported only here, when a
figure is drawn. Long series are drawn from a min/max envelope of at most
:data:`MAX_POINTS` points, so a one-sample peak still shows.
"""

from __future__ import annotations

import functools
import io
import math
import re
from typing import Any, Callable

import matplotlib
import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Patch
from matplotlib.ticker import MaxNLocator

from .data import LABELS, duration_text
from .tables import sig, value_std
from .style import COLOURS, COLUMN_IN, PAGE_IN, PHASE_FILL, RC

MAX_POINTS = 1200  # 600 min/max pairs: more than one a point across a 7 in figure



def envelope(t: np.ndarray, y: np.ndarray, max_points: int = MAX_POINTS
             ) -> tuple[np.ndarray, np.ndarray]:
    """A min/max envelope of ``y`` in at most ``max_points`` points, for display only.

    Each bucket of equal length keeps its smallest and largest value (in time order),
    so a peak one sample long still shows; NaN buckets stay NaN, so gaps show as gaps.
    """
    n = len(y)
    if n <= max_points:
        return t, y
    buckets = max_points // 2
    k = -(-n // buckets)                 # samples a bucket, the last one padded
    buckets = -(-n // k)
    pad = buckets * k - n
    yy = np.concatenate([np.asarray(y, dtype=np.float64), np.full(pad, np.nan)]).reshape(-1, k)
    tt = np.concatenate([t, np.full(pad, t[-1])]).reshape(-1, k)
    bad = np.isnan(yy)
    empty = bad.all(axis=1)
    lo = np.argmin(np.where(bad, np.inf, yy), axis=1)
    hi = np.argmax(np.where(bad, -np.inf, yy), axis=1)
    a, b = np.minimum(lo, hi), np.maximum(lo, hi)
    rows = np.arange(buckets)
    out_t = np.column_stack([tt[rows, a], tt[rows, b]])
    out_y = np.column_stack([yy[rows, a], yy[rows, b]])
    out_t[empty] = np.column_stack([tt[empty, 0], tt[empty, -1]])
    out_y[empty] = np.nan
    return out_t.ravel(), out_y.ravel()


def _svg(fig: Any, label: str) -> str:
    buf = io.StringIO()
    fig.savefig(buf, format="svg", metadata={"Date": None, "Creator": None})
    text = buf.getvalue()
    text = text[text.index("<svg"):]
    # The RDF metadata block names outside namespaces and says nothing to a reader.
    text = re.sub(r"\s*<metadata>.*?</metadata>", "", text, count=1, flags=re.S)
    # Screen: scale down to the column; print: the size it was drawn at.
    return text.replace("<svg ", f'<svg role="img" aria-label="{label}" class="fig" ', 1)


def figure(label: str) -> Callable[[Callable[..., Any]], Callable[..., str]]:
    """Draw the decorated function's Figure in the report's style; return its SVG."""
    def wrap(draw: Callable[..., Any]) -> Callable[..., str]:
        @functools.wraps(draw)
        def run(*args: Any, **kw: Any) -> str:
            with matplotlib.rc_context(RC):
                fig = draw(*args, **kw)
                return _svg(fig, label)
        return run
    return wrap


def _new(width: float, height: float, rows: int = 1, cols: int = 1, **kw: Any) -> tuple[Any, Any]:
    fig = Figure(figsize=(width, height), layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False, **kw)
    return fig, axes


def _shade(ax: Any, phases: list[Any], t0: float, t1: float) -> None:
    for p in phases:
        if p.stop_s < t0 or p.start_s > t1 or p.phase == "rest":
            continue
        ax.axvspan(max(p.start_s, t0), min(p.stop_s, t1), color=PHASE_FILL.get(p.phase, "#EEE"),
                   lw=0, zorder=0)


def _phase_legend(fig: Any, phases: list[Any]) -> None:
    kinds = [k for k in ("lift", "hold", "lower") if any(p.phase == k for p in phases)]
    if not kinds:
        return
    handles = [Patch(facecolor=PHASE_FILL[k], edgecolor="#BBBBBB", lw=0.4, label=k)
               for k in kinds] + [Patch(facecolor="white", edgecolor="#BBBBBB", lw=0.4,
                                        label="rest")]
    fig.legend(handles=handles, loc="outside lower center", ncols=len(handles),
               title=None, handlelength=1.2, columnspacing=1.0)


def _above(ax: Any, ncols: int) -> None:
    """The legend in a row above the axes, clear of the curves."""
    ax.legend(loc="lower left", bbox_to_anchor=(0.0, 1.0), ncols=ncols, borderaxespad=0.15,
              columnspacing=1.2)


def _plot(ax: Any, t: np.ndarray, y: np.ndarray, **kw: Any) -> None:
    ax.plot(*envelope(t, y), **kw)


@figure("Tracking: reference, measured and re-simulated angle, with the error below")
def tracking(tr: Any, phases: list[Any]) -> Any:
    s = tr.series
    t = s.shown.t_s
    fig, ax = _new(PAGE_IN, 3.4, 2, 1, sharex=True, gridspec_kw={"height_ratios": [2, 1.2]})
    top, err = ax[0, 0], ax[1, 0]
    for x in (top, err):
        _shade(x, phases, t[0], t[-1])
    if s.reference_deg is not None:
        _plot(top, t, s.reference_deg, color=COLOURS["reference"], lw=2.6,
              label="reference", solid_capstyle="butt")
    _plot(top, t, s.measured_deg, color=COLOURS["measured"], lw=0.9, label="measured")
    if s.closed_loop_deg is not None:
        _plot(top, t, s.closed_loop_deg, color=COLOURS["simulated"], lw=0.9,
              ls=(0, (4, 2)), label=f"re-simulated ({tr.controller})")
    top.set_ylabel("angle [°]")
    _above(top, 3)
    if s.reference_deg is not None:
        _plot(err, t, s.measured_deg - s.reference_deg, color=COLOURS["measured"],
              lw=0.8, label="measured − reference")
    if s.closed_loop_deg is not None:
        _plot(err, t, s.closed_loop_deg - s.measured_deg, color=COLOURS["simulated"],
              lw=0.8, label="re-simulated − measured")
    err.axhline(0.0, color="#999999", lw=0.5)
    err.set_ylabel("error [°]")
    err.set_xlabel("time [s]")
    _above(err, 2)
    top.set_xlim(t[0], t[-1])
    _phase_legend(fig, phases)
    return fig


@figure("Open-loop re-simulation at nominal and at identified parameters")
def open_loop(tr: Any, phases: list[Any]) -> Any:
    s = tr.series
    # One cycle is enough to see the model's drift: at most 12 s.
    k = len(s.shown.t_s)
    if s.shown.session_ticks > 1:
        k = min(k, int(round(12.0 / max(s.shown.tick_s, 1e-9))))
    t = s.shown.t_s[:k]
    fig, ax = _new(PAGE_IN, 2.3, 1, 2, sharey=True)
    for x, sim, fit, title, colour in (
            (ax[0, 0], s.open_nominal_deg, tr.open_loop_nominal, "nominal parameters",
             COLOURS["simulated"]),
            (ax[0, 1], s.open_identified_deg, tr.open_loop_identified, "identified parameters",
             COLOURS["identified"])):
        _shade(x, phases, t[0], t[-1])
        _plot(x, t, s.measured_deg[:k], color=COLOURS["measured"], lw=0.9, label="measured")
        if sim is not None:
            _plot(x, t, sim[:k], color=colour, lw=0.9, ls=(0, (4, 2)),
                  label=f"{title}: fit {fit['angle_fit_percent']:.1f} %")
        else:
            x.text(0.5, 0.5, f"{title}: not available", transform=x.transAxes, ha="center")
        x.set_xlabel("time [s]")
        x.set_xlim(t[0], t[-1])
        _above(x, 1)
    ax[0, 0].set_ylabel("angle [°]")
    return fig


@figure("Commands and muscle pressures, commanded against measured")
def control(c: Any, phases: list[Any]) -> Any:
    t = c.shown.t_s
    rows = [k for k in ("force", "torque", "pressure")
            if (k != "pressure" or c.p_measured) and (k == "pressure" or c.u)]
    fig, ax = _new(PAGE_IN, 1.35 * len(rows) + 0.5, len(rows), 1, sharex=True)
    axes = dict(zip(rows, ax[:, 0]))
    for x in axes.values():
        _shade(x, phases, t[0], t[-1])
    if "force" in axes:
        for name, act, lab in (("u1_N", "muscle1", "u1 (muscle 1)"),
                              ("u2_N", "muscle2", "u2 (muscle 2)")):
            _plot(axes["force"], t, c.u[name], color=COLOURS[act], lw=0.8, label=lab)
        axes["force"].set_ylabel("force [N]")
        _above(axes["force"], 2)
        _plot(axes["torque"], t, c.u["u3_Nm"], color=COLOURS["motor"], lw=0.8,
              label="u3 (motor)")
        axes["torque"].set_ylabel("torque [N·m]")
        _above(axes["torque"], 1)
    if "pressure" in axes:
        x = axes["pressure"]
        for i, act in ((1, "muscle1"), (2, "muscle2")):
            k = f"p{i}_bar"
            if k in c.p_commanded:
                _plot(x, t, c.p_commanded[k], color=COLOURS[act], lw=0.8, ls=(0, (3, 1.5)),
                      label=f"p{i} commanded")
            _plot(x, t, c.p_measured[k], color=COLOURS[act], lw=0.9, label=f"p{i} measured")
        x.set_ylabel("pressure [bar]")
        _above(x, 4)
    ax[-1, 0].set_xlabel("time [s]")
    ax[0, 0].set_xlim(t[0], t[-1])
    _phase_legend(fig, phases)
    return fig


@figure("The user's torque on the joystick against the actuators' torque on the joint")
def human(h: Any, phases: list[Any]) -> Any:
    t = h.shown.t_s
    fig, ax = _new(PAGE_IN, 2.0)
    x = ax[0, 0]
    _shade(x, phases, t[0], t[-1])
    _plot(x, t, h.human_Nm, color=COLOURS["measured"], lw=0.9, label="user (joystick)")
    _plot(x, t, h.joint_Nm, color=COLOURS["identified"], lw=0.9,
          label="joint (muscles + motor)")
    x.set_ylabel("torque [N·m]")
    x.set_xlabel("time [s]")
    x.set_xlim(t[0], t[-1])
    _above(x, 2)
    return fig


@figure("Battery power and air flow of each phase, per second of the phase")
def energy_phases(e: Any) -> Any:
    fig, ax = _new(PAGE_IN, 2.2, 1, 2)
    names = [f"{p.phase}\n({p.duration_s:.0f} s)" for p in e.phases]
    x = np.arange(len(names))
    bottom = np.zeros(len(names))
    for key, lab in (("motor", "motor"), ("valves", "valves"), ("electronics", "board")):
        v = np.array([p.per_s(p.battery_J[key]) for p in e.phases])
        ax[0, 0].bar(x, v, bottom=bottom, color=COLOURS[key], label=lab, width=0.6)
        bottom += v
    ax[0, 0].set_ylabel("battery power [W]")
    ax[0, 0].legend(loc="upper left", ncols=3, bbox_to_anchor=(0, 1.16))
    bottom = np.zeros(len(names))
    for key, lab in (("muscle1", "muscle 1"), ("muscle2", "muscle 2")):
        v = np.array([60.0 * p.per_s(p.air_NL[key]) for p in e.phases])
        ax[0, 1].bar(x, v, bottom=bottom, color=COLOURS[key], label=lab, width=0.6)
        bottom += v
    ax[0, 1].set_ylabel("air flow [NL/min]")
    ax[0, 1].legend(loc="upper left", ncols=2, bbox_to_anchor=(0, 1.16))
    for a in ax[0]:
        a.set_xticks(x, names)
        a.grid(axis="x", visible=False)
    return fig


#: Up to this many cycles are drawn as bars; more as stacked areas (one artist each).
BAR_CYCLES = 40


def _stack(ax: Any, idx: np.ndarray, parts: list[tuple[str, str, np.ndarray]]) -> None:
    bottom = np.zeros(len(idx))
    for key, lab, v in parts:
        if len(idx) <= BAR_CYCLES:
            ax.bar(idx, v, bottom=bottom, color=COLOURS[key], label=lab, width=0.7)
        else:
            ax.fill_between(idx, bottom, bottom + v, step="mid", color=COLOURS[key], label=lab,
                            lw=0)
        bottom = bottom + v


@figure("Battery energy and air of each task cycle")
def energy_cycles(e: Any) -> Any:
    cyc = e.cycles
    fig, ax = _new(PAGE_IN, 2.0, 1, 2, sharex=True)
    idx = np.array([c["index"] for c in cyc])
    complete = np.array([c["complete"] for c in cyc])
    _stack(ax[0, 0], idx, [(k, lab, np.array([c[k]["electrical_J"] for c in cyc]))
                           for k, lab in (("motor", "motor"), ("valves", "valves"),
                                          ("electronics", "board"))])
    _stack(ax[0, 1], idx, [(k, lab, np.array([c[k]["air_NL"] for c in cyc]))
                           for k, lab in (("muscle1", "muscle 1"), ("muscle2", "muscle 2"))])
    for x in ax[0]:
        for i in idx[~complete]:
            x.axvspan(i - 0.45, i + 0.45, color="#F2F2F2", lw=0, zorder=0)
        x.set_xlabel("cycle")
        x.grid(axis="x", visible=False)
        if len(idx) <= 12:
            x.set_xticks(idx)
    ax[0, 0].set_ylabel("battery energy [J]")
    ax[0, 1].set_ylabel("air [NL]")
    ax[0, 0].legend(loc="upper left", ncols=3, bbox_to_anchor=(0, 1.16))
    ax[0, 1].legend(loc="upper left", ncols=2, bbox_to_anchor=(0, 1.16))
    return fig


@figure("Battery and air left from the session's end, at its duty, to the predicted end")
def depletion(au: Any, session_s: float) -> Any:
    """From now (the session's end): the charge above the cut-off and the air above the
    minimum supply, falling to empty at the time left's P50 (P10-P90 shaded); a log
    without that state: a full pack and full tanks at the session's mean draw."""
    fig, ax = _new(COLUMN_IN, 2.4)
    x = ax[0, 0]
    rem = getattr(au, "remaining", None)
    lives: dict[str, tuple[float, float, float] | None] = {}
    start = {"battery": 100.0, "air": 100.0}
    if rem is not None:
        for key in ("battery", "air"):
            p = rem.get(f"{key}_h")
            lives[key] = None if p is None else (p["p10"], p["p50"], p["p90"])
        soc = (rem.get("state_of_charge") or {}).get("end")
        if soc is not None:
            start["battery"] = 100.0 * soc["value"]
        s = au.assumptions
        full = s["tank_start_pressure_bar"] - rem["min_supply_bar"]
        if full > 0:
            start["air"] = float(np.clip(100.0 * (rem["tank_pressure_bar"] - rem["min_supply_bar"])
                                         / full, 0.0, 100.0))
        end_h = rem["operating_h"]["p50"]
    else:
        lives = {"battery": (au.battery_h,) * 3,
                 "air": None if au.air_h is None else (au.air_h,) * 3}
        end_h = au.operating_h if math.isfinite(au.operating_h) else au.battery_h
    finite = [v[2] for v in lives.values() if v is not None and math.isfinite(v[2])]
    horizon = min(max(min([end_h] + finite) if math.isfinite(end_h) else max(finite or [1.0]),
                      1e-6) * 1.25, 1e6)
    minutes = horizon < 2.0
    scale = 60.0 if minutes else 1.0
    tt = np.linspace(0.0, horizon, 200)
    for key, life in lives.items():
        if life is None or not math.isfinite(life[1]) or life[1] <= 0:
            continue
        left = np.clip(start[key] * (1.0 - tt / life[1]), 0.0, 100.0)
        x.plot(tt * scale, left, color=COLOURS[key],
               label=f"{key}: empty at {_dur(life[1])}", lw=1.2)
        if life[0] != life[2] and math.isfinite(life[2]):
            x.axvspan(life[0] * scale, min(life[2], horizon) * scale, color=COLOURS[key],
                      alpha=0.12, lw=0)
    if math.isfinite(end_h):
        x.axvline(end_h * scale, color="#444444", lw=0.7, ls=(0, (3, 2)))
        x.text(end_h * scale, 103, f" end {_dur(end_h)}", ha="left", va="bottom", fontsize=8)
    if rem is None:
        x.axvspan(0, session_s / 3600.0 * scale, color="#E8E8E8", lw=0, zorder=0)
    x.set_ylim(0, 115)
    x.set_yticks([0, 25, 50, 75, 100])
    x.set_xlim(0, horizon * scale)
    x.set_xlabel(f"time from {'now' if rem is not None else 'a full charge'} "
                 f"[{'min' if minutes else 'h'}]")
    x.set_ylabel("left [%]")
    x.legend(loc="lower left")
    return fig


def _dur(h: float) -> str:
    return duration_text(h)


@figure("Identified parameters against nominal, with 3σ intervals")
def estimates(ident: Any) -> Any:
    rows = [r for r in ident.parameters if r.status == "estimated" and r.std is not None]
    fig, ax = _new(COLUMN_IN, 0.52 * len(rows) + 0.45, len(rows), 1)
    for x, r in zip(ax[:, 0], rows):
        colour = COLOURS["trend"] if r.beyond_3sigma else COLOURS["muscle1"]
        x.errorbar(r.value, 0, xerr=3.0 * r.std, fmt="o", ms=3.5, color=colour, capsize=2.5,
                   lw=1.0)
        if r.nominal is not None:
            x.axvline(r.nominal, color="#444444", lw=0.8, ls=(0, (3, 2)))
        lo = min(r.value - 3.5 * r.std, r.nominal if r.nominal is not None else r.value)
        hi = max(r.value + 3.5 * r.std, r.nominal if r.nominal is not None else r.value)
        pad = 0.08 * (hi - lo or abs(r.value) or 1.0)
        x.set_xlim(lo - pad, hi + pad)
        x.set_yticks([])
        x.set_ylim(-1, 1)
        x.spines["left"].set_visible(False)
        x.grid(axis="y", visible=False)
        x.xaxis.set_major_locator(_locator())
        x.set_title(f"{LABELS.get(r.name, r.name)} [{r.unit}]", loc="left", pad=2)
    return fig


def _locator() -> Any:
    return MaxNLocator(4)


@figure("Correlations of the identified parameters")
def correlations(ident: Any) -> Any:
    names = [LABELS.get(n, n) for n in ident.correlation_names]
    m = np.array(ident.correlation, dtype=float)
    k = len(names)
    fig, ax = _new(COLUMN_IN, 0.36 * k + 0.75)
    x = ax[0, 0]
    # aspect auto: a fixed aspect defeats the constrained layout, which then clips labels.
    im = x.imshow(m, cmap="RdBu_r", vmin=-1, vmax=1, aspect="auto")
    for i in range(k):
        for j in range(k):
            x.text(j, i, f"{m[i, j]:.2f}", ha="center", va="center", fontsize=8,
                   color="white" if abs(m[i, j]) > 0.6 else "black")
    x.set_xticks(range(k), [str(i + 1) for i in range(k)])
    x.set_yticks(range(k), [f"{n} ({i + 1})" for i, n in enumerate(names)])
    x.grid(False)
    del im
    return fig


@figure("Autocorrelation of the identification residuals")
def whiteness(ident: Any) -> Any:
    ws = ident.whiteness
    fig, ax = _new(COLUMN_IN, 2.1)
    x = ax[0, 0]
    colours = [COLOURS["muscle1"], COLOURS["muscle2"], COLOURS["motor"]]
    for i, w in enumerate(ws):
        rho = w.get("autocorrelation")
        off = (i - (len(ws) - 1) / 2) * 0.18
        verdict = "white" if w["white"] else "not white"
        lab = f"{w['key']}: p = {sig(w['ljung_box_p'], 2)}, {verdict}"
        if rho:
            lags = np.arange(1, len(rho) + 1) + off
            x.vlines(lags, 0, rho, color=colours[i % 3], lw=1.2)
            x.plot(lags, rho, "o", ms=2.5, color=colours[i % 3], label=lab)
        else:
            x.plot([1 + off], [w["max_abs_autocorrelation"]], "o", color=colours[i % 3], label=lab)
    if ws:
        b = max(w["bound_99"] for w in ws)
        x.axhspan(-b, b, color="#EEEEEE", lw=0, zorder=0)
    x.axhline(0, color="#444444", lw=0.5)
    x.set_xlabel("lag [samples]")
    x.set_ylabel("autocorrelation [–]")
    x.legend(loc="upper right")
    return fig


@figure("Planned task: operating time under each controller, P10–P90")
def plan(pl: Any) -> Any:
    fig, ax = _new(COLUMN_IN, 0.45 * len(pl.rows) + 0.8)
    x = ax[0, 0]
    y = np.arange(len(pl.rows))[::-1]
    for yi, r in zip(y, pl.rows):
        if not r.passes:  # its operating time is for a task it does not do: no bar
            x.text(0, yi, " fails the task", va="center", fontsize=8, color="#A00000")
            continue
        pc = r.percentiles.get("operating_h")
        x.barh(yi, r.operating_h, color=COLOURS["motor"], height=0.55)
        if pc:
            # the nominal run may fall outside its samples' P10–P90
            x.errorbar(r.operating_h, yi, xerr=[[max(r.operating_h - pc["p10"], 0.0)],
                                                [max(pc["p90"] - r.operating_h, 0.0)]],
                       fmt="none", color="#222222", capsize=2.5, lw=0.9)
    x.set_yticks(y, [r.controller for r in pl.rows])
    x.set_xlabel("operating time [h]")
    x.grid(axis="y", visible=False)
    return fig


def _date_ticks(ax: Any, rows: list[dict[str, Any]]) -> None:
    """Each session's name and date under its point while they fit (a few sessions, well
    apart); otherwise dates alone, no two closer than an eighth of the span."""
    days = [r["days"] for r in rows]
    span = (max(days) - min(days)) or 1.0
    gaps = np.diff(sorted(days))
    if len(rows) <= 4 and (len(gaps) == 0 or gaps.min() >= 0.3 * span):
        ticks = days
        labels = [f"{r['name']}\n{r['start_time_utc'][:10]}" for r in rows]
    else:
        ticks, labels = [], []
        for d, r in sorted(zip(days, rows), key=lambda dr: dr[0]):
            if not ticks or d - ticks[-1] >= span / 8:
                ticks.append(d)
                labels.append(r["start_time_utc"][:10])
    ax.set_xticks(ticks, labels)
    ax.set_xlim(min(days) - 0.08 * span, max(days) + 0.08 * span)


#: The marker of each device's sessions in the comparison across sessions.
DEVICE_MARKERS = ("o", "s", "D", "^", "v", "P")


def _device_series(x: Any, days: np.ndarray, y: np.ndarray, sd: np.ndarray | None,
                   colour: str, marker: str, tr: Any, label: str | None) -> None:
    """One device's estimates of a quantity over the days, and its trend line if any."""
    if sd is not None:
        x.errorbar(days, y, yerr=sd, fmt=marker, ms=3.5, color=colour, capsize=2.5, lw=1.0,
                   label=label)
    else:
        x.plot(days, y, marker, ms=3.5, color=colour, label=label)
    ok = np.isfinite(y)
    if tr is None or not ok.any():
        return
    xm = days[ok].mean()
    ym = np.average(y[ok], weights=None if sd is None else 1 / sd[ok] ** 2)
    xx = np.array([days.min(), days.max()])
    x.plot(xx, ym + tr.slope_per_day * (xx - xm), color=COLOURS["trend"], lw=0.9,
           ls="-" if tr.significant else (0, (3, 2)))


@figure("Across sessions: device parameters and air use, in time order, with trends")
def across(ac: Any) -> Any:
    """Each quantity per session over the days, with each device's trend line (one
    marker a device when the sessions are of more than one)."""
    rows = ac.sessions
    keys = list(dict.fromkeys(t.quantity for t in ac.trends))
    if not keys:
        keys = [k for k in ("air_NL_per_cycle", "air_NL_per_min")
                if any(r.get(k) is not None for r in rows)]
    devices = list(dict.fromkeys(r.get("device_id") for r in rows))
    trend = {(t.quantity, t.device): t for t in ac.trends}
    ncol = 2
    nrow = max(1, math.ceil(len(keys) / ncol))
    fig, ax = _new(PAGE_IN, 1.95 * nrow + 0.2, nrow, ncol, sharex=True)
    days = np.array([r["days"] for r in rows])
    for i, k in enumerate(keys):
        x = ax[i // ncol, i % ncol]
        if k in ("air_NL_per_cycle", "air_NL_per_min", "leak_NL_per_min"):
            y = np.array([r.get(k) if r.get(k) is not None else np.nan for r in rows], float)
            sd = None
        else:
            y = np.array([r["parameters"].get(k, {}).get("value", np.nan) for r in rows], float)
            sd = np.array([r["parameters"].get(k, {}).get("std") or np.nan for r in rows], float)
        colour = COLOURS["air"] if "NL" in k else COLOURS["measured"]
        for j, dev in enumerate(devices):
            mine = np.array([r.get("device_id") == dev for r in rows])
            _device_series(x, days[mine], y[mine], None if sd is None else sd[mine], colour,
                           DEVICE_MARKERS[j % len(DEVICE_MARKERS)], trend.get((k, dev)),
                           str(dev) if len(devices) > 1 and i == 0 else None)
        tr = trend.get((k, devices[0])) if len(devices) == 1 else None
        unit = next((t.unit for (q, _), t in trend.items() if q == k),
                    "NL" if k.endswith("cycle") else "NL/min")
        if tr is not None:
            x.set_title(f"{LABELS.get(k, k)}\n{_num(tr.slope_per_day, tr.slope_std_per_day)} "
                        f"{unit}/day, p = {sig(tr.p_value, 2)}"
                        + (" (significant)" if tr.significant else ""), loc="left")
        else:  # several devices: each one's slope is in the table
            x.set_title(LABELS.get(k, k), loc="left")
        x.set_ylabel(f"[{unit}]")
    if len(devices) > 1 and keys:
        ax[0, 0].legend(loc="best", fontsize=7, frameon=False)
    for j in range(len(keys), nrow * ncol):
        ax[j // ncol, j % ncol].set_visible(False)
    for j in range(ncol):
        col = [ax[r, j] for r in range(nrow) if ax[r, j].get_visible()]
        if col:
            _date_ticks(col[-1], rows)
            col[-1].tick_params(axis="x", labelbottom=True)
    return fig


def _num(v: float, sd: float) -> str:
    a, b = value_std(v, sd, signed=True)
    return f"{a} ± {b}"


def strip_ids(svg: str, prefix: str) -> str:
    """Give the ids of one SVG a prefix, so several inline SVGs never share one."""
    return re.sub(r'(id="|url\(#|href="#)([^")]+)', lambda m: f"{m.group(1)}{prefix}{m.group(2)}",
                  svg)


@figure("Planned task: the longest operating time against the tracking error")
def plan_front(pl: Any) -> Any:
    """The search's front (the constraints but the error's met), the controllers, the
    optimized settings and the session's own law."""
    fig, ax = _new(COLUMN_IN, 2.4)
    x = ax[0, 0]
    front = pl.optimized["front"] if pl.optimized else []
    if front:
        e = [f["tracking_rms_deg"] for f in front]
        h = [f["operating_h"] for f in front]
        x.step(e, h, where="post", color="#555555", lw=1.0, label="best found at this error")
    for r in pl.rows:
        if r.passes:
            x.plot(r.tracking_rms_deg, r.operating_h, "o", ms=4, label=r.controller + (
                " (default)" if r.controller == "suboptimal" else ""))
    if getattr(pl, "own_law_h", None) is not None and getattr(pl, "own_law_rms_deg", None):
        x.plot(pl.own_law_rms_deg, pl.own_law_h, "s", ms=4, color="#444444",
               label=f"this session's law ({pl.own_law})")
    if pl.optimized:
        o = pl.optimized
        x.plot(o["tracking_rms_deg"], o["operating_h"]["p50"], "*", ms=9, color="#C00000",
               label="optimized")
    if pl.optimize:
        x.axvline(pl.optimize["max_error_deg"], color="#999999", ls="--", lw=0.8)
    x.set_xlabel("tracking RMS error [°]")
    x.set_ylabel("operating time [h]")
    x.legend(fontsize=7, loc="best")
    return fig
