"""The text ``exolog energy`` prints.
"""

from __future__ import annotations

import math

from .session import EnergyReport, EnergyTotals

__all__ = ["format_energy"]


def _f(x: float | None, spec: str = ".2f") -> str:
    return "—" if x is None or not math.isfinite(x) else format(x, spec)


def _totals_row(label: str, t: EnergyTotals) -> str:
    return (f"{label:<16} {t.duration_s:8.1f} {t.air_NL[0]:8.3f} {t.air_NL[1]:8.3f} "
            f"{t.motor_electrical_J:9.2f} {t.valves_electrical_J:9.2f} "
            f"{t.electronics_electrical_J:9.2f} {t.battery_J:9.2f}")


def format_energy(r: EnergyReport) -> str:
    """The report ``exolog energy`` prints."""
    t, m = r.totals, r.motor
    lines = [f"{r.log}: {r.duration_s:.1f} s", "",
             f"{'actuator':<12} {'air NL':>9} {'exergy J':>10} {'elec. J':>10} {'elec. Wh':>9}"]
    lines.append("-" * len(lines[-1]))
    for i in range(2):
        lines.append(f"{'muscle ' + str(i + 1):<12} {t.air_NL[i]:9.3f} {t.exergy_J[i]:10.1f} "
                     f"{'':>10} {'':>9}")
    lines.append(f"{'motor':<12} {'':>9} {'':>10} {m.electrical_J:10.2f} "
                 f"{m.electrical_J / 3600:9.4f}  ({m.source})")
    lines.append(f"{'valves':<12} {'':>9} {'':>10} {t.valves_electrical_J:10.2f} "
                 f"{t.valves_electrical_J / 3600:9.4f}")
    lines.append(f"{'electronics':<12} {'':>9} {'':>10} {t.electronics_electrical_J:10.2f} "
                 f"{t.electronics_electrical_J / 3600:9.4f}")
    lines.append(f"{'battery':<12} {'':>9} {'':>10} {t.battery_J:10.2f} "
                 f"{t.battery_J / 3600:9.4f}")
    lines.append("")
    diff = m.difference_J
    lines.append(f"motor: measured {_f(m.measured_J)} J, modelled {_f(m.modelled_J)} J, "
                 f"difference {_f(diff)} J; mechanical work {m.mechanical_J:.2f} J, losses "
                 f"{m.losses_J:.2f} J (copper {m.copper_loss_J:.2f}, drive "
                 f"{m.drive_loss_J:.2f}, braking {m.braking_loss_J:.2f})")
    for i, f in enumerate(r.air_filters):
        if f.method == "command model":
            tau_s = f.time_constant_s if f.time_constant_s is not None else math.nan
            lines.append(f"muscle {i + 1} air: command-model filter, valve lag "
                         f"{1e3 * tau_s:.1f} ms + {f.dead_time_ticks} ticks, "
                         f"residual {f.residual_rms_bar:.4f} bar RMS (raw trace: "
                         f"{_f(f.raw_air_NL, '.2f')} NL)")
        elif f.method != "none":
            lines.append(f"muscle {i + 1} air: {f.method} filter")
    if r.tank is not None:
        tk = r.tank
        lines.append(f"tank check: tank drop {tk.tank_NL:.3f} NL ({tk.swaps} swaps), muscles "
                     f"{tk.muscles_NL:.3f} NL (volume growth {tk.volume_part_NL:.3f}), "
                     f"difference {_f(tk.difference_percent, '+.1f')} %")
        v = tk.implied_contracted_volume_L
        if v is not None:
            lines.append(f"  the tank's drop implies a volume at full contraction of {v:.3f} L "
                         f"({tk.implied_growth:.2f} × rest; device "
                         f"{tk.contracted_volume_L:.3f} L)")

    if r.motor_heat is not None:
        h = r.motor_heat
        when = ("never reached" if math.isinf(h.time_to_limit_s) else
                f"reached after {h.time_to_limit_s / 60:.1f} min" + (
                    " (in this session)" if h.time_to_limit_s <= r.duration_s else
                    " (the session repeated)"))
        lines.append(f"motor heat: RMS torque {h.trace_rms_torque_Nm:.2f} N·m, over "
                     f"{h.time_constant_s:g} s up to {h.rms_torque_Nm:.2f} N·m against "
                     f"{h.continuous_torque_Nm:g} N·m continuous: {when}")
    if r.control_effort is not None:
        lines.append(f"control effort (ts·Σ u'u, R = I): {r.control_effort:.4g}")
    head = (f"{'':<16} {'time s':>8} {'M1 NL':>8} {'M2 NL':>8} {'motor J':>9} "
            f"{'valves J':>9} {'board J':>9} {'batt. J':>9}")
    if r.phases:
        lines += ["", "by phase", head]
        for ph in r.phases:
            lines.append(_totals_row(f"{ph.phase} ({ph.count})", ph.totals))
    if r.cycles:
        lines += ["", f"by cycle ({len(r.complete_cycles())} complete)", head]
        shown = r.cycles if len(r.cycles) <= 12 else r.cycles[:5] + r.cycles[-5:]
        for c in shown:
            if len(r.cycles) > 12 and c is r.cycles[-5]:
                lines.append(f"... {len(r.cycles) - 10} more")
            mark = "" if c.complete else " *"
            lines.append(_totals_row(f"cycle {c.index}{mark}", c.totals))
        if any(not c.complete for c in r.cycles):
            lines.append("* incomplete cycle")
    for analysis, why in r.ruled_out.items():
        lines.append(f"not done: {analysis}: {why}")
    return "\n".join(lines)
