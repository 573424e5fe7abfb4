"""How many threads an analysis may use: BLAS's, and the ones exolog starts itself.

numpy's and scipy's OpenBLAS start a thread per core and keep them spinning between
calls. The analyses call BLAS on tall, thin matrices (DIDIM's 180,000 x 6
Jacobian, IDIM's regressors), where the threads gain nothing, and DIDIM already
runs its Jacobian's columns in threads of its own: on the 1 h log the spinning
threads cost DIDIM 0.7 s of CPU of 1.6 s (same result bit for bit, one thread or
two). threadpoolctl limits the libraries loaded in the process, whichever they are,
and restores them afterwards, so a caller's own BLAS setting survives.

A batch of sessions is parallel over sessions (one Dask worker a core), so each
session runs on one thread: :func:`one_thread` also keeps DIDIM's segments and the
log reader's read-ahead in the calling thread (:func:`kernel_threads`). The results
are the same bit for bit.

:func:`in_threads` is the one way exolog splits a job among threads of its own
(DIDIM's segments; identification's filters, stores and Gram sums): the kernels
release the GIL.
"""

from __future__ import annotations

import contextvars
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from functools import lru_cache
from typing import Any, Callable, Iterator, Sequence, TypeVar

import numpy  # noqa: F401 - its BLAS loaded before the controller looks

from .._native import KERNEL_THREADS, kernel_threads

__all__ = ["one_blas_thread", "one_thread", "kernel_threads", "in_threads"]

T = TypeVar("T")


@lru_cache(maxsize=1)
def _controller() -> Any:
    """One threadpoolctl controller a process: finding the libraries costs a millisecond.

    numpy's and scipy's BLAS (the libraries the analyses and the kernels call) are
    loaded first, so the controller sees both.
    """
    import scipy.linalg  # noqa: F401  # lazy: scipy.linalg, BLAS limits only
    from threadpoolctl import ThreadpoolController  # lazy: threadpoolctl, BLAS limits only

    return ThreadpoolController()


@contextmanager
def one_blas_thread() -> Iterator[None]:
    """Run the ``with`` block with BLAS limited to one thread (restored after)."""
    with _controller().limit(limits=1, user_api="blas"):
        yield


@contextmanager
def one_thread() -> Iterator[None]:
    """Run the ``with`` block on this thread alone: one BLAS thread, no kernel threads.

    The setting belongs to the calling thread (a ``contextvars`` variable), so other
    threads of the process (a Dask worker's other tasks) keep theirs.
    """
    token = KERNEL_THREADS.set(1)
    try:
        with one_blas_thread():
            yield
    finally:
        KERNEL_THREADS.reset(token)


def in_threads(calls: Sequence[Callable[[], T]], threads: int) -> list[T]:
    """``[c() for c in calls]``, on up to :func:`kernel_threads` ``(threads)`` threads.

    The first call runs in the calling thread, the others each on a thread of a pool
    made for them (with the caller's context, so :func:`one_thread` reaches them);
    with one thread allowed, all run in the calling thread, in order. The calls must
    be independent (each writes only its own output), so the results do not depend on
    the number of threads. Meant for a few calls that release the GIL (C kernels,
    large numpy operations); the pool costs about 0.1 ms a thread.
    """
    threads = min(kernel_threads(threads), len(calls))
    if threads <= 1:
        return [c() for c in calls]
    with ThreadPoolExecutor(threads - 1) as ex:
        rest = [ex.submit(contextvars.copy_context().run, c) for c in calls[1:]]
        first = calls[0]()
        return [first] + [f.result() for f in rest]
