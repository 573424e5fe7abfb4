"""What the command benchmarks share: the logs, the baseline decode, a timed command.

The baseline of every ratio is the mcap package's default reader and the standard
library's JSON, the first thing anyone writes to read a v1 log::

    for _schema, _channel, message in make_reader(f).iter_messages():
        json.loads(message.data)

timed on the same file in the same run as the command it is compared with. A
command runs as a user runs it, in a fresh Python process (``exolog.cli.main``):
the wall time covers importing exolog and what the command imports, reading the
log and the analysis; not the interpreter's own start (about 20 ms). Its peak
memory is ``VmHWM`` of that process (``/proc/self/status``): the interpreter,
numpy, scipy and the data. The checkout's compiled kernels must be built
(``python setup.py build_ext --inplace``, or ``pip install -e .``): without them
every kernel runs its Python tier, and the figures say so (exolog prints one line).
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
SAMPLE = REPO / "sample_logs" / "lift_5kg.mcap"
sys.path.insert(0, str(HERE))

from make_logs import long_log  # noqa: E402

__all__ = ["REPO", "SAMPLE", "Run", "decode_baseline", "hours_label", "long_log",
           "run_command", "scaling"]

_CHILD = r"""
import json, resource, sys, time
t = time.perf_counter()
from exolog.cli import main
try:
    main(json.loads(sys.argv[1]), standalone_mode=False)
except SystemExit:
    pass
wall = time.perf_counter() - t
ru = resource.getrusage(resource.RUSAGE_SELF)
with open("/proc/self/status") as fh:
    hwm = int(next(l for l in fh if l.startswith("VmHWM")).split()[1])
mods = [m for m in ("matplotlib", "scipy.signal", "scipy.optimize") if m in sys.modules]
import exolog
sys.stderr.write("BENCH " + json.dumps({"wall_s": wall, "cpu_s": ru.ru_utime + ru.ru_stime,
                                        "peak_MB": hwm / 1024, "modules": mods,
                                        "origin": exolog.__file__}) + "\n")
"""


@dataclass
class Run:
    """One command in a fresh process: wall and CPU seconds, peak memory."""

    wall_s: float
    cpu_s: float
    peak_MB: float
    modules: list[str]
    origin: str = ""


def run_command(argv: list[str], root: Path = REPO) -> Run:
    """``exolog ARGV`` in a fresh process, measured (see the module docstring).

    ``root`` is where exolog is imported from: this checkout, or an install's folder.
    """
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(root), *filter(None, [os.environ.get("PYTHONPATH")])])}
    # An installed exolog has its bytecode compiled by pip; a checkout run with
    # PYTHONDONTWRITEBYTECODE set (this project's machines set it) would compile every
    # module from source in every process, 0.15 s a command that no user pays.
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    # From an install's folder, the checkout must not be the current directory (which
    # ``python -c`` puts first on the path).
    cwd = None if root == REPO else root
    r = subprocess.run([sys.executable, "-c", _CHILD, json.dumps(argv)], capture_output=True,
                       text=True, env=env, cwd=cwd)
    line = [ln for ln in r.stderr.splitlines() if ln.startswith("BENCH ")]
    if not line:
        raise SystemExit(f"exolog {' '.join(argv)} failed:\n{r.stderr[-3000:]}")
    d = json.loads(line[-1][6:])
    if not Path(d["origin"]).resolve().is_relative_to(Path(root).resolve()):
        raise SystemExit(f"exolog was imported from {d['origin']}, not from {root}")
    return Run(d["wall_s"], d["cpu_s"], d["peak_MB"], d["modules"], d["origin"])


def decode_baseline(path: Path) -> Run:
    """mcap's ``iter_messages`` + ``json.loads`` over ``path``, wall and CPU seconds."""
    from mcap.reader import make_reader

    t, c = time.perf_counter(), time.process_time()
    with open(path, "rb") as f:
        for _schema, _channel, message in make_reader(f).iter_messages():
            json.loads(message.data)
    return Run(time.perf_counter() - t, time.process_time() - c, math.nan, [])


def hours_label(h: float) -> str:
    """``1 h``, ``8 h``, ``36 s``: a log's length for a table."""
    return f"{h:g} h" if h >= 1 else f"{h * 3600:g} s"


def scaling(name: str, short: tuple[float, Run], long: tuple[float, Run] | None,
            base: Run, goal_ratio: float) -> list[str]:
    """The lines every command benchmark prints: runs, ratio, linearity, memory."""
    rows = [short] + ([long] if long else [])
    out = [f"{'log':>8} {'wall s':>8} {'cpu s':>8} {'peak MB':>8}"]
    for h, r in rows:
        out.append(f"{hours_label(h):>8} {r.wall_s:8.2f} {r.cpu_s:8.2f} {r.peak_MB:8.0f}")
    h1, r1 = short
    out.append(f"baseline, mcap iter_messages + json.loads of the {hours_label(h1)} log: "
               f"{base.wall_s:.2f} s (cpu {base.cpu_s:.2f} s)")
    out.append(f"{name}, {hours_label(h1)}: {base.wall_s / r1.wall_s:.1f}x faster than the "
               f"baseline (goal >= {goal_ratio:g}x); in CPU time "
               f"{base.cpu_s / r1.cpu_s:.1f}x")
    if long:
        h8, r8 = long
        k = h8 / h1
        out.append(f"{hours_label(h8)} / {hours_label(h1)}: wall {r8.wall_s / r1.wall_s:.2f}x, "
                   f"cpu {r8.cpu_s / r1.cpu_s:.2f}x for {k:g}x the log "
                   f"(goal <= {1.0625 * k:.3g}x)")
        out.append(f"memory: peak {r8.peak_MB:.0f} MB on {hours_label(h8)} (goal < 1000 MB); "
                   f"{(r8.peak_MB - r1.peak_MB) / (h8 - h1):.0f} MB per hour of log")
    return out
