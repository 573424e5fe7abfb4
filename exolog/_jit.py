"""Compile the per-sample kernels with numba when it is there.

The kernels are plain Python over floats and numpy arrays. Numba compiles them
(cached on disk after the first run); with ``EXOLOG_NO_JIT=1`` or without numba
they run as ordinary Python, which the tests use to check both give one answer.

Two decorators:

``njit`` / ``njit(signature)``
    A compiled kernel. With an explicit signature numba compiles exactly one
    specialisation, when the module is imported (from the disk cache after the
    first run), instead of one per combination of argument types met at run time.
``jitable``
    A helper that stays an ordinary Python function, so numpy code can call it on
    whole arrays, and that compiled kernels call on scalars. The plant's equations
    are written once this way (:mod:`exolog.dynamics.plant`).
"""

from __future__ import annotations

import os
from typing import Any, Callable

_DISABLED = os.environ.get("EXOLOG_NO_JIT", "") not in ("", "0")

try:  # pragma: no cover - depends on the environment
    if _DISABLED:
        raise ImportError
    import numba as _numba
    from numba.extending import register_jitable as _register_jitable
except ImportError:  # pragma: no cover
    _numba = None
    _register_jitable = None

#: Options of every compiled kernel. ``error_model="numpy"``: a division by zero
#: gives inf or NaN as in numpy instead of raising, which spares each kernel the
#: code that builds the exception (compile time) and never happens on valid input.
_OPTIONS = {"cache": True, "nogil": True, "error_model": "numpy"}


def njit(*args: Any) -> Any:
    """``numba.njit`` with exolog's options, or the function itself without numba.

    Use as ``@njit`` or ``@njit("void(float64[::1], ...)")``.
    """
    if len(args) == 1 and callable(args[0]):
        func = args[0]
        return func if _numba is None else _numba.njit(**_OPTIONS)(func)

    def decorate(func: Callable[..., Any]) -> Callable[..., Any]:
        if _numba is None:
            return func
        return _numba.njit(*args, **_OPTIONS)(func)

    return decorate


def jitable(func: Callable[..., Any]) -> Callable[..., Any]:
    """Make ``func`` callable from compiled kernels; it stays a Python function."""
    if _register_jitable is None:
        return func
    return _register_jitable(func)
