"""The inputs of a batch: the logs its arguments name, and the workers by default.

Kept apart from the analyses so that a batch can find its logs and start its local
cluster before it imports them.
"""

from __future__ import annotations

import glob
import os
from pathlib import Path

from ...errors import UsageError

LOG_SUFFIXES = (".mcap",)


def find_logs(inputs: list[str]) -> list[Path]:
    """Every log named by ``inputs`` (files, folders searched for ``*.mcap``, globs).

    Paths are absolute and sorted; a path given twice counts once. A name that is
    neither an existing path nor a glob matching something is a :class:`UsageError`.
    """
    found: dict[Path, None] = {}
    for item in inputs:
        p = Path(item)
        if p.is_dir():
            hits = sorted(q for q in p.rglob("*") if q.suffix.lower() in LOG_SUFFIXES
                          and q.is_file())
        elif p.exists():
            hits = [p]
        elif glob.has_magic(item):
            hits = sorted(Path(q) for q in glob.glob(item, recursive=True) if Path(q).is_file())
            if not hits:
                raise UsageError(f"{item}: the pattern matches no file; check it (quote it "
                                 "so that exolog, not the shell, expands it)")
        else:
            raise UsageError(f"{item}: no such file or folder")
        for q in hits:
            found[q.resolve()] = None
    if not found:
        raise UsageError(f"no session log (*.mcap) in {', '.join(inputs)}")
    return sorted(found)


def default_workers() -> int:
    """The machine's cores (the CPU count this process may use)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)
