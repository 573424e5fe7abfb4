"""``python -m exolog.model [--check] [--root DIR]``: write the files built from the table.

Writes ``schemas/exolog.Params.json``, ``schemas/exolog.Device.json`` and
``docs/parameters.md`` of the checkout this package sits in (or of ``DIR``);
``--check`` writes nothing and exits 1 if any of them differs from the table.
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

from .files import rendered

ROOT = Path(__file__).resolve().parents[2]


def _write(path: Path, text: str) -> None:
    """Whole or not at all: a temporary file in the same folder, then a rename."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


def main(argv: list[str]) -> int:
    check = "--check" in argv
    root = Path(argv[argv.index("--root") + 1]) if "--root" in argv else ROOT
    stale = []
    for rel, text in rendered().items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        old = path.read_text(encoding="utf-8") if path.exists() else None
        if old == text:
            continue
        stale.append(rel)
        if not check:
            _write(path, text)
            print(f"wrote {rel}", file=sys.stderr)
    if check and stale:
        print(f"out of date with exolog/model/table.py: {', '.join(stale)}; run "
              "python -m exolog.model", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
