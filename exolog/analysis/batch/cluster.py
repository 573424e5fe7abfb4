"""Running one function over many inputs on Dask, one task an input.

``workers == 1`` without a scheduler runs the tasks in this process, one after the
other (Dask's synchronous scheduler in effect: no cluster to start, which takes a
second or two and a fresh import of exolog in every worker). Otherwise a
``distributed.LocalCluster`` of ``workers`` processes (one thread each: the
analyses are CPU-bound Python and numba) bound to 127.0.0.1, or the existing
cluster at ``scheduler``.

At most :func:`window` tasks are in flight: the driver holds the rows that came
back and a bounded number of futures, never one future per session of a
100,000-session batch, and a worker that dies loses only its own task (its input
comes back as a :class:`TaskFailed`).
"""

from __future__ import annotations

import contextlib
import logging
from typing import Any, Callable, Iterator, Sequence

from ...errors import UsageError

#: Seconds to wait for an existing scheduler to answer.
CONNECT_TIMEOUT_S = 10.0


class TaskFailed(Exception):
    """A task that did not come back: the worker died, or the cluster lost it."""


@contextlib.contextmanager
def dask_client(workers: int, scheduler: str | None) -> Iterator[Any]:
    """A ``distributed.Client`` (``None``: run in this process), closed at the end."""
    if scheduler is None and workers <= 1:
        yield None
        return
    try:
        from distributed import Client, LocalCluster
    except ImportError:  # pragma: no cover - a dependency
        raise UsageError("exolog batch needs dask and distributed: pip install "
                         "'dask>=2024.1' 'distributed>=2024.1'") from None
    if scheduler is not None:
        try:
            client = Client(scheduler, timeout=CONNECT_TIMEOUT_S, set_as_default=False)
        except (OSError, TimeoutError, ValueError) as exc:
            raise UsageError(f"--scheduler {scheduler}: no Dask scheduler answered within "
                             f"{CONNECT_TIMEOUT_S:g} s ({type(exc).__name__}); start one "
                             "(`dask scheduler`) or check the address") from None
        try:
            yield client
        finally:
            client.close()
        return
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                           host="127.0.0.1", dashboard_address=None,
                           silence_logs=logging.CRITICAL)
    client = Client(cluster, set_as_default=False)
    try:
        yield client
    finally:
        client.close()
        cluster.close()


def window(client: Any) -> int:
    """Tasks kept in flight: a few per worker thread, so none waits for work."""
    if client is None:
        return 1
    threads = sum(client.nthreads().values()) or 1
    return 4 * threads + 4


def run_tasks(client: Any, func: Callable[..., Any], args: Sequence[tuple],
              progress: Callable[[int, int], None] | None = None
              ) -> Iterator[tuple[tuple, Any]]:
    """Yield ``(args, func(*args))`` for each argument tuple, as the tasks finish.

    A task whose worker died yields a :class:`TaskFailed` as its result; an
    exception ``func`` raises on a worker is re-raised here (``func`` should not raise).
    """
    total = len(args)
    done = 0
    if progress is not None:
        progress(0, total)
    if client is None:
        for a in args:
            yield a, func(*a)
            done += 1
            if progress is not None:
                progress(done, total)
        return
    from distributed import as_completed
    from distributed.scheduler import KilledWorker

    todo = iter(args)
    pending: dict[Any, tuple] = {}

    def submit_next() -> Any:
        a = next(todo, None)
        if a is None:
            return None
        fut = client.submit(func, *a, pure=False)
        pending[fut] = a
        return fut

    first = [f for f in (submit_next() for _ in range(window(client))) if f is not None]
    queue = as_completed(first, loop=client.loop)
    for fut in queue:
        a = pending.pop(fut)
        try:
            result = fut.result()
        except (KilledWorker, OSError) as exc:
            result = TaskFailed(f"the worker analysing it died or was lost ({type(exc).__name__})")
        fut.release()
        nxt = submit_next()
        if nxt is not None:
            queue.add(nxt)
        done += 1
        if progress is not None:
            progress(done, total)
        yield a, result
