"""exolog's compiled kernels: C built at install time, each with its Python twin.

A few loops cannot be written as whole-array numpy: the simulator's closed loop,
DIDIM's sensitivities, the valve's lag, the MCAP record scanner. Each is written
twice, on purpose:

* in Python (the *Python tier*), the reference: plain floats or numpy, readable,
  what runs where no C compiler was available at install time, and what
  ``tests/test_tiers.py`` holds the C to;
* in C (``exolog/_native/*.c``), the same operations in the same order, compiled
  once by ``pip install`` (``setup.py``) with fused multiply-add off, so both
  tiers give the same numbers bit for bit.

Why C built at install time, rather than a JIT compiler: a JIT (numba, before)
compiles on a fresh install's first run (3-11 s of CPU) and costs every later
process about a second to import and load its cache, a third of a one-hour
re-simulation. A built library loads in a millisecond and its calls release the
GIL (ctypes), which threads of a Dask worker use.

The library is found beside this file (an installed package, or a checkout built
with ``python setup.py build_ext --inplace``), else in the installed distribution
(a checkout's tests with exolog installed from it). It is used only if it was built
from the sources beside this file (:mod:`exolog._native.digest`); otherwise the
Python tier runs and one line on stderr says how to rebuild.
``EXOLOG_NO_NATIVE=1`` runs every kernel's Python tier.
"""

from __future__ import annotations

import ctypes
import os
import sys
from contextvars import ContextVar
from pathlib import Path
from typing import Any, Callable

import numpy as np
from numpy.ctypeslib import ndpointer

from .digest import sources_digest

__all__ = ["F64", "I64", "F64A", "I64A", "I32A", "U8A", "U64A", "BOOLA", "Native", "native",
           "available", "KERNEL_THREADS", "kernel_threads"]

_HERE = Path(__file__).resolve().parent
_DISABLED = os.environ.get("EXOLOG_NO_NATIVE", "") not in ("", "0")

# Argument types of a kernel's C signature (ctypes checks each array's dtype and layout,
# so a wrong array is a TypeError, never memory read out of bounds).
F64 = ctypes.c_double
I64 = ctypes.c_int64
F64A = ndpointer(np.float64, flags="C_CONTIGUOUS")
I64A = ndpointer(np.int64, flags="C_CONTIGUOUS")
I32A = ndpointer(np.int32, flags="C_CONTIGUOUS")
U8A = ndpointer(np.uint8, flags="C_CONTIGUOUS")
U64A = ndpointer(np.uint64, flags="C_CONTIGUOUS")
BOOLA = ndpointer(np.bool_, flags="C_CONTIGUOUS")


#: Threads exolog's own kernels may split a job into (DIDIM's segments, the reader's
#: read-ahead); None: their default. A batch's session sets 1
#: (:func:`exolog.analysis.blas.one_thread`); a ``contextvars`` variable, so the setting
#: belongs to the calling thread and other threads of the process keep theirs.
KERNEL_THREADS: ContextVar[int | None] = ContextVar("exolog_kernel_threads", default=None)


def kernel_threads(default: int) -> int:
    """Threads a kernel may split its job into here: ``default`` unless limited."""
    limit = KERNEL_THREADS.get()
    return default if limit is None else min(default, limit)


def _candidates() -> list[Path]:
    """Built libraries beside this file, then in the installed distribution's files."""
    found = sorted(_HERE.glob("_lib.*.so")) + sorted(_HERE.glob("_lib.*.pyd"))
    if found:
        return found
    from importlib import metadata  # lazy: importlib.metadata, installed copies only

    return [Path(str(f.locate())) for dist in metadata.distributions(name="exolog")
            for f in dist.files or []
            if f.parent.as_posix() == "exolog/_native" and f.name.startswith("_lib.")]


def _load() -> ctypes.CDLL | None:
    """The library built from the sources beside this file, or None (see the module)."""
    if _DISABLED:
        return None
    want = sources_digest(_HERE)
    stale = None
    for path in _candidates():
        try:
            lib = ctypes.CDLL(str(path))
        except OSError:
            continue
        lib.exo_sources_digest.restype = ctypes.c_char_p
        if lib.exo_sources_digest().decode() == want:
            return lib
        stale = path
    if stale is not None:
        print(f"exolog: {stale} was built from other sources than {_HERE}; running the "
              "Python kernels (slow): rebuild with `pip install .` (or `python setup.py "
              "build_ext --inplace` in a checkout)", file=sys.stderr)
    return None


_LIB = _load()


def available() -> bool:
    """Whether the compiled kernels are in use."""
    return _LIB is not None


class Native:
    """A kernel: its C function when the library is loaded, its Python twin otherwise.

    Parameters
    ----------
    python
        The Python tier: the same arguments and results as the C function, bit for bit.
    name
        The C function's name in the library.
    restype
        Its ctypes return type (None for void).
    argtypes
        Its ctypes argument types (:data:`F64`, :data:`I64`, :data:`F64A`, ...).
    """

    def __init__(self, python: Callable[..., Any], name: str, restype: Any,
                 argtypes: list[Any]) -> None:
        self.python = python
        self.name = name
        self.c: Callable[..., Any] | None = None
        if _LIB is not None:
            func = getattr(_LIB, name)
            func.restype = restype
            func.argtypes = argtypes
            self.c = func
        self.__doc__ = python.__doc__
        self.__name__ = name

    def __call__(self, *args: Any) -> Any:
        """Run the C function (or, without the library, the Python tier)."""
        if self.c is None:
            return self.python(*args)
        return self.c(*args)


def native(name: str, restype: Any, argtypes: list[Any]) -> Callable[[Callable[..., Any]],
                                                                      Native]:
    """Decorate a kernel's Python tier with the C function that replaces it."""
    def decorate(python: Callable[..., Any]) -> Native:
        return Native(python, name, restype, argtypes)
    return decorate
