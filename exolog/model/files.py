"""The files written from the parameter table: two JSON schemas and docs/parameters.md.

``python -m exolog.model`` writes them into a checkout; ``tests/test_parameter_table.py``
fails when a file on disk is not what this module would write.
"""

from __future__ import annotations

import json
import math
from typing import Any, Iterable

from .range import Range
from .table import (CONTROLLER_SETTING, DEVICE_PHYSICS, DEVICE_SETTING, KINDS, PARAMETERS, SESSION_FACT,
                    SESSION_TOTAL, Parameter, file_aliases, rows, uncertainty_keys)

SCHEMA = "https://json-schema.org/draft/2020-12/schema"
#: The files this module writes, relative to a checkout's root.
FILES = ("schemas/exolog.Params.json", "schemas/exolog.Device.json", "docs/parameters.md")


def toml_value(v: Any) -> str:
    """``v`` as a TOML value (a pair list as an array of arrays)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    return repr(v)


def _default_text(p: Parameter, value: Any) -> str:
    if value is None:
        return p.none_means or "none"
    return toml_value(value)


def _limits(rng: Range | None) -> dict[str, float]:
    if rng is None:
        return {}
    out: dict[str, float] = {}
    if math.isfinite(rng.lo):
        out["exclusiveMinimum" if rng.lo_open else "minimum"] = rng.lo
    if math.isfinite(rng.hi):
        out["exclusiveMaximum" if rng.hi_open else "maximum"] = rng.hi
    return out


def _value_schema(p: Parameter, rng: Range | None) -> dict[str, Any]:
    """The JSON schema of one value of ``p`` (without words or a description)."""
    if p.value_type == "boolean":
        return {"type": "boolean"}
    if p.value_type == "string":
        out: dict[str, Any] = {"type": "string"}
    elif p.value_type == "pairs":
        pair = {"type": "array", "prefixItems": [{"type": "number"}, {"type": "number"}],
                "minItems": 2, "maxItems": 2}
        return {"type": "array", "items": pair, "minItems": 1}
    else:
        out = {"type": p.value_type, **_limits(rng)}
    if p.choices:
        out["enum"] = list(p.choices)
    return out


def _describe(p: Parameter, default: Any) -> str:
    unit = f" ({p.unit})" if p.unit not in ("", "1") and p.unit not in p.description else ""
    details = f"; {p.details}" if p.details else ""
    return f"{p.description}{unit}{details}; default {_default_text(p, default)}"


def params_schema(table: Iterable[Parameter] = PARAMETERS) -> dict[str, Any]:
    """The schema of a parameters file (``schemas/exolog.Params.json``)."""
    table = tuple(table)
    model: dict[str, Any] = {}
    for p in rows("model", table=table):
        if p.kind in (DEVICE_PHYSICS, DEVICE_SETTING):
            model[p.name] = {**_value_schema(p, p.range), "description": _describe(p, p.default)}
    for p in rows("model", table=table):
        if p.kind in (SESSION_FACT, SESSION_TOTAL):
            what = ("a session fact" if p.kind == SESSION_FACT else
                    f"a load-dependent total (stored as {p.device_part})")
            model[p.name] = {"type": "number", "deprecated": True,
                             "description": f"{what} that files of exolog 0.1 wrote; read, "
                             "never applied: each session's own value is used, with a warning"}
    for old, new in file_aliases("params", table).items():
        model[old] = {"deprecated": True, "description": f"old name of {new}, read with a warning"}
    parts = uncertainty_keys(table)
    std: dict[str, Any] = {}
    for p in table:
        if p.identifiable:
            key = parts.get(p.name, p.name)
            std[key] = {"type": "number", "minimum": 0,
                        "description": f"standard deviation of {key}, same unit ({p.unit})"}
    for old, new in file_aliases("uncertainty", table).items():
        std[old] = {"type": "number", "minimum": 0, "deprecated": True,
                    "description": f"old name of {new}, read with a warning"}
    return {
        "$schema": SCHEMA, "$id": "exolog.Params", "title": "exolog parameters file (TOML)",
        "description": "Device physics read by --params: [model] holds the physical parameters "
                       "of the device for any load (no session facts), [uncertainty] their "
                       "standard deviations, [identification] where they came from. Written "
                       "from exolog's parameter table (python -m exolog.model).",
        "type": "object", "additionalProperties": False,
        "properties": {
            "model": {"type": "object", "additionalProperties": False, "properties": model},
            "uncertainty": {"type": "object", "properties": std},
            "identification": {"type": "object"},
        },
        "required": ["model"],
    }


def device_schema(table: Iterable[Parameter] = PARAMETERS) -> dict[str, Any]:
    """The schema of a device file (``schemas/exolog.Device.json``)."""
    table = tuple(table)
    props: dict[str, Any] = {}
    for p in rows("device", table=table):
        value = _value_schema(p, p.device_file_range)
        default = p.device_file_default
        if default is None:
            default = next((w for w, v in p.words.items() if v is None), None)
        desc = _describe(p, default)
        if p.words:
            props[p.name] = {"oneOf": [value] + [{"const": w} for w in p.words],
                             "description": desc}
        else:
            props[p.name] = {**value, "description": desc}
    for old, new in file_aliases("device", table).items():
        props[old] = {"deprecated": True, "description": f"old name of {new}, read with a warning"}
    return {
        "$schema": SCHEMA, "$id": "exolog.Device", "title": "exolog device file (TOML)",
        "description": "Energy-related settings of one device, and the McKibben muscles' force "
                       "curve where the device fixes it, read by --device; `exolog device` "
                       "prints the defaults. Flat: one NAME = VALUE per setting, the unit in "
                       "the name; every key optional. Written from exolog's parameter table "
                       "(python -m exolog.model).",
        "type": "object", "additionalProperties": False, "properties": props,
    }


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def _where(p: Parameter) -> str:
    out = []
    if "model" in p.containers:
        if p.kind in (DEVICE_PHYSICS, DEVICE_SETTING):
            out.append("params")
        else:
            out.append("model")
    if "device" in p.containers:
        out.append("device")
    if p.session_key:
        out.append(f"log `{p.session_key}`")
    if p.controller:
        out.append(f"task `[controller.{p.controller}]`, log `controller_params`")
    return ", ".join(out)


def _range_text(p: Parameter) -> str:
    parts = []
    if p.range is not None:
        parts.append(str(p.range))
    if "device" in p.containers and p.device_file_range != p.range and p.device_file_range:
        parts.append(f"device file {p.device_file_range}")
    if p.choices:
        parts.append(" or ".join(f"`{toml_value(c)}`" for c in p.choices))
    if p.words:
        parts.append(" or ".join(f'`"{w}"`' for w in p.words))
    return "; ".join(parts)


def _fit_text(p: Parameter) -> str:
    if p.fit is None:
        return ""
    lo = 0.0 if p.fit.lower is None else p.fit.lower
    hi = math.inf if p.fit.upper is None else p.fit.upper
    return f"[{lo:g}, {hi:g}], scale {p.fit.typical:g}"


_TITLES = {SESSION_FACT: "Session facts", SESSION_TOTAL: "Session totals",
           DEVICE_PHYSICS: "Device physics", DEVICE_SETTING: "Device settings",
           CONTROLLER_SETTING: "Controller settings"}


def _doc_value(p: Parameter, value: Any) -> str:
    if isinstance(value, float) and not isinstance(value, bool):
        return f"{value:.6g}"
    return _default_text(p, value)


def parameters_markdown(table: Iterable[Parameter] = PARAMETERS) -> str:
    """docs/parameters.md: every parameter by kind, with its metadata."""
    table = tuple(table)
    lines = [
        "# Parameters",
        "",
        "<!-- Written by `python -m exolog.model` from exolog/model/table.py; edit the table,",
        "     not this page. tests/test_parameter_table.py checks that they agree. -->",
        "",
        "Every parameter exolog knows, once: its name (the unit is in the name), unit,",
        "default, physical range, the bounds `exolog identify` fits it within, and where",
        "it is read. A value outside its physical range is refused wherever it is read.",
        "*Where*: `params` is a parameters file's `[model]` (`--params`), `device` a device",
        "file (`--device`, `exolog device` prints one), `model` the model an analysis runs",
        "(in every JSON result's `\"model\"`), `log` the session message of a log.",
        "A default marked `*` is an assumption the paper does not give. A parameters",
        "file's `[uncertainty]` gives standard deviations under the `[model]` names",
        "(`forearm_inertia_kgm2`: the session's inertia has the same one, the load being",
        "known). A log keeps the names of its format (`geometry.L1_m`), given here.",
        "",
        "How the kinds combine into the model of one session is told in",
        "[model.md](model.md).",
    ]
    for kind in KINDS:
        group = [p for p in table if p.kind == kind]
        if not group:
            continue
        lines += ["", f"## {_TITLES[kind]}", "",
                  "| name | symbol | unit | default | physical range | identify fits in | "
                  "where | what it is |",
                  "|---|---|---|---|---|---|---|---|"]
        for p in group:
            default = _doc_value(p, p.default) + (" *" if p.assumed else "")
            if "device" in p.containers and p.device_file_default != p.default:
                word = next((w for w, v in p.words.items() if v is None), None)
                dev = f'"{word}"' if p.device_file_default is None and word else _doc_value(
                    p, p.device_file_default)
                default += f" (device file: {dev})"
            desc = p.description + (f"; {p.details}" if p.details else "")
            lines.append("| " + " | ".join(_cell(x) for x in (
                f"`{p.name}`", p.symbol, p.unit, default, _range_text(p), _fit_text(p),
                _where(p), desc)) + " |")
    old = [(a, p) for p in table for a in p.aliases]
    if old:
        lines += ["", "## Old names", "",
                  "Still read, with a warning naming the new one; an attribute is the Python",
                  "property that gives the same quantity.", "",
                  "| old name | where | name |", "|---|---|---|"]
        for a, p in old:
            where = {"uncertainty": "a parameters file's `[uncertainty]`",
                     "params": "a parameters file's `[model]`", "device": "a device file",
                     "attribute": "Python attribute"}[a.where]
            lines.append(f"| `{a.name}` | {where} | `{p.name}` |")
    lines += [
        "", "## Adding a parameter", "",
        "Add its row to `exolog/model/table.py` (the module's docstring says how, also for",
        "values that are not numbers and for renaming), the field to the dataclass that holds",
        "it, and run `python -m exolog.model` to rewrite the schemas and this page.", "",
    ]
    return "\n".join(lines)


def dump_json(doc: dict[str, Any]) -> str:
    """A schema as the file holds it."""
    return json.dumps(doc, indent=2, ensure_ascii=False) + "\n"


def rendered(table: Iterable[Parameter] = PARAMETERS) -> dict[str, str]:
    """``{relative path: text}`` of every file written from the table."""
    table = tuple(table)
    return {FILES[0]: dump_json(params_schema(table)), FILES[1]: dump_json(device_schema(table)),
            FILES[2]: parameters_markdown(table)}
