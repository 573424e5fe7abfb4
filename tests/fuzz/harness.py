"""Run one fuzz case and judge each of its command lines.

Each command line runs in its own process, forked from a parent that has already
imported exolog and compiled its kernels: as faithful as a fresh ``exolog``
process (its own exit code, file descriptors, memory limit and state), without
paying a second of imports per run. In the child:

* ``RLIMIT_AS`` caps memory (a ``MemoryError`` is then a failure, "memory");
* stdout and stderr go to files; the parent kills the child after the time limit
  (a failure, "hang").

After the run the case folder is compared with its state before: the inputs'
sha256 must be unchanged, no temporary file may remain, and a failed command
must leave nothing new behind. stderr must be one ``exolog: error:`` line naming
a file or an option (warnings aside), with a documented exit code, and never a
traceback or the CLI's "internal error" line.
"""

from __future__ import annotations

import hashlib
import os
import resource
import signal
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from .cases import Case

#: Exit codes the README documents (1, the internal error, is a failure here).
DOCUMENTED = {0, 2, 3, 4, 5, 6, 7}
FAILURES = ("traceback", "internal", "hang", "memory", "crash", "exit_code", "not_one_line",
            "names_nothing", "stray_stderr", "input_modified", "partial_output")


@dataclass
class RunResult:
    family: str
    case: int
    argv: list[str]
    exit_code: int
    seconds: float
    failure: str | None
    detail: str


def _vm_bytes() -> int:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmSize:"):
            return int(line.split()[1]) * 1024
    return 0


def _snapshot(folder: Path) -> dict[str, str]:
    """Relative path -> sha256 (files), "dir", or "other" (links, FIFOs: not followed)."""
    out: dict[str, str] = {}
    for root, dirs, files in os.walk(folder, followlinks=False):
        for d in dirs:
            out[os.path.relpath(os.path.join(root, d), folder)] = "dir"
        for f in files:
            p = os.path.join(root, f)
            rel = os.path.relpath(p, folder)
            st = os.lstat(p)
            if os.path.islink(p) or not os.path.isfile(p):
                out[rel] = "other"
            else:
                h = hashlib.sha256()
                with open(p, "rb") as fh:
                    for block in iter(lambda: fh.read(1 << 20), b""):
                        h.update(block)
                out[rel] = f"{h.hexdigest()}:{st.st_size}"
    return out


def _child(argv: list[str], folder: Path, mem_bytes: int) -> None:
    """In the forked child: limits, redirections, the CLI; never returns."""
    code = 70
    try:
        os.chdir(folder)
        resource.setrlimit(resource.RLIMIT_AS, (mem_bytes, mem_bytes))
        out = os.open(".fuzz_stdout", os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        err = os.open(".fuzz_stderr", os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        os.dup2(out, 1)
        os.dup2(err, 2)
        os.close(out)
        os.close(err)
        from exolog.cli import main

        try:
            main(args=argv, prog_name="exolog")
            code = 0
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    except BaseException:  # noqa: BLE001 - anything escaping the CLI is a traceback
        import traceback

        traceback.print_exc()
        code = 71
    finally:
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        finally:
            os._exit(code)


def _names_something(line: str, argv: list[str]) -> bool:
    """Whether an error line names one of the run's files or options (or the argument)."""
    for tok in argv:
        t = tok.strip()
        if not t and "error: .:" in line or "write .:" in line:  # '' is the folder "."
            return True
        for cand in (t, t.removeprefix("./"), os.path.basename(t.rstrip("/"))):
            if len(cand) >= 2 and (cand.startswith("-") or "." in cand or "/" in cand) \
                    and cand in line:
                return True
        if t.startswith("-") and t.split("=")[0] in line:
            return True
    return any(w in line for w in ("argument", "command", "option", "--"))


def judge(argv: list[str], rc: int, stderr: str, before: dict[str, str],
          after: dict[str, str], inputs: list[str], timed_out: bool) -> tuple[str | None, str]:
    """The first failure of one run, and a detail line, or ``(None, "")``."""
    if timed_out:
        return "hang", "killed at the time limit"
    # The files the command reads: named in argv, except as the value of -o.
    named = {os.path.normpath(t) for i, t in enumerate(argv)
             if t and not (i and argv[i - 1] in ("-o", "--output"))}
    for name in inputs:  # the worst failure first
        if name in named and before.get(name) != after.get(name):
            return "input_modified", name
    if "Traceback (most recent call last)" in stderr or rc == 71:
        return "traceback", stderr.strip().splitlines()[-1] if stderr.strip() else ""
    if "internal error" in stderr:
        return "internal", stderr.strip()
    if "out of memory" in stderr:
        return "memory", stderr.strip()
    if rc < 0:
        return "crash", f"signal {-rc}"
    temps = [p for p in after if p.endswith(".tmp") or "/.tmp" in p]
    if temps:
        return "partial_output", f"temporary files left: {temps[:3]}"
    lines = [ln for ln in stderr.splitlines() if not ln.startswith("warning:")]
    if rc != 0:
        new = sorted(p for p in after if p not in before and not p.startswith(".fuzz_"))
        if new:
            return "partial_output", f"a failed command left {new[:3]}"
        if rc not in DOCUMENTED:
            return "exit_code", f"exit {rc}: {stderr.strip()[:200]}"
        if len(lines) != 1 or not lines[0].startswith("exolog: error:"):
            return "not_one_line", stderr.strip()[:300]
        if not _names_something(lines[0], argv):
            return "names_nothing", lines[0]
        return None, lines[0]
    stray = [ln for ln in lines if not ln.startswith("wrote ")]
    if stray:
        return "stray_stderr", stray[0][:200]
    return None, ""


def run_case(case: Case, time_limit_s: float, mem_bytes: int) -> list[RunResult]:
    """Run every command line of ``case`` in turn; judge each."""
    results = []
    for argv in case.runs:
        before = _snapshot(case.folder)
        t0 = time.perf_counter()
        pid = os.fork()
        if pid == 0:
            _child(argv, case.folder, mem_bytes)
        timed_out = False
        while True:
            done, status = os.waitpid(pid, os.WNOHANG)
            if done:
                break
            if time.perf_counter() - t0 > time_limit_s:
                os.kill(pid, signal.SIGKILL)
                os.waitpid(pid, 0)
                timed_out, status = True, -signal.SIGKILL
                break
            time.sleep(0.005)
        seconds = time.perf_counter() - t0
        rc = status if timed_out else (os.waitstatus_to_exitcode(status))
        err_path = case.folder / ".fuzz_stderr"
        stderr = err_path.read_text(errors="replace") if err_path.exists() else ""
        after = _snapshot(case.folder)
        before = {k: v for k, v in before.items() if not k.startswith(".fuzz_")}
        after = {k: v for k, v in after.items() if not k.startswith(".fuzz_")}
        failure, detail = judge(argv, rc, stderr, before, after, case.inputs, timed_out)
        results.append(RunResult(case.family, case.index, argv, rc, seconds, failure, detail))
    return results


def memory_limit(extra_bytes: int) -> int:
    """The children's address-space limit: what the parent maps now plus ``extra_bytes``."""
    return _vm_bytes() + extra_bytes


def as_dict(r: RunResult) -> dict:
    return asdict(r)
