"""``convert`` of a log some of whose topics do not decode at all.

A topic none of whose messages decodes is left out of the copy with a warning
(exit 0); every ``/exo/joint`` message unreadable is exit 3, since a copy without
the joint would not be a v1 log. Never an internal error (exit 1).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import Writer

from exolog.cli import main
from exolog.dynamics.scenarios import write_scenario
from exolog.errors import UsageError
from exolog.io.logs import decode_log
from exolog.io.writer import Stream, encode_rows, write_log

JUNK = b"[" * 4000  # nested deeper than any JSON reader goes: no message decodes


@pytest.fixture(scope="module")
def log(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("conv") / "lift.mcap"
    write_scenario(path, "lift", seed=7, duration_s=2.0)
    return path


def with_junk(src: Path, dst: Path, topic: str) -> Path:
    """A copy of ``src`` in which every message of ``topic`` is :data:`JUNK`."""
    with open(src, "rb") as fin, open(dst, "wb") as fout:
        w = Writer(fout)
        w.start()
        schemas: dict[int, int] = {}
        chans: dict[int, int] = {}
        for sch, ch, msg in make_reader(fin).iter_messages(log_time_order=False):
            if sch.id not in schemas:
                schemas[sch.id] = w.register_schema(sch.name, sch.encoding, sch.data)
            if ch.id not in chans:
                chans[ch.id] = w.register_channel(ch.topic, ch.message_encoding,
                                                  schemas[sch.id])
            w.add_message(chans[ch.id], msg.log_time, JUNK if ch.topic == topic else msg.data,
                          msg.publish_time, sequence=msg.sequence)
        w.finish()
    return dst


@pytest.mark.parametrize("topic", ["/exo/reference", "/exo/power", "/exo/muscles"])
def test_a_topic_that_never_decodes_is_left_out_with_a_warning(runner, log, tmp_path, topic):
    src = with_junk(log, tmp_path / "in.mcap", topic)
    before = src.read_bytes()
    out = tmp_path / "out.mcap"
    res = runner.invoke(main, ["convert", str(src), "-o", str(out)])
    assert res.exit_code == 0 and res.exception is None, (res.exception, res.stderr)
    assert f"{topic}: none of its" in res.stderr and "left out of the copy" in res.stderr
    assert src.read_bytes() == before
    copy, orig = decode_log(out), decode_log(log)
    assert topic not in copy.topics
    assert set(copy.topics) == set(orig.topics) - {topic}
    # what did decode is copied unchanged
    np.testing.assert_array_equal(copy.topics["/exo/joint"][1]["angle_rad"],
                                  orig.topics["/exo/joint"][1]["angle_rad"])


def test_every_joint_message_unreadable_is_exit_3(runner, log, tmp_path):
    src = with_junk(log, tmp_path / "in.mcap", "/exo/joint")
    out = tmp_path / "out.mcap"
    res = runner.invoke(main, ["convert", str(src), "-o", str(out)])
    assert res.exit_code == 3, (res.exit_code, res.exception, res.stderr)
    assert isinstance(res.exception, SystemExit)
    err = res.stderr.strip().splitlines()[-1]
    assert str(src) in err and "/exo/joint" in err and "nothing to convert" in err
    assert not out.exists()


def test_the_writer_refuses_stamps_without_fields(tmp_path, log):
    dec = decode_log(log)
    joint = dec.topics["/exo/joint"]
    streams = [Stream("/exo/joint", *joint), Stream("/exo/reference", joint[0], {})]
    with pytest.raises(UsageError, match="no field to write"):
        write_log(tmp_path / "x.mcap", dec.info, streams, start_ns=int(joint[0][0]))
    assert not (tmp_path / "x.mcap").exists()


def test_rows_are_one_a_message_or_an_error():
    assert len(encode_rows({"a": np.arange(3.0)}, 3)) == 3
    with pytest.raises(UsageError):
        encode_rows({}, 3)
    with pytest.raises(UsageError):
        encode_rows({"a": np.arange(2.0)}, 3)
