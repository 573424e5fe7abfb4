"""What a Dask worker of ``exolog batch`` does once, not per task.

:class:`BatchWorker` is a ``distributed`` worker plugin (``Client.register_plugin``):

* ``setup`` imports the analyses a session goes through (reading, identify, energy,
  autonomy), so that the import's second or so is paid while the cluster starts, on
  every worker at once, instead of inside the first task;
* ``teardown`` (only on workers of the batch's own ``LocalCluster``) ends the worker
  process without Python's interpreter teardown once it has closed: freeing every
  module (numpy, scipy, pandas, distributed) costs up to a second a process and the
  batch would wait for it. Workers of a cluster given with ``--scheduler`` are
  never touched.

This module imports ``distributed``; only a batch that uses a cluster imports it.
"""

from __future__ import annotations

import atexit
import os
import sys
from typing import Any

from distributed.diagnostics.plugin import WorkerPlugin

from .row import warm_up


def _exit_now() -> None:
    """End the process at once: its work is done and its streams are flushed."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError, AttributeError):  # closed or replaced streams
            pass
    os._exit(0)


class BatchWorker(WorkerPlugin):
    """Warm a worker up at start; optionally skip its interpreter teardown at the end."""

    name = "exolog-batch"

    def __init__(self, fast_exit: bool = False) -> None:
        self.fast_exit = fast_exit

    def setup(self, worker: Any) -> None:
        warm_up()

    def teardown(self, worker: Any) -> None:
        if self.fast_exit:
            # atexit runs last-registered first: this ends the process before the
            # module teardown, after distributed has closed the worker and its queues
            atexit.register(_exit_now)
