"""The post-session report: the analyses' results gathered, then drawn and written.

``exolog.report`` is both this package and the library's report function (see
:func:`exolog.api.report`): calling the package calls that function. A package
module becomes an attribute of ``exolog`` as soon as it is imported, so a plain
function of the same name would be replaced by the module; a callable module
keeps ``exolog.report(sessions, out_dir)`` working either way.
"""

from __future__ import annotations

import sys
import types
from typing import Any


class _CallableModule(types.ModuleType):
    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        from ..api import report

        return report(*args, **kwargs)


sys.modules[__name__].__class__ = _CallableModule
