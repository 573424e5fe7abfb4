"""What the command benchmarks share: the logs, the baseline decode, a timed command.

The baseline of every ratio is the mcap package's default reader and the standard
library's JSON, the first thing anyone writes to read a v1 log::

    for _schema, _channel, message in make_reader(f).iter_messages():
        json.loads(message.data)

timed on the same file in the same run as the command it is compared with. A
command runs as a user runs it: in a fresh Python process, as the ``exolog``
program calls ``exolog.cli.main`` (with the settings the program makes for its own
process, ``exolog.cli.process_environment_defaults``), and a command that fails
stops the benchmark. The wall time covers importing exolog and what the command
imports, reading the log and the analysis; not the interpreter's own start (about
20 ms). Its peak
memory is ``VmHWM`` of that process (``/proc/self/status``): the interpreter,
numpy, scipy and the data. The checkout's compiled kernels must be built
(``python setup.py build_ext --inplace``, or ``pip install -e .``): without them
every kernel runs its Python tier, and the figures say so (exolog prints one line).

On a shared machine one run of either side moves by 20-40 %, so one ratio of one
run each is not a figure. :func:`repeat` runs a command and the baseline ``n``
times each, interleaved (command, baseline, command, baseline, ...) so that a
drift of the machine's load falls on both alike; its :class:`Runs` report the
median wall and CPU seconds with their min-max range and the peak memory of the
worst run, and :func:`scaling` takes them where it takes a :class:`Run`: the ratio
is that of the medians, with the range of the ratios of run i of one to run i of
the other beside it. With ``n = 1`` the figures and the lines are those of one run.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
SAMPLE = REPO / "sample_logs" / "lift_5kg.mcap"
sys.path.insert(0, str(HERE))

from make_logs import long_log  # noqa: E402

__all__ = ["REPO", "SAMPLE", "Run", "Runs", "add_repeat_option", "as_runs", "decode_baseline",
           "hours_label", "long_log", "ratio", "ratio_line", "repeat", "run_command", "scaling"]

_CHILD = r"""
import json, resource, sys, time
t = time.perf_counter()
from exolog.cli import main
code = 0
try:
    main(json.loads(sys.argv[1]), prog_name="exolog")  # as the exolog program calls it
except SystemExit as exc:
    code = exc.code if isinstance(exc.code, int) else int(exc.code is not None)
wall = time.perf_counter() - t
ru = resource.getrusage(resource.RUSAGE_SELF)
with open("/proc/self/status") as fh:
    hwm = int(next(l for l in fh if l.startswith("VmHWM")).split()[1])
mods = [m for m in ("matplotlib", "scipy.signal", "scipy.optimize") if m in sys.modules]
import exolog
sys.stderr.write("BENCH " + json.dumps({"code": code, "wall_s": wall, "cpu_s": ru.ru_utime + ru.ru_stime,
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


@dataclass(frozen=True)
class Runs:
    """The same measurement repeated: Run's fields as medians, the peak as the maximum.

    ``runs`` are in the order they ran; with :func:`repeat`, run i of one ``Runs`` ran
    in the same round as run i of another, which :func:`ratio` pairs.
    """

    runs: tuple[Run, ...]

    def __post_init__(self) -> None:
        if not self.runs:
            raise ValueError("Runs needs at least one run")

    @property
    def n(self) -> int:
        """How many runs."""
        return len(self.runs)

    @property
    def wall_s(self) -> float:
        """Median wall seconds."""
        return statistics.median(r.wall_s for r in self.runs)

    @property
    def cpu_s(self) -> float:
        """Median CPU seconds (user plus system)."""
        return statistics.median(r.cpu_s for r in self.runs)

    @property
    def wall_range_s(self) -> tuple[float, float]:
        """Fastest and slowest wall seconds."""
        return _span([r.wall_s for r in self.runs])

    @property
    def cpu_range_s(self) -> tuple[float, float]:
        """Least and most CPU seconds."""
        return _span([r.cpu_s for r in self.runs])

    @property
    def peak_MB(self) -> float:
        """The highest peak memory of any run (NaN where none was measured)."""
        peaks = [r.peak_MB for r in self.runs if not math.isnan(r.peak_MB)]
        return max(peaks) if peaks else math.nan

    @property
    def modules(self) -> list[str]:
        """Every watched module that any run imported, in the order first seen."""
        return list(dict.fromkeys(m for r in self.runs for m in r.modules))

    @property
    def origin(self) -> str:
        """Where the first run imported exolog from."""
        return self.runs[0].origin

    def spread(self, unit: str = "s") -> str:
        """``""`` for one run; else ``"; median of 5, wall 1.40-1.95 s, cpu 1.70-2.10 s"``."""
        if self.n == 1:
            return ""
        (w0, w1), (c0, c1) = self.wall_range_s, self.cpu_range_s
        return f"; median of {self.n}, wall {w0:.2f}-{w1:.2f} {unit}, cpu {c0:.2f}-{c1:.2f} {unit}"


#: The plan benchmarks' task, and the standard deviations they draw the parameters from.
PLAN_TASK = REPO / "examples" / "tasks" / "lift_5kg.toml"
PLAN_UNCERTAINTY = ("\n[uncertainty]\nforearm_inertia_kgm2 = 0.02\nmuscle1_gain_N_per_bar = 15.0\n"
                    "viscous_friction_Nms = 0.01\npressure_time_constant_s = 0.003\n")


def best(fn: Callable[[], object], repeat: int) -> tuple[float, object]:
    """The shortest of ``repeat`` in-process runs of ``fn`` (s), and the last result."""
    times, out = [], None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return min(times), out


def hardware_params_file(folder: Path) -> Path:
    """A parameters file of the simulator's hardware truth with :data:`PLAN_UNCERTAINTY`."""
    from exolog.dynamics.physics import DeviceParams
    from exolog.dynamics.scenarios import HARDWARE_TRUTH

    path = Path(folder) / "params.toml"
    path.write_text(DeviceParams.from_model(HARDWARE_TRUTH).to_toml() + PLAN_UNCERTAINTY)
    return path


def _span(xs: list[float]) -> tuple[float, float]:
    return min(xs), max(xs)


def as_runs(r: Run | Runs) -> Runs:
    """``r`` as a :class:`Runs` (one run stays one run)."""
    return r if isinstance(r, Runs) else Runs((r,))


def repeat(n: int, **jobs: Callable[[], Run]) -> dict[str, Runs]:
    """Each job ``n`` times, interleaved round by round, as :class:`Runs` by name.

    Round i runs every job once in the order given (``command, baseline, command,
    baseline, ...``), so that a change in the machine's load falls on every job
    alike and run i of one job pairs with run i of another (:func:`ratio`).
    """
    if n < 1:
        raise ValueError(f"repeat needs n >= 1, not {n}")
    done: dict[str, list[Run]] = {name: [] for name in jobs}
    for _ in range(n):
        for name, job in jobs.items():
            done[name].append(job())
    return {name: Runs(tuple(runs)) for name, runs in done.items()}


def _at_least_one(text: str) -> int:
    n = int(text)
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, not {n}")
    return n


def add_repeat_option(ap: argparse.ArgumentParser) -> None:
    """The ``--repeat N`` option of the command benchmarks (default 1: one run each)."""
    ap.add_argument("--repeat", type=_at_least_one, default=1, metavar="N",
                    help="Run each command and the baseline N times, interleaved, in fresh "
                         "processes; print medians with min-max (default: 1).")


def ratio(num: Run | Runs, den: Run | Runs, field: str = "wall_s"
          ) -> tuple[float, tuple[float, float] | None]:
    """``num / den`` of the medians of ``field``, and the range of the paired ratios.

    The pairs are run i of ``num`` with run i of ``den`` (the same round of
    :func:`repeat`); the range is ``None`` when the counts differ or there is one run.
    """
    a, b = as_runs(num), as_runs(den)
    mid = getattr(a, field) / getattr(b, field)
    if a.n != b.n or a.n == 1:
        return mid, None
    return mid, _span([getattr(x, field) / getattr(y, field) for x, y in zip(a.runs, b.runs)])


def ratio_line(label: str, base: Run | Runs, cmd: Run | Runs, goal_ratio: float) -> str:
    """``LABEL: 11.3x faster than the baseline (goal >= 10x); in CPU time 9.2x``.

    With more than one run the ratios are of the medians, and the line adds the
    range of the ratios round by round (:func:`ratio`).
    """
    (wall, wall_pairs), (cpu, cpu_pairs) = ratio(base, cmd), ratio(base, cmd, "cpu_s")
    line = (f"{label}: {wall:.1f}x faster than the baseline (goal >= {goal_ratio:g}x); "
            f"in CPU time {cpu:.1f}x")
    if max(as_runs(base).n, as_runs(cmd).n) > 1:
        line += "; ratios of the medians"
    if wall_pairs and cpu_pairs:
        line += (f", run by run {wall_pairs[0]:.1f}-{wall_pairs[1]:.1f}x wall, "
                 f"{cpu_pairs[0]:.1f}-{cpu_pairs[1]:.1f}x CPU")
    return line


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
    if d["code"] != 0:
        raise SystemExit(f"exolog {' '.join(argv)} exited with {d['code']}:\n{r.stderr[-3000:]}")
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


def scaling(name: str, short: tuple[float, Run | Runs], long: tuple[float, Run | Runs] | None,
            base: Run | Runs, goal_ratio: float) -> list[str]:
    """The lines every command benchmark prints: runs, ratio, linearity, memory.

    Each of ``short``, ``long`` and ``base`` is one :class:`Run` or the :class:`Runs`
    of :func:`repeat`; with more than one run the times are medians, each line says
    so and gives the min-max range, and the ratio's range comes from pairing rounds.
    """
    rows = [(h, as_runs(r)) for h, r in [short] + ([long] if long else [])]
    base = as_runs(base)
    many = max(r.n for _, r in rows + [(0, base)]) > 1
    head = f"{'log':>8} {'wall s':>8} {'cpu s':>8} {'peak MB':>8}"
    out = [head + ("   median of each (min-max); peak: the highest of any run" if many else "")]
    for h, r in rows:
        line = f"{hours_label(h):>8} {r.wall_s:8.2f} {r.cpu_s:8.2f} {r.peak_MB:8.0f}"
        if many:
            (w0, w1), (c0, c1) = r.wall_range_s, r.cpu_range_s
            line += f"   {r.n} runs: wall {w0:.2f}-{w1:.2f}, cpu {c0:.2f}-{c1:.2f}"
        out.append(line)
    h1, r1 = rows[0]
    out.append(f"baseline, mcap iter_messages + json.loads of the {hours_label(h1)} log: "
               f"{base.wall_s:.2f} s (cpu {base.cpu_s:.2f} s){base.spread()}")
    out.append(ratio_line(f"{name}, {hours_label(h1)}", base, r1, goal_ratio))
    if long:
        h8, r8 = rows[1]
        k = h8 / h1
        out.append(f"{hours_label(h8)} / {hours_label(h1)}: wall {r8.wall_s / r1.wall_s:.2f}x, "
                   f"cpu {r8.cpu_s / r1.cpu_s:.2f}x for {k:g}x the log "
                   f"(goal <= {1.0625 * k:.3g}x)" + (" of the medians" if many else ""))
        out.append(f"memory: peak {r8.peak_MB:.0f} MB on {hours_label(h8)} (goal < 1000 MB); "
                   f"{(r8.peak_MB - r1.peak_MB) / (h8 - h1):.0f} MB per hour of log"
                   + (" (the highest peak of each)" if many else ""))
    return out
