"""Device physics, kept apart from session facts.

A :class:`~exolog.dynamics.params.ModelParams` mixes two kinds of value:

* **session facts**: the load, ``theta0``, the sample time and the geometry. They
  belong to one session and come from its log (or, for a planned task, from the
  task file);
* **device physics**: the forearm's own inertia and gravity moment, friction, the
  torque offset, the muscle gains and force model, the valve, the motor. They
  belong to the device, hold for any load, and come from a parameters file.

:class:`DeviceParams` is the second kind as an object (after PyBaMM's
``ParameterValues``): what ``exolog identify`` produces, what a parameters file
holds, and what every analysis takes. :meth:`DeviceParams.apply` puts it on top of
a session's facts. A parameters file that still states session facts (files of
exolog 0.1 did) is read, those values are set aside in
:attr:`DeviceParams.stated_facts`, and the caller warns that the session's own
values are used.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from ..errors import ConfigError
from ..model import alias_warning, file_aliases, uncertainty_keys
from ..model.limits import MODEL as MODEL_RANGES, first_outside
from ..fileio import read_toml
from .params import JOINT_GEOMETRIES, MODEL_FIELDS, MUSCLE_MODELS, ModelParams

#: Facts of one session: they come from its log (or task), never from a params file.
SESSION_FACTS = (
    "sample_time_s", "load_kg", "theta0_rad", "load_arm_m", "muscle1_arm_m",
    "muscle2_arm_m", "forearm_com_m", "forearm_mass_kg",
)
#: Totals that depend on the session's load; a params file holds their device part.
LOAD_DEPENDENT = ("inertia_kgm2", "gravity_moment_Nm")
#: Everything a parameters file's ``[model]`` table may set.
PHYSICS = tuple(n for n in MODEL_FIELDS if n not in SESSION_FACTS + LOAD_DEPENDENT)
#: Tables of a parameters file.
TABLES = ("model", "uncertainty", "identification")
_STRINGS = {"muscle_model": MUSCLE_MODELS, "joint_geometry": JOINT_GEOMETRIES}
#: ``[uncertainty]`` keys of the totals identify fits: the std of the session's inertia
#: is that of the forearm's own (the load is known), stored under the [model] key.
STD_KEYS: dict[str, str] = uncertainty_keys()
_STD_NAMES = {v: k for k, v in STD_KEYS.items()}
#: Old names a parameters file's tables still read, with a warning (the parameter table's).
OLD_NAMES: dict[str, dict[str, str]] = {t: file_aliases(t) for t in ("params", "uncertainty")}


@dataclass(frozen=True)
class DeviceParams:
    """The physical parameters of one device, independent of any session.

    Attributes
    ----------
    values : ``{name: value}`` over :data:`PHYSICS` names; names not given keep the
        defaults of :class:`ModelParams` (or of the base they are applied to).
    std : standard deviations by identification names (``inertia_kgm2`` is the
        forearm's inertia, whose std equals the session inertia's: the load is known);
        a file holds them under the [model] names (``forearm_inertia_kgm2``,
        :data:`STD_KEYS`).
    provenance : how the values were obtained (logs, loads, method, fit).
    stated_facts : session facts (or load-dependent totals) an older file stated;
        never applied, reported by :meth:`fact_warnings`.
    source : the file the values came from, if any.
    """

    values: Mapping[str, Any] = field(default_factory=dict)
    std: Mapping[str, float] = field(default_factory=dict)
    provenance: Mapping[str, Any] = field(default_factory=dict)
    stated_facts: Mapping[str, Any] = field(default_factory=dict)
    source: str | None = None

    def __post_init__(self) -> None:
        bad = sorted(set(self.values) - set(PHYSICS))
        if bad:
            raise ConfigError(f"{', '.join(bad)} {'is' if len(bad) == 1 else 'are'} not device "
                              f"physics; a session's facts come from its log", self.source)
        # Validate the values once, here, against the model's own checks.
        ModelParams().replace(**dict(self.values)) if self.values else None

    # -- use ------------------------------------------------------------------------
    def apply(self, base: ModelParams) -> ModelParams:
        """``base`` (a session's facts) with this device's physics on top."""
        try:
            return base.replace(**dict(self.values))
        except ConfigError as exc:
            raise ConfigError(exc.message, self.source) from None

    def replace(self, **values: Any) -> "DeviceParams":
        """A copy with some physics values changed."""
        return dataclasses.replace(self, values={**self.values, **values})

    def fact_warnings(self, session: ModelParams, where: str) -> list[str]:
        """One warning per session fact this file states that the session contradicts."""
        out = []
        for name, value in self.stated_facts.items():
            if name in LOAD_DEPENDENT:
                continue  # converted to the device's part on reading; said there
            own = getattr(session, name)
            if not _same(own, value):
                out.append(f"{self.source}: states {name} = {value:g}, a session fact; "
                           f"{where}'s own {name} = {own:g} is used")
        out.extend(self.provenance.get("_conversion_notes", []))
        return out

    @classmethod
    def from_model(cls, p: ModelParams, **kw: Any) -> "DeviceParams":
        """The physics part of a full model, load-dependent totals turned into device parts."""
        values = {n: getattr(p, n) for n in PHYSICS if getattr(p, n) is not None}
        values["forearm_inertia_kgm2"] = p.J_kgm2 - p.load_kg * p.load_arm_m**2
        values["forearm_gravity_moment_Nm"] = (p.gravity_torque_max_Nm
                                               - p.load_kg * p.load_arm_m * p.gravity_m_s2)
        return cls(values=values, **kw)

    def to_dict(self) -> dict[str, Any]:
        """The values, stds and provenance as plain JSON-ready objects."""
        prov = {k: v for k, v in self.provenance.items() if not k.startswith("_")}
        return {"values": dict(self.values), "std": dict(self.std), "provenance": prov,
                "source": self.source}

    def to_toml(self, header: str = "") -> str:
        """A parameters file that :func:`load_device_params` reads back to this object."""
        lines = [f"# {line}" for line in header.splitlines()] if header else []
        lines.append("[model]")
        lines += [f"{n} = {_toml_value(self.values[n])}" for n in PHYSICS if n in self.values]
        if self.std:
            lines += ["", "[uncertainty]"]
            std = {STD_KEYS.get(n, n): v for n, v in self.std.items() if math.isfinite(v)}
            lines += [f"{n} = {v!r}" for n, v in std.items()]
        prov = {k: v for k, v in self.provenance.items() if not k.startswith("_")}
        if prov:
            lines += ["", "[identification]"]
            lines += [f"{k} = {_toml_value(v)}" for k, v in prov.items()]
        return "\n".join(lines) + "\n"


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return math.isclose(float(a), float(b), rel_tol=1e-9, abs_tol=1e-12)
    return a == b


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ("nan" if math.isnan(v) else
                                                  ("inf" if v > 0 else "-inf"))
    return repr(v)


# -- reading a parameters file ------------------------------------------------------------
def _number(key: str, value: Any, path: Path) -> Any:
    if key == "gravity_sign":
        if isinstance(value, bool) or value not in (-1, 1):
            raise ConfigError("[model] gravity_sign must be -1 or 1", path)
        return int(value)
    if key in _STRINGS:
        if value not in _STRINGS[key]:
            raise ConfigError(f"[model] {key} must be one of {', '.join(_STRINGS[key])}, "
                              f"got {value!r}", path)
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"[model] {key} must be a number, got {type(value).__name__} "
                          f"{value!r}", path)
    return float(value)


def _renamed(table: dict[str, Any], where: str, path: Path,
             notes: list[str]) -> dict[str, Any]:
    """``table`` with old names (the parameter table's aliases) as the new, each with a note."""
    old = OLD_NAMES[where]
    out: dict[str, Any] = {}
    for key, value in table.items():
        new = old.get(key, key)
        if new != key:
            if new in table:
                raise ConfigError(f"[{'model' if where == 'params' else where}] states both "
                                  f"{key} and {new}, the old and the new name of one "
                                  f"parameter; keep {new}", path)
            notes.append(alias_warning(where, key, new, str(path)))
        out[new] = value
    return out


def _model_table(doc: dict[str, Any], path: Path,
                 notes: list[str] | None = None) -> dict[str, Any]:
    for table in doc:
        if table not in TABLES:
            raise ConfigError(f"unknown table [{table}]; a parameters file has [model] "
                              "(and optionally [uncertainty], [identification])", path)
    model = doc.get("model")
    if model is None:
        raise ConfigError("missing table [model]; put the parameters under [model]", path)
    if not isinstance(model, dict):
        raise ConfigError("[model] must be a table of NAME = VALUE", path)
    out = {}
    model = _renamed(model, "params", path, [] if notes is None else notes)
    for key, value in model.items():
        if key not in MODEL_FIELDS:
            raise ConfigError(f"[model] has unknown key '{key}'; valid keys: "
                              f"{', '.join(PHYSICS)}", path)
        out[key] = _number(key, value, path)
    return out


def _uncertainty_table(doc: dict[str, Any], path: Path,
                       notes: list[str] | None = None) -> dict[str, float]:
    """Standard deviations by identification names (``forearm_inertia_kgm2``'s as the
    session inertia's, ``inertia_kgm2``; the old name is read with a note)."""
    table = doc.get("uncertainty", {})
    if not isinstance(table, dict):
        raise ConfigError("[uncertainty] must be a table of NAME = STD", path)
    out = {}
    written = {new: k for k, new in zip(table, _renamed(table, "uncertainty", path,
                                                         [] if notes is None else notes))}
    for new, k in written.items():
        v = table[k]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (v >= 0):
            raise ConfigError(f"[uncertainty] {k} must be a standard deviation >= 0 (same "
                              f"unit as the parameter), got {v!r}", path)
        rng = MODEL_RANGES.get(new)
        if rng is not None and not v <= rng.hi - rng.lo:
            raise ConfigError(f"[uncertainty] {k} = {v!r} is wider than the parameter's whole "
                              f"physical range {rng}", path)
        out[_STD_NAMES.get(new, new)] = float(v)
    return out


def _split_old_totals(model: dict[str, Any], facts: dict[str, Any],
                      path: Path) -> list[str]:
    """Turn an older file's load-dependent totals into the device's parts, in place."""
    notes = []
    ref = ModelParams().replace(**{k: v for k, v in facts.items()})
    if "inertia_kgm2" in model:
        J = model.pop("inertia_kgm2")
        if "load_kg" in facts:
            fi = J - ref.load_kg * ref.load_arm_m**2
            model.setdefault("forearm_inertia_kgm2", fi)
            notes.append(f"{path}: inertia_kgm2 = {J:g} is the total at its {ref.load_kg:g} kg "
                         f"load; the forearm's own {fi:g} kg·m² is used, plus each session's load")
        else:
            model.setdefault("forearm_inertia_kgm2", J)
            notes.append(f"{path}: inertia_kgm2 = {J:g} states no load; it is taken as the "
                         "forearm's own inertia, to which each session's load is added")
        facts["inertia_kgm2"] = J
    if "gravity_moment_Nm" in model:
        G = model.pop("gravity_moment_Nm")
        fg = G - ref.load_kg * ref.load_arm_m * ref.gravity_m_s2 if "load_kg" in facts else G
        model.setdefault("forearm_gravity_moment_Nm", fg)
        facts["gravity_moment_Nm"] = G
    return notes


def load_device_params(path: str | Path) -> DeviceParams:
    """Read a parameters file (TOML ``[model]``, ``[uncertainty]``, ``[identification]``).

    Session facts stated in ``[model]`` are set aside (see :class:`DeviceParams`);
    an unknown table or key, or a value of the wrong type, is a :class:`ConfigError`
    naming the file, the key and the fix.
    """
    path = Path(path)
    doc = read_toml(path, "parameters")
    notes: list[str] = []
    model = _model_table(doc, path, notes)
    facts = {k: model.pop(k) for k in SESSION_FACTS if k in model}
    msg = first_outside(facts, MODEL_RANGES, prefix="[model] ")
    if msg:
        raise ConfigError(msg, path)
    notes += _split_old_totals(model, facts, path)
    std = _uncertainty_table(doc, path, notes)
    prov = doc.get("identification", {})
    if not isinstance(prov, dict):
        raise ConfigError("[identification] must be a table", path)
    prov = {**prov, "_conversion_notes": notes}
    try:
        return DeviceParams(values=model, std=std,
                            provenance=prov, stated_facts=facts, source=str(path))
    except ConfigError as exc:
        raise ConfigError(f"[model] {exc.message}", path) from None
