"""The exolog exception family.

Every error exolog raises on bad input is an :class:`ExologError`. Each subclass
writes its own one-line message naming the file, the place and the fix; only
:mod:`exolog.cli` turns them into exit codes. The exit codes are documented in the
README and fixed here so that scripts can rely on them.
"""

from __future__ import annotations

from pathlib import Path


class ExologError(Exception):
    """Root of every error exolog reports to a user."""

    #: Process exit code the CLI uses for this kind of error.
    exit_code: int = 1

    def __init__(self, message: str, path: str | Path | None = None) -> None:
        self.path = None if path is None else str(path)
        self.message = message
        super().__init__(self.__str__())

    def __str__(self) -> str:
        return f"{self.path}: {self.message}" if self.path else self.message


class LogError(ExologError):
    """A log file cannot be read: not MCAP, empty, corrupt, unknown schema."""

    exit_code = 3


class LogContentError(ExologError):
    """A log reads, but lacks what the analysis needs (a topic, enough samples)."""

    exit_code = 4


class DataQualityError(ExologError):
    """Data-quality problems (NaN, stamps backwards, out of range) under ``--strict``."""

    exit_code = 5


class ConfigError(ExologError):
    """A device, parameters or task file is wrong: unknown key, wrong type or unit."""

    exit_code = 6


class UsageError(ExologError):
    """An option value that is not allowed (for example an unknown controller name)."""

    exit_code = 2


class OutputError(ExologError):
    """An output cannot be stored: the disk is full, a write fails. Nothing partial is left."""

    exit_code = 7


class MissingExtraError(ExologError):
    """An optional part of exolog is not installed (``pip install 'exolog[EXTRA]'``)."""

    exit_code = 8
