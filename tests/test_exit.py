"""What the ``exolog`` program sets for its own process, and leaves alone for a library caller.

It ends its process without the interpreter's last collections, and unless the
environment says otherwise it starts BLAS with one thread and numpy without huge pages.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from conftest import REPO

# The handler registered first runs last (atexit is last in, first out): it sees
# whether the command's gc.freeze ran before the interpreter's final collections.
_CHILD = r"""
import atexit, gc, sys
atexit.register(lambda: print("frozen", gc.get_freeze_count()))
from exolog.cli import main
main(["info", sys.argv[1]], standalone_mode=sys.argv[2] == "1")
"""


@pytest.mark.parametrize("standalone", [True, False])
def test_the_program_freezes_its_objects_at_exit_and_a_library_caller_is_left_alone(
        standalone: bool) -> None:
    r = subprocess.run([sys.executable, "-c", _CHILD, str(REPO / "sample_logs" / "lift_5kg.mcap"),
                        "1" if standalone else "0"], capture_output=True, text=True, cwd=REPO,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    count = int(r.stdout.strip().splitlines()[-1].split()[1])
    assert (count > 0) is standalone


_SETTINGS_CHILD = r"""
import atexit, json, os, sys
def show():
    from threadpoolctl import threadpool_info
    from numpy._core.multiarray import _get_madvise_hugepage  # what numpy read at import
    print(json.dumps({"env": {n: os.environ.get(n) for n in sys.argv[3].split(",")},
                      "hugepage": bool(_get_madvise_hugepage()),
                      "threads": [i["num_threads"] for i in threadpool_info()
                                  if i["user_api"] == "blas"]}))
atexit.register(show)
from exolog.cli import main
assert "numpy" not in sys.modules  # the program loads numpy only for its command
main(["info", sys.argv[1]], standalone_mode=sys.argv[2] == "1")
"""


def _settings_in_child(standalone: bool, **env: str) -> dict:
    from exolog.cli import PROCESS_ENVIRONMENT

    clean = {k: v for k, v in os.environ.items() if k not in PROCESS_ENVIRONMENT}
    r = subprocess.run([sys.executable, "-c", _SETTINGS_CHILD, str(REPO / "sample_logs" / "lift_5kg.mcap"),
                        "1" if standalone else "0", ",".join(PROCESS_ENVIRONMENT)],
                       capture_output=True, text=True, cwd=REPO, timeout=120,
                       env={**clean, **env})
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


def test_the_program_starts_blas_with_one_thread_and_numpy_without_huge_pages() -> None:
    from exolog.cli import PROCESS_ENVIRONMENT

    out = _settings_in_child(True)
    assert out["threads"], "numpy's BLAS was not found loaded"
    assert set(out["threads"]) == {1}
    assert out["env"] == PROCESS_ENVIRONMENT
    assert out["hugepage"] is False


def test_the_program_keeps_a_blas_thread_count_the_user_set() -> None:
    out = _settings_in_child(True, OPENBLAS_NUM_THREADS="3")
    assert out["env"]["OPENBLAS_NUM_THREADS"] == "3"
    assert out["env"]["OMP_NUM_THREADS"] == "1"  # the variables not set get their default


def test_a_library_caller_keeps_its_environment() -> None:
    out = _settings_in_child(False)
    assert set(out["env"].values()) == {None}
