"""`autonomy --follow`: the time left of a log another process is still writing."""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import orjson
import pytest

from exolog import __version__
from exolog.analysis.autonomy import session_autonomy
from exolog.analysis.follow import ends_with_footer, follow, time_left
from exolog.dynamics.scenarios import START_NS, simulate_scenario
from exolog.errors import LogError
from exolog.io import read_log
from exolog.io.logformat import TOPICS, schema_bytes
from exolog.io.writer import encode_rows

from conftest import REPO


class Trickle:
    """A file that takes each write in pieces of ``piece`` bytes, flushed, ``pause_s`` apart.

    A reader in between sees the last chunk cut anywhere, as a logger's file is.
    ``gates`` are ``(offset, event)``: past ``offset`` bytes the writing waits for
    ``event`` (the reader has seen the file so far), so that a loaded machine still
    sees the log at several lengths.
    """

    def __init__(self, path: Path, piece: int, pause_s: float,
                 gates: list[tuple[int, threading.Event]] = ()) -> None:
        self.fh = open(path, "wb")
        self.piece, self.pause_s = piece, pause_s
        self.gates = sorted(gates, key=lambda g: g[0])

    def write(self, data: bytes) -> int:
        view = memoryview(data)
        while len(view):
            room = self.piece - self.fh.tell() % self.piece
            self.fh.write(view[:room])
            view = view[room:]
            if self.fh.tell() % self.piece == 0:   # a piece is whole: out, then a pause
                self.fh.flush()
                time.sleep(self.pause_s)
                while self.gates and self.fh.tell() >= self.gates[0][0]:
                    self.gates.pop(0)[1].wait(timeout=120)
        return len(data)

    def tell(self) -> int:
        return self.fh.tell()

    def close(self) -> None:
        self.fh.close()


def write_slowly(path: Path, sim, piece: int = 4096, pause_s: float = 0.008,
                 gates: list[tuple[int, threading.Event]] = ()) -> None:
    """The simulated session as a v1 log, through the mcap writer, a piece at a time."""
    from mcap.writer import CompressionType, Writer

    out = Trickle(path, piece, pause_s, gates)
    w = Writer(out, chunk_size=32 * 1024, compression=CompressionType.ZSTD)
    w.start(profile="", library=f"exolog {__version__}")
    chan = {}
    for topic in ["/exo/session", *[s.topic for s in sim.streams]]:
        sid = w.register_schema(TOPICS[topic].schema, "jsonschema",
                                schema_bytes(TOPICS[topic].schema))
        chan[topic] = w.register_channel(topic, "json", sid)
    w.add_message(chan["/exo/session"], START_NS, orjson.dumps(sim.info.to_message()),
                  START_NS, sequence=0)
    rows = [(s.topic, t, r) for s in sim.streams
            for t, r in zip(np.asarray(s.log_time_ns).tolist(),
                            encode_rows(s.fields, len(s.log_time_ns)))]
    rows.sort(key=lambda x: x[1])
    for i, (topic, t, data) in enumerate(rows):
        w.add_message(chan[topic], int(t), data, int(t), sequence=i + 1)
    w.finish()
    out.close()


def _finished(tmp_path, sim) -> Path:
    path = tmp_path / "done.mcap"
    write_slowly(path, sim, piece=1 << 20, pause_s=0.0)
    return path


@pytest.fixture(scope="module")
def sim():
    return simulate_scenario("lift", seed=5, duration_s=30.0)


# A writer thread and a follower process: a long end-to-end check.
@pytest.mark.slow
def test_follow_a_log_being_written_ends_at_the_finished_logs_time_left(tmp_path, sim):
    size = _finished(tmp_path, sim).stat().st_size
    path = tmp_path / "live.mcap"
    # the writing waits at a third and at two thirds until the follower has printed
    # another update; in between it trickles, so each reading is cut somewhere
    gates = [(size // 3, threading.Event()), (2 * size // 3, threading.Event())]
    writer = threading.Thread(target=write_slowly, args=(path, sim, 4096, 0.005, gates))
    writer.start()
    proc = subprocess.Popen([sys.executable, "-m", "exolog", "autonomy", str(path), "--follow",
                             "--interval", "0.3"], cwd=REPO, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    lines = []
    for line in proc.stdout:
        lines.append(line)
        if len(lines) <= len(gates):
            gates[len(lines) - 1][1].set()
    proc.wait(timeout=300)
    writer.join()
    assert proc.returncode == 0, proc.stderr.read()
    updates = [json.loads(line) for line in lines]
    assert len(updates) >= 3, lines
    assert updates[-1]["closed"] and not any(u["closed"] for u in updates[:-1])
    durations = [u["duration_s"] for u in updates]
    assert durations == sorted(durations) and durations[0] < 0.8 * durations[-1]
    for u in updates:
        assert {"operating_h", "limiting", "source", "model", "device"} <= set(u)
        q = u["operating_h"]
        assert q["p10"] <= q["p50"] <= q["p90"]
    # the finished log, read as a whole
    assert ends_with_footer(path)
    final = session_autonomy(read_log(path))
    want, _, _, limiting, source = time_left(final)
    got = updates[-1]["operating_h"]
    assert updates[-1]["source"] == source == "remaining"
    for k in ("p10", "p50", "p90"):
        assert got[k] == pytest.approx(want[k], rel=0.05)
    assert updates[-1]["limiting"] == limiting


def test_follow_reads_cut_chunks_and_waits_for_data(tmp_path, sim):
    """Driven by hand: the file grows between two readings, cut inside a chunk."""
    whole = tmp_path / "whole.mcap"
    write_slowly(whole, sim, piece=1 << 20, pause_s=0.0)
    data = whole.read_bytes()
    path = tmp_path / "growing.mcap"
    cuts = [40, len(data) // 3 + 123, 2 * len(data) // 3 + 7, len(data)]
    state = {"i": 0}
    path.write_bytes(data[:cuts[0]])

    def grow(_: float) -> None:
        state["i"] += 1
        path.write_bytes(data[:cuts[min(state["i"], len(cuts) - 1)]])

    seen, reasons = [], []
    last = follow(path, seen.append, interval_s=1.0, sleep=grow, waiting=reasons.append)
    assert reasons, "the first 40 bytes hold no joint sample: it waits"
    assert [u.closed for u in seen] == [False, False, True]
    assert seen[0].duration_s < seen[1].duration_s < seen[2].duration_s
    assert last is seen[-1] and seen[-1].size_bytes == len(data)


def test_follow_refuses_a_file_that_is_not_mcap(tmp_path):
    f = tmp_path / "notes.mcap"
    f.write_bytes(b"just some text, no log at all\n")
    with pytest.raises(LogError, match="MCAP magic"):
        follow(f, lambda u: None, sleep=lambda s: None)


@pytest.mark.slow
def test_on_a_terminal_one_updating_line(tmp_path, sim):
    import os
    import pty

    path = _finished(tmp_path, sim)
    master, slave = pty.openpty()
    proc = subprocess.Popen([sys.executable, "-m", "exolog", "autonomy", str(path), "--follow"],
                            cwd=REPO, stdout=slave, stderr=subprocess.PIPE)
    os.close(slave)
    out = b""
    while True:
        try:
            chunk = os.read(master, 4096)
        except OSError:
            break
        if not chunk:
            break
        out += chunk
    assert proc.wait(timeout=120) == 0, proc.stderr.read()
    text = out.decode()
    assert text.startswith("\r\x1b[K") and "time left" in text and "closed" in text
    assert text.count("\n") == 1 and "{" not in text     # one line, no JSON


@pytest.mark.slow
def test_ctrl_c_ends_the_follow(tmp_path, sim):
    import signal

    data = _finished(tmp_path, sim).read_bytes()
    path = tmp_path / "open.mcap"
    path.write_bytes(data[: len(data) // 2])           # a logger that has not closed it
    proc = subprocess.Popen([sys.executable, "-m", "exolog", "autonomy", str(path), "--follow",
                             "--interval", "0.2"], cwd=REPO, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    first = proc.stdout.readline()                     # one update, then it waits
    assert json.loads(first)["closed"] is False
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    assert "Traceback" not in err and out == ""


def test_follow_refuses_a_missing_file(runner, tmp_path):
    from exolog.cli import main

    res = runner.invoke(main, ["autonomy", str(tmp_path / "nope.mcap"), "--follow"])
    assert res.exit_code == 3 and "no such file" in res.stderr
    assert isinstance(res.exception, SystemExit)
