"""The ``exolog`` program ends its process without the interpreter's last collections."""

from __future__ import annotations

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
