"""The local back ends, and what a local worker process is: how it starts, what it has
cost, and one task's work.

The two local back ends (:mod:`.processes`, Dask's multiprocessing scheduler, and
:mod:`.cluster`'s ``distributed.LocalCluster``) share these, so both import this
module and neither imports the other's.
"""

from __future__ import annotations

import sys
from typing import Any, Callable

from ...errors import UsageError

#: The local back ends of ``workers > 1``: Dask's multiprocessing scheduler and a
#: ``distributed.LocalCluster``.
LOCAL_BACKENDS = ("processes", "distributed")
#: The default local back end. On 200 one-minute sessions on 2 cores
#: (``bench/bench_batch.py``) the multiprocessing scheduler's run took less wall
#: time than the LocalCluster's: it has no servers to start, heartbeat and close.
DEFAULT_LOCAL = "processes"


def local_backend(local: str | None) -> str:
    """``local`` checked to be one of :data:`LOCAL_BACKENDS`; none given:
    :data:`DEFAULT_LOCAL`. The one check of ``--local``, for the command line and
    :func:`exolog.app.fleet.run_fleet` alike."""
    local = local or DEFAULT_LOCAL
    if local not in LOCAL_BACKENDS:
        raise UsageError(f"--local {local}: not a local back end; give one of "
                         f"{', '.join(LOCAL_BACKENDS)}")
    return local


def local_start_method() -> str:
    """How the batch's local cluster starts its workers: ``fork`` on Linux, else ``spawn``.

    A forked worker starts with what this process has imported (distributed, exolog's
    analyses: :func:`~exolog.app.batch.cluster.prepare_local_workers`) and shares its pages until it writes
    them: it is ready in a tenth of a second instead of importing everything again
    (a second or two of CPU a worker, while the driver imports the same). ``spawn``,
    Dask's default, is kept where forking a process with threads is unsafe (macOS's
    system libraries) or impossible (Windows).
    """
    import multiprocessing  # lazy: multiprocessing, batch only

    forks = sys.platform.startswith("linux") and "fork" in multiprocessing.get_all_start_methods()
    return "fork" if forks else "spawn"


def process_stats() -> dict[str, float]:
    """This process's CPU seconds (user + system) and peak resident memory, MB."""
    import resource  # lazy: resource, Unix only

    r = resource.getrusage(resource.RUSAGE_SELF)
    return {"cpu_s": r.ru_utime + r.ru_stime, "peak_rss_MB": r.ru_maxrss / 1024.0}


def call_each(func: Callable[..., Any], items: list[tuple], *shared: Any) -> list[Any]:
    """``[func(*item, *shared) for item in items]``: one task's work, on a worker."""
    return [func(*item, *shared) for item in items]
