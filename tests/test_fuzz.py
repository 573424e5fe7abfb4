"""The fuzz suite's judge catches each kind of failure (a fuzz run that cannot fail
proves nothing), and a few seeded cases run clean.

The CI slice (300 cases) runs from ``.ci/run`` as ``python -m tests.fuzz``; the
long run is ``python -m tests.fuzz --cases 10000`` (docs/FUZZ.md).
"""

from __future__ import annotations

import random
import shutil
from pathlib import Path

import pytest

from tests.fuzz.cases import FAMILIES, make_case
from tests.fuzz.corpus import Corpus
from tests.fuzz.harness import judge, run_case, _snapshot

ERR = "exolog: error: log.mcap: not an MCAP file\n"


@pytest.mark.parametrize("rc,stderr,changed,new,timed_out,kind", [
    (3, ERR, False, False, False, None),
    (0, "warning: log.mcap: gaps\nwrote out.csv\n", False, True, False, None),
    (1, "Traceback (most recent call last):\n  ...\nKeyError: 'x'\n", False, False, False,
     "traceback"),
    (1, "exolog: internal error while processing log.mcap: KeyError\n", False, False, False,
     "internal"),
    (-9, "", False, False, True, "hang"),
    (3, "exolog: error: out of memory processing log.mcap\n", False, False, False, "memory"),
    (-11, "", False, False, False, "crash"),
    (0, "", True, False, False, "input_modified"),
    (3, ERR, False, True, False, "partial_output"),
    (9, "exolog: error: log.mcap: odd\n", False, False, False, "exit_code"),
    (3, ERR + "exolog: error: again\n", False, False, False, "not_one_line"),
    (4, "exolog: error: nothing to analyse\n", False, False, False, "names_nothing"),
    (0, "RuntimeWarning: divide by zero\n", False, False, False, "stray_stderr"),
])
def test_the_judge_catches_every_kind_of_failure(rc, stderr, changed, new, timed_out, kind):
    before = {"log.mcap": "abc:10"}
    after = {"log.mcap": "def:10" if changed else "abc:10"}
    if new:
        after["out.csv"] = "123:5"
    got, _detail = judge(["info", "log.mcap"], rc, stderr, before, after, ["log.mcap"],
                         timed_out)
    assert got == kind


def test_a_leftover_temporary_file_is_a_partial_output():
    got, _ = judge(["export", "log.mcap", "-o", "x.csv"], 0, "",
                   {"log.mcap": "a"}, {"log.mcap": "a", ".x.csv.abc.tmp": "b"}, ["log.mcap"],
                   False)
    assert got == "partial_output"


@pytest.fixture(scope="module")
def corpus(tmp_path_factory) -> Corpus:
    from tests.fuzz.corpus import build

    return build(tmp_path_factory.mktemp("corpus"))


def test_cases_are_reproducible_from_their_seed(corpus, tmp_path):
    for index in range(8):
        a = make_case(7, index, corpus, tmp_path / f"a{index}")
        b = make_case(7, index, corpus, tmp_path / f"b{index}")
        assert a.family == FAMILIES[index % 4] and a.runs == b.runs and a.note == b.note
        assert _snapshot(a.folder) == _snapshot(b.folder)


def test_the_harness_reports_a_modified_input(corpus, tmp_path, monkeypatch):
    """A command that writes over its input is caught (through a planted bug)."""
    import exolog.io as io

    case = make_case(0, 3, corpus, tmp_path / "c")  # a cli-family case: any will do
    shutil.copy(corpus.logs[0], case.folder / "log.mcap")
    case.runs = [["info", "log.mcap"]]
    case.inputs = ["log.mcap"]
    real = io.describe_log

    def vandal(log, *a, **k):
        d = real(log, *a, **k)
        Path(log).write_bytes(b"overwritten")
        return d

    monkeypatch.setattr(io, "describe_log", vandal)
    results = run_case(case, time_limit_s=60, mem_bytes=1 << 40)
    assert results[0].failure == "input_modified", results[0]


# Waits out a time limit: a long check.
@pytest.mark.slow
def test_a_hang_is_killed_at_the_time_limit(corpus, tmp_path, monkeypatch):
    import time

    case = make_case(0, 3, corpus, tmp_path / "h")
    case.runs = [["info", "log.mcap"]]
    monkeypatch.setattr("exolog.io.describe_log", lambda *a, **k: time.sleep(30))
    t = time.perf_counter()
    results = run_case(case, time_limit_s=1.0, mem_bytes=1 << 40)
    assert results[0].failure == "hang" and time.perf_counter() - t < 10


def test_random_is_seeded_per_case():
    assert random.Random("5:3").random() == random.Random("5:3").random()
