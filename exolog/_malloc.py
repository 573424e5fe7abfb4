"""Giving freed memory back to the operating system (glibc's ``malloc_trim``).

A log is decoded in thousands of small pieces (one per chunk and topic, tens of kB
each), which glibc serves from its heap; joined into grid-long arrays they are
freed, but the heap keeps their pages (the process's memory does not shrink) while
the joined arrays, too big for the heap, get pages of their own. Reading an 8 h
log so held its raw samples twice over. :func:`trim` returns the heap's free pages,
as ``distributed``'s workers do for the same reason; elsewhere than glibc it does
nothing (other allocators return memory themselves or cannot be asked).
"""

from __future__ import annotations

import ctypes
import ctypes.util
from functools import lru_cache
from typing import Any

__all__ = ["trim"]


@lru_cache(maxsize=1)
def _libc() -> Any:
    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name) if name else None
    except OSError:
        return None
    return libc if libc is not None and hasattr(libc, "malloc_trim") else None


def trim() -> None:
    """Return the heap's free pages to the system (glibc; elsewhere a no-op)."""
    libc = _libc()
    if libc is not None:
        libc.malloc_trim(0)
