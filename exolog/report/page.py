"""The report as one self-contained HTML page: summary first, inline SVG figures, tables.

The same page is what the PDF prints (:mod:`.pdf`): A4 pages, a footer with the
session and the page number, no figure or table row split across pages.
"""

from __future__ import annotations

import math
from typing import Any, Callable

import numpy as np

from .._version import __version__
from ..analysis.chatter import CHATTER_SHARE
from ..analysis.identify import UNITS
from ..analysis.tank import leak_text
from . import figures as F
from .data import PHASES, AcrossSessions, Report, SessionReport, duration_text, on_page
from .tables import esc, num, sig, table, value_std

CSS = """
@page { size: A4; margin: 14mm 15mm 17mm 15mm;
  @bottom-left { content: "FOOTER"; font: 8pt "DejaVu Sans", sans-serif; color: #555; }
  @bottom-right { content: "page " counter(page) " of " counter(pages);
                  font: 8pt "DejaVu Sans", sans-serif; color: #555; } }
html { -webkit-print-color-adjust: exact; print-color-adjust: exact; }
body { font: 9.5pt/1.4 "DejaVu Sans", "Liberation Sans", Arial, sans-serif; color: #1a1a1a;
       max-width: 180mm; margin: 1.5rem auto; padding: 0 1rem; overflow-wrap: break-word; }
.path { overflow-wrap: anywhere; }
td, th { overflow-wrap: normal; }
@media print { body { margin: 0; padding: 0; max-width: none; } }
h1 { font-size: 15pt; margin: 0 0 .2rem; }
h2 { font-size: 11.5pt; border-bottom: .6pt solid #999; margin: 1.1rem 0 .4rem;
     break-after: avoid; }
h3 { font-size: 10pt; margin: .8rem 0 .3rem; break-after: avoid; }
p { margin: .3rem 0; }
.meta { color: #555; font-size: 8.5pt; }
#summary { border: .8pt solid #777; padding: .3rem .8rem .5rem; margin: .6rem 0 1rem;
           break-inside: avoid; }
#summary h2 { border: 0; margin-top: .3rem; }
#summary ul { margin: 0; padding-left: 1.1rem; }
#summary li { margin: .15rem 0; }
#summary a { color: inherit; text-decoration: none; }
#summary a:hover { text-decoration: underline; }
li.warn::marker, li.bad::marker { color: #C05000; }
li.warn strong, li.bad strong { color: #A04000; }
figure { margin: .5rem 0 .8rem; break-inside: avoid; }
figcaption { font-size: 8.5pt; color: #333; margin-top: .15rem; }
svg.fig { display: block; max-width: 100%; height: auto; }
.row { display: flex; gap: 0; justify-content: space-between; align-items: flex-start;
       break-inside: avoid; }
.row figure { flex: 0 1 auto; }
table { border-collapse: collapse; margin: .3rem 0 .6rem; font-size: 8.5pt; }
caption { text-align: left; font-size: 8.5pt; color: #333; caption-side: top;
          padding-bottom: .15rem; }
th, td { padding: 1.5pt 6pt; border-bottom: .5pt solid #DDD; text-align: right;
         vertical-align: top; }
th { border-bottom: .8pt solid #888; font-weight: 600; }
th:first-child, td:first-child { text-align: left; }
td.text, th.text { text-align: left; }
tr { break-inside: avoid; }
table { break-inside: avoid; }
.kv th { text-align: left; font-weight: normal; color: #444; border-bottom: .5pt solid #EEE; }
.kv td { text-align: left; border-bottom: .5pt solid #EEE; }
.na { color: #8A1C00; }
.flag { color: #A04000; font-weight: 600; }
.fail { color: #A00000; font-weight: 600; }
.note { font-size: 8.5pt; color: #444; }
ol.note { break-inside: avoid; }  /* a table's notes on one page, never one line alone */
.session + .session, .many .session { break-before: page; }
ul.warnings li { margin: .15rem 0; }
"""


class Figures:
    """Numbers the page's figures in order."""

    def __init__(self) -> None:
        self.n = 0

    def __call__(self, svg: str, caption: str) -> str:
        self.n += 1
        return (f'<figure>{F.strip_ids(svg, f"f{self.n}-")}<figcaption><b>Fig. {self.n}.</b> '
                f"{esc(caption)}</figcaption></figure>")


def _kv(rows: list[tuple[str, str]]) -> str:
    return '<table class="kv">' + "".join(f"<tr><th>{esc(k)}</th><td>{v}</td></tr>"
                                           for k, v in rows) + "</table>"


def _na(reason: str) -> str:
    return f'<p class="na">Not available: {esc(reason)}</p>'


class SessionPage:
    """The sections of one session, as HTML."""

    def __init__(self, r: SessionReport, i: int, fig: Figures, prefix: str) -> None:
        self.r, self.i, self.fig, self.prefix = r, i, fig, prefix

    def key(self, *path: Any) -> str:
        return ".".join(["sessions", str(self.i), *map(str, path)])

    def anchor(self, name: str) -> str:
        return f"{self.prefix}{name}"

    def head(self, name: str, title: str) -> str:
        return f'<h2 id="{self.anchor(name)}">{esc(title)}</h2>'

    def phases(self) -> list[Any]:
        e = self.r.sections.get("energy")
        return e.phase_spans if e is not None and e.available else []

    # -- sections ----------------------------------------------------------------
    def session(self) -> str:
        f = self.r.facts
        q = f.data_quality
        rows = [("file", esc(f.path)), ("start (UTC)", esc(f.start_time_utc.replace("T", " "))),
                ("device", esc(f.device_id or "–")), ("controller", esc(f.controller or "–")),
                ("load", f"{num(self.key('session', 'load_kg'), sig(f.load_kg, 3))} kg"
                 if f.load_kg is not None else "–"),
                ("duration", f"{num(self.key('session', 'duration_s'), f'{f.duration_s:.1f}')} s "
                 f"({duration_text(f.duration_s / 3600)})"),
                ("data quality", ('' if f.clean else '<span class="flag">') + esc(f.verdict)
                 + ('' if f.clean else '</span>')),
                ("gaps, NaN, saturated, out of range",
                 f"{q['gap_slots']} slots, {q['nan_samples']}, {q['saturated_samples']}, "
                 f"{q['out_of_range_samples']} samples")]
        return self.head("session", "Session and data quality") + _kv(rows)

    def tracking(self) -> str:
        t = self.r.sections["tracking"]
        out = [self.head("tracking", "Tracking")]
        if not t.available:
            return out[0] + _na(t.reason)
        ph = self.phases()
        note = t.series.shown.note()
        out.append(self.fig(F.tracking(t, ph), "Reference (wide grey), measured (black) and "
                            f"the closed-loop re-simulation through {t.controller} (dashed); "
                            "below, the errors. Shaded: lift, hold, lower."
                            + (f" {note}." if note else "")))
        if t.open_loop_nominal is not None:
            out.append(self.fig(F.open_loop(t, ph),
                                "The model driven by the recorded pressures and motor command, "
                                f"restarted from the measured state every {t.segment_s:g} s, at "
                                "nominal (left) and identified (right) parameters."))
        rows = []
        if t.tracking_rmse_deg is not None:
            rows.append(["measured − reference", num(self.key("tracking", "tracking_rmse_deg"),
                                                     f"{t.tracking_rmse_deg:.3f}"),
                         f"{t.tracking_max_error_deg:.3f}", "–"])
        if t.closed_loop is not None:
            c = t.closed_loop
            rows.append([f"closed-loop re-simulation ({esc(t.controller)})",
                         f"{c['angle_rmse_deg']:.3f}", f"{c['angle_max_error_deg']:.3f}",
                         num(self.key("tracking", "angle_fit_percent"),
                             f"{c['angle_fit_percent']:.1f}")])
        for lab, d, k in (("open loop, nominal parameters", t.open_loop_nominal, "nominal"),
                          ("open loop, identified parameters", t.open_loop_identified,
                           "identified")):
            if d is not None:
                rows.append([lab, f"{d['angle_rmse_deg']:.3f}", f"{d['angle_max_error_deg']:.3f}",
                             num(self.key("tracking", "open_loop", k, "angle_fit_percent"),
                                 f"{d['angle_fit_percent']:.1f}")])
        out.append(table(["angle", "RMS error [°]", "largest error [°]", "fit [%]"], rows,
                         raw=True))
        if t.control_effort_recorded is not None:
            sim = t.control_effort_simulated
            out.append(f'<p class="note">Control effort ts·Σ uᵀu (the paper\'s measure): '
                       f"recorded {sig(t.control_effort_recorded, 3)}"
                       + (f", re-simulated {sig(sim, 3)}" if sim is not None else "") + ".</p>")
        for k, why in t.not_done.items():
            out.append(f'<p class="na">{esc(k)} not done: {esc(why)}</p>')
        return "".join(out)

    def control(self) -> str:
        c = self.r.sections["control"]
        out = [self.head("control", "Commands and pressures")]
        if not c.available:
            return out[0] + _na(c.reason)
        out.append(self.fig(F.control(c, self.phases()),
                            "Force commands of the muscles, the motor's torque command, and each "
                            "muscle's pressure: commanded (u/k, dashed) and measured (solid)."))
        rows = []
        if c.motor_torque_rms_Nm is not None:
            rows.append(("motor torque command, RMS / largest",
                         f"{num(self.key('control', 'motor_torque_rms_Nm'), f'{c.motor_torque_rms_Nm:.2f}')}"
                         f" / {c.motor_torque_max_Nm:.2f} N·m"))
        if c.highest_pressure_bar is not None:
            rows.append(("highest muscle pressure (the one the air supply must exceed)",
                         f"{num(self.key('control', 'highest_pressure_bar'), f'{c.highest_pressure_bar:.2f}')} bar"))
        for i, e in enumerate(c.pressure_error_rms_bar, start=1):
            if e is not None:
                rows.append((f"muscle {i}: measured − commanded pressure, RMS", f"{e:.3f} bar"))
        return "".join(out) + _kv(rows)

    def human(self) -> str:
        h = self.r.sections["human"]
        out = [self.head("human", "The user's torque and the joint's")]
        if not h.available:
            return out[0] + _na(h.reason)
        out.append(self.fig(F.human(h, self.phases()),
                            "Torque the user applies on the joystick (eq. 1 of the paper) and the "
                            "torque the muscles and motor put on the joint."))
        out.append(_kv([
            ("largest user torque", f"{h.human_torque_max_Nm:.2f} N·m"),
            ("largest joint torque", f"{h.joint_torque_max_Nm:.2f} N·m"),
            ("amplification", f"{num(self.key('human', 'amplification'), f'{h.amplification:.1f}')}×")]))
        return "".join(out)

    def identification(self) -> str:
        d = self.r.sections["identification"]
        out = [self.head("identification", "Identified parameters")]
        if not d.available:
            return out[0] + _na(d.reason)
        rows = []
        notes: list[str] = []
        for p in d.parameters:
            name = F.LABELS.get(p.name, p.name)
            nominal = sig(p.nominal, 4) if p.nominal is not None else "–"
            if p.status == "estimated":
                v, s = value_std(p.value, p.std)
                lo, _ = value_std(p.value - 3 * p.std, p.std) if p.std else ("", "")
                hi, _ = value_std(p.value + 3 * p.std, p.std) if p.std else ("", "")

                chtxt = "–" if p.nominal is None else p.change_text()
                if p.beyond_3sigma:
                    chtxt = f'<span class="flag">{chtxt}</span>'
                vtxt = num(self.key("identification", "parameters", p.name, "value"), v)
                rows.append([esc(name), esc(p.unit), vtxt, esc(s),
                             f"[{lo}, {hi}]" if lo else "", nominal, chtxt])
            else:
                notes.append(f"{name}: {p.status}" + (f" ({p.reason})" if p.reason else ""))
                rows.append([esc(name), esc(p.unit), sig(p.value, 4), "", "", nominal,
                             f'<span class="note">{esc(p.status)} ({len(notes)})</span>'])
        out.append(table(["parameter", "unit", "value", "std", "3σ interval", "nominal",
                          "change"], rows, raw=True,
                         caption=f"Method {d.method}, values from {d.reported_from}; the std "
                         "is a block jackknife's; change is from nominal, flagged where the "
                         "nominal lies outside the 3σ interval."))
        if notes:
            out.append('<ol class="note">' + "".join(f"<li>{esc(n)}</li>" for n in notes)
                       + "</ol>")
        figs = [F.estimates(d)] if any(p.status == "estimated" for p in d.parameters) else []
        if d.correlation_names:
            figs.append(F.correlations(d))
        if figs:
            capt = ["Each estimate with its 3σ interval; dashed: the nominal value (orange: "
                    "outside the interval).",
                    "Correlations of the estimates: near ±1 the data hardly tell two apart."]
            out.append('<div class="row">' + "".join(self.fig(s, c) for s, c in zip(figs, capt))
                       + "</div>")
        parts = []
        if d.whiteness:
            # the lags drawn are the ones the whiteness test used (fewer on short logs)
            n_lags = max(int(w["lags"]) for w in d.whiteness)
            lags = f"lags 1–{n_lags}; " if n_lags > 1 else ""
            parts.append(self.fig(F.whiteness(d), "Autocorrelation of the validation residuals, "
                                  f"{lags}grey band: 99 % bound of white noise. White only "
                                  "when the Ljung–Box p ≥ 0.05."))
        fits = [[esc(k.replace("_", " ")), f"{v:.1f}"] for k, v in d.fit_percent.items()]
        wrows = [[esc(w["key"]), sig(w["ljung_box_p"], 2),
                  "white" if w["white"] else '<span class="flag">not white</span>']
                 for w in d.whiteness]
        side = table(["fit (held-out last 30 %)", "[%]"], fits, raw=True)
        side += table(["residual", "Ljung–Box p", "verdict"], wrows, raw=True)
        side += f'<p class="note">condition number {sig(d.condition_number, 3)}</p>'
        out.append('<div class="row">' + "".join(parts) + f"<div>{side}</div></div>")
        return "".join(out)

    def energy(self) -> str:
        e = self.r.sections["energy"]
        out = [self.head("energy", "Energy and air")]
        if not e.available:
            return out[0] + _na(e.reason)
        out.append(_kv([
            ("battery", f"{num(self.key('energy', 'battery_J'), sig(e.battery_J, 3))} J "
                        f"({num(self.key('energy', 'battery_W'), f'{e.battery_W:.2f}')} W mean)"),
            ("air, both muscles", f"{num(self.key('energy', 'air_NL'), sig(e.air_NL, 3))} NL "
                                  f"({num(self.key('energy', 'air_NL_per_min'), sig(e.air_NL_per_min, 3))} NL/min mean)")]))
        if e.phases:
            out.append(self.fig(F.energy_phases(e),
                                "Per second of each phase: battery power by consumer and air flow "
                                "by muscle (NL: litres at 1.013 bar, 20 °C)."))
            rows = []
            for p in e.phases:
                bat = sum(p.battery_J.values())
                air = sum(p.air_NL.values())
                rows.append([p.phase, str(p.count), f"{p.duration_s:.1f}",
                             f"{p.per_s(p.battery_J['motor']):.2f}",
                             f"{p.per_s(p.battery_J['valves']) + p.per_s(p.battery_J['electronics']):.2f}",
                             f"{p.per_s(bat):.2f}", sig(60 * p.per_s(air), 3),
                             sig(air, 3)])
            out.append(table(["phase", "count", "time [s]", "motor [W]", "valves + board [W]",
                              "battery [W]", "air [NL/min]", "air [NL]"], rows))
            rest = next((p for p in e.phases if p.phase == "rest"), None)
            hold = next((p for p in e.phases if p.phase == "hold"), None)
            if rest and hold and hold.duration_s > 0 and rest.duration_s > 0:
                r_air = sum(rest.air_NL.values()) / rest.duration_s
                h_air = sum(hold.air_NL.values()) / hold.duration_s
                if h_air > 0 and r_air > 1.5 * h_air:
                    out.append(f'<p class="note">At rest the muscles draw {r_air / h_air:.1f}× '
                               "the air per second they draw at hold, though the arm is still: "
                               "see command chatter below.</p>")
        if e.cycles:
            out.append(self.fig(F.energy_cycles(e), "Battery energy and air of each task cycle "
                                "(a lift after a rest to the next); grey: incomplete."))
            out.append(self._cycle_table(e))
        tc = e.tank_check
        if tc:
            out.append(_kv([("tank check", f"the tank pressure fell {tc['start_bar']:.2f} → "
                             f"{tc['end_bar']:.2f} bar: {sig(tc['tank_NL'], 3)} NL drawn; "
                             f"the muscles' estimate {sig(tc['muscles_NL'], 3)} NL "
                             f"({tc['difference_percent']:+.0f} %)" + (
                                 "" if tc.get("implied_volume_growth") is None else
                                 f"; the drop implies the muscles' volume grows "
                                 f"{tc['implied_volume_growth']:.2f}× from rest to full "
                                 "contraction"))]))
        return "".join(out)

    def _cycle_table(self, e: Any) -> str:
        cyc = e.cycles
        head = ["cycle", "start [s]", "time [s]", "battery [J]", "motor [J]", "air M1 [NL]",
                "air M2 [NL]", "complete"]

        def row(c: dict[str, Any]) -> list[str]:
            return [str(c["index"]), f"{c['start_s']:.1f}", f"{c['end_s'] - c['start_s']:.2f}",
                    f"{c['battery_J']:.1f}", f"{c['motor']['electrical_J']:.2f}",
                    f"{c['muscle1']['air_NL']:.3f}", f"{c['muscle2']['air_NL']:.3f}",
                    "yes" if c["complete"] else "no"]

        if len(cyc) <= 24:
            return table(head, [row(c) for c in cyc], caption="Each task cycle.")
        done = [c for c in cyc if c["complete"]] or cyc
        stat = []
        for lab, fn in (("mean", np.mean), ("std", np.std), ("min", np.min), ("max", np.max)):
            vals = [fn([c["end_s"] - c["start_s"] for c in done]),
                    fn([c["battery_J"] for c in done]),
                    fn([c["motor"]["electrical_J"] for c in done]),
                    fn([c["muscle1"]["air_NL"] for c in done]),
                    fn([c["muscle2"]["air_NL"] for c in done])]
            stat.append([lab, "", f"{vals[0]:.2f}", f"{vals[1]:.1f}", f"{vals[2]:.2f}",
                         f"{vals[3]:.3f}", f"{vals[4]:.3f}", ""])
        return (table(head, stat, caption=f"{len(done)} complete cycles of {len(cyc)}: "
                      "statistics (every cycle is in report.json), then the first and last 5.")
                + table(head, [row(c) for c in cyc[:5] + cyc[-5:]]))

    def autonomy(self) -> str:
        a = self.r.sections["autonomy"]
        out = [self.head("autonomy", "Autonomy")]
        if not a.available:
            return out[0] + _na(a.reason)
        rem = a.remaining
        out_fig = self.fig(F.depletion(a, self.r.facts.duration_s),
                           "From the session's end: the charge above the cut-off and the air "
                           "above the lowest supply pressure, at the session's duty; shaded: "
                           "P10 to P90 of when each runs out." if rem is not None else
                           "Battery and usable air left at the session's mean draw; shaded "
                           "grey at the left: the session itself "
                           f"({duration_text(self.r.facts.duration_s / 3600.0)}).")
        s = a.assumptions
        op_min = a.operating_h * 60.0
        optext = (f"{num(self.key('autonomy', 'operating_min'), f'{op_min:.0f}', 1.0)} min"
                  if op_min < 60 else
                  f"{num(self.key('autonomy', 'operating_h'), f'{a.operating_h:.2f}')} h")
        rows = [["operating time", optext + f" ({a.operating_h:.2f} h)",
                 f"limited by the {esc(a.limiting)}"],
                ["battery", duration_text(a.battery_h), f"{a.battery_W:.2f} W mean draw"],
                ["air", duration_text(a.air_h), "–" if a.air_NL_per_min is None
                 else f"{a.air_NL_per_min:.2f} NL/min mean draw"],
                ["task cycles that fit",
                 num(self.key("autonomy", "cycles"), str(a.cycles)) if a.cycles is not None
                 else "–", f"{s['cycle_s']:.1f} s a cycle" if s.get("cycle_s") else ""]]
        if a.motor_rms_torque_Nm is not None:
            rows.insert(3, ["motor heat", duration_text(a.motor_heat_h),
                            f"RMS {a.motor_rms_torque_Nm:.2f} N·m over "
                            f"{s['motor_thermal_time_constant_s']:g} s, rating "
                            f"{s['motor_continuous_torque_Nm']:g} N·m"])
        tab = table(["", "time", "at"], rows, raw=True,
                    caption="On a full charge and full tanks, at the session's mean draw.")
        if rem is not None:
            tab = _time_left(rem) + tab
        assume = _kv([
            ("battery", f"{s['battery_capacity_Ah']:g} A·h at {s['battery_voltage_V']:g} V, "
                        f"{100 * s['battery_usable_fraction']:g} % usable = "
                        f"{s['battery_usable_J'] / 3600:.0f} Wh"),
            ("air", f"{s['tank_count']} × {s['tank_volume_L']:g} L from "
                    f"{s['tank_start_pressure_bar']:g} bar down to {s['min_supply_bar']:.2f} bar "
                    f"= {sig(s['air_usable_NL'], 3)} NL usable"),
            ("lowest supply pressure", esc(s["min_supply_source"])),
            ("consumption", esc(s["consumption"]) + f"; motor energy {esc(s['motor_source'])}"),
        ])
        out.append(f'<div class="row">{out_fig}<div>{tab}<h3>Assumptions</h3>{assume}</div>'
                   "</div>")
        return "".join(out)

    def chatter(self) -> str:
        c = self.r.sections.get("chatter")
        out = [self.head("chatter", "Command chatter while the reference is still")]
        if c is None:
            return ""
        if not c.available:
            return out[0] + _na(c.reason)
        rows = [[r.phase, r.signal, f"{r.range_low:.3g}–{r.range_high:.3g} {r.unit}",
                 f"{r.tick_rms:.3g} {r.unit}", f"{100 * r.share_of_range:.2f} %",
                 '<span class="flag">chatter</span>' if r.chatter else "steady"]
                for r in c.rows]
        out.append(table(["phase", "command", "range (1–99 %)", "RMS change a tick",
                          "of full scale", "verdict"], rows, raw=True,
                         caption="While the reference was still (at least 0.5 s at a time); "
                         "chatter is a tick-to-tick RMS change above "
                         f"{100 * CHATTER_SHARE:g} % of the actuator's full scale."))
        crow = [[k.phase, f"{k.still_s:.1f}",
                 num(self.key("chatter", "cost", k.phase, "air_NL"), sig(k.air_NL, 3)),
                 sig(k.air_NL_per_min, 3), f"{k.air_share_percent:.0f}",
                 sig(k.motor_extra_J, 3), sig(k.motor_extra_W, 2)] for k in c.costs]
        out.append(table(["phase", "still [s]", "air [NL]", "air [NL/min]",
                          "of the session's air [%]", "motor extra [J]", "motor extra [W]"],
                         crow, raw=True, caption="What the still stretches cost: a steady "
                         "command draws no air; the motor's extra is its draw over that of "
                         "its mean torque held steady."))
        if c.detected:
            out.append('<p class="flag">The commands oscillate while the arm should be still '
                       f"({', '.join(c.flagged_phases())}): a limit cycle of the controller, "
                       "worth a smaller gain or a dead band there.</p>")
        return "".join(out)

    def plan(self) -> str:
        pl = self.r.sections.get("plan")
        if pl is None:
            return ""
        out = [self.head("plan", "Planned task")]
        if not pl.available:
            return out[0] + _na(pl.reason)
        rows = []
        for r in pl.rows:
            pc = r.percentiles.get("operating_h")
            # hours to two decimals, unbroken: a 5-line "50 min – 1 h 11 min" is unreadable
            spread = (f'<span style="white-space:nowrap">{pc["p10"]:.2f}–{pc["p90"]:.2f}'
                      '&nbsp;h</span>') if pc else "–"
            mid = _unbroken(duration_text(pc["p50"])) if pc else "–"
            status = (f"{r.rank}" if r.passes
                      else f'<span class="fail">fails (&gt; {pl.tolerance_deg:g}°)</span>')
            ok = r.passes
            rows.append([esc(r.controller), f"{r.tracking_rms_deg:.2f}", f"{r.tracking_max_deg:.2f}",
                         sig(r.battery_J_per_cycle, 3), sig(r.air_NL_per_cycle, 3),
                         _unbroken(duration_text(r.operating_h)) if ok else "–",
                         mid if ok else "–",
                         spread if ok else "–", esc(r.limiting) if ok else "–",
                         str(r.cycles) if ok and r.cycles is not None else "–",
                         "–" if r.motor_rms_torque_Nm is None else f"{r.motor_rms_torque_Nm:.2f}",
                         esc(", ".join(k for k, v in r.chatter.items() if v == "chatter")
                             or "steady"), status])
        out.append(table(["controller", "RMS error [°]", "largest [°]", "battery a cycle [J]",
                          "air a cycle [NL]", "operating time", "P50", "P10 – P90",
                          "runs out", "cycles", "motor RMS [N·m]", "chatter", "rank"], rows,
                         raw=True,
                         caption=f"{pl.task}: each controller on the task; percentiles over "
                         f"{pl.samples} parameter draws from {pl.uncertainty_source}. A "
                         f"controller whose arm leaves the reference by more than "
                         f"{pl.tolerance_deg:g}° fails the task and is not ranked."))
        out.append(self.fig(F.plan(pl), "Operating time of the task under each controller; "
                            "bars P10–P90; grey: fails the task."))
        out.append(self._optimized(pl))
        return "".join(out)

    def _optimized(self, pl: Any) -> str:
        """The settings the search found, their gain over the session's law, the front."""
        o, info = pl.optimized, pl.optimize
        if not info:
            return ""
        if o is None:
            return f"<p>{esc(info.get('message', ''))}</p>"
        own = ""
        if pl.gain_over_own is not None:
            own = (f" That is {pl.gain_over_own:.2f} times the {duration_text(pl.own_law_h)} "
                   f"of the law this session ran ({esc(pl.own_law)}).")
        table_text = "\n".join(["[controller.suboptimal]",
                                 *(f"{k} = {v:g}" for k, v in o["settings"].items())])
        out = [f"<p>The suboptimal law's settings that make the task last longest with "
               f"tracking within {info['max_error_deg']:g}° RMS, the motor within its "
               f"rating and no chatter ({o['evaluated']} settings tried): "
               f"{duration_text(o['operating_h']['p50'])} (P50), limited by "
               f"{esc(o['limiting'])}, tracking {o['tracking_rms_deg']:.2f}° RMS; "
               f"{o['gain_over_default']:.2f} times the default law.{own} To use them, "
               f"paste into the task:</p><pre>{esc(table_text)}</pre>"]
        out.append(self.fig(F.plan_front(pl), "The longest operating time found at each "
                            "tracking error (the other constraints met), the controllers, "
                            "the optimized settings (star); dashed: the error allowed."))
        return "".join(out)

    def warnings(self) -> str:
        w = self.r.warnings
        out = [f'<h2 id="{self.anchor("warnings")}">Warnings</h2>']
        if not w:
            return ""
        path = self.r.path if isinstance(self.r, SessionReport) else None
        out.append('<ul class="warnings">'
                   + "".join(f"<li>{esc(on_page(x, path))}</li>" for x in w) + "</ul>")
        return "".join(out)

    def sections(self) -> str:
        parts: list[Callable[[], str]] = [self.session, self.tracking, self.control, self.human,
                                          self.identification, self.energy, self.autonomy,
                                          self.chatter, self.plan, self.warnings]
        return "".join(p() for p in parts)

    def summary_items(self) -> str:
        out = []
        for line in self.r.summary:
            href = "#" + self.prefix + line.href.lstrip("#")
            text = esc(line.text)
            if line.key == "operating_time":
                a = self.r.sections["autonomy"]
                text = text.replace(esc(duration_text(a.operating_h)),
                                    _summary_time(self.key("autonomy"), a.operating_h), 1)
            body = f'<a href="{href}">{text}</a>'
            if line.level != "info":
                body = f"<strong>{body}</strong>"
            out.append(f'<li class="{line.level}">{body}</li>')
        return "<ul>" + "".join(out) + "</ul>"


def _time_left(rem: dict[str, Any]) -> str:
    """The time left from the session's end: P50 with P10-P90, and the state it starts from."""
    def span(p: dict[str, float] | None) -> str:
        if p is None:
            return "–"
        return (f"{duration_text(p['p50'])} (P10–P90 {duration_text(p['p10'])} to "
                f"{duration_text(p['p90'])})")

    soc = rem.get("state_of_charge") or {}
    r0 = rem["battery_internal_resistance_ohm"]
    leak = rem["leak_NL_per_min"]
    rows = [["time left", span(rem["operating_h"]), f"limited by the {esc(rem['limiting'])}"],
            ["battery", span(rem["battery_h"]),
             (f"charge {100 * soc['end']['value']:.0f} ± {100 * soc['end']['std']:.0f} % "
              f"(start {100 * soc['start']['value']:.0f} %), R0 {r0['value']:.3f} ± "
              f"{r0['std']:.3f} Ω ({esc(r0['source'])})") if soc.get("end") else
             "a full pack: the log has no bus voltage"],
            ["air", span(rem.get("air_h")),
             f"tank {rem['tank_pressure_bar']:.2f} bar, "
             + esc(leak_text(leak["value"], leak["std"]))]]
    return table(["", "time", "from"], rows, raw=True,
                 caption="From the session's end, at its duty (its complete cycles repeated).")


def _summary_time(key: str, hours: float) -> str:
    """The operating time in the summary, tied to the JSON (minutes or hours)."""
    if not math.isfinite(hours):
        return "unlimited"
    if hours < 1.0:
        return f"{num(key + '.operating_min', f'{hours * 60:.0f}')} min"
    return f"{num(key + '.operating_h', f'{hours:.1f}')} h ({duration_text(hours)})"


def _across(ac: AcrossSessions, fig: Figures) -> str:
    rows = ac.sessions
    out = ['<section class="session" id="across"><h2>Across sessions</h2>',
           '<p class="note">In time order. Device parameters do not depend on the load (the '
           "forearm's own inertia is the identified inertia less the load's); the leak "
           "indicator is the tank's drop less the muscles' air, per minute.</p>"]
    head = ["session", "start (UTC)", "load [kg]", "time [min]", "cycles", "air per cycle [NL]",
            "air [NL/min]", "leak [NL/min]", "tracking RMS [°]"]

    def f(x: Any, d: int) -> str:
        return "–" if x is None else f"{x:.{d}f}"

    body = [[esc(r["name"]), esc(r["start_time_utc"][:16].replace("T", " ")), f(r["load_kg"], 1),
             f(r["duration_s"] / 60, 1), str(r.get("cycles", "–")),
             f(r.get("air_NL_per_cycle"), 3), f(r.get("air_NL_per_min"), 3),
             f(r.get("leak_NL_per_min"), 3), f(r.get("tracking_rmse_deg"), 2)] for r in rows]
    out.append(table(head, body, raw=True))
    names = [n for n in ("forearm_inertia_kgm2", "viscous_friction_Nms", "coulomb_friction_Nm",
                         "muscle1_gain_N_per_bar", "muscle2_gain_N_per_bar",
                         "pressure_time_constant_s")
             if any(n in r["parameters"] for r in rows)]
    if names:
        units = {**UNITS, "forearm_inertia_kgm2": "kg·m²"}
        prow = []
        for r in rows:
            cells = [esc(r["name"])]
            for n in names:
                p = r["parameters"].get(n)
                if p is None:
                    cells.append("–")
                else:
                    v, s = value_std(p["value"], p["std"])
                    cells.append(f"{v} ± {s}" if s else v)
            prow.append(cells)
        out.append(table(["session"] + [f"{F.LABELS.get(n, n)} [{units.get(n, '')}]"
                                        for n in names], prow, raw=True,
                         caption="Device parameters identified on each session, ± 1 std."))
    if ac.trends:
        many = len({t.device for t in ac.trends}) > 1
        trows = []
        for t in ac.trends:
            a, b = value_std(t.slope_per_day, t.slope_std_per_day, signed=True)
            trows.append(([esc(str(t.device))] if many else [])
                         + [esc(F.LABELS.get(t.quantity, t.quantity)), f"{a} ± {b}",
                            esc(t.unit + "/day"), f"{t.p_value:.2g}",
                            f"{t.p_value_adjusted:.2g}",
                            '<span class="flag">significant</span>' if t.significant
                            else "not significant", str(t.sessions)])
        out.append(table((["device"] if many else [])
                         + ["quantity", "slope", "unit", "p", "p (Holm)", "at 5 %", "sessions"],
                         trows, raw=True, caption="A straight line through each quantity over "
                         "the days"
                         + (", one for each device's sessions" if many else "")
                         + " (weighted by the stds where there are stds); the verdict is on p "
                         "adjusted by Holm's method over the quantities tested."))
    if len(rows) >= 2:
        several = len({r.get("device_id") for r in rows}) > 1
        out.append(fig(F.across(ac), "Each quantity per session (error bars ± 1 std), in time "
                       "order, with its trend line (solid: significant at 5 %; dashed: not)"
                       + ("; one marker and one line for each device" if several else "")
                       + "."))
    out.append("</section>")
    return "".join(out)


def footer_text(rep: Report) -> str:
    names = [r.facts.name for r in rep.sessions]
    if len(names) == 1:
        f = rep.sessions[0].facts
        txt = f"exolog report · {f.name} · {f.start_time_utc[:16].replace('T', ' ')} UTC"
    else:
        txt = f"exolog report · {len(names)} sessions: {', '.join(names)}"
        if len(txt) > 90:
            txt = txt[:88] + "…"
    return txt.replace("\\", "/").replace('"', "'")


def render_html(rep: Report) -> str:
    """The whole page."""
    fig = Figures()
    many = len(rep.sessions) > 1
    pages = [SessionPage(r, i, fig, f"s{i}-" if many else "") for i, r in enumerate(rep.sessions)]
    title = (rep.sessions[0].facts.name if not many
             else f"{len(rep.sessions)} sessions")
    css = CSS.replace("FOOTER", footer_text(rep))
    out = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
           '<meta name="viewport" content="width=device-width, initial-scale=1">',
           f"<title>exolog report: {esc(title)}</title><style>{css}</style></head>",
           '<body class="many">' if many else "<body>",
           f"<header><h1>Session report: {esc(title)}</h1>"]
    if not many:
        f = rep.sessions[0].facts
        out.append(f'<p class="meta">{esc(f.path)} · {esc(f.start_time_utc.replace("T", " "))} · '
                   f"device {esc(f.device_id or '–')} · controller {esc(f.controller or '–')} · "
                   f"{sig(f.load_kg, 3) if f.load_kg is not None else '–'} kg · "
                   f"exolog {__version__}, {esc(rep.created_utc.replace('T', ' '))}</p>")
    else:
        out.append(f'<p class="meta">{", ".join(esc(p.r.facts.name) for p in pages)} · '
                   f"exolog {__version__}, {esc(rep.created_utc.replace('T', ' '))}</p>")
    out.append("</header>")
    out.append('<section id="summary"><h2>Summary</h2>')
    if many:
        for p in pages:
            out.append(f'<h3><a href="#{p.prefix}session">{esc(p.r.facts.name)}</a> '
                       f'<span class="meta">{esc(p.r.facts.start_time_utc[:10])}</span></h3>')
            out.append(p.summary_items())
        sig_tr = [t for t in (rep.across.trends if rep.across else []) if t.significant]
        if rep.across is not None:
            txt = ("; ".join(f"{F.LABELS.get(t.quantity, t.quantity)} "
                             f"{value_std(t.slope_per_day, t.slope_std_per_day, True)[0]} "
                             f"{t.unit}/day" for t in sig_tr)
                   or "no quantity changes significantly over the sessions")
            out.append(f'<h3><a href="#across">Across sessions</a></h3><ul><li class='
                       f'"{"warn" if sig_tr else "info"}"><a href="#across">Trends: '
                       f"{esc(txt)}</a></li></ul>")
    else:
        out.append(pages[0].summary_items())
    out.append("</section>")
    for p in pages:
        out.append('<section class="session">'
                   + (f"<h1>{esc(p.r.facts.name)}</h1>" if many else "")
                   + p.sections() + "</section>")
    if many and rep.across is not None:
        out.append(_across(rep.across, fig))
    out.append("</body></html>")
    return "\n".join(out)


__all__ = ["render_html", "PHASES"]


def _unbroken(text: str) -> str:
    """``text`` with non-breaking spaces: a duration in a narrow column stays on one line."""
    return text.replace(" ", "&nbsp;")
