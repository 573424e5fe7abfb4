"""Small file helpers every stage shares: TOML input, whole-or-nothing output, JSON.

* :func:`read_toml` reads a settings file (parameters, device, task) and turns
  every way it can fail into one :class:`~exolog.errors.ConfigError` line.
* :func:`atomic_write` writes an output whole or not at all: to a temporary file
  in the same folder, then renamed over the target.
* :func:`json_safe` turns NaN and infinities into ``null`` (JSON has none) and
  numpy scalars into Python numbers.
"""

from __future__ import annotations

import math
import os
import tempfile
import tomllib
from pathlib import Path
from typing import Any, BinaryIO, Callable

import numpy as np

from .errors import ConfigError, UsageError


def read_toml(path: str | Path, what: str) -> dict[str, Any]:
    """The document of a TOML file; ``what`` names the kind of file in errors."""
    path = Path(path)
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(f"no such {what} file", path) from None
    except IsADirectoryError:
        raise ConfigError(f"is a directory, not a {what} file", path) from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"not valid TOML ({exc}); fix the syntax", path) from None
    except UnicodeDecodeError:
        raise ConfigError("not a text file (TOML is UTF-8 text)", path) from None
    except OSError as exc:
        raise ConfigError(f"cannot read ({exc.strerror})", path) from None


def atomic_write(path: str | Path, write: Callable[[BinaryIO], None]) -> Path:
    """Call ``write(fh)`` on a temporary file beside ``path``, then rename it to ``path``.

    On any error the temporary file is removed and ``path`` is left as it was. The
    file gets the ordinary permissions of a new file (the umask applies; a bare
    ``mkstemp`` file would be private).
    """
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if path.is_dir():
        raise UsageError(f"cannot write {path}: it is a directory; give a file name")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
    except FileNotFoundError:
        raise UsageError(f"cannot write {path}: the folder {folder} does not exist; "
                         "create it or write elsewhere") from None
    except PermissionError:
        raise UsageError(f"cannot write {path}: no permission to write in {folder}") from None
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return path


def json_safe(obj: Any) -> Any:
    """``obj`` with non-finite floats as ``None`` and numpy scalars as Python ones."""
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        obj = obj.item()
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    return obj
