"""The post-session report: the analyses' results gathered, then drawn and written.

``exolog.report`` is both this package and the library's report function
(:func:`report`): calling the package calls that function. A package module
becomes an attribute of ``exolog`` as soon as it is imported, so a plain function
of the same name would be replaced by the module; a callable module keeps
``exolog.report(sessions, out_dir)`` working either way. The report sits above the
API (it gathers the analyses' results), so its entry point lives here, not in
:mod:`exolog.api`.
"""

from __future__ import annotations

import sys
import types
from pathlib import Path
from typing import TYPE_CHECKING, Any, Sequence

if TYPE_CHECKING:
    from ..dynamics.device import DeviceSettings
    from ..analysis.plan import Task
    from ..dynamics.physics import DeviceParams
    from ..io.session import SessionLog

__all__ = ["report"]


def report(sessions: "Sequence[SessionLog | str | Path]", out_dir: str | Path,
           formats: Sequence[str] = ("html", "pdf", "json"),
           params: "DeviceParams | None" = None, device: "DeviceSettings | None" = None,
           task: "Task | None" = None) -> Any:
    """Write the post-session report of ``sessions`` into ``out_dir``.

    Parameters
    ----------
    sessions : logs, or paths of logs, reported together.
    out_dir : the folder the report's files are written into.
    formats : any of ``"html"``, ``"pdf"``, ``"json"``.
    params, device : identified parameters and the device settings (defaults if None).
    task : a planned task whose front and settings the report adds.
    """
    # matplotlib is loaded here, on first use: importing exolog.report stays cheap
    from .render import build_report

    return build_report(list(sessions), Path(out_dir), formats=tuple(formats), params=params,
                        device=device, task=task)


class _CallableModule(types.ModuleType):
    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        return report(*args, **kwargs)


sys.modules[__name__].__class__ = _CallableModule
