"""Small file helpers every stage shares: bounded TOML input, safe output, JSON.

* :func:`read_toml` reads a settings file (parameters, device, task, mapping) and
  turns every way it can fail into one :class:`~exolog.errors.ConfigError` line. It
  refuses, before parsing, what is not a regular file (``/dev/zero``, a FIFO) and a
  file over :data:`MAX_SETTINGS_BYTES`, and refuses tables nested deeper than
  :data:`MAX_NESTING`.
* :func:`protect_inputs` and :func:`refuse_inputs`: a command names the files it
  reads; no output may be one of them (same device and inode: symlinks and hard
  links included). :func:`atomic_write` checks it again before it renames.
* :func:`atomic_write` writes an output whole or not at all: to a temporary file
  in the same folder, then renamed over the target. :func:`output_folder` creates
  an output folder and removes it again if the command fails.
* :func:`json_safe` turns NaN and infinities into ``null`` (JSON has none) and
  numpy scalars into Python numbers.
"""

from __future__ import annotations

import contextlib
import errno
import functools
import math
import os
import stat
import tempfile
import tomllib
from pathlib import Path
from typing import Any, BinaryIO, Callable, Iterable, Iterator

from .errors import ConfigError, OutputError, UsageError

#: Largest settings file (TOML) read; the biggest real one is a few kB.
MAX_SETTINGS_BYTES = 1_000_000
#: Deepest nesting of tables and arrays in a settings file.
MAX_NESTING = 16

#: errno values that mean the output cannot be stored (not that an input is bad).
_NO_SPACE = {errno.ENOSPC, errno.EDQUOT, errno.EFBIG}


def _depth(doc: Any) -> int:
    """Deepest nesting of dicts and lists in ``doc`` (iterative: no recursion limit)."""
    deepest = 0
    stack = [(doc, 0)]
    while stack:
        obj, d = stack.pop()
        if isinstance(obj, dict):
            stack.extend((v, d + 1) for v in obj.values())
        elif isinstance(obj, list):
            stack.extend((v, d + 1) for v in obj)
        else:
            continue
        deepest = max(deepest, d + 1)
        if deepest > MAX_NESTING:
            break
    return deepest


def read_toml(path: str | Path, what: str) -> dict[str, Any]:
    """The document of a TOML file; ``what`` names the kind of file in errors."""
    path = Path(path)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise ConfigError(f"no such {what} file", path) from None
    except NotADirectoryError:
        raise ConfigError(f"no such {what} file (a part of the path is a file)", path) from None
    except OSError as exc:
        raise ConfigError(f"cannot read ({exc.strerror})", path) from None
    if stat.S_ISDIR(st.st_mode):
        raise ConfigError(f"is a directory, not a {what} file", path)
    if not stat.S_ISREG(st.st_mode):
        raise ConfigError(f"not a regular file (a device, FIFO or socket); give a {what} "
                          "file (TOML)", path)
    if st.st_size > MAX_SETTINGS_BYTES:
        raise ConfigError(f"{st.st_size:,} bytes is too large for a {what} file (at most "
                          f"{MAX_SETTINGS_BYTES:,}); is it the right file?", path)
    try:
        with path.open("rb") as fh:
            raw = fh.read(MAX_SETTINGS_BYTES + 1)
    except OSError as exc:
        raise ConfigError(f"cannot read ({exc.strerror})", path) from None
    if len(raw) > MAX_SETTINGS_BYTES:  # grew since the stat
        raise ConfigError(f"too large for a {what} file (at most {MAX_SETTINGS_BYTES:,} "
                          "bytes)", path)
    try:
        doc = tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise ConfigError("not a text file (TOML is UTF-8 text)", path) from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"not valid TOML ({exc}); fix the syntax", path) from None
    except RecursionError:
        raise ConfigError(f"nested deeper than a {what} file can be (at most "
                          f"{MAX_NESTING} levels)", path) from None
    if _depth(doc) > MAX_NESTING:
        raise ConfigError(f"tables or arrays nested deeper than {MAX_NESTING} levels; a "
                          f"{what} file is flat", path)
    return doc


# -- inputs are never outputs -----------------------------------------------------------
#: (device, inode) -> path of every file the running command reads.
_PROTECTED: dict[tuple[int, int], Path] = {}


def _identity(path: Path) -> tuple[int, int] | None:
    """``(st_dev, st_ino)`` of ``path`` (symlinks followed), None if it does not exist."""
    try:
        st = os.stat(path)
    except OSError:
        return None
    return (st.st_dev, st.st_ino)


@contextlib.contextmanager
def protect_inputs(paths: Iterable[str | Path | None]) -> Iterator[None]:
    """While inside, :func:`atomic_write` refuses to replace any of ``paths``."""
    added = []
    for p in paths:
        if p is None:
            continue
        ident = _identity(Path(p))
        if ident is not None and ident not in _PROTECTED:
            _PROTECTED[ident] = Path(p)
            added.append(ident)
    try:
        yield
    finally:
        for ident in added:
            _PROTECTED.pop(ident, None)


def input_behind(output: str | Path) -> Path | None:
    """The protected input that writing ``output`` would replace, or None."""
    output = Path(output)
    ident = _identity(output)
    if ident is not None and ident in _PROTECTED:
        return _PROTECTED[ident]
    return None


def check_output_folder(path: str | Path, missing_ok: bool = False) -> None:
    """A :class:`UsageError` now, not after the work, if ``path``'s folder cannot hold it.

    With ``missing_ok`` a folder that does not exist yet is fine (it will be made),
    as long as the path to it does not run through a file.
    """
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if path.is_dir():
        raise UsageError(f"cannot write {path}: it is a directory; give a file name")
    if folder.is_dir():
        if not os.access(folder, os.W_OK):
            raise UsageError(f"cannot write {path}: no permission to write in the folder "
                             f"{folder}")
        return
    p = folder
    while not p.exists() and p != p.parent:
        p = p.parent
    if p.exists() and not p.is_dir():
        raise UsageError(f"cannot write {path}: {p} is a file, not a folder")
    if not missing_ok:
        raise UsageError(f"cannot write {path}: the folder {folder} does not exist; create "
                         "it or write elsewhere")


def refuse_inputs(outputs: Iterable[str | Path], option: str = "-o") -> None:
    """A :class:`UsageError` (exit 2) if any of ``outputs`` is a protected input."""
    for out in outputs:
        src = input_behind(out)
        if src is not None:
            same = "" if Path(out) == src else f" (the same file as {src})"
            raise UsageError(f"{option} {out}{same} is an input of this command; exolog "
                             "never writes over its inputs: give another output name")


# -- whole-or-nothing output ------------------------------------------------------------
def _folder_error(path: Path, folder: Path, exc: OSError) -> UsageError | OutputError:
    """The error for a temporary file that cannot be made in ``folder``."""
    if isinstance(exc, FileNotFoundError):
        return UsageError(f"cannot write {path}: the folder {folder} does not exist; "
                          "create it or write elsewhere")
    if isinstance(exc, NotADirectoryError):
        return UsageError(f"cannot write {path}: {folder} is not a folder (a part of the "
                          "path is a file)")
    if isinstance(exc, PermissionError) or exc.errno == errno.EROFS:
        return UsageError(f"cannot write {path}: no permission to write in the folder "
                          f"{folder}")
    if exc.errno in _NO_SPACE:
        return OutputError(f"cannot write {path}: no space left in the folder {folder}; "
                           "nothing was written")
    return OutputError(f"cannot write {path} in the folder {folder} ({exc.strerror}); "
                       "nothing was written")


def atomic_write(path: str | Path, write: Callable[[BinaryIO], object]) -> Path:
    """Call ``write(fh)`` on a temporary file beside ``path``, then rename it to ``path``.

    On any error the temporary file is removed and ``path`` is left as it was; a
    full disk is an :class:`OutputError`. A ``path`` that is one of the command's
    inputs (:func:`protect_inputs`) is refused. The file gets the ordinary
    permissions of a new file (the umask applies; a bare ``mkstemp`` file would be
    private).
    """
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if path.is_dir():
        raise UsageError(f"cannot write {path}: it is a directory; give a file name")
    refuse_inputs([path], option="output")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
    except OSError as exc:
        raise _folder_error(path, folder, exc) from None
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        refuse_inputs([path], option="output")  # the input may have appeared meanwhile
        os.replace(tmp, path)
    except OSError as exc:
        _unlink_quietly(tmp)
        if exc.errno in _NO_SPACE:
            raise OutputError(f"cannot write {path}: no space left on its disk (or the "
                              "file size limit reached); nothing was written") from None
        raise
    except BaseException:
        _unlink_quietly(tmp)
        raise
    return path


def _unlink_quietly(path: str | Path) -> None:
    try:
        os.unlink(path)
    except OSError:
        pass


@contextlib.contextmanager
def output_folder(folder: str | Path) -> Iterator[Path]:
    """Create ``folder`` (and missing parents); remove the ones made if the body fails.

    Only folders this call created, and only while they are empty, are removed:
    a failed command leaves the file system as it found it.
    """
    folder = Path(folder)
    made: list[Path] = []
    p = folder
    while not p.exists() and p != p.parent:
        made.append(p)
        p = p.parent
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise UsageError(f"cannot write into {folder}: it is a file, not a folder") from None
    except NotADirectoryError:
        raise UsageError(f"cannot make the folder {folder}: a part of the path is a "
                         "file") from None
    except PermissionError:
        raise UsageError(f"cannot make the folder {folder}: no permission to write in "
                         f"{made[-1].parent if made else folder}") from None
    except OSError as exc:
        if exc.errno in _NO_SPACE:
            raise OutputError(f"cannot make the folder {folder}: no space left") from None
        if exc.errno == errno.EROFS:
            raise UsageError(f"cannot make the folder {folder}: read-only file "
                             "system") from None
        raise OutputError(f"cannot make the folder {folder} ({exc.strerror})") from None
    try:
        yield folder
    except BaseException:
        for d in made:  # deepest first
            try:
                d.rmdir()
            except OSError:
                break
        raise


@functools.lru_cache(maxsize=1)
def _np_scalar_types() -> tuple[type[Any], ...]:
    """numpy's scalar types, imported on first use: the command line imports this
    module before it sets how numpy starts
    (:func:`exolog.cli.process_environment_defaults`)."""
    import numpy as np

    return (np.floating, np.integer, np.bool_)


def json_safe(obj: Any) -> Any:
    """``obj`` with non-finite floats as ``None`` and numpy scalars as Python ones."""
    if isinstance(obj, _np_scalar_types()):
        obj = obj.item()
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    return obj
