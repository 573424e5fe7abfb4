"""CSV and LabVIEW LVM tables through a channel mapping (pandas).

An optional unit row under the header supplies units the mapping leaves out;
LVM's header gives the start time and decimal separator. Input is bounded before
pandas sees it: a line longer than :data:`MAX_LINE_BYTES` is refused naming its
line, and a time column that is mostly not numbers (a duplicated header, garbage)
fails fast naming the first bad line, instead of being dropped row by row.
"""

from __future__ import annotations

import warnings
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError, LogContentError, LogError
from .decoded import DecodedLog, assemble_topics
from .mapping import ChannelMapping, parse_time, times_ns
from .reader import open_regular

__all__ = ["MAX_LINE_BYTES", "read_text"]

#: Longest line a CSV/LVM table may have (a row of a few dozen numbers is ~1 kB).
MAX_LINE_BYTES = 64 * 1024
#: Share of rows whose time may be missing before the time column counts as garbage.
_MAX_BAD_TIME_SHARE = 0.1
_NO_TIME = np.iinfo(np.int64).min


def _check_lines(path: Path) -> None:
    """Refuse a table with a line longer than :data:`MAX_LINE_BYTES` (reading in blocks)."""
    with open_regular(path) as fh:
        line, run = 1, 0
        while True:
            block = fh.read(1 << 20)
            if not block:
                return
            start = 0
            while True:
                nl = block.find(b"\n", start)
                if nl < 0:
                    run += len(block) - start
                    break
                run += nl - start
                if run > MAX_LINE_BYTES:
                    break
                line += 1
                run, start = 0, nl + 1
            if run > MAX_LINE_BYTES:
                raise LogError(f"line {line} is longer than {MAX_LINE_BYTES // 1024} kB; not "
                               "a table of samples (one row per time step)", path)


def _lvm_header(path: Path) -> tuple[int, dict[str, str]]:
    """Lines before the column header of an LVM file, and its header fields."""
    fields: dict[str, str] = {}
    ends = 0
    with open(path, encoding="latin-1") as fh:
        for i, line in enumerate(fh):
            cells = line.rstrip("\r\n").split("\t")
            if cells[0].startswith("***End_of_Header***"):
                ends += 1
                if ends == 2:
                    return i + 1, fields
                continue
            if len(cells) > 1 and cells[0] and cells[0] not in fields:
                fields[cells[0]] = cells[1]
            if i > 10000:
                break
    if ends == 1:
        return 0, fields  # a header-less data part follows ...
    raise LogError("not a LabVIEW measurement file: no ***End_of_Header*** line", path)


def _table(path: Path, m: ChannelMapping, problems: list[tuple[str, str]]
           ) -> tuple[Any, dict[str, str], str, int | None, int]:
    """The table as strings, its unit row, decimal mark, start time and header lines."""
    import pandas as pd

    skip, sep, decimal, start = m.skip_rows, m.delimiter, m.decimal, m.start_time_ns
    if m.format == "lvm":
        skip, hdr = _lvm_header(path)
        sep = sep or {"Tab": "\t", "Comma": ",", "Semicolon": ";"}.get(
            hdr.get("Separator", "Tab"), "\t")
        decimal = hdr.get("Decimal_Separator", decimal) or decimal
        if start is None and "Date" in hdr and "Time" in hdr:
            t = hdr["Time"].replace(",", ".")
            start = parse_time(f"{hdr['Date'].replace('/', '-')}T{t}", "LVM header", path)
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            df = pd.read_csv(path, sep=sep or None, decimal=decimal, skiprows=skip,
                             engine="python" if sep is None else "c", dtype=str,
                             skipinitialspace=True, on_bad_lines="warn")
    except (ValueError, pd.errors.ParserError, UnicodeDecodeError) as exc:
        raise LogError(f"not a readable {m.format.upper()} table ({exc})", path) from None
    skipped = [str(w.message).strip() for w in caught if "Skipping line" in str(w.message)]
    if skipped:
        problems.append(("rows", f"rows with the wrong number of cells skipped: "
                                 f"{skipped[0].splitlines()[0]}"))
    df.columns = [str(c).strip() for c in df.columns]
    units: dict[str, str] = {}
    first_line = skip + 2  # 1-based file line of the first data row
    if m.unit_row and len(df):
        units = {c: str(df.iloc[0][c]).strip() for c in df.columns
                 if isinstance(df.iloc[0][c], str)}
        df = df.iloc[1:]
        first_line += 1
    return df, units, decimal, start, first_line


def _numbers(df: Any, col: str, decimal: str) -> np.ndarray:
    import pandas as pd

    s = df[col].fillna("").str.strip()
    if decimal != ".":
        s = s.str.replace(decimal, ".", regex=False)
    return pd.to_numeric(s, errors="coerce").to_numpy(dtype=np.float64)


def _time_column(path: Path, m: ChannelMapping, df: Any, decimal: str, start: int | None,
                 first_line: int, problems: list[tuple[str, str]]) -> np.ndarray:
    """Stamps (int64 ns) of every row; rows without a time get :data:`_NO_TIME`."""
    mm = replace(m, start_time_ns=start)
    if m.time_unit == "datetime":
        return times_ns(df[m.time].to_numpy(dtype=object), mm, problems, m.time, path)
    tv = _numbers(df, m.time, decimal)
    bad_t = ~np.isfinite(tv)
    if bad_t.any():
        i = int(np.argmax(bad_t))
        where = f"line {first_line + i}: {df[m.time].iloc[i]!r}"
        if bad_t.mean() > _MAX_BAD_TIME_SHARE:
            raise LogContentError(f"time column {m.time!r} is not numbers in "
                                  f"{int(bad_t.sum())} of {len(tv)} rows (first at {where}); "
                                  "fix the file or the mapping's time/time_unit", path)
        problems.append(("time", f"{int(bad_t.sum())} rows without a time dropped (first "
                                 f"at {where})"))
    try:
        t = times_ns(tv, mm, problems, m.time, path)
    except LogContentError as exc:
        raise LogContentError(exc.message.replace(", row ", ", data row "), path) from None
    return np.where(bad_t, _NO_TIME, t)


def read_text(path: Path, m: ChannelMapping) -> DecodedLog:
    """A CSV or LVM table through mapping ``m`` (module docstring)."""
    _check_lines(path)
    problems: list[tuple[str, str]] = []
    df, units, decimal, start, first_line = _table(path, m, problems)
    cols = list(df.columns)
    if m.time not in cols:
        raise LogContentError(f"{m.name}: time column {m.time!r} is not in the file; it has: "
                              f"{', '.join(cols)}; fix the mapping", path)
    t = _time_column(path, m, df, decimal, start, first_line, problems)
    keep = t != _NO_TIME
    per_signal: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for sig, src in m.signals.items():
        if src.column not in cols:
            raise LogContentError(f"{m.name}: signals.{sig}: column {src.column!r} is not in "
                                  f"the file; it has: {', '.join(cols)}; fix the mapping", path)
        assert src.column is not None  # one of the file's columns (checked above)
        unit = units.get(src.column) if src.unit is None else None
        cell = df[src.column]
        # An empty cell is "no sample" (a slower signal's row), unlike a NaN token.
        present = keep & ~(cell.isna() | (cell.str.strip() == "")).to_numpy()
        vals = _numbers(df, src.column, decimal)[present]
        if present.any() and not np.isfinite(vals).any() and \
                not cell[present].str.strip().str.lower().isin(["nan", "inf", "-inf"]).all():
            example = cell[present].iloc[0]
            raise ConfigError(f"signals.{sig}: column {src.column!r} of {path} holds text "
                              f"(e.g. {example!r}), not numbers; map a numeric column",
                              m.path)
        if not present.any():
            problems.append(("field", f"signals.{sig}: column {src.column!r} is empty "
                                      "(not logged)"))
            continue
        try:
            per_signal[sig] = (t[present], src.convert(vals, unit))
        except ConfigError:
            raise ConfigError(f"signals.{sig}: the unit row of {path} gives column "
                              f"{src.column!r} the unit {unit!r}, which is not a unit of this "
                              "signal; give unit = ... in the mapping", m.path) from None
    topics = assemble_topics(path, per_signal, m, problems)
    return DecodedLog(path, m, None, topics, problems, None, 0, path.stat().st_size, [])
