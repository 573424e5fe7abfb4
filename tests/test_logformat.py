"""Log format v1: the schemas, the writer, and what the mcap package reads back."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from mcap.reader import make_reader

from exolog.errors import UsageError
from exolog.io.logformat import TOPICS, SessionInfo, schema_bytes
from exolog.io.writer import Stream, write_log
from exolog.dynamics.scenarios import START_NS

from conftest import REPO


def small_log(path, angle=None):
    n = 50
    t = START_NS + 10_000_000 * np.arange(1, n + 1)
    angle = np.linspace(0.3, 1.2, n) if angle is None else angle
    streams = [
        Stream("/exo/joint", t, {"angle_rad": angle}),
        Stream("/exo/muscles", t, {"p1_bar": np.full(n, 1.5), "p2_bar": np.zeros(n)}),
    ]
    return write_log(path, SessionInfo(), streams, start_ns=START_NS)


def test_every_schema_file_is_embedded_byte_for_byte(tmp_path, sim_logs):
    with open(sim_logs["lift"], "rb") as fh:
        summary = make_reader(fh).get_summary()
    embedded = {s.name: s for s in summary.schemas.values()}
    assert set(embedded) == {t.schema for t in TOPICS.values()}
    for name, schema in embedded.items():
        assert schema.encoding == "jsonschema"
        assert schema.data == (REPO / "schemas" / f"{name}.json").read_bytes() == schema_bytes(name)
        json.loads(schema.data)


def test_messages_carry_their_schemas_required_fields(sim_logs):
    seen = set()
    with open(sim_logs["excitation"], "rb") as fh:
        for schema, channel, message in make_reader(fh).iter_messages():
            if channel.topic in seen and channel.topic != "/exo/session":
                continue
            seen.add(channel.topic)
            assert channel.message_encoding == "json"
            doc = json.loads(message.data)
            required = json.loads(schema.data)["required"]
            assert set(required) <= set(doc), (channel.topic, doc)
    assert seen == set(TOPICS)


def test_session_message_comes_first_and_round_trips(sim_logs):
    with open(sim_logs["lift"], "rb") as fh:
        first = next(make_reader(fh).iter_messages())
    assert first[1].topic == "/exo/session"
    info = SessionInfo.from_message(json.loads(first[2].data))
    assert info.load_kg == 5.0 and info.sample_time_s == 0.01
    assert SessionInfo.from_message(info.to_message()) == info


def test_nan_is_written_as_null(tmp_path):
    angle = np.linspace(0.3, 1.2, 50)
    angle[7] = math.nan
    path = small_log(tmp_path / "n.mcap", angle)
    with open(path, "rb") as fh:
        docs = [json.loads(m.data) for _, c, m in make_reader(fh).iter_messages(topics=["/exo/joint"])]
    assert docs[7]["angle_rad"] is None and docs[8]["angle_rad"] == angle[8]


def test_writer_refuses_an_unknown_topic_and_leaves_nothing(tmp_path):
    with pytest.raises(UsageError, match="/exo/imu"):
        write_log(tmp_path / "x.mcap", SessionInfo(), [Stream("/exo/imu", np.zeros(1, np.int64), {})],
                  start_ns=START_NS)
    assert list(tmp_path.iterdir()) == []


def test_an_existing_output_is_replaced_whole(tmp_path):
    path = tmp_path / "x.mcap"
    path.write_bytes(b"old")
    small_log(path)
    assert path.read_bytes()[:8] == b"\x89MCAP0\r\n"
    assert [p.name for p in tmp_path.iterdir()] == ["x.mcap"]


def test_writing_into_a_missing_folder_is_a_clear_error(tmp_path):
    target = tmp_path / "no" / "such" / "x.mcap"
    with pytest.raises(UsageError, match="folder .* does not exist"):
        small_log(target)
    assert not (tmp_path / "no").exists()
