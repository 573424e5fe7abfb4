"""Output: the readable table and the parameters file."""

from __future__ import annotations

import math
from pathlib import Path

from ...dynamics.params import ModelParams
from ...fileio import atomic_write
from .names import UNITS
from .results import IdentificationResult

#: ModelParams fields an identification writes: the device's physics, never a session's
#: facts (load, theta0, sample time, geometry come from each session's own log).
DEVICE_FIELDS = (
    "forearm_inertia_cm_kgm2", "inertia_kgm2", "viscous_friction_Nms", "coulomb_friction_Nm",
    "muscle1_gain_N_per_bar", "muscle2_gain_N_per_bar", "muscle_nominal_gain_N_per_bar",
    "supply_pressure_bar", "pressure_time_constant_s", "motor_gain", "motor_torque_max_Nm",
    "gravity_sign", "gravity_moment_Nm", "torque_offset_Nm", "muscle_model", "muscle_beta",
    "muscle_contraction_per_rad", "muscle_precontraction", "valve_dead_time_s",
)


def format_identification(result: IdentificationResult) -> str:
    """A readable table of the estimates, fit and checks."""
    r = result
    lines = [f"identification ({r.method}; values from {r.chosen}; muscle force "
             f"{r.muscle_model}) from {len(r.logs)} log(s), last {100 * r.validate:g} % of "
             "each held out"]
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
            for m in r.estimates.values():
                cells.append(f"{m.values[n]:12.6g} ± {m.stds[n]:<7.2g}" if n in m.free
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


def params_text(result: IdentificationResult) -> str:
    """The parameters file: ``[model]`` (device physics), ``[uncertainty]``, ``[identification]``.

    The inertia goes in as ``forearm_inertia_cm_kgm2`` (``I_cm = J - m l^2 - Mp Lm^2``),
    so that the file holds for any load; only if that comes out negative (an
    inconsistent geometry) is ``inertia_kgm2`` written instead. The gravity moment is
    written only when it was estimated or given (it is the first log's load's).
    """
    r = result
    b = r.base_params
    v = {n: p.value for n, p in r.parameters.items()}
    I_cm = v["inertia_kgm2"] - b.forearm_mass_kg * b.forearm_com_m**2 - b.load_kg * b.load_arm_m**2
    changes = r.device_changes()
    if I_cm >= 0:
        changes["forearm_inertia_cm_kgm2"] = I_cm
    else:
        changes["inertia_kgm2"] = v["inertia_kgm2"]
    g_default = (b.load_kg * b.load_arm_m + b.forearm_mass_kg * b.forearm_com_m) * b.gravity_m_s2
    gp = r.parameters["gravity_moment_Nm"]
    if not gp.fixed or abs(gp.value - g_default) > 1e-9 * max(1.0, g_default):
        changes["gravity_moment_Nm"] = gp.value
    model: ModelParams = b.replace(**changes)
    lines = ["# written by exolog identify; [uncertainty] holds standard deviations "
             "(block jackknife over 0.8 s blocks,", "# widened where the data show model "
             "error), [identification] how they were obtained", "[model]"]
    for name in DEVICE_FIELDS:
        value = getattr(model, name)
        if value is None or (name in ("inertia_kgm2", "gravity_moment_Nm")
                             and name not in changes):
            continue
        lines.append(f"{name} = {_toml_value(value)}")
    lines += ["", "[uncertainty]"]
    for n, p in r.parameters.items():
        if p.std is not None and math.isfinite(p.std):
            lines.append(f"{n} = {p.std!r}")
    lines += ["", "[identification]",
              f"method = {_toml_str(r.method)}",
              f"muscle_model = {_toml_str(r.muscle_model)}",
              f"muscle_model_reason = {_toml_str(r.muscle_model_reason)}",
              f"validate_fraction = {r.validate!r}",
              f"logs = [{', '.join(_toml_str(li.path) for li in r.logs)}]",
              f"loads_kg = [{', '.join(repr(li.load_kg) for li in r.logs)}]",
              f"inertia_kgm2 = [{', '.join(repr(li.inertia_kgm2) for li in r.logs)}]"]
    for key, test in (("free", lambda p: not p.fixed and p.identifiable),
                      ("not_identifiable", lambda p: not p.identifiable),
                      ("fixed", lambda p: p.fixed)):
        names = [n for n, p in r.parameters.items() if test(p)]
        lines.append(f"{key} = [{', '.join(_toml_str(n) for n in names)}]")
    for k, val in r.fit_percent.items():
        if math.isfinite(val):
            lines.append(f"fit_percent_{k} = {val!r}")
    if math.isfinite(r.condition_number):
        lines.append(f"condition_number = {r.condition_number!r}")
    lines.append(f"warnings = {len(r.warnings)}")
    return "\n".join(lines) + "\n"


def write_params(result: IdentificationResult, path: str | Path) -> None:
    """Write :func:`params_text` to ``path``, whole or not at all."""
    text = params_text(result).encode("utf-8")
    atomic_write(Path(path), lambda fh: fh.write(text))


def _toml_value(value: object) -> str:
    return _toml_str(value) if isinstance(value, str) else repr(value)


def _toml_str(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'
