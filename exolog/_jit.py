"""Compile the per-sample kernels with numba when it pays.

The kernels are plain Python over floats and numpy arrays. Numba compiles them
(cached on disk after the first run); with ``EXOLOG_NO_JIT=1`` or without numba
they run as ordinary Python, which the tests use to check both give one answer.

Four decorators:

``njit`` / ``njit(signature)``
    A compiled kernel. With an explicit signature numba compiles exactly one
    specialisation, when the module is imported (from the disk cache after the
    first run), instead of one per combination of argument types met at run time.
``jitable``
    A helper that stays an ordinary Python function, so numpy code can call it on
    whole arrays, and that compiled kernels call (and inline) on scalars. The
    plant's equations are written once this way (:mod:`exolog.dynamics.plant`).
``kernel(signature)``
    A top-level loop that runs compiled once numba's cache holds it, and until then
    as Python while the process has asked little of it (:meth:`Kernel.for_work`).
    Compiling the simulator's loops costs seconds of CPU once per install, while a
    session of a few thousand ticks runs in Python in a few tenths of a second: the
    bundled sessions and the test suite never wait for the compiler, and an
    hour-long log pays it once (cached).
``tiered(python, work, compile_from)``
    The same for a kernel its callers call directly: each call measures its job
    (``work(*args)``) and runs ``python``, an implementation giving the same
    results bit for bit (plain Python, ``struct``, ``re`` or numpy), until the
    process's work reaches ``compile_from`` or numba's cache holds the kernel.
    ``tests/test_tiers.py`` holds every pair of tiers to one answer.

``EXOLOG_JIT=1`` compiles every job (benchmarks, the equivalence tests).
"""

from __future__ import annotations

import hashlib
import inspect
import os
from pathlib import Path
from typing import Any, Callable

_DISABLED = os.environ.get("EXOLOG_NO_JIT", "") not in ("", "0")
_ALWAYS = os.environ.get("EXOLOG_JIT", "") not in ("", "0")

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

#: Work (ticks times integration steps a tick) from which a :class:`Kernel` compiles.
#: Measured on the closed loop: about 80 µs a tick-step as Python, against a compile
#: of several seconds of CPU (once; then the disk cache loads it in a few tenths).
COMPILE_FROM_WORK = 20_000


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


class Kernel:
    """A loop run as Python for small jobs, compiled by numba (once, cached) for large ones.

    ``func`` is what numba compiles; ``python`` (default ``func`` itself) is what
    runs below the threshold, which must give the same results.
    """

    def __init__(self, func: Callable[..., Any], signature: str | None,
                 python: Callable[..., Any] | None = None,
                 work: Callable[..., int] | None = None,
                 compile_from: int = COMPILE_FROM_WORK) -> None:
        self.py_func = func
        self.python = func if python is None else python
        self.signature = signature
        self.work = work
        self.compile_from = compile_from
        self._compiled: Callable[..., Any] | None = None
        self._marked = False
        self._work = 0
        self._cached: bool | None = None
        self.__doc__ = func.__doc__
        self.__name__ = func.__name__
        self.__qualname__ = func.__qualname__
        self.__module__ = func.__module__

    @property
    def compiled(self) -> Callable[..., Any]:
        """The numba-compiled loop (compiled, or loaded from the cache, on first use).

        Without a signature numba compiles on the first call, for its argument types.
        """
        if _numba is None:
            return self.python
        if self._compiled is None:
            if self.signature is None:
                self._compiled = _numba.njit(**_OPTIONS)(self.py_func)
            else:
                self._compiled = _numba.njit(self.signature, **_OPTIONS)(self.py_func)
                self._mark()
        return self._compiled

    def _mark(self) -> None:
        """Leave the marker saying numba's cache holds the loop (once a process)."""
        if self._marked:
            return
        self._marked = True
        marker = self._marker()
        if marker is not None:
            try:
                marker.parent.mkdir(parents=True, exist_ok=True)
                marker.touch()
            except OSError:  # a read-only install: numba cannot cache there either
                pass

    def _marker(self) -> Path | None:
        """A file saying numba's cache holds this loop for the current sources.

        Numba keys its cache on the loop's own file; the marker's name also carries
        the size and time of every module beside it (the helpers the loop inlines),
        so an edited helper sends the loop back to the Python tier until recompiled.
        """
        src = Path(inspect.getsourcefile(self.py_func) or "")
        if not src.is_file():
            return None
        stamps = [(f.name, f.stat().st_mtime_ns, f.stat().st_size)
                  for f in sorted(src.parent.glob("*.py"))]
        digest = hashlib.sha1(repr((_numba.__version__, stamps)).encode()).hexdigest()[:16]
        root = Path(_numba.config.CACHE_DIR) if _numba.config.CACHE_DIR else \
            src.parent / "__pycache__"
        return root / f"exolog-{src.stem}.{self.__name__}-{digest}.compiled"

    def compiles_for(self, work: int) -> bool:
        """Whether a job of ``work`` units (tick-steps, bytes, ...) runs compiled.

        It does once the work this process asked of the loop, this job included,
        reaches ``compile_from``: one long session, or many short ones (a plan's
        Monte Carlo cycles) alike.
        """
        if _numba is None:
            return False
        if _ALWAYS or self._compiled is not None or self._work + work >= self.compile_from:
            return True
        if self._cached is None:  # once a process: is the compiled loop on disk already?
            marker = self._marker()
            self._cached = marker is not None and marker.exists()
        return self._cached

    def for_work(self, work: int) -> Callable[..., Any]:
        """The loop to run for a job of ``work`` units (counted, see above)."""
        run = self.compiled if self.compiles_for(work) else self.python
        self._work += work
        return run

    def __call__(self, *args: Any) -> Any:
        """Run the job on the tier its size asks for (``work(*args)``; Python without)."""
        if self.work is None:
            return self.python(*args)
        run = self.for_work(int(self.work(*args)))
        if run is self.python:
            return run(*args)
        out = run(*args)
        self._mark()  # numba compiled (and cached) it for these argument types
        return out


def kernel(signature: str) -> Callable[[Callable[..., Any]], Kernel]:
    """Decorate a top-level loop as a :class:`Kernel` with an explicit numba signature."""
    def decorate(func: Callable[..., Any]) -> Kernel:
        return Kernel(func, signature)
    return decorate


def tiered(python: Callable[..., Any], work: Callable[..., int], compile_from: int,
           signature: str | None = None) -> Callable[[Callable[..., Any]], Kernel]:
    """Decorate a kernel as a :class:`Kernel` its callers call directly.

    Parameters
    ----------
    python
        The small-input implementation: the same results as the kernel, bit for bit.
    work
        The size of a job from the call's arguments (bytes, samples, ...).
    compile_from
        Work a process runs as ``python`` before numba compiles the kernel: about
        what costs as much CPU as compiling it (measured, see the call sites).
    signature
        Numba's signature; None: the argument types of the first compiled call.
    """
    def decorate(func: Callable[..., Any]) -> Kernel:
        return Kernel(func, signature, python=python, work=work, compile_from=compile_from)
    return decorate
