"""A local batch on Dask's own multiprocessing scheduler (``dask.multiprocessing.get``).

The scheduler is a loop in the driver's thread and a pool of worker processes: no
scheduler server, nannies, heartbeats or comms to start, run and close, which a
``distributed.LocalCluster`` pays for before the first session and after the last
(about 3 s on 2 cores, the run's serial part). The tasks are the same as on a
cluster: a few inputs a task (:func:`~exolog.app.batch.cluster.batch_sizes`),
at most one task a worker in flight (Dask's ``chunksize=1``), so a worker holds one
session at a time and the graph only a few inputs a task.

On Linux the workers are forked from the driver once it has imported the analyses
(:func:`~exolog.app.batch.cluster.prepare_local_workers`), at once when the
pool starts; elsewhere they are spawned and import them once each. A worker ends
without Python's interpreter teardown (``multiprocessing`` ends a worker with
``os._exit``).

A worker that dies breaks the pool (``concurrent.futures`` reports it rather than
waiting for ever): the inputs whose results had not come back yet come back as
:class:`~exolog.app.batch.cluster.TaskFailed`, not reusable by the next run.
"""

from __future__ import annotations

import gc
import os
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Callable, Iterator, Sequence

from .local import call_each, local_start_method, process_stats


def _warm_up_spawned() -> None:
    """Pool initializer of spawned workers: import the analyses once, at start."""
    from .row import warm_up

    warm_up()


def _call_batch(func: Callable[..., Any], items: list[tuple],
                *shared: Any) -> tuple[int, dict[str, float], list[Any]]:
    """One task on a worker: its pid, its process figures so far, and its results."""
    results = call_each(func, items, *shared)
    return os.getpid(), process_stats(), results


class ProcessPool:
    """``workers`` local processes that Dask's multiprocessing scheduler runs tasks on."""

    def __init__(self, workers: int) -> None:
        import multiprocessing

        method = local_start_method()
        self.workers = workers
        self.forked = method == "fork"
        self._pool = ProcessPoolExecutor(
            workers, mp_context=multiprocessing.get_context(method),
            initializer=None if self.forked else _warm_up_spawned)
        # what the workers inherit is out of their collector's reach: its full
        # collections would walk (and write to, unsharing the pages) every object
        # of the imported modules in every worker (gc.freeze's documented use)
        gc.freeze()
        try:
            # start every worker now: what the caller does next (its imports) must
            # not overlap their fork (see prepare_local_workers)
            for f in [self._pool.submit(os.getpid) for _ in range(workers)]:
                f.result()
        finally:
            gc.unfreeze()  # this process collects as before
        #: Per worker pid: its CPU seconds and peak RSS as of its last task.
        self.stats: dict[int, dict[str, float]] = {}

    def run_tasks(self, func: Callable[..., Any], tasks: Sequence[list[tuple]],
                  shared: tuple, on_result: Callable[[list[Any]], None]) -> list[Any]:
        """Run ``call_each(func, items, *shared)`` for each task; the results by task.

        ``on_result`` is called (in this thread) with each task's results as it
        comes back. A task that did not come back (a worker died) gives ``None``.
        """
        import dask.multiprocessing

        done: dict[str, list[Any]] = {}

        def finished(key: str, result: Any, *_: Any) -> None:
            pid, stats, results = result
            self.stats[pid] = stats
            done[key] = results
            on_result(results)

        keys = [f"exolog-batch-{i}" for i in range(len(tasks))]
        graph = {k: (_call_batch, func, items, *shared) for k, items in zip(keys, tasks)}
        try:
            dask.multiprocessing.get(graph, keys, pool=self._pool, chunksize=1,
                                     optimize_graph=False,
                                     # (start, start_state, pretask, posttask, finish)
                                     callbacks=[(None, None, None, finished, None)])
        except BrokenProcessPool:
            pass  # the tasks not done are lost; the caller says so in their rows
        return [done.get(k) for k in keys]

    def worker_stats(self) -> dict[str, dict[str, float]]:
        """Per worker (``pid-N``): CPU seconds and peak RSS (MB) as of its last task."""
        return {f"pid-{pid}": dict(s) for pid, s in self.stats.items()}

    def close(self) -> None:
        """Wait for the workers to end."""
        self._pool.shutdown(wait=True, cancel_futures=True)


def run_on_pool(pool: ProcessPool, func: Callable[..., Any], args: Sequence[tuple],
                sizes: Iterator[int], shared: tuple,
                progress: Callable[[int, int], None] | None,
                lost: Callable[[], Any]) -> Iterator[tuple[tuple, Any]]:
    """:func:`~exolog.app.batch.cluster.run_tasks` on a :class:`ProcessPool`."""
    total = len(args)
    tasks: list[list[tuple]] = []
    todo = list(args)
    start = 0
    for n in sizes:
        tasks.append(todo[start:start + n])
        start += n
    count = [0]

    def on_result(results: list[Any]) -> None:
        count[0] += len(results)
        if progress is not None:
            progress(count[0], total)

    for items, results in zip(tasks, pool.run_tasks(func, tasks, shared, on_result)):
        if results is None:
            results = [lost()] * len(items)
            on_result(results)  # they are done too, as failures
        yield from zip(items, results)
