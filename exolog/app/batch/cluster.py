"""Running one function over many inputs on Dask, a few inputs a task.

``workers == 1`` without a scheduler runs the work in this process, one input after
the other (no cluster to start, which takes a second or two and an import of exolog
in every worker). Otherwise, by default (:data:`DEFAULT_LOCAL`), ``workers`` processes
under Dask's own multiprocessing scheduler (:mod:`.processes`: the fastest on one
machine), or a ``distributed.LocalCluster`` of ``workers`` processes (one thread each:
the analyses are CPU-bound Python and compiled kernels) bound to 127.0.0.1, or the
existing cluster at ``scheduler``. What follows is about the ``distributed`` cluster.

What a batch pays for its cluster, and how it keeps that small:

* **start**: on Linux the local workers are forked from this process once it has
  imported the analyses (:func:`local_start_method`, :func:`prepare_local_workers`);
  elsewhere every worker imports them once, when the cluster starts
  (:class:`~exolog.app.batch.worker.BatchWorker`), all workers at once;
* **per task**: a task takes a few inputs (:data:`PER_TASK`, fewer towards the end so
  that no worker waits long for the last one), and the settings every input shares
  go to the workers once (``Client.scatter``), not with every task; each session
  runs on its task's thread alone (:func:`exolog.analysis.blas.one_thread`);
* **between tasks**: the local cluster's periodic callbacks (the statistical
  profiler, health checks, monitors) run rarely or not at all (:data:`LOCAL_CONFIG`):
  each takes the GIL from a session;
* **end**: the local cluster closes while the batch writes its outputs
  (:meth:`Cluster.close_in_background`), and its workers skip Python's interpreter
  teardown.

At most :func:`window` tasks are in flight: the driver holds the results that came
back and a bounded number of futures, never one future per session of a
100,000-session batch, and a worker that dies loses only its own task (its inputs
come back as :class:`TaskFailed`).
"""

from __future__ import annotations

import logging
import threading
import time
from typing import Any, Callable, Iterator, Sequence

from ...errors import UsageError
from .local import DEFAULT_LOCAL, call_each, local_backend, local_start_method, process_stats

#: Seconds to wait for an existing scheduler to answer.
CONNECT_TIMEOUT_S = 10.0
#: Dask settings of the batch's own local cluster (documented ``distributed`` keys).
#: Each worker's event loop shares the GIL and the core with the task it runs, and
#: the scheduler and the nannies share this process's with the driver: every wake-up
#: of a periodic callback takes the GIL from a session. The defaults suit an
#: interactive cluster (a dashboard, short tasks); a batch of sessions of a tenth of
#: a second each needs none of them often. On 80 sessions this took the workers'
#: event loops from 0.6-0.7 s of CPU to 0.15 s each and the driver's from 1.25 s to
#: 0.43 s (``bench/bench_batch.py`` prints the effect on the whole batch).
LOCAL_CONFIG = {
    # the statistical profiler samples the task's stack every 10 ms
    "distributed.worker.profile.enabled": False,
    # the event loop's health check, every 20 ms in every server
    "distributed.admin.tick.interval": "1s",
    # psutil's CPU, memory and disk figures for the dashboard, every 500 ms
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.admin.system-monitor.disk": False,
    "distributed.admin.system-monitor.gil.enabled": False,
    # the memory limits (spill, pause, terminate) are still checked, every second
    # instead of every 100 ms: a session's memory does not grow that fast
    "distributed.worker.memory.monitor-interval": "1s",
    # tasks without dependencies, at most window() in flight and queued on the
    # scheduler: there is nothing to steal and no replica to drop
    "distributed.scheduler.work-stealing": False,
    "distributed.scheduler.active-memory-manager.start": False,
}


def prepare_local_workers(local: str = DEFAULT_LOCAL) -> None:
    """Import what a session's analysis needs, here, before a local cluster forks.

    Call it in the thread that goes on while the cluster starts, before starting it:
    that thread must not be importing while the cluster forks (a module lock held at
    the fork stays held in the child). Nothing to do for spawned workers, which
    import for themselves (:class:`~exolog.app.batch.worker.BatchWorker`).
    """
    if local_start_method() == "fork":
        from .row import warm_up  # lazy: the analyses, before a fork

        warm_up()
        if local == "processes":
            # the workers run dask.local's task code (a tenth of a second to import)
            import dask.multiprocessing  # noqa: F401  # lazy: dask (fleet extra)


class TaskFailed(Exception):
    """A task that did not come back: the worker died, or the cluster lost it."""


class Cluster:
    """A Dask client and the local cluster it may own, with what starting them cost.

    ``client`` is ``None`` when the batch runs in this process, a
    :class:`~exolog.app.batch.processes.ProcessPool` on ``local="processes"``,
    else a ``distributed`` client. Use as a context manager;
    :meth:`close_in_background` lets the caller go on while it closes.
    """

    def __init__(self, workers: int, scheduler: str | None, local: str = DEFAULT_LOCAL) -> None:
        self.client: Any = None
        self._cluster: Any = None
        self._closer: threading.Thread | None = None
        #: Wall seconds: starting the cluster, warming its workers up.
        self.start_s = 0.0
        self.warm_up_s = 0.0
        local = local_backend(local)
        if scheduler is None and workers <= 1:
            return
        if scheduler is None and local == "processes":
            from .processes import ProcessPool  # lazy: multiprocessing, a pool only

            t = time.perf_counter()
            self.client = ProcessPool(workers)
            self.start_s = time.perf_counter() - t
            return
        try:
            from distributed import Client, LocalCluster  # lazy: distributed (fleet extra)
        except ImportError:  # pragma: no cover - a dependency
            raise UsageError("exolog batch needs dask and distributed: pip install "
                             "'dask>=2024.1' 'distributed>=2024.1'") from None
        from .worker import BatchWorker  # lazy: distributed (fleet extra)

        t = time.perf_counter()
        if scheduler is not None:
            try:
                self.client = Client(scheduler, timeout=CONNECT_TIMEOUT_S,
                                     set_as_default=False)
            except (OSError, TimeoutError, ValueError) as exc:
                raise UsageError(f"--scheduler {scheduler}: no Dask scheduler answered "
                                 f"within {CONNECT_TIMEOUT_S:g} s ({type(exc).__name__}); "
                                 "start one (`dask scheduler`) or check the address") from None
        else:
            import dask  # lazy: dask (fleet extra)

            with dask.config.set({**LOCAL_CONFIG, "distributed.worker.multiprocessing-method":
                                  local_start_method()}):
                self._cluster = LocalCluster(n_workers=workers, threads_per_worker=1,
                                             processes=True, host="127.0.0.1",
                                             dashboard_address=None,
                                             silence_logs=logging.CRITICAL)
            self.client = Client(self._cluster, set_as_default=False)
        self.start_s = time.perf_counter() - t
        t = time.perf_counter()
        # only the batch's own workers may end without their interpreter's teardown
        self.client.register_plugin(BatchWorker(fast_exit=self._cluster is not None))
        self.warm_up_s = time.perf_counter() - t

    @property
    def forked(self) -> bool:
        """Whether the workers are this batch's own, forked from this process."""
        if self.pool is not None:
            return self.pool.forked
        return self._cluster is not None and local_start_method() == "fork"

    @property
    def pool(self) -> Any:
        """The :class:`~exolog.app.batch.processes.ProcessPool`, if that is the back end."""
        from .processes import ProcessPool  # lazy: multiprocessing, a pool only

        return self.client if isinstance(self.client, ProcessPool) else None

    @property
    def backend(self) -> str:
        """``in process``, ``processes`` or ``distributed``."""
        if self.client is None:
            return "in process"
        return "processes" if self.pool is not None else "distributed"

    def worker_stats(self) -> dict[str, dict[str, float]]:
        """Per worker: CPU seconds since it started and its peak RSS (MB)."""
        if self.client is None:
            return {}
        if self.pool is not None:
            return self.pool.worker_stats()
        return dict(self.client.run(process_stats))

    def _close(self) -> None:
        if self.client is None:
            return
        if self.pool is not None:
            self.pool.close()
            return
        if self._cluster is None:
            # a cluster that is not ours keeps running: only our plugin leaves it
            try:
                self.client.unregister_worker_plugin("exolog-batch")
            except Exception:  # noqa: BLE001 - best effort on a cluster we do not own
                pass
        self.client.close()
        if self._cluster is not None:
            self._cluster.close()

    def close_in_background(self) -> None:
        """Start closing (the caller goes on); :meth:`close` waits for the end."""
        if self._closer is None and self.client is not None:
            self._closer = threading.Thread(target=self._close, name="exolog-batch-close",
                                            daemon=True)
            self._closer.start()

    def close(self) -> None:
        """Close the client and the local cluster, and wait until they are closed."""
        if self._closer is None:
            self._close()
        else:
            self._closer.join()
        self.client = None

    def __enter__(self) -> Cluster:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def _threads(client: Any) -> int:
    """Worker threads of ``client`` (a pool's processes, a cluster's threads)."""
    from .processes import ProcessPool  # lazy: multiprocessing, a pool only

    if isinstance(client, ProcessPool):
        return client.workers
    return sum(client.nthreads().values()) or 1


def window(client: Any) -> int:
    """Tasks kept in flight: two per worker thread and two more, so none waits."""
    if client is None:
        return 1
    threads = _threads(client)
    return 2 * threads + 2


#: Inputs a task takes at most: a task's memory is one input's at a time (inputs run
#: one after the other), and its Dask overhead is shared by a few.
PER_TASK = 4


def batch_sizes(total: int, threads: int, most: int = PER_TASK) -> Iterator[int]:
    """Inputs of each task: ``most`` while there is plenty of work, then fewer, to 1.

    A task never takes more than its share of what remains over twice the threads,
    so the last tasks are short and the workers finish together.
    """
    left = total
    while left > 0:
        n = max(1, min(most, left // (2 * max(1, threads))))
        yield n
        left -= n


def run_tasks(client: Any, func: Callable[..., Any], args: Sequence[tuple],
              progress: Callable[[int, int], None] | None = None,
              shared: tuple = (), most: int = PER_TASK) -> Iterator[tuple[tuple, Any]]:
    """Yield ``(item, func(*item, *shared))`` for each item of ``args``, as tasks finish.

    ``shared`` are arguments every call takes (sent to the workers once); a task
    takes up to ``most`` items. An item whose worker died yields a
    :class:`TaskFailed` as its result; an exception ``func`` raises on a worker is
    re-raised here (``func`` should not raise).
    """
    total = len(args)
    done = 0
    if progress is not None:
        progress(0, total)
    if client is None:
        for a in args:
            yield a, func(*a, *shared)
            done += 1
            if progress is not None:
                progress(done, total)
        return
    from .processes import ProcessPool, run_on_pool  # lazy: multiprocessing, a pool only

    if isinstance(client, ProcessPool):
        yield from run_on_pool(client, func, args, batch_sizes(total, client.workers, most),
                               shared, progress, lambda: TaskFailed(
                                   "the worker process analysing it died"))
        return
    from distributed import as_completed  # lazy: distributed (fleet extra)
    from distributed.scheduler import KilledWorker  # lazy: distributed (fleet extra)

    if any(s is not None for s in shared):
        shared = tuple(client.scatter(list(shared), broadcast=True, hash=False))
    threads = _threads(client)
    sizes = batch_sizes(total, threads, most)
    todo = iter(args)
    pending: dict[Any, list[tuple]] = {}

    def submit_next() -> Any:
        n = next(sizes, 0)
        items = [a for a in (next(todo, None) for _ in range(n)) if a is not None]
        if not items:
            return None
        fut = client.submit(call_each, func, items, *shared, pure=False)
        pending[fut] = items
        return fut

    first = [f for f in (submit_next() for _ in range(window(client))) if f is not None]
    queue = as_completed(first, loop=client.loop)
    for fut in queue:
        items = pending.pop(fut)
        try:
            results = fut.result()
        except (KilledWorker, OSError) as exc:
            lost = TaskFailed("the worker analysing it died or was lost "
                              f"({type(exc).__name__})")
            results = [lost] * len(items)
        fut.release()
        nxt = submit_next()
        if nxt is not None:
            queue.add(nxt)
        for a, result in zip(items, results):
            done += 1
            if progress is not None:
                progress(done, total)
            yield a, result
