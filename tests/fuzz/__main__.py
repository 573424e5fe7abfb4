"""``python -m tests.fuzz [--cases N] [--seed S] [--jobs J]``: the fuzz run, with a table.

Builds the corpus, imports exolog and compiles its kernels once, then runs the
cases (``tests/fuzz/cases.py``) ``--jobs`` at a time, each command line in a
process of its own (``tests/fuzz/harness.py``). Prints a summary table by family
and every failure with the line that reproduces it
(``python -m tests.fuzz --seed S --only I --keep DIR``). Exits 1 if any run failed.
"""

from __future__ import annotations

import os

# One thread per process: the runs are parallel already, and a BLAS pool forked
# mid-operation could deadlock a child.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import shutil  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from collections import Counter, defaultdict  # noqa: E402
from pathlib import Path  # noqa: E402

from .cases import FAMILIES, make_case  # noqa: E402
from .corpus import build  # noqa: E402
from .harness import FAILURES, RunResult, as_dict, memory_limit, run_case  # noqa: E402


def _warm_up(corpus, scratch: Path) -> None:
    """Import every command's modules and load the compiled kernels in this process."""
    from click.testing import CliRunner

    from exolog.cli import main

    scratch.mkdir()
    log = str(corpus.logs[0])
    r = CliRunner()
    for args in (["info", log], ["resim", log, "--json"], ["energy", log],
                 ["autonomy", log], ["identify", log, "--method", "both"],
                 ["plan", str(corpus.task), "--params", str(corpus.params), "--samples", "2"],
                 ["export", log, "--to", "csv", "-o", str(scratch / "a.csv")],
                 ["convert", log, "-o", str(scratch / "a.mcap")],
                 ["info", str(corpus.csv), "--mapping", str(corpus.csv_mapping)],
                 ["report", log, "--format", "json", "-o", str(scratch / "rep")]):
        r.invoke(main, args)


def _case_process(seed: int, index: int, corpus, root: Path, out: Path, time_limit: float,
                  mem: int, keep: bool) -> int:
    pid = os.fork()
    if pid:
        return pid
    code = 0
    try:
        folder = root / f"case{index:06d}"
        case = make_case(seed, index, corpus, folder)
        results = run_case(case, time_limit, mem)
        out.write_text(json.dumps({"note": case.note,
                                   "runs": [as_dict(r) for r in results]}))
        if not keep:
            shutil.rmtree(folder, ignore_errors=True)
    except BaseException as exc:  # noqa: BLE001 - a broken generator is reported, not hidden
        out.write_text(json.dumps({"note": f"generator failed: {exc!r}", "runs": []}))
        code = 1
    os._exit(code)


def run(cases: int, seed: int, jobs: int, time_limit: float, mem_extra: int,
        only: int | None = None, keep: Path | None = None) -> tuple[list[RunResult], dict]:
    """Run the cases; the results and each case's note."""
    tmp = Path(tempfile.mkdtemp(prefix="exolog-fuzz-"))
    root = keep or tmp / "cases"
    root.mkdir(parents=True, exist_ok=True)
    try:
        t0 = time.perf_counter()
        corpus = build(tmp / "corpus")
        _warm_up(corpus, tmp / "warm")
        print(f"corpus and warm-up {time.perf_counter() - t0:.1f} s", file=sys.stderr)
        mem = memory_limit(mem_extra)
        indices = [only] if only is not None else list(range(cases))
        running: dict[int, tuple[int, Path]] = {}
        results: list[RunResult] = []
        notes: dict[int, str] = {}

        def reap(block: bool) -> None:
            for pid, (index, out) in list(running.items()):
                done, _status = os.waitpid(pid, 0 if block else os.WNOHANG)
                if done:
                    del running[pid]
                    doc = json.loads(out.read_text()) if out.exists() else {
                        "note": "case process died", "runs": []}
                    notes[index] = doc["note"]
                    results.extend(RunResult(**r) for r in doc["runs"])
                    if not doc["runs"]:
                        results.append(RunResult(FAMILIES[index % 4], index, [], -1, 0.0,
                                                 "crash", doc["note"]))
                    if block:
                        return

        for index in indices:
            while len(running) >= jobs:
                reap(block=False)
                if len(running) >= jobs:
                    time.sleep(0.01)
            out = tmp / f"result{index:06d}.json"
            pid = _case_process(seed, index, corpus, root, out, time_limit, mem,
                                keep is not None)
            running[pid] = (index, out)
        while running:
            reap(block=True)
        return results, notes
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def table(results: list[RunResult], cases: int, seconds: float) -> str:
    """The summary: cases, runs, exit codes and failures by family."""
    by_family: dict[str, list[RunResult]] = defaultdict(list)
    for r in results:
        by_family[r.family].append(r)
    head = ("| family | cases | runs | exit 0 | exit 2-7 | failures | slowest run |\n"
            "|---|---|---|---|---|---|---|")
    rows = [head]
    tot_cases = 0
    for fam in FAMILIES:
        rs = by_family.get(fam, [])
        n_cases = len({r.case for r in rs})
        tot_cases += n_cases
        fails = sum(r.failure is not None for r in rs)
        ok0 = sum(r.exit_code == 0 and r.failure is None for r in rs)
        err = sum(r.exit_code in range(2, 8) and r.failure is None for r in rs)
        slow = max((r.seconds for r in rs), default=0.0)
        rows.append(f"| {fam} | {n_cases} | {len(rs)} | {ok0} | {err} | {fails} | "
                    f"{slow:.1f} s |")
    fails = Counter(r.failure for r in results if r.failure)
    rows.append(f"| all | {tot_cases} | {len(results)} | "
                f"{sum(r.exit_code == 0 and r.failure is None for r in results)} | "
                f"{sum(r.exit_code in range(2, 8) and r.failure is None for r in results)} | "
                f"{sum(fails.values())} | {max((r.seconds for r in results), default=0):.1f} s |")
    kinds = ", ".join(f"{k} {fails.get(k, 0)}" for k in FAILURES)
    return "\n".join(rows) + f"\n\nfailures by kind: {kinds}\nwall time {seconds:.0f} s"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tests.fuzz", description=__doc__.split("\n")[0])
    ap.add_argument("--cases", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--time-limit", type=float, default=60.0, help="seconds per run")
    ap.add_argument("--memory-mb", type=int, default=2048,
                    help="address space a run may add to the parent's")
    ap.add_argument("--only", type=int, default=None, help="run this case index only")
    ap.add_argument("--keep", type=Path, default=None, help="keep the case folders here")
    ap.add_argument("--json", type=Path, default=None, help="write every run's result here")
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    results, notes = run(a.cases, a.seed, a.jobs, a.time_limit, a.memory_mb << 20,
                         only=a.only, keep=a.keep)
    print(table(results, a.cases, time.perf_counter() - t0))
    failed = [r for r in results if r.failure]
    for r in failed[:40]:
        print(f"FAIL {r.failure} case {r.case} ({r.family}: {notes.get(r.case, '')}): "
              f"exolog {' '.join(r.argv)} -> exit {r.exit_code}: {r.detail[:240]}\n"
              f"     reproduce: python -m tests.fuzz --seed {a.seed} --only {r.case} "
              f"--keep /tmp/fuzz-case")
    if a.json:
        a.json.write_text(json.dumps([as_dict(r) for r in results], indent=1))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
