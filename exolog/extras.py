"""Optional back ends, installed as extras: one line naming the extra when one is missing.

``pip install exolog`` reads v1 logs, CSV and LVM files and runs every analysis and
the report. The back ends that only some users need are extras
(``pyproject.toml``): ``ros2`` (ROS 2 bags, mcap-ros2-support), ``tdms`` (LabVIEW
TDMS, nptdms) and ``fleet`` (``exolog batch``: dask, distributed, pyarrow);
``parquet`` is ``export --to parquet`` alone. :func:`require` imports a back end's
module where it is first used and, when it is absent, raises
:class:`~exolog.errors.MissingExtraError` (exit 8) with the command that installs it.
"""

from __future__ import annotations

import importlib
from types import ModuleType

from .errors import MissingExtraError

__all__ = ["EXTRAS", "require"]

#: Each extra and the distributions it installs (as pyproject.toml lists them).
EXTRAS: dict[str, tuple[str, ...]] = {
    "ros2": ("mcap-ros2-support",),
    "tdms": ("nptdms",),
    "fleet": ("dask", "distributed", "pyarrow"),
    "parquet": ("pyarrow",),
}


def require(module: str, extra: str, what: str) -> ModuleType:
    """``import module``, or a :class:`MissingExtraError` naming ``extra``.

    Parameters
    ----------
    module : the module to import (``"nptdms"``).
    extra : the extra of exolog that installs it (a key of :data:`EXTRAS`).
    what : what needs it, for the message (``"reading TDMS files"``).
    """
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        if exc.name is not None and not module.startswith(exc.name.split(".")[0]):
            raise  # the module is there but one of its own imports is broken
        raise MissingExtraError(
            f"{what} needs {', '.join(EXTRAS[extra])}, which is not installed: "
            f"pip install 'exolog[{extra}]'") from None
