"""Compile the per-sample kernels with numba when it is there.

The kernels are plain Python over floats and numpy arrays. Numba compiles them
(cached on disk after the first run); with ``EXOLOG_NO_JIT=1`` or without numba
they run as ordinary Python, which the tests use to check both give one answer.
"""

from __future__ import annotations

import os
from typing import Any, Callable

_DISABLED = os.environ.get("EXOLOG_NO_JIT", "") not in ("", "0")

try:  # pragma: no cover - depends on the environment
    if _DISABLED:
        raise ImportError
    import numba as _numba
except ImportError:  # pragma: no cover
    _numba = None


def njit(func: Callable[..., Any]) -> Callable[..., Any]:
    """``numba.njit(cache=True)`` or the function itself."""
    if _numba is None:
        return func
    return _numba.njit(cache=True, nogil=True)(func)


JIT_ENABLED = _numba is not None
