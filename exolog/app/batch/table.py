"""The fleet's table: ``sessions.parquet``, read, merged and written whole.

One row per session (per distinct sha256). Rows are sorted by device, start time
and file, and the columns put the session's facts first, so the same inputs give
the same table whatever ran them. The file is written to a temporary file beside
it, then renamed (:func:`exolog.fileio.atomic_write`): a batch stopped half-way
leaves the previous table as it was.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from ...errors import UsageError
from ...fileio import atomic_write

TABLE_NAME = "sessions.parquet"
#: Columns in this order first; the others follow in the order they first appear.
LEADING = ("file", "sha256", "settings_sha256", "device_id", "start_time_utc", "duration_s",
           "load_kg", "controller", "muscle_model", "error", "error_class")
SORT_KEYS = ("device_id", "start_time_utc", "file")


def read_table(path: Path) -> Any:
    """The table at ``path`` as a pandas DataFrame, or ``None`` if there is none."""
    import pandas as pd

    if not path.exists():
        return None
    try:
        return pd.read_parquet(path)
    except Exception as exc:  # noqa: BLE001 - pyarrow raises several kinds
        raise UsageError(f"{path}: cannot read the existing table ({type(exc).__name__}: "
                         f"{' '.join(str(exc).split())[:160]}); move it away, or run with "
                         "--force to rebuild it") from None


def records(df: Any) -> list[dict[str, Any]]:
    """Rows of a table as plain dicts: missing values as ``None``, lists as lists."""
    out = []
    for rec in df.astype(object).where(df.notna(), None).to_dict(orient="records"):
        w = rec.get("warnings")
        if w is not None and not isinstance(w, list):
            rec["warnings"] = list(w)
        out.append(rec)
    return out


def _key(row: dict[str, Any]) -> tuple:
    def part(v: Any) -> tuple:
        if v is None or (isinstance(v, float) and math.isnan(v)):
            return (1, "")
        return (0, v.isoformat() if hasattr(v, "isoformat") else str(v))
    return tuple(part(row.get(k)) for k in SORT_KEYS)


def frame(rows: list[dict[str, Any]]) -> Any:
    """The table of ``rows``: sorted, leading columns first."""
    import pandas as pd

    rows = sorted(rows, key=_key)
    names: dict[str, None] = dict.fromkeys(LEADING)
    for r in rows:
        names.update(dict.fromkeys(r))
    df = pd.DataFrame.from_records(rows, columns=list(names))
    for c in df.columns:
        df[c] = _typed(c, df[c])
    return df


#: Columns of text (an all-empty column of these stays text, not numbers).
TEXT = ("file", "sha256", "settings_sha256", "device_id", "controller", "muscle_model",
        "error", "error_class", "missing_topics", "identify_reported_from",
        "motor_energy_source", "limiting_resource")


#: Whole-number columns (counts, bytes).
INTEGERS = ("size_bytes", "bytes_lost", "cycles_complete", "cycles_that_fit")


def _typed(name: str, col: Any) -> Any:
    """One dtype a column, whatever mix of values and gaps the rows gave it.

    Counts and flags keep their kind with gaps (pandas' nullable ``Int64`` and
    ``boolean``), so a table read back and merged with new rows has the schema of
    one written at once.
    """
    import pandas as pd

    if name == "start_time_utc":
        return pd.to_datetime(col, utc=True)
    if name == "warnings" or name in TEXT:
        return col if name == "warnings" else col.astype(object).where(col.notna(), None)
    vals = [v for v in col if v is not None and not (isinstance(v, float) and v != v)]
    if name.endswith("_identifiable") or name == "truncated" or (
            vals and all(isinstance(v, (bool, np.bool_)) for v in vals)):
        return col.astype("boolean")
    if name in INTEGERS or name.startswith("quality_") and name != "quality_longest_gap_s":
        return pd.to_numeric(col).astype("Int64")
    if all(isinstance(v, (int, float, np.number)) for v in vals):
        return col.astype("float64")
    return col


def write_table(path: Path, df: Any) -> Path:
    """Write ``df`` as Parquet at ``path``, whole or not at all."""
    return atomic_write(path, lambda fh: df.to_parquet(fh, index=False))
