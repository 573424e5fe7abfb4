"""exolog: session logs of a hybrid elbow exoskeleton.

The library's front is :mod:`exolog.api`, re-exported here: :func:`open_log`,
:func:`identify`, :func:`resimulate`, :func:`energy`, :func:`autonomy`,
:func:`plan`, and the readers :func:`load_params`, :func:`load_device`,
:func:`load_task`; :func:`report` comes from :mod:`exolog.report`. The layers, in
the order data flows, are drawn in docs/ARCHITECTURE.md: :mod:`exolog.model` (the
parameter table), :mod:`exolog.io` (records → sessions), :mod:`exolog.dynamics`
(the plant, the controllers, the simulator), :mod:`exolog.analysis` (resim,
identify, energy, autonomy, plan), :mod:`exolog.api`, :mod:`exolog.app` (batches
and fleets), :mod:`exolog.report`, :mod:`exolog.cli`.

Importing exolog is cheap: the names are resolved on first use, so a script that
only reads logs never loads scipy, and nothing loads matplotlib until a report
is drawn.
"""

from __future__ import annotations

import importlib
from typing import Any

from ._version import __version__
from .errors import (ConfigError, DataQualityError, ExologError, LogContentError, LogError,
                     UsageError)

_API = ("open_log", "load_params", "load_device", "load_task", "identify", "resimulate",
        "energy", "autonomy", "plan", "report")
__all__ = [*_API, "ExologError", "LogError", "LogContentError", "DataQualityError",
           "ConfigError", "UsageError", "__version__"]


def __getattr__(name: str) -> Any:
    # PEP 562: the API functions come from exolog.api on first use.
    if name == "report":
        # the report package is callable: exolog.report(sessions, out_dir)
        return importlib.import_module(".report", __name__)
    if name in _API:
        from . import api

        return getattr(api, name)
    raise AttributeError(f"module 'exolog' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
