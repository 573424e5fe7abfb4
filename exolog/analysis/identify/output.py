"""Output: the readable table and the parameters file."""

from __future__ import annotations

from pathlib import Path

from ...fileio import atomic_write
from .names import UNITS
from .results import IdentificationResult

def format_identification(result: IdentificationResult) -> str:
    """A readable table of the estimates, fit and checks."""
    r = result
    b = r.base_params
    joint = ("" if b.joint_geometry == "lever" else
             "; {} joint, radii {:g} and {:g} m".format(b.joint_geometry, *b.muscle_arms_m))
    lines = [f"identification ({r.method}; values from {r.chosen}; muscle force "
             f"{r.muscle_model}{joint}) from {len(r.logs)} log(s), last {100 * r.validate:g} % "
             "of each held out"]
    head = f"{'parameter':<26} {'value':>12} {'std':>10} {'unit':<10} status"
    lines += [head, "-" * len(head)]
    for n, p in r.parameters.items():
        sd = "" if p.std is None else f"{p.std:10.3g}"
        status = "fixed" if p.fixed else ("estimated" if p.identifiable else "NOT identifiable")
        if p.reason:
            status += f" ({p.reason})"
        lines.append(f"{n:<26} {p.value:12.6g} {sd:>10} {UNITS[n]:<10} {status}")
    if len(r.estimates) > 1:
        lines.append("")
        lines.append(f"{'by method':<26} " + " ".join(f"{m:>22}" for m in r.estimates))
        names = list(dict.fromkeys(n for m in r.estimates.values() for n in m.free))
        for n in names:
            cells = []
            for est in r.estimates.values():
                cells.append(f"{est.values[n]:12.6g} ± {est.stds[n]:<7.2g}" if n in est.free
                             else f"{'':>22}")
            lines.append(f"{n:<26} " + " ".join(f"{c:>22}" for c in cells))
    if len(r.model_comparison) > 1:
        lines.append("")
        lines.append("muscle force models (IDIM): " + r.muscle_model_reason)
        for m, c in r.model_comparison.items():
            p = c["ljung_box_p"]
            lines.append(f"  {m:<9} held-out torque fit {c['idim_torque_validation_fit_percent']:7.2f} %,"
                         f" BIC {c['bic']:10.1f}, whiteness p = "
                         + ("n/a" if p is None else f"{p:.3g}"))
    lines.append("")
    for k, v in r.fit_percent.items():
        lines.append(f"fit % {k:<28} {v:8.2f}")
    lines.append(f"condition number {r.condition_number:.3g}")
    for k, w in r.whiteness.items():
        lines.append(f"whiteness {k}: Ljung-Box p = {w.ljung_box_p:.3g} over {w.lags} lags "
                     f"({'white' if w.white else 'NOT white'})")
    if r.valve is not None:
        lines.append(f"valve: dead time {r.valve.dead_time_ticks} tick(s), lag "
                     f"{1e3 * r.valve.time_constant_s:.1f} ms (from commanded against measured "
                     "pressure)")
    for li in r.logs:
        fp = ", ".join(f"{k} {v:.1f} %" for k, v in li.fit_percent.items())
        lines.append(f"{li.path}: {li.duration_s:.1f} s, {li.load_kg:g} kg, J = "
                     f"{li.inertia_kgm2:.5g} kg·m², gravity moment {li.gravity_moment_Nm:.5g} N·m"
                     + (f"; {fp}" if fp else ""))
    return "\n".join(lines)


def write_params(result: IdentificationResult, path: str | Path) -> None:
    """Write the identified device physics as a parameters file.

    ``[model]`` holds the device's physics only (no load, geometry or sample time:
    those are each session's), ``[uncertainty]`` the standard deviations (widened
    where the data show model error) and ``[identification]`` the provenance: which
    logs and loads, which method, which muscle force model and why. Written whole or
    not at all.
    """
    header = ("written by exolog identify: the device's physics, for any session; "
              "[uncertainty] holds standard deviations (block jackknife over 0.8 s blocks, "
              "widened where the data show model error), [identification] where they came "
              "from")
    text = result.params.to_toml(header).encode("utf-8")
    atomic_write(Path(path), lambda fh: fh.write(text))
