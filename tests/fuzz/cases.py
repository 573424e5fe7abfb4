"""The four families of hostile cases, each drawn from a seeded ``random.Random``.

A case is a folder of input files and one or more command lines run in it. The
same seed gives the same cases, byte for byte, on any machine.

* ``bytes``: an MCAP log damaged at the byte level (cut, flipped, overwritten,
  inserted, deleted, duplicated, zeroed ranges).
* ``content``: a structurally valid MCAP whose messages say odd things (facts no
  device has, NaN, strings, deep JSON, huge numbers, stamps out of order, missing
  or unknown topics and schemas).
* ``side``: bad parameters, device, task and mapping files (wrong types and
  ranges, unknown keys, deep nesting, huge, binary, empty, not a regular file).
* ``cli``: odd command lines (out-of-range numbers, outputs onto inputs through
  links, folders that do not exist or are files, unknown options, odd paths).
"""

from __future__ import annotations

import json
import os
import random
import shutil
from dataclasses import dataclass, field
from pathlib import Path

from .corpus import Corpus

FAMILIES = ("bytes", "content", "side", "cli")


@dataclass
class Case:
    """Inputs written in ``folder`` and the command lines to run there."""

    family: str
    index: int
    folder: Path
    runs: list[list[str]]
    inputs: list[str] = field(default_factory=list)
    note: str = ""


# -- commands over a log ------------------------------------------------------------------
def _log_commands(rng: random.Random, log: str, extra: list[str] | None = None,
                  n: int = 2) -> list[list[str]]:
    """``n`` commands over ``log``: info always, then some of the others."""
    extra = extra or []
    others = [
        ["resim", log, "--json"],
        ["energy", log, "--json"],
        ["autonomy", log],
        ["identify", log, "--method", "idim"],
        ["export", log, "--to", "csv", "-o", "out.csv"],
        ["convert", log, "-o", "out.mcap"],
        ["resim", log, "-o", "resim.mcap"],
        ["info", log, "--strict"],
    ]
    runs = [["info", log, *extra]]
    for cmd in rng.sample(others, k=max(0, n - 1)):
        runs.append([*cmd, *extra])
    return runs


# -- family 1: byte damage ------------------------------------------------------------------
def _damage(rng: random.Random, data: bytes) -> tuple[bytes, str]:
    n = len(data)
    op = rng.choice(["cut", "flip", "overwrite", "insert", "delete", "dup", "zero", "many"])
    a = rng.randrange(n)
    if op == "cut":
        return data[:a], f"cut at {a}"
    if op == "flip":
        b = bytearray(data)
        for _ in range(rng.randint(1, 8)):
            i = rng.randrange(n)
            b[i] ^= 1 << rng.randrange(8)
        return bytes(b), "bit flips"
    if op == "overwrite":
        k = rng.randint(1, 64)
        return data[:a] + rng.randbytes(k) + data[a + k:], f"overwrite {k} at {a}"
    if op == "insert":
        k = rng.randint(1, 64)
        return data[:a] + rng.randbytes(k) + data[a:], f"insert {k} at {a}"
    if op == "delete":
        k = rng.randint(1, 256)
        return data[:a] + data[a + k:], f"delete {k} at {a}"
    if op == "dup":
        k = rng.randint(1, 512)
        return data[:a] + data[a:a + k] * 2 + data[a + k:], f"duplicate {k} at {a}"
    if op == "zero":
        k = rng.randint(1, 512)
        return data[:a] + bytes(min(k, n - a)) + data[a + k:], f"zero {k} at {a}"
    out = data
    for _ in range(3):
        out, _note = _damage(rng, out) if len(out) > 16 else (out, "")
    return out, "several"


def bytes_case(rng: random.Random, corpus: Corpus, case: Case) -> None:
    src = rng.choice(corpus.logs)
    data, note = _damage(rng, src.read_bytes())
    (case.folder / "log.mcap").write_bytes(data)
    case.inputs = ["log.mcap"]
    case.runs = _log_commands(rng, "log.mcap")
    case.note = f"{src.name}: {note}"


# -- family 2: valid MCAP, bad content ------------------------------------------------------
def _deep(depth: int) -> object:
    obj: object = 1.0
    for _ in range(depth):
        obj = {"a": obj}
    return obj


ODD_VALUES = [None, "x", "", [], {}, True, -5.0, 0.0, -0.0, 1e300, -1e300, 1e15, 1e-9,
              2**63, -(2**63), 1, "NaN", [1.0, 2.0], "deep"]


def _odd(rng: random.Random) -> object:
    v = rng.choice(ODD_VALUES)
    return _deep(rng.choice([50, 2000, 100000])) if v == "deep" else v


def _edit_json(rng: random.Random, data: bytes) -> bytes:
    try:
        msg = json.loads(data)
    except ValueError:
        return data
    if not isinstance(msg, dict) or not msg:
        return data
    key = rng.choice(list(msg))
    if key == "geometry" and isinstance(msg[key], dict) and rng.random() < 0.7:
        sub = rng.choice(list(msg[key]) or ["L1_m"])
        msg[key][sub] = _odd(rng)
    elif rng.random() < 0.15:
        del msg[key]
    else:
        msg[key] = _odd(rng)
    try:
        return json.dumps(msg).encode()
    except (ValueError, RecursionError):
        return b'{"a":' * 5000 + b"1" + b"}" * 5000


def content_case(rng: random.Random, corpus: Corpus, case: Case) -> None:
    from mcap.writer import CompressionType, Writer

    msgs = list(corpus.messages)
    kind = rng.choice(["session", "samples", "one_sample", "stamps", "drop_topic",
                       "unknown_schema", "raw_garbage", "empty", "deep_payload"])
    note = kind
    topics = sorted({m[0] for m in msgs})
    if kind == "session":
        msgs = [(t, s, d, lt, _edit_json(rng, data) if t == "/exo/session" else data)
                for t, s, d, lt, data in msgs]
    elif kind == "samples":
        topic = rng.choice(topics)
        p = rng.choice([0.01, 0.2, 1.0])
        msgs = [(t, s, d, lt, _edit_json(rng, data) if t == topic and rng.random() < p
                 else data) for t, s, d, lt, data in msgs]
        note = f"samples of {topic} ({p:.0%})"
    elif kind == "one_sample":
        i = rng.randrange(len(msgs))
        t, s, d, lt, data = msgs[i]
        msgs[i] = (t, s, d, lt, _edit_json(rng, data))
        note = f"one {t} sample"
    elif kind == "stamps":
        how = rng.choice(["reverse", "shuffle", "duplicate", "zero", "huge", "jump"])
        stamps = [m[3] for m in msgs]
        if how == "reverse":
            stamps = stamps[::-1]
        elif how == "shuffle":
            rng.shuffle(stamps)
        elif how == "duplicate":
            stamps = [stamps[0]] * len(stamps)
        elif how == "zero":
            stamps = [0] * len(stamps)
        elif how == "huge":
            stamps = [2**64 - 1 - i for i in range(len(stamps))]
        else:
            k = rng.randrange(len(stamps))
            stamps = stamps[:k] + [x + 10**15 for x in stamps[k:]]
        msgs = [(t, s, d, st, data) for (t, s, d, _lt, data), st in zip(msgs, stamps)]
        note = f"stamps {how}"
    elif kind == "drop_topic":
        drop = set(rng.sample(topics, k=rng.randint(1, len(topics))))
        msgs = [m for m in msgs if m[0] not in drop]
        note = f"without {', '.join(sorted(drop))}"
    elif kind == "unknown_schema":
        topic = rng.choice(topics)
        msgs = [(t, "other.Thing" if t == topic else s, d, lt, data)
                for t, s, d, lt, data in msgs]
        note = f"{topic} under an unknown schema"
    elif kind == "raw_garbage":
        topic = rng.choice(topics)
        msgs = [(t, s, d, lt, rng.randbytes(rng.randint(0, 40)) if t == topic else data)
                for t, s, d, lt, data in msgs]
        note = f"{topic} payloads are random bytes"
    elif kind == "empty":
        msgs = []
    else:
        i = rng.randrange(len(msgs))
        t, s, d, lt, _data = msgs[i]
        depth = rng.choice([100, 5000, 200000])
        msgs[i] = (t, s, d, lt, b'{"angle_rad":' + b"[" * depth + b"]" * depth + b"}")
        note = f"one {t} payload nested {depth} deep"
    comp = rng.choice([CompressionType.ZSTD, CompressionType.LZ4, CompressionType.NONE])
    with open(case.folder / "log.mcap", "wb") as fh:
        w = Writer(fh, compression=comp, chunk_size=rng.choice([4096, 1 << 20]))
        w.start("exolog", "exolog-fuzz")
        schemas: dict[tuple[str, str], int] = {}
        channels: dict[str, int] = {}
        for t, s, d, lt, data in msgs:
            if (s, d) not in schemas:
                schemas[(s, d)] = w.register_schema(s, "jsonschema", d.encode())
            if t not in channels:
                channels[t] = w.register_channel(t, "json", schemas[(s, d)])
            w.add_message(channels[t], lt, data, lt)
        w.finish()
    case.inputs = ["log.mcap"]
    case.runs = _log_commands(rng, "log.mcap")
    case.note = note


# -- family 3: bad side files ------------------------------------------------------------------
def _toml_value(v: object) -> str:
    if v is None:
        return '"none"'
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        if v != v:
            return "nan"
        if v in (float("inf"), float("-inf")):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, (int, list)):
        return json.dumps(v)
    if isinstance(v, dict):
        return "{}"
    return json.dumps(str(v))


SIDE_VALUES = [-5.0, 0.0, -1.0, 1e300, -1e300, 1e-9, float("nan"), float("inf"), "x", [],
               [1, 2], True, 1000.0, 2**63 - 1, None, {}]


def _mutate_toml(rng: random.Random, text: str) -> tuple[str, str]:
    lines = text.splitlines()
    keyed = [i for i, ln in enumerate(lines)
             if "=" in ln and not ln.lstrip().startswith(("#", "["))]
    op = rng.choice(["value", "value", "value", "unknown_key", "unknown_table", "deep",
                     "garbage", "truncate", "empty", "huge", "binary", "dup_key"])
    if op == "value" and keyed:
        i = rng.choice(keyed)
        key = lines[i].split("=", 1)[0].strip()
        v = rng.choice(SIDE_VALUES)
        lines[i] = f"{key} = {_toml_value(v)}"
        return "\n".join(lines) + "\n", f"{key} = {_toml_value(v)}"
    if op == "unknown_key":
        return text + "\nno_such_key_kg = 1.0\n", op
    if op == "unknown_table":
        return text + "\n[no_such_table]\nx = 1\n", op
    if op == "deep":
        depth = rng.choice([20, 500, 5000])
        how = rng.choice(["array", "inline", "dotted"])
        if how == "array":
            return f"a = {'[' * depth}{']' * depth}\n" + text, f"deep {how} {depth}"
        if how == "inline":
            return "a = " + "{b = " * depth + "1" + "}" * depth + "\n" + text, f"deep {how}"
        return "[" + ".".join(["t"] * min(depth, 400)) + "]\nx = 1\n" + text, f"deep {how}"
    if op == "garbage":
        return text + "\n= = [[[ \"\n", op
    if op == "truncate":
        return text[:rng.randrange(max(1, len(text)))], op
    if op == "empty":
        return "", op
    if op == "huge":
        return text + "# " + "x" * 1_200_000 + "\n", op
    if op == "binary":
        return "\x00\xff\xfe" + text, op
    if keyed:
        i = rng.choice(keyed)
        return text + "\n" + lines[i] + "\n", op
    return text, "none"


def side_case(rng: random.Random, corpus: Corpus, case: Case) -> None:
    which = rng.choice(["params", "device", "task", "mapping"])
    src = {"params": corpus.params, "device": corpus.device, "task": corpus.task,
           "mapping": corpus.csv_mapping}[which]
    name = f"bad_{which}.toml"
    special = rng.random() < 0.08
    if special:  # not a regular file
        kind = rng.choice(["dev_zero", "dev_urandom", "fifo", "dir"])
        if kind == "fifo":
            os.mkfifo(case.folder / name)
        elif kind == "dir":
            (case.folder / name).mkdir()
        else:
            os.symlink(f"/dev/{kind[4:]}", case.folder / name)
        note = f"{which}: {kind}"
    else:
        text, note = _mutate_toml(rng, src.read_text())
        (case.folder / name).write_bytes(text.encode("utf-8", "surrogateescape"))
        note = f"{which}: {note}"
    log = rng.choice(corpus.logs)
    shutil.copy(log, case.folder / "log.mcap")
    shutil.copy(corpus.task, case.folder / "task.toml")
    shutil.copy(corpus.csv, case.folder / "run.csv")
    case.inputs = ["log.mcap", "task.toml", "run.csv"] + ([] if special else [name])
    if which == "params":
        runs = [["plan", "task.toml", "--params", name, "--samples", "3"],
                ["resim", "log.mcap", "--params", name], ["energy", "log.mcap", "--params", name]]
    elif which == "device":
        runs = [["plan", "task.toml", "--device", name, "--samples", "3"],
                ["energy", "log.mcap", "--device", name],
                ["autonomy", "log.mcap", "--device", name]]
    elif which == "task":
        runs = [["plan", name, "--samples", "3"],
                ["plan", name, "--controller", "all", "--samples", "2"]]
    else:
        runs = [["info", "run.csv", "--mapping", name],
                ["export", "run.csv", "--mapping", name, "--to", "csv"],
                ["convert", "run.csv", "--mapping", name, "-o", "out.mcap"]]
    case.runs = rng.sample(runs, k=min(2, len(runs)))
    case.note = note


# -- family 4: odd command lines ---------------------------------------------------------------
ODD_NUMBERS = ["inf", "-inf", "nan", "1e300", "-1e300", "0", "-1", "9223372036854775807",
               "10000000", "1e-300", "x", "", "0x10", "1_0", " 5 "]


def cli_case(rng: random.Random, corpus: Corpus, case: Case) -> None:
    shutil.copy(rng.choice(corpus.logs), case.folder / "log.mcap")
    shutil.copy(corpus.task, case.folder / "task.toml")
    shutil.copy(corpus.params, case.folder / "params.toml")
    shutil.copy(corpus.csv, case.folder / "run.csv")
    shutil.copy(corpus.csv_mapping, case.folder / "map.toml")
    os.link(case.folder / "log.mcap", case.folder / "hard.mcap")
    os.symlink("log.mcap", case.folder / "link.mcap")
    case.inputs = ["log.mcap", "task.toml", "params.toml", "run.csv", "map.toml"]
    num = rng.choice(ODD_NUMBERS)
    out = rng.choice(["log.mcap", "./log.mcap", "hard.mcap", "link.mcap", "task.toml",
                      "params.toml", "task.toml/out.mcap", "missing/out.mcap", ".", "",
                      "run.csv", "map.toml", "ok.mcap"])
    pool = [
        ["resim", "log.mcap", "--segment", num],
        ["plan", "task.toml", "--samples", num],
        ["plan", "task.toml", "--params", "params.toml", "--samples", num],
        ["identify", "log.mcap", "--validate", num],
        ["identify", "log.mcap", "--fixed", f"motor_gain={num}"],
        ["identify", "log.mcap", "--free", rng.choice(["", ",", "nope", "inertia_kgm2,nope"])],
        ["simulate", "lift", "-o", "sim.mcap", "--duration", num],
        ["simulate", "lift", "-o", "sim.mcap", "--seed", num, "--duration", "1"],
        ["autonomy", "log.mcap", rng.choice(["--battery-Ah", "--tank-L", "--tanks",
                                             "--tank-bar", "--min-supply-bar"]), num],
        ["info", "log.mcap", "--fact", rng.choice(["load_kg", "sample_time_s", "theta0_deg",
                                                   "geometry.L1_m", "nope", "geometry.x"])
         + "=" + num],
        ["resim", "log.mcap", "-o", out],
        ["identify", "log.mcap", "--method", "idim", "-o", out],
        ["export", "log.mcap", "--to", rng.choice(["csv", "parquet", "xls"]), "-o", out],
        ["convert", "log.mcap", "-o", out],
        ["convert", "run.csv", "--mapping", "map.toml", "-o", out],
        ["export", "run.csv", "--mapping", "map.toml", "--to", "csv"],
        ["report", "log.mcap", "--format", "json", "-o", out],
        ["report", "log.mcap", "--format", rng.choice(["", "nope", "json,json", "json,"]),
         "-o", "rep"],
        ["report", "log.mcap", "--format", "json", "--task", rng.choice(["nope.toml", "."])],
        ["info", rng.choice(["", ".", "nope.mcap", "-", "log.mcap/x", "/dev/null"])],
        ["info", "log.mcap", rng.choice(["--bogus", "--json=1", "--strict=no"])],
        [rng.choice(["nosuch", "INFO", "", "--version", "-h"])],
        ["resim", "log.mcap", "--controller", rng.choice(["nope", "", "PDG"])],
        ["plan", "task.toml", "--controller", "all", "--samples", "2"],
        # the time left, the shift and the law's settings
        ["plan", "task.toml", "--samples", "2", "--shift-h", num],
        ["plan", "task.toml", "--samples", "2", "--from",
         rng.choice(["log.mcap", "run.csv", "task.toml", "nope.mcap", "."])],
        ["plan", "task.toml", "--max-error-deg", num],  # without --optimize
        ["autonomy", "log.mcap", "--follow", "--interval", num],
        ["simulate", "drain", "-o", "sim.mcap", "--duration", "1",
         rng.choice(["--battery-soc", "--tank-bar", "--leak"]), num],
        ["resim", "log.mcap", "--controller", "suboptimal", "--settings",
         rng.choice(["task.toml", "params.toml", "nope.toml", "log.mcap", "."])],
    ]
    case.runs = [rng.choice(pool)]
    case.note = " ".join(case.runs[0])


GENERATORS = {"bytes": bytes_case, "content": content_case, "side": side_case, "cli": cli_case}


def make_case(seed: int, index: int, corpus: Corpus, folder: Path) -> Case:
    """Case ``index`` of the run seeded ``seed``, written into ``folder``."""
    rng = random.Random(f"{seed}:{index}")
    family = FAMILIES[index % len(FAMILIES)]
    folder.mkdir(parents=True, exist_ok=True)
    case = Case(family, index, folder, runs=[])
    GENERATORS[family](rng, corpus, case)
    return case
