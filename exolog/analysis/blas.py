"""One BLAS thread while an analysis runs.

numpy's and scipy's OpenBLAS start a thread per core and keep them spinning between
calls. The analyses call BLAS on tall, thin matrices (DIDIM's 180,000 x 6
Jacobian, IDIM's regressors), where the threads gain nothing, and DIDIM already
runs its Jacobian's columns in threads of its own: on the 1 h log the spinning
threads cost DIDIM 0.7 s of CPU of 1.6 s (same result bit for bit, one thread or
two). threadpoolctl limits the libraries loaded in the process, whichever they are,
and restores them afterwards, so a caller's own BLAS setting survives.
"""

from __future__ import annotations

from contextlib import contextmanager
from typing import Iterator


@contextmanager
def one_blas_thread() -> Iterator[None]:
    """Run the ``with`` block with BLAS limited to one thread (restored after)."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        yield
