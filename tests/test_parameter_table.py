"""The parameter table (exolog/model) and every place that holds a parameter agree.

Each ``*_drift(table)`` check returns the disagreements between a table and one
container, file or header: the real table gives none, and a copy with one row
altered gives at least one (``test_each_check_catches_a_drift``), so no check
passes by construction. The old names are read with a warning.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
import tomllib
from pathlib import Path
from typing import Any, Callable

import jsonschema
import pytest

import exolog._native
import exolog.model.limits
from exolog.dynamics import device as device_mod
from exolog.dynamics.device import FIELDS, DeviceSettings, default_device_toml
from exolog.analysis.identify import names
from exolog.analysis.resolve import resolve_model
from exolog.dynamics import params as P
from exolog.dynamics import physics
from exolog.dynamics.params import ModelParams, session_params
from exolog.dynamics.physics import DeviceParams, load_device_params
from exolog.errors import ConfigError
from exolog.io.logformat import Geometry, SessionInfo
from exolog.model import (DEVICE_PHYSICS, DEVICE_SETTING, PARAMETERS, SESSION_FACT,
                          SESSION_TOTAL, Alias, Parameter, by_name, controller_settings,
                          device_doc, fit_table, ranges, rows)
from exolog.model.files import rendered

REPO = Path(__file__).resolve().parent.parent
HEADER = Path(exolog._native.__file__).parent / "params.h"
Table = tuple[Parameter, ...]


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return math.isclose(a, b, rel_tol=1e-12)
    return type(a) is type(b) and a == b


def _field_defaults(cls: type) -> dict[str, Any]:
    return {f.name: f.default for f in dataclasses.fields(cls)}


def _names_differ(what: str, have: set[str], want: set[str]) -> list[str]:
    out = []
    if have - want:
        out.append(f"{what} has {sorted(have - want)}, which the table does not")
    if want - have:
        out.append(f"the table has {sorted(want - have)}, which {what} does not")
    return out


# -- the checks ---------------------------------------------------------------------------
def model_drift(table: Table) -> list[str]:
    """ModelParams: the fields, their defaults, the muscle models."""
    fields = _field_defaults(ModelParams)
    model = {p.name: p for p in rows("model", table=table)}
    out = _names_differ("ModelParams", set(fields), set(model))
    for name in set(fields) & set(model):
        if not _same(fields[name], model[name].default):
            out.append(f"ModelParams.{name} = {fields[name]!r}, table {model[name].default!r}")
    if "muscle_model" in model and tuple(model["muscle_model"].choices) != P.MUSCLE_MODELS:
        out.append(f"MUSCLE_MODELS {P.MUSCLE_MODELS} != table {model['muscle_model'].choices}")
    return out


def physics_drift(table: Table) -> list[str]:
    """DeviceParams' SESSION_FACTS, LOAD_DEPENDENT and PHYSICS are the table's kinds."""
    model = rows("model", table=table)
    out = _names_differ("SESSION_FACTS", set(physics.SESSION_FACTS),
                        {p.name for p in model if p.kind == SESSION_FACT})
    out += _names_differ("LOAD_DEPENDENT", set(physics.LOAD_DEPENDENT),
                         {p.name for p in model if p.kind == SESSION_TOTAL})
    out += _names_differ("PHYSICS", set(physics.PHYSICS),
                         {p.name for p in model if p.kind in (DEVICE_PHYSICS, DEVICE_SETTING)})
    out += [f"{k}: [uncertainty] key {v} is not a device physics row"
            for k, v in physics.STD_KEYS.items() if v not in physics.PHYSICS]
    return out


def device_drift(table: Table) -> list[str]:
    """DeviceSettings: fields, defaults, the comments, and the text ``exolog device`` prints."""
    fields = {k: v for k, v in _field_defaults(DeviceSettings).items() if k in FIELDS}
    dev = {p.name: p for p in rows("device", table=table)}
    out = _names_differ("DeviceSettings", set(fields), set(dev))
    for name in set(fields) & set(dev):
        if not _same(fields[name], dev[name].device_file_default):
            out.append(f"DeviceSettings.{name} = {fields[name]!r}, table "
                       f"{dev[name].device_file_default!r}")
    if device_mod._DOC != device_doc(table):
        out.append("device.py's _DOC is not the table's device_doc()")
    text = default_device_toml()
    for name, p in dev.items():
        line = re.search(rf"^{name} = (.*?)\s+# (.*)$", text, re.M)
        if line is None or line.group(2) != p.comment:
            out.append(f"`exolog device` has no line {name} = ... # {p.comment}")
    titles = re.findall(r"^# -- (.*)$", text, re.M)
    if titles != [p.section for p in dev.values() if p.section]:
        out.append(f"`exolog device` sections {titles} are not the table's")
    return out


def geometry_drift(table: Table) -> list[str]:
    """The log's session facts: Geometry, SessionInfo, the schema, session_params()."""
    facts = {p.session_key: p for p in rows("session", table=table) if p.session_key}
    geo = {k.split(".", 1)[1]: p for k, p in facts.items() if k.startswith("geometry.")}
    top = {k: p for k, p in facts.items() if not k.startswith("geometry.")}
    out = _names_differ("Geometry", set(_field_defaults(Geometry)), set(geo))
    out += [f"Geometry.{k} = {v!r}, table {geo[k].default!r}"
            for k, v in _field_defaults(Geometry).items() if k in geo
            and not _same(v, geo[k].default)]
    info = _field_defaults(SessionInfo)
    out += [f"SessionInfo.{k} = {info.get(k)!r}, table {p.default!r}" for k, p in top.items()
            if not _same(info.get(k), p.default)]
    schema = json.loads((REPO / "schemas" / "exolog.SessionInfo.json").read_text())
    props = schema["properties"]
    out += _names_differ("SessionInfo.json's geometry", set(props["geometry"]["properties"]),
                         set(geo))
    out += [f"SessionInfo.json lacks {k}" for k in top if k not in props]
    # Each log key lands on its row's ModelParams field: distinct values, read back.
    values = {k: 0.01 * (i + 2) for i, k in enumerate(sorted(geo))}
    m = session_params(SessionInfo(geometry=Geometry(**{k: v for k, v in values.items()
                                         if k in _field_defaults(Geometry)})))
    out += [f"geometry.{k} does not become ModelParams.{p.name}" for k, p in geo.items()
            if k in values and not _same(getattr(m, p.name, None), values[k])]
    return out


def ranges_drift(table: Table) -> list[str]:
    """exolog.model.limits' dicts, in their order (the first value outside is the one named)."""
    out = []
    for attr, container in (("MODEL", "model"), ("DEVICE", "device"), ("SESSION", "session"),
                            ("GEOMETRY", "geometry")):
        have, want = getattr(exolog.model.limits, attr), ranges(container, table)
        if list(have.items()) != list(want.items()):
            out.append(f"exolog.model.limits.{attr} is not the table's ranges({container!r})")
    return out


def identify_drift(table: Table) -> list[str]:
    """identify's names: what it fits, their units, bounds and scales."""
    fitted = {p.name for p in table if p.identifiable}
    out = _names_differ("identify's PARAM_NAMES", set(names.PARAM_NAMES), fitted)
    if out:
        return out
    units, lower, upper, typical = fit_table(names.PARAM_NAMES, table)
    for what, have, want in (("UNITS", names.UNITS, units), ("LOWER", names.LOWER, lower),
                             ("UPPER", names.UPPER, upper), ("TYPICAL", names.TYPICAL, typical)):
        if have != want:
            out.append(f"identify's {what} is not the table's")
    return out


def files_drift(table: Table) -> list[str]:
    """The schemas and docs/parameters.md on disk are what the table writes."""
    out = []
    for rel, text in rendered(table).items():
        disk = (REPO / rel).read_text(encoding="utf-8")
        if rel.endswith(".json") and json.loads(disk) != json.loads(text) or disk != text:
            out.append(f"{rel} is not what the table writes (python -m exolog.model)")
    return out


def kernel_drift(table: Table, header: str | None = None) -> list[str]:
    """params.h's #defines and ModelParams.as_vector's positions are the table's slots."""
    header = HEADER.read_text() if header is None else header
    defines = {k: int(v) for k, v in re.findall(r"^#define\s+P_(\w+)\s+(\S+)\s*$", header, re.M)}
    slots = {p.kernel: p for p in table if p.kernel}
    out = []
    if sorted(getattr(P, s, -1) for s in slots) != list(range(P.N_PARAMS)):
        out.append("the table's kernel slots are not params.py's 0 .. N_PARAMS - 1")
    if defines.get("N_PARAMS") != P.N_PARAMS:
        out.append("params.h's P_N_PARAMS is not params.py's N_PARAMS")
    out += [f"params.h P_{s} = {defines.get(s)}, params.py {s} = {getattr(P, s, None)}"
            for s in slots if defines.get(s) != getattr(P, s, None)]
    choices = slots.get("MUSCLE_MODEL")
    if choices is not None:
        out += [f"params.h P_MUSCLE_{c.upper()} is not {i}"
                for i, c in enumerate(choices.choices) if defines.get(f"MUSCLE_{c.upper()}") != i]
    # Distinct values, packed: each slot holds its row's value.
    values: dict[str, Any] = {}
    for i, (_slot, p) in enumerate(sorted(slots.items())):
        if p.choices:
            values[p.name] = p.choices[-1]
        elif p.range is not None:
            values[p.name] = p.range.lo + (p.range.hi - p.range.lo) * (0.01 + 0.003 * i)
    values["gravity_sign"] = 1  # so the signed gravity slot holds the moment itself
    try:
        m = ModelParams(**{k: v for k, v in values.items() if k in _field_defaults(ModelParams)})
    except ConfigError as exc:
        return out + [f"the table's kernel values make no model: {exc}"]
    v = m.as_vector()
    for s, p in slots.items():
        want = (p.choices.index(values[p.name]) if p.choices else values.get(p.name))
        if not hasattr(P, s) or want is None or not math.isclose(v[getattr(P, s)], want):
            out.append(f"as_vector()[{s}] does not hold {p.name}")
    return out


def controller_drift(table: Table) -> list[str]:
    """Each controller's settings: names, defaults, the choices and the lower bounds it keeps."""
    from exolog.dynamics.controllers import CONTROLLER_PARAMS, controller_params
    from exolog.errors import UsageError

    out = _names_differ("CONTROLLER_PARAMS", set(CONTROLLER_PARAMS),
                        {p.controller for p in table if p.controller})
    task = json.loads((REPO / "schemas" / "exolog.Task.json").read_text())
    out += _names_differ("Task.json's [controller]",
                         set(task["properties"]["controller"]["properties"]),
                         {p.controller for p in table if p.controller})
    for name, cls in CONTROLLER_PARAMS.items():
        rows_ = controller_settings(name, table)
        fields = _field_defaults(cls)
        out += _names_differ(f"{name}'s settings", set(fields), set(rows_))
        for k in set(fields) & set(rows_):
            p = rows_[k]
            if not _same(fields[k], p.default):
                out.append(f"{name}.{k} = {fields[k]!r}, table {p.default!r}")
            if p.choices:
                inside, outside = list(p.choices), ["no such choice"]
            elif p.range is not None:
                r, step = p.range, 1 if p.value_type == "integer" else 1e-9
                # an open end is outside itself (a weight that must be > 0)
                lo_in, lo_out = (r.lo + step, r.lo) if r.lo_open else (r.lo, r.lo - step)
                inside = [lo_in] + ([r.hi] if math.isfinite(r.hi) else [])
                outside = [lo_out] + ([r.hi + step] if math.isfinite(r.hi) else [])
            else:
                inside, outside = [], []
            for x in inside:
                try:
                    controller_params(name, {k: x})
                except UsageError:
                    out.append(f"{name} refuses {k} = {x!r}, inside the table's range")
            for x in outside:
                try:
                    controller_params(name, {k: x})
                    out.append(f"{name} takes {k} = {x!r}, outside the table's range")
                except UsageError:
                    pass
    return out


def report_drift(table: Table) -> list[str]:
    """The fleet report's units of the parameters it trends are the table's."""
    from exolog.report.fleet import UNITS

    t = {p.name: p for p in table}
    return [f"report.fleet.UNITS[{k!r}] = {u!r}, table {t[k].unit!r}"
            for k, u in UNITS.items() if k in t and t[k].unit != u]


CHECKS: dict[str, Callable[[Table], list[str]]] = {
    "model": model_drift, "physics": physics_drift, "device": device_drift,
    "geometry": geometry_drift, "ranges": ranges_drift, "identify": identify_drift,
    "files": files_drift, "kernel": kernel_drift, "report": report_drift,
    "controller": controller_drift,
}


@pytest.mark.parametrize("name", list(CHECKS))
def test_the_table_and_each_container_agree(name: str) -> None:
    assert CHECKS[name](PARAMETERS) == []


def _altered(name: str, **changes: Any) -> Table:
    return tuple(dataclasses.replace(p, **changes) if p.name == name else p for p in PARAMETERS)


def _swapped_kernels(a: str, b: str) -> Table:
    t = by_name()
    return tuple(
        dataclasses.replace(p, kernel=t[b].kernel) if p.name == a else
        dataclasses.replace(p, kernel=t[a].kernel) if p.name == b else p for p in PARAMETERS)


#: One altered copy of the table per check: each must be caught.
DRIFTS: list[tuple[str, Callable[[], Table]]] = [
    ("model", lambda: _altered("viscous_friction_Nms", default=0.02)),
    ("model", lambda: _altered("muscle_model", choices=("mckibben", "linear"))),
    ("physics", lambda: _altered("forearm_com_m", kind=DEVICE_PHYSICS)),
    ("device", lambda: _altered("tank_count", description="count of tanks")),
    ("device", lambda: _altered("battery_capacity_Ah", default=6.0)),
    ("device", lambda: _altered("muscle_beta", device_default=0.0)),
    ("geometry", lambda: _altered("load_arm_m", session_key="geometry.l_m")),
    ("geometry", lambda: _altered("forearm_mass_kg", default=0.3)),
    ("ranges", lambda: _altered("load_kg", limits=dataclasses.replace(
        by_name()["load_kg"].limits, hi=40.0))),
    ("identify", lambda: _altered("muscle_beta", fit=dataclasses.replace(
        by_name()["muscle_beta"].fit, upper=0.8))),
    ("identify", lambda: _altered("valve_dead_time_s", fit=None)),
    ("files", lambda: _altered("motor_gain", description="motor gain")),
    ("kernel", lambda: _swapped_kernels("muscle1_gain_N_per_bar", "muscle2_gain_N_per_bar")),
    ("kernel", lambda: _altered("muscle_model", choices=("mckibben", "linear"))),
    ("report", lambda: _altered("viscous_friction_Nms", unit="N·m·s")),
    ("controller", lambda: _altered("suboptimal.r_muscle1", default=0.5)),
    ("controller", lambda: _altered("pdg.motor_share", limits=dataclasses.replace(
        by_name()["pdg.motor_share"].limits, lo=0.1))),
]


@pytest.mark.parametrize("name, make", DRIFTS, ids=[f"{n}-{i}" for i, (n, _) in
                                                     enumerate(DRIFTS)])
def test_each_check_catches_a_drift(name: str, make: Callable[[], Table]) -> None:
    assert CHECKS[name](make()) != []


def test_the_kernel_check_catches_a_header_out_of_step() -> None:
    text = HEADER.read_text()
    swapped = text.replace("#define P_K1 9", "#define P_K1 10").replace(
        "#define P_K2 10", "#define P_K2 9")
    assert swapped != text
    assert kernel_drift(PARAMETERS, swapped) != []


# -- the table itself -----------------------------------------------------------------------
def test_each_name_is_in_the_table_once_and_each_default_is_inside_its_range() -> None:
    t = by_name()  # raises on a name given twice
    with pytest.raises(ValueError, match="twice"):
        by_name(PARAMETERS + (PARAMETERS[0],))
    for p in t.values():
        if isinstance(p.default, (int, float)) and not isinstance(p.default, bool) \
                and p.range is not None:
            assert p.range.holds(p.default), p.name
        d = p.device_file_default
        if "device" in p.containers and isinstance(d, (int, float)) and not isinstance(d, bool):
            assert p.device_file_range is not None and p.device_file_range.holds(d), p.name
        if p.choices:
            assert p.default in p.choices, p.name


def _outside(rng: Any) -> list[float]:
    span = max(1.0, abs(rng.hi), abs(rng.lo))
    return [rng.lo if rng.lo_open else rng.lo - 1e-3 * span,
            rng.hi if rng.hi_open else rng.hi + 1e-3 * span]


@pytest.mark.parametrize("p", [p for p in rows("model") if p.range is not None],
                         ids=lambda p: p.name)
def test_model_params_refuses_a_value_outside_the_table_s_range(p: Parameter) -> None:
    for x in _outside(p.range):
        with pytest.raises(ConfigError, match=p.name):
            ModelParams().replace(**{p.name: x})


@pytest.mark.parametrize("p", [p for p in rows("device") if p.device_file_range is not None],
                         ids=lambda p: p.name)
def test_device_settings_refuse_a_value_outside_the_table_s_range(p: Parameter) -> None:
    for x in _outside(p.device_file_range):
        x = int(math.floor(x)) if x < p.device_file_range.lo and p.value_type == "integer" \
            else (int(math.ceil(x)) if p.value_type == "integer" else x)
        with pytest.raises(ConfigError):
            DeviceSettings(**{p.name: x})


@pytest.mark.parametrize("alias", [(a, p) for p in PARAMETERS for a in p.aliases
                                   if a.where == "attribute"], ids=lambda ap: ap[0].name)
def test_an_attribute_alias_gives_its_row_s_quantity(alias: tuple[Alias, Parameter]) -> None:
    a, p = alias
    m = ModelParams().replace(**{p.name: 0.0987})
    assert getattr(m, a.name) == pytest.approx(0.0987)


def test_a_value_that_is_not_a_number_has_a_row_and_a_schema() -> None:
    curve = Parameter("battery_ocv_curve", "V", ((0.0, 21.0), (1.0, 25.2)), DEVICE_SETTING,
                      "open-circuit voltage against state of charge", value_type="pairs",
                      containers=("device",))
    chem = Parameter("battery_chemistry", "", "li-ion", DEVICE_SETTING, "cell chemistry",
                     value_type="string", choices=("li-ion", "lifepo4"), containers=("device",))
    files = rendered(PARAMETERS + (curve, chem))
    schema = json.loads(files["schemas/exolog.Device.json"])
    jsonschema.validate({"battery_ocv_curve": [[0.0, 21.0], [1.0, 25.2]],
                         "battery_chemistry": "lifepo4"}, schema)
    for bad in ({"battery_ocv_curve": [[0.0]]}, {"battery_chemistry": "lead"}):
        with pytest.raises(jsonschema.ValidationError):
            jsonschema.validate(bad, schema)
    assert "`battery_ocv_curve`" in files["docs/parameters.md"]
    assert '[[0.0, 21.0], [1.0, 25.2]]' in files["docs/parameters.md"]


def test_the_files_exolog_writes_are_valid_by_their_schemas(tmp_path: Path) -> None:
    device = json.loads((REPO / "schemas" / "exolog.Device.json").read_text())
    jsonschema.validate(tomllib.loads(default_device_toml()), device)
    params = json.loads((REPO / "schemas" / "exolog.Params.json").read_text())
    p = DeviceParams.from_model(ModelParams(), std={"inertia_kgm2": 0.002,
                                                    "viscous_friction_Nms": 0.001},
                                provenance={"method": "both"})
    jsonschema.validate(tomllib.loads(p.to_toml()), params)


# -- one name per quantity: the old names are read, with a warning --------------------------
def _params_file(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "p.toml"
    path.write_text("[model]\nviscous_friction_Nms = 0.02\n" + text)
    return path


def _warnings(params: DeviceParams) -> list[str]:
    return list(resolve_model(ModelParams(), params).warnings)


def test_the_forearm_s_inertia_std_is_written_under_its_model_name(tmp_path: Path) -> None:
    p = DeviceParams.from_model(ModelParams(), std={"inertia_kgm2": 0.002,
                                                    "gravity_moment_Nm": 0.05})
    text = p.to_toml()
    std = text.split("[uncertainty]")[1]
    assert "forearm_inertia_kgm2 = 0.002" in std and "forearm_gravity_moment_Nm = 0.05" in std
    assert not re.search(r"^inertia_kgm2", std, re.M)
    path = tmp_path / "p.toml"
    path.write_text(text)
    back = load_device_params(path)
    assert dict(back.std) == {"inertia_kgm2": 0.002, "gravity_moment_Nm": 0.05}
    assert _warnings(back) == []


def test_the_old_uncertainty_name_is_read_with_a_warning(tmp_path: Path) -> None:
    p = load_device_params(_params_file(tmp_path, "[uncertainty]\ninertia_kgm2 = 0.003\n"))
    assert p.std["inertia_kgm2"] == 0.003
    w = [x for x in _warnings(p) if "old name" in x]
    assert len(w) == 1 and "[uncertainty] inertia_kgm2" in w[0] \
        and "forearm_inertia_kgm2" in w[0] and str(tmp_path / "p.toml") in w[0]


def test_the_old_and_the_new_name_together_are_refused(tmp_path: Path, runner: Any) -> None:
    from exolog.cli import main

    path = _params_file(tmp_path, "[uncertainty]\ninertia_kgm2 = 0.003\n"
                                  "forearm_inertia_kgm2 = 0.003\n")
    with pytest.raises(ConfigError, match="both inertia_kgm2 and forearm_inertia_kgm2"):
        load_device_params(path)
    res = runner.invoke(main, ["plan", "--params", str(path), str(tmp_path / "task.toml")])
    assert res.exit_code == 6, res.output


def test_an_old_model_name_is_read_as_the_new(tmp_path: Path,
                                              monkeypatch: pytest.MonkeyPatch) -> None:
    # No [model] key has been renamed yet; the reader takes one the table would add.
    monkeypatch.setitem(physics.OLD_NAMES, "params",
                        {"friction_viscous_Nms": "viscous_friction_Nms"})
    path = tmp_path / "p.toml"
    path.write_text("[model]\nfriction_viscous_Nms = 0.03\n")
    p = load_device_params(path)
    assert p.values == {"viscous_friction_Nms": 0.03}
    assert any("[model] friction_viscous_Nms is the old name of viscous_friction_Nms" in w
               for w in _warnings(p))


def test_an_old_device_key_is_read_as_the_new(tmp_path: Path, runner: Any,
                                              monkeypatch: pytest.MonkeyPatch) -> None:
    from exolog.dynamics.device import load_device
    from exolog.cli import main

    # No device key has been renamed yet; the reader takes one the table would add.
    monkeypatch.setitem(device_mod.OLD_NAMES, "tank_size_L", "tank_volume_L")
    path = tmp_path / "d.toml"
    path.write_text("tank_size_L = 6.0\n")
    d = load_device(path)
    assert d.tank_volume_L == 6.0 and d == DeviceSettings(tank_volume_L=6.0)
    w = resolve_model(ModelParams(), device=d).warnings
    assert any(f"{path}: tank_size_L is the old name of tank_volume_L" in x for x in w)
    res = runner.invoke(main, ["device", str(path)])
    assert res.exit_code == 0 and res.exception is None
    assert "warning: " in res.stderr and "tank_size_L is the old name" in res.stderr
    assert "tank_volume_L = 6.0" in res.stdout
    path.write_text("tank_size_L = 6.0\ntank_volume_L = 6.0\n")
    res = runner.invoke(main, ["device", str(path)])
    assert res.exit_code == 6 and "both tank_size_L and tank_volume_L" in res.stderr


def test_python_m_exolog_model_writes_the_files_and_checks_them(tmp_path: Path) -> None:
    import subprocess
    import sys

    def run(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run([sys.executable, "-m", "exolog.model", "--root", str(tmp_path),
                               *args], capture_output=True, text=True, cwd=REPO, timeout=120)

    assert run("--check").returncode == 1  # nothing there yet
    assert run().returncode == 0
    for rel, text in rendered().items():
        assert (tmp_path / rel).read_text(encoding="utf-8") == text
    assert run("--check").returncode == 0
    doc = tmp_path / "docs" / "parameters.md"
    doc.write_text(doc.read_text().replace("viscous friction", "dry friction"))
    res = run("--check")
    assert res.returncode == 1 and "docs/parameters.md" in res.stderr


#: How each unit is written at the end of a name (the project's naming rule).
UNIT_SUFFIX = {"kg": ("_kg",), "m": ("_m",), "s": ("_s",), "rad": ("_rad",),
               "kg·m²": ("_kgm2",), "N·m": ("_Nm",), "N/bar": ("_N_per_bar",), "bar": ("_bar",),
               "m/s²": ("_m_s2",), "L": ("_L",), "N·m/A": ("_Nm_per_A",), "Ω": ("_ohm",),
               "W": ("_W",), "V": ("_V",), "A·h": ("_Ah",), "K": ("_K",),
               "J/(kg·K)": ("_J_per_kgK",), "1/rad": ("_per_rad",),
               "N·m·s/rad": ("_Nms", "_Nms_per_rad"), "N·m/rad": ("_Nm_per_rad",),
               "1/s": ("_1_s",)}


def test_every_name_carries_its_unit() -> None:
    for p in PARAMETERS:
        if p.unit in ("", "1"):
            continue
        assert p.unit in UNIT_SUFFIX, f"{p.name}: unit {p.unit} has no suffix rule"
        assert p.name.endswith(UNIT_SUFFIX[p.unit]), p.name
    t = by_name()
    for p in PARAMETERS:
        if p.device_part is not None:
            assert t[p.device_part].kind == DEVICE_PHYSICS and t[p.device_part].unit == p.unit


def test_the_table_is_the_ground_floor() -> None:
    import ast
    import sys

    for path in (REPO / "exolog" / "model").glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                mods = [("." * node.level) + (node.module or "")]
            elif isinstance(node, ast.Import):
                mods = [a.name for a in node.names]
            else:
                continue
            for mod in mods:
                ok = (mod.startswith(".") and not mod.startswith("..")) or \
                    mod.split(".")[0] in sys.stdlib_module_names or mod == "__future__"
                assert ok, f"{path.name} imports {mod}"
