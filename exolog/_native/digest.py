"""The fingerprint of the C kernels' sources, shared by ``setup.py`` and the loader.

``setup.py`` compiles it into the library (``exo_sources_digest()``); the loader
computes it again from the sources beside the package it imports, and uses the
library only when the two agree, so a library built from older sources is never
run against newer Python code. This file imports nothing from exolog: ``setup.py``
runs it before exolog's dependencies are installed.
"""

from __future__ import annotations

import hashlib
from pathlib import Path


def source_files(folder: Path) -> list[Path]:
    """The C sources and headers the library is built from, in a fixed order."""
    return sorted([*folder.glob("*.c"), *folder.glob("*.h")], key=lambda p: p.name)


def sources_digest(folder: Path) -> str:
    """SHA-256 over the names and bytes of :func:`source_files`, as 64 hex digits."""
    h = hashlib.sha256()
    for path in source_files(folder):
        h.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()
