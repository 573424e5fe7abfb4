"""Tests of exolog.io (v1 logs): reading v1 logs, alignment, data quality and bad input.

Every fixture writes its own synthetic log in ``tmp_path``; the truth is what was
written in (values, stamps), never the reader's own output.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import struct
from pathlib import Path

import numpy as np
import orjson
import pytest
from mcap.writer import CompressionType, Writer

from exolog.errors import DataQualityError, LogContentError, LogError
from exolog.io import describe_log, format_info, read_log
from exolog.io.logformat import TOPICS, SessionInfo, schema_bytes
from exolog.io.writer import Stream, write_log

START = 1_717_243_200_000_000_000
TS_NS = 10_000_000
N = 600  # 6 s at 100 Hz

MODES = {
    "zstd": dict(compression="zstd"),
    "lz4": dict(compression="lz4"),
    "none": dict(compression="none"),
    "unchunked": dict(compression="none", use_chunking=False),
}


# ----------------------------------------------------------------------------- helpers


def truth(n: int = N) -> dict[str, dict[str, np.ndarray]]:
    """Known, exactly representable-ish values per topic and field."""
    k = np.arange(n, dtype=np.float64)
    m = n // 10
    kp = np.arange(m, dtype=np.float64)
    return {
        "/exo/joint": {"angle_rad": 0.3 + 0.001 * k, "velocity_rad_s": np.sin(k / 50)},
        "/exo/muscles": {"p1_bar": 2 + np.cos(k / 30), "p2_bar": 4 - 0.001 * k},
        "/exo/command": {"u1_N": 100 + k, "u2_N": 50 - k / 7, "u3_Nm": np.sin(k / 9)},
        "/exo/reference": {"angle_rad": 0.5 + 0.0005 * k, "velocity_rad_s": 0.05 + 0 * k,
                           "joystick_rad": 0.4 + 0.0001 * k},
        # Linear ramps: interpolation onto the grid must reproduce them.
        "/exo/power": {"bus_voltage_V": 48 - 0.01 * kp, "motor_current_A": 1 + 0.5 * kp,
                       "tank_pressure_bar": 10 - 0.02 * kp},
    }


def streams(n: int = N, stamps: dict[str, np.ndarray] | None = None,
            values: dict[str, dict[str, np.ndarray]] | None = None,
            topics: tuple[str, ...] | None = None) -> list[Stream]:
    vals = values or truth(n)
    out = []
    for topic, fields in vals.items():
        if topics is not None and topic not in topics:
            continue
        if stamps and topic in stamps:
            t = stamps[topic]
        elif topic == "/exo/power":
            t = START + 1_000_000 + np.arange(n // 10, dtype=np.int64) * 100_000_000
        else:
            t = START + np.arange(n, dtype=np.int64) * TS_NS
        out.append(Stream(topic, t, fields))
    return out


def write(path: Path, ss: list[Stream] | None = None, **kw) -> Path:
    return write_log(path, SessionInfo(notes="test"), streams() if ss is None else ss,
                     START, **kw)


def sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def records(data: bytes) -> list[tuple[int, int, int]]:
    """Top-level records as (opcode, start, end)."""
    out, pos = [], 8
    while pos + 9 <= len(data):
        op, ln = struct.unpack_from("<BQ", data, pos)
        out.append((op, pos, pos + 9 + ln))
        pos += 9 + ln
        if op == 2:
            break
    return out


def raw_log(path: Path, messages: list[tuple[str, int, bytes]], *,
            schema_name: dict[str, str] | None = None, schema_encoding: str = "jsonschema",
            message_encoding: str = "json", compression=CompressionType.ZSTD) -> Path:
    """A log written with mcap's Writer in exactly the given message order."""
    with open(path, "wb") as fh:
        w = Writer(fh, compression=compression)
        w.start(profile="", library="test")
        cids: dict[str, int] = {}
        for topic, _, _ in messages:
            if topic not in cids:
                name = (schema_name or {}).get(topic) or (
                    TOPICS[topic].schema if topic in TOPICS else "other.Thing")
                data = schema_bytes(TOPICS[topic].schema) if topic in TOPICS else b"{}"
                sid = w.register_schema(name, schema_encoding, data)
                cids[topic] = w.register_channel(topic, message_encoding, sid)
        for i, (topic, t, data) in enumerate(messages):
            w.add_message(cids[topic], t, data, t, sequence=i)
        w.finish()
    return path


def session_msg() -> tuple[str, int, bytes]:
    return ("/exo/session", START, orjson.dumps(SessionInfo().to_message()))


def joint_msgs(n: int = 50, order: list[int] | None = None) -> list[tuple[str, int, bytes]]:
    return [("/exo/joint", START + k * TS_NS, orjson.dumps({"angle_rad": 0.01 * k}))
            for k in (order if order is not None else range(n))]


def bad(path: Path, exc: type, *words: str) -> str:
    """Read ``path`` expecting ``exc``; check the message and that the file is unchanged."""
    before = sha(path)
    with pytest.raises(exc) as ei:
        read_log(path)
    assert sha(path) == before
    msg = str(ei.value)
    assert str(path) in msg
    for w in words:
        assert w.lower() in msg.lower(), msg
    return msg


# ----------------------------------------------------------------------------- good logs


@pytest.mark.parametrize("mode", list(MODES))
def test_roundtrip_exact_on_grid(tmp_path: Path, mode: str) -> None:
    path = write(tmp_path / f"{mode}.mcap", chunk_size=4096, **MODES[mode])
    before = sha(path)
    seen = []
    log = read_log(path, progress=lambda done, total: seen.append((done, total)))
    assert sha(path) == before
    assert log.warnings == []
    assert log.start_ns == START and log.sample_time_s == 0.01 and len(log.t_s) == N
    np.testing.assert_array_equal(log.t_s, np.arange(N) * 0.01)
    assert log.info == SessionInfo(notes="test")
    tr = truth()
    for topic, fields in tr.items():
        if topic == "/exo/power":
            continue
        for f, v in fields.items():
            sig = {"/exo/reference": "ref_" + f if f != "joystick_rad" else f}.get(topic, f)
            np.testing.assert_array_equal(log.signals[sig], v)  # exact float round-trip
            assert log.valid[sig].all()
        q = log.topics[topic]
        assert (q.count, q.gap_slots, q.duplicates, q.out_of_order) == (N, 0, 0, 0)
        assert q.rate_hz == pytest.approx(100.0)
    # Power: raw on its own base, and on the grid by interpolation (exact on a ramp).
    pr = log.power_raw
    np.testing.assert_allclose(pr["t_s"], 0.001 + np.arange(N // 10) * 0.1, atol=1e-12)
    np.testing.assert_array_equal(pr["bus_voltage_V"], tr["/exo/power"]["bus_voltage_V"])
    inside = (log.t_s >= 0.001) & (log.t_s <= pr["t_s"][-1])
    for f in ("bus_voltage_V", "motor_current_A", "tank_pressure_bar"):
        want = np.interp(log.t_s, pr["t_s"], pr[f])
        np.testing.assert_allclose(log.signals[f][inside], want[inside], rtol=1e-12, atol=1e-12)
        assert not log.valid[f][~inside].any()  # never extrapolated
    assert log.topics["/exo/power"].gap_slots == 0
    assert log.missing_topics == [] and log.ruled_out == {}
    assert not log.truncated and log.bytes_lost == 0
    assert seen and seen[-1] == (path.stat().st_size,) * 2
    assert all(a[0] <= b[0] for a, b in zip(seen, seen[1:]))


def test_dropped_sample_is_one_gap(tmp_path: Path) -> None:
    t = START + np.arange(N, dtype=np.int64) * TS_NS
    keep = np.ones(N, bool)
    keep[123] = False
    ss = streams(topics=("/exo/joint", "/exo/muscles"))
    ss[1] = Stream("/exo/muscles", t[keep], {f: v[keep] for f, v in ss[1].fields.items()})
    log = read_log(write(tmp_path / "drop.mcap", ss))
    p1 = log.signals["p1_bar"]
    assert np.isnan(p1[123]) and np.isnan(p1).sum() == 1
    assert not log.valid["p1_bar"][123] and log.valid["p1_bar"].sum() == N - 1
    np.testing.assert_array_equal(p1[keep], truth()["/exo/muscles"]["p1_bar"][keep])
    q = log.topics["/exo/muscles"]
    assert (q.gap_slots, q.gap_runs, q.longest_gap_s) == (1, 1, pytest.approx(0.01))
    assert any("/exo/muscles: 1 missing samples" in w and "1.23 s" in w for w in log.warnings)


def test_duplicate_stamp_counted_once(tmp_path: Path) -> None:
    t = START + np.arange(N, dtype=np.int64) * TS_NS
    t2 = np.insert(t, 51, t[50])  # slot 50 twice
    v = truth()["/exo/muscles"]
    fields = {f: np.insert(x, 51, 99.0) for f, x in v.items()}
    ss = [*streams(topics=("/exo/joint",)), Stream("/exo/muscles", t2, fields)]
    log = read_log(write(tmp_path / "dup.mcap", ss))
    assert log.topics["/exo/muscles"].duplicates == 1
    np.testing.assert_array_equal(log.signals["p1_bar"], v["p1_bar"])  # first one kept
    assert any("1 duplicate samples" in w for w in log.warnings)
    with pytest.raises(DataQualityError, match="duplicate"):
        read_log(tmp_path / "dup.mcap", strict=True)


def test_swapped_stamps_counted_and_realigned(tmp_path: Path) -> None:
    order = list(range(50))
    order[10], order[11] = 11, 10  # written in this file order
    path = raw_log(tmp_path / "swap.mcap", [session_msg(), *joint_msgs(order=order)])
    log = read_log(path)
    assert log.topics["/exo/joint"].out_of_order == 1
    np.testing.assert_array_equal(log.signals["angle_rad"], 0.01 * np.arange(50))
    w = [w for w in log.warnings if "backwards" in w]
    assert len(w) == 1 and "0.10 s" in w[0] and w[0].startswith(str(path))
    with pytest.raises(DataQualityError) as ei:
        read_log(path, strict=True)
    assert str(ei.value) == w[0]


def test_jitter_3ms_still_aligned(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    base = START + np.arange(N, dtype=np.int64) * TS_NS
    jit = rng.integers(-3_000_000, 3_000_001, N)
    jit[0] = 0  # t0 is the first joint stamp
    st = {t: base + (jit if t == "/exo/joint" else rng.integers(-3_000_000, 3_000_001, N))
          for t in ("/exo/joint", "/exo/muscles", "/exo/command", "/exo/reference")}
    log = read_log(write(tmp_path / "jit.mcap", streams(stamps=st)))
    tr = truth()
    np.testing.assert_array_equal(log.signals["angle_rad"], tr["/exo/joint"]["angle_rad"])
    np.testing.assert_array_equal(log.signals["u2_N"], tr["/exo/command"]["u2_N"])
    for t in st:
        q = log.topics[t]
        assert q.gap_slots == 0 and q.duplicates == 0
        assert 0.002 < q.max_jitter_s <= 0.003 + 1e-9


def test_power_gap_not_interpolated(tmp_path: Path) -> None:
    ss = streams()
    p = ss[-1]
    assert p.topic == "/exo/power"
    keep = np.ones(len(p.log_time_ns), bool)
    keep[[20, 21]] = False  # 0.3 s between samples 19 and 22
    ss[-1] = Stream(p.topic, p.log_time_ns[keep], {f: v[keep] for f, v in p.fields.items()})
    log = read_log(write(tmp_path / "pgap.mcap", ss))
    v = log.signals["bus_voltage_V"]
    t = log.t_s
    in_gap = (t > 1.901 + 1e-9) & (t < 2.201 - 1e-9)
    assert np.isnan(v[in_gap]).all() and in_gap.sum() == 30
    ok = (t >= 0.001) & (t <= 5.901) & ~in_gap
    np.testing.assert_allclose(v[ok], 48 - 0.1 * (t[ok] - 0.001), rtol=1e-12)
    q = log.topics["/exo/power"]
    assert (q.gap_slots, q.gap_runs) == (30, 1)
    assert len(log.power_raw["t_s"]) == len(p.log_time_ns) - 2


def test_missing_summary_and_footer(tmp_path: Path) -> None:
    path = write(tmp_path / "full.mcap", chunk_size=4096)
    data = path.read_bytes()
    recs = records(data)
    data_end = next(e for op, s, e in recs if op == 0x0F)
    footer = next(s for op, s, e in recs if op == 0x02)
    cut = tmp_path / "nosummary.mcap"
    cut.write_bytes(data[:data_end])
    nofoot = tmp_path / "nofooter.mcap"
    nofoot.write_bytes(data[:footer])
    ref = read_log(path)
    for p in (cut, nofoot):
        log = read_log(p)
        assert not log.truncated and log.warnings == []
        for k, v in ref.signals.items():
            np.testing.assert_array_equal(log.signals[k], v)


def test_chunks_in_any_order(tmp_path: Path) -> None:
    path = write(tmp_path / "ordered.mcap", chunk_size=2048)
    data = path.read_bytes()
    recs = records(data)
    chunks = [(s, e) for op, s, e in recs if op == 0x06]
    assert len(chunks) > 3
    first = chunks[0][0]
    # Chunks reversed; message indexes and the summary (now wrong) dropped.
    body = b"".join(data[s:e] for s, e in reversed(chunks))
    data_end = next(data[s:e] for op, s, e in recs if op == 0x0F)
    rev = tmp_path / "reversed.mcap"
    rev.write_bytes(data[:first] + body + data_end)
    a, b = read_log(path), read_log(rev)
    assert b.topics["/exo/joint"].out_of_order == 0
    assert b.warnings == []
    for k, v in a.signals.items():
        np.testing.assert_array_equal(b.signals[k], v)


def test_missing_topics_rule_out_analyses(tmp_path: Path) -> None:
    ss = streams(topics=("/exo/joint", "/exo/command"))
    log = read_log(write(tmp_path / "part.mcap", ss))
    assert log.missing_topics == ["/exo/muscles", "/exo/reference", "/exo/power"]
    # a motor-only session still identifies its motor and link
    assert set(log.ruled_out) == {"closed-loop resim", "measured motor energy",
                                  "air consumption", "tank check"}
    assert "/exo/reference" in log.ruled_out["closed-loop resim"]
    assert log.power_raw is None and not log.has("p1_bar") and log.has("u3_Nm")
    log.require("angle_rad", "u1_N", analysis="open-loop resim")
    with pytest.raises(LogContentError) as ei:
        log.require("angle_rad", "p1_bar", analysis="air consumption")
    assert "/exo/muscles" in str(ei.value) and "air consumption" in str(ei.value)
    assert str(log.path) in str(ei.value)


def test_optional_velocity_absent(tmp_path: Path) -> None:
    v = truth()
    v["/exo/joint"] = {"angle_rad": v["/exo/joint"]["angle_rad"]}
    log = read_log(write(tmp_path / "novel.mcap", streams(values=v,
                                                          topics=("/exo/joint",))))
    assert log.has("angle_rad") and not log.has("velocity_rad_s")
    assert log.topics["/exo/joint"].nan == {"angle_rad": 0}
    with pytest.raises(LogContentError, match="no field 'velocity_rad_s'"):
        log.require("velocity_rad_s", analysis="identification")


def test_no_session_uses_stamps(tmp_path: Path) -> None:
    msgs = [("/exo/joint", START + k * 20_000_000 + (k % 2) * 40_000,
             orjson.dumps({"angle_rad": 0.0})) for k in range(40)]
    log = read_log(raw_log(tmp_path / "nosession.mcap", msgs))
    assert log.info is None and log.sample_time_s == pytest.approx(0.02)
    assert "/exo/session" in log.missing_topics
    assert "closed-loop resim" in log.ruled_out
    assert any("no /exo/session" in w for w in log.warnings)


def test_unknown_topic_ignored_with_warning(tmp_path: Path) -> None:
    msgs = [session_msg(), *joint_msgs(), ("/camera/info", START + 5, b"{}")]
    log = read_log(raw_log(tmp_path / "extra.mcap", msgs))
    assert log.unknown_topics == ["/camera/info"]
    assert any("/camera/info" in w and "ignored" in w for w in log.warnings)
    assert len(log.signals["angle_rad"]) == 50


def test_non_numeric_value_is_nan(tmp_path: Path) -> None:
    msgs = [session_msg(), *joint_msgs(10)]
    msgs[3] = ("/exo/joint", msgs[3][1], b'{"angle_rad": "0.5"}')
    msgs[6] = ("/exo/joint", msgs[6][1], b'{"angle_rad": true}')
    log = read_log(raw_log(tmp_path / "str.mcap", msgs))
    a = log.signals["angle_rad"]
    assert np.isnan(a[[2, 5]]).all() and np.isfinite(a).sum() == 8
    assert any("2 NaN samples (2 of them non-numeric" in w for w in log.warnings)


def test_message_not_an_object(tmp_path: Path) -> None:
    msgs = [session_msg(), *joint_msgs(10)]
    msgs[3] = ("/exo/joint", msgs[3][1], b"[1, 2]")
    path = raw_log(tmp_path / "list.mcap", msgs)
    bad(path, LogError, "/exo/joint", f"log_time {msgs[3][1]}", "not a JSON object")


def test_json_nan_token_accepted(tmp_path: Path) -> None:
    msgs = [session_msg(), *joint_msgs(10)]
    msgs[5] = ("/exo/joint", msgs[5][1], b'{"angle_rad": NaN}')
    log = read_log(raw_log(tmp_path / "nantoken.mcap", msgs))
    assert np.isnan(log.signals["angle_rad"][4]) and log.valid["angle_rad"].sum() == 9


# ----------------------------------------------------------------------------- data quality


def test_nan_values_warn_and_strict(tmp_path: Path) -> None:
    v = truth()
    v["/exo/joint"]["angle_rad"][[320, 321, 400]] = np.nan
    path = write(tmp_path / "nan.mcap", streams(values=v))
    log = read_log(path)
    a = log.signals["angle_rad"]
    assert np.isnan(a[[320, 321, 400]]).all() and np.isnan(a).sum() == 3
    assert not log.valid["angle_rad"][[320, 321, 400]].any()
    assert log.topics["/exo/joint"].nan["angle_rad"] == 3
    line = f"{path}: /exo/joint angle_rad: 3 NaN samples, first at 3.20 s; marked as gaps"
    assert line in log.warnings
    before = sha(path)
    with pytest.raises(DataQualityError) as ei:
        read_log(path, strict=True)
    assert str(ei.value) == line and sha(path) == before


def test_out_of_range_angle_set_to_nan(tmp_path: Path) -> None:
    v = truth()
    v["/exo/joint"]["angle_rad"][100] = 50.0
    v["/exo/muscles"]["p1_bar"][200:205] = 10.0  # sensor full scale: kept, counted
    path = write(tmp_path / "oor.mcap", streams(values=v))
    log = read_log(path)
    assert np.isnan(log.signals["angle_rad"][100]) and not log.valid["angle_rad"][100]
    assert np.isfinite(log.signals["angle_rad"]).sum() == N - 1
    q = log.topics["/exo/joint"]
    assert q.out_of_range["angle_rad"] == 1 and q.nan["angle_rad"] == 0
    assert any("angle_rad: 1 samples out of range" in w and "1.00 s" in w
               for w in log.warnings)
    assert log.topics["/exo/muscles"].saturated["p1_bar"] == 5
    assert (log.signals["p1_bar"][200:205] == 10.0).all()
    with pytest.raises(DataQualityError, match="out of range"):
        read_log(path, strict=True)


def test_backwards_stamps_strict(tmp_path: Path) -> None:
    order = list(range(60))
    order[30:33] = [32, 31, 30]
    path = raw_log(tmp_path / "back.mcap", [session_msg(), *joint_msgs(order=order)])
    log = read_log(path)
    assert log.topics["/exo/joint"].out_of_order == 2
    np.testing.assert_array_equal(log.signals["angle_rad"], 0.01 * np.arange(60))
    with pytest.raises(DataQualityError, match="backwards"):
        read_log(path, strict=True)


# ----------------------------------------------------------------------------- bad input


def test_not_mcap(tmp_path: Path) -> None:
    p = tmp_path / "notes.mcap"
    p.write_bytes(b"hello, this is a text file and not a log\n" * 10)
    bad(p, LogError, "not an MCAP log")


def test_empty(tmp_path: Path) -> None:
    p = tmp_path / "empty.mcap"
    p.write_bytes(b"")
    bad(p, LogError, "empty")


def test_shorter_than_magic(tmp_path: Path) -> None:
    p = tmp_path / "short.mcap"
    p.write_bytes(b"\x89MCA")
    bad(p, LogError, "shorter than the MCAP magic")


def test_missing_file(tmp_path: Path) -> None:
    bad_path = tmp_path / "nope.mcap"
    with pytest.raises(LogError, match="cannot open"):
        read_log(bad_path)


def _linear_joint_count(data: bytes) -> int:
    """Joint messages mcap's linear reader gets out of (possibly cut) bytes."""
    from mcap.stream_reader import StreamReader
    from mcap.records import Channel, Message

    chans, n = {}, 0
    try:
        for rec in StreamReader(io.BytesIO(data)).records:
            if isinstance(rec, Channel):
                chans[rec.id] = rec.topic
            elif isinstance(rec, Message) and chans.get(rec.channel_id) == "/exo/joint":
                n += 1
    except Exception:  # the cut
        pass
    return n


@pytest.mark.parametrize("compression", ["zstd", "none"])
def test_truncated_mid_chunk(tmp_path: Path, compression: str) -> None:
    full = write(tmp_path / "full.mcap", streams(n=3000), chunk_size=16384,
                 compression=compression)
    data = full.read_bytes()
    chunks = [(s, e) for op, s, e in records(data) if op == 0x06]
    s, e = chunks[len(chunks) * 2 // 3]
    cut_at = (s + e) // 2
    p = tmp_path / "cut.mcap"
    p.write_bytes(data[:cut_at])
    before = sha(p)
    log = read_log(p)
    assert sha(p) == before
    assert log.truncated and log.bytes_lost == cut_at - s
    linear = _linear_joint_count(data[:cut_at])
    got = log.topics["/exo/joint"].count
    per_chunk = 3000 / len(chunks)
    assert linear <= got <= linear + per_chunk + 1
    if compression == "none":  # zstd salvages whole 128 KiB blocks only: none here
        assert got > linear  # messages salvaged from the partly written chunk
    np.testing.assert_array_equal(log.signals["angle_rad"], truth(3000)["/exo/joint"]
                                  ["angle_rad"][:len(log.t_s)])
    w = log.warnings[0]
    assert w.startswith(f"{p}: truncated at byte {s} of {cut_at}") and "recovered" in w
    assert f"recovered {log.duration_s:.1f} s" in w
    with pytest.raises(DataQualityError, match="truncated"):
        read_log(p, strict=True)


@pytest.mark.parametrize("compression", ["zstd", "lz4"])
def test_truncated_single_chunk_salvaged(tmp_path: Path, compression: str) -> None:
    full = write(tmp_path / "one.mcap", streams(n=3000), chunk_size=1 << 26,
                 compression=compression)
    data = full.read_bytes()
    (s, e), = [(s, e) for op, s, e in records(data) if op == 0x06]
    p = tmp_path / "onecut.mcap"
    p.write_bytes(data[:s + (e - s) * 6 // 10])
    log = read_log(p)
    assert log.truncated
    assert 0.3 * 3000 < log.topics["/exo/joint"].count < 0.8 * 3000


def test_truncated_before_data(tmp_path: Path) -> None:
    data = write(tmp_path / "x.mcap").read_bytes()
    p = tmp_path / "head.mcap"
    p.write_bytes(data[:40])
    bad(p, LogError, "truncated", "nothing to recover")


def test_flipped_byte_fails_crc(tmp_path: Path) -> None:
    path = write(tmp_path / "flip.mcap", compression="none", chunk_size=8192)
    data = bytearray(path.read_bytes())
    s, e = next((s, e) for op, s, e in records(bytes(data)) if op == 0x06)
    i = s + (e - s) // 2
    data[i] ^= 0x20
    path.write_bytes(bytes(data))
    bad(path, LogError, f"chunk at byte {s}", "CRC")


def test_flipped_byte_zstd(tmp_path: Path) -> None:
    path = write(tmp_path / "flipz.mcap", chunk_size=8192)
    data = bytearray(path.read_bytes())
    s, e = next((s, e) for op, s, e in records(bytes(data)) if op == 0x06)
    data[s + (e - s) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    msg = bad(path, LogError, f"chunk at byte {s}")
    assert "CRC" in msg or "decompress" in msg or "corrupt" in msg


def _walker_threads() -> list[str]:
    import threading

    return [t.name for t in threading.enumerate() if t.name.startswith("ThreadPoolExecutor")]


def test_read_ahead_reads_what_one_thread_reads(tmp_path: Path, monkeypatch) -> None:
    """Chunks decompressed ahead on a second thread: the same samples, in file order."""
    from exolog.analysis.blas import one_thread
    from exolog.io import reader

    path = write(tmp_path / "many.mcap", chunk_size=4096)
    assert sum(op == 0x06 for op, _, _ in records(path.read_bytes())) > 20
    started = []
    submit = reader.ThreadPoolExecutor.submit
    monkeypatch.setattr(reader.ThreadPoolExecutor, "submit",
                        lambda self, fn, *a: started.append(a[1]) or submit(self, fn, *a))
    ahead = read_log(path)
    with one_thread():
        alone = read_log(path)
    assert len(started) > 20  # the read-ahead ran, and not inside one_thread()
    assert len(started) == len(set(started))
    for name, x in alone.signals.items():
        np.testing.assert_array_equal(ahead.signals[name], x, err_msg=name)
    np.testing.assert_allclose(ahead.signals["angle_rad"], truth()["/exo/joint"]["angle_rad"])
    assert not _walker_threads()


@pytest.mark.parametrize("which", [0, 5])
def test_read_ahead_corrupt_chunk_same_error(tmp_path: Path, which: int) -> None:
    """A bad chunk decompressed ahead fails where the walk reaches it, and only then."""
    from exolog.analysis.blas import one_thread

    path = write(tmp_path / "flip.mcap", compression="none", chunk_size=4096)
    data = bytearray(path.read_bytes())
    s, e = [(s, e) for op, s, e in records(bytes(data)) if op == 0x06][which]
    data[s + (e - s) // 2] ^= 0x20
    path.write_bytes(bytes(data))
    msg = bad(path, LogError, f"chunk at byte {s}", "CRC")
    with one_thread():
        assert bad(path, LogError) == msg
    assert not _walker_threads()


def test_chunk_opcode_flipped(tmp_path: Path) -> None:
    path = write(tmp_path / "op.mcap", chunk_size=4096)
    data = bytearray(path.read_bytes())
    s, _ = [(s, e) for op, s, e in records(bytes(data)) if op == 0x06][2]
    data[s] = 0x46  # an unknown record type: a reader would skip it silently
    path.write_bytes(bytes(data))
    bad(path, LogError, f"chunk at byte {s}", "summary")


def test_record_past_chunk_end(tmp_path: Path) -> None:
    path = write(tmp_path / "inner.mcap", compression="none", chunk_size=4096)
    data = bytearray(path.read_bytes())
    s, _ = next((s, e) for op, s, e in records(bytes(data)) if op == 0x06)
    struct.pack_into("<I", data, s + 9 + 24, 0)  # no CRC to catch it first
    struct.pack_into("<Q", data, s + 49 + 1, 2**50)  # the first inner record's length
    path.write_bytes(bytes(data))
    bad(path, LogError, f"inside chunk at byte {s}", "runs past")


def test_absurd_uncompressed_size(tmp_path: Path) -> None:
    path = write(tmp_path / "huge.mcap")
    data = bytearray(path.read_bytes())
    s, _ = next((s, e) for op, s, e in records(bytes(data)) if op == 0x06)
    struct.pack_into("<Q", data, s + 9 + 16, 2**40)
    path.write_bytes(bytes(data))
    try:
        bad(path, LogError, f"chunk at byte {s}", "absurd")
    except MemoryError:  # pragma: no cover - the point of the test
        pytest.fail("allocated the declared size")


def test_no_joint(tmp_path: Path) -> None:
    path = write(tmp_path / "nojoint.mcap", streams(topics=("/exo/muscles",)))
    msg = bad(path, LogContentError, "no /exo/joint", "/exo/muscles")
    assert "topics present" in msg


def test_unknown_schema_on_v1_topic(tmp_path: Path) -> None:
    path = raw_log(tmp_path / "schema.mcap", [session_msg(), *joint_msgs()],
                   schema_name={"/exo/joint": "other.JointState"})
    bad(path, LogError, "/exo/joint", "other.JointState", "exolog.JointState")


def test_wrong_message_encoding(tmp_path: Path) -> None:
    path = raw_log(tmp_path / "enc.mcap", [session_msg(), *joint_msgs()],
                   message_encoding="cbor")
    bad(path, LogError, "cbor", "/exo/")


def test_invalid_json_message(tmp_path: Path) -> None:
    msgs = [session_msg(), *joint_msgs(10)]
    msgs[4] = ("/exo/joint", msgs[4][1], b'{"angle_rad": 0.1')
    path = raw_log(tmp_path / "badjson.mcap", msgs)
    bad(path, LogError, "/exo/joint", f"log_time {msgs[4][1]}", "not valid JSON")


# ----------------------------------------------------------------------------- describe


def test_describe_log_json_and_counts(tmp_path: Path) -> None:
    v = truth()
    v["/exo/joint"]["angle_rad"][7] = np.nan
    path = write(tmp_path / "desc.mcap", streams(values=v, topics=(
        "/exo/joint", "/exo/muscles", "/exo/power")))
    d = describe_log(path)
    text = json.dumps(d, allow_nan=False)
    assert json.loads(text) == d
    assert d["file"] == str(path) and d["size_bytes"] == path.stat().st_size
    assert d["samples"] == N and d["duration_s"] == pytest.approx((N - 1) * 0.01)
    assert d["start_time_utc"] == "2024-06-01T12:00:00.000Z"
    assert d["session"]["notes"] == "test" and d["session"]["geometry"]["L1_m"] == 0.0532
    assert d["topics"]["/exo/joint"]["count"] == N
    assert d["topics"]["/exo/joint"]["nan"] == {"angle_rad": 1, "velocity_rad_s": 0}
    assert d["topics"]["/exo/power"]["count"] == N // 10
    assert d["missing_topics"] == ["/exo/command", "/exo/reference"]
    # no command topic, but the muscles' pressures: a muscles-only session, identifiable
    assert "identification" not in d["ruled_out"] and "closed-loop resim" in d["ruled_out"]
    assert any("NaN" in w for w in d["warnings"])
    out = format_info(d)
    for t in ("/exo/joint", "/exo/muscles", "/exo/power", "closed-loop resim", str(path)):
        assert t in out
    with pytest.raises(DataQualityError):
        describe_log(path, strict=True)


def test_describe_handles_all_nan_fields(tmp_path: Path) -> None:
    v = truth()
    v["/exo/joint"]["velocity_rad_s"][:] = np.nan
    d = describe_log(write(tmp_path / "allnan.mcap", streams(values=v)))
    json.dumps(d, allow_nan=False)
    assert d["topics"]["/exo/joint"]["nan"]["velocity_rad_s"] == N
    assert math.isfinite(d["topics"]["/exo/joint"]["rate_hz"])


# ----------------------------------------------------------------------------- sample logs

REPO = Path(__file__).resolve().parent.parent
#: sha256 over every aligned array of each bundled sample log, as read before the
#: timing of real loggers was added (exolog 0.1's nearest-slot alignment): the myRIO's
#: exact 10 ms logs must read bit for bit the same. Pinned again when the logs were
#: regenerated (the battery's power topic; the muscles' volume growth), each time by
#: the reader that still gave the old digests on the old logs. Reading is parsing and IEEE arithmetic: the same on
#: every x86-64 machine.
SAMPLE_DIGESTS = {
    "excitation.mcap": "77536fe50e6d696114425f121a86589e3e7942ff8146b26ead6cb70a2aebb572",
    "fig3.mcap": "9cf9381936746a9b7551908afb670d2c503b2f950db81a30ff3e704a45d1b499",
    "joystick_2kg.mcap": "d18763cbe68d931e415ed1802c83ae5be7232cf1eb6bc2cd1a22d03fa3497a46",
    "lift_5kg.mcap": "83318f9c14592abaf39d9585a01b2b5451bd813839d0b5ab51fc06ebccbba756",
}


def aligned_digest(log) -> str:
    h = hashlib.sha256()
    h.update(np.asarray(log.t_s).tobytes())
    for k in sorted(log.signals):
        h.update(k.encode())
        h.update(log.signals[k].tobytes())
        h.update(log.valid[k].tobytes())
    h.update(log.joint_stamp_ns.tobytes())
    for k in sorted(log.power_raw or {}):
        h.update(k.encode())
        h.update(np.asarray(log.power_raw[k]).tobytes())
    return h.hexdigest()


@pytest.mark.parametrize("name", sorted(SAMPLE_DIGESTS))
def test_sample_logs_read_bit_for_bit(name: str) -> None:
    log = read_log(REPO / "sample_logs" / name)
    assert aligned_digest(log) == SAMPLE_DIGESTS[name]
    assert log.warnings == [] and not any(q.resampled for q in log.topics.values())


# ----------------------------------------------------------------------------- JSON spacing


def test_spaced_json_takes_the_fast_path(tmp_path: Path, monkeypatch) -> None:
    """``json.dumps``' default spacing reads like compact JSON, without the general path."""
    from exolog.io.v1 import V1JsonDecoder

    tr = truth()
    msgs = [session_msg()]
    for k in range(N):
        msgs.append(("/exo/joint", START + k * TS_NS, json.dumps(
            {"angle_rad": float(tr["/exo/joint"]["angle_rad"][k]),
             "velocity_rad_s": float(tr["/exo/joint"]["velocity_rad_s"][k])}).encode()))
        msgs.append(("/exo/muscles", START + k * TS_NS, json.dumps(
            {"p1_bar": float(tr["/exo/muscles"]["p1_bar"][k]),
             "p2_bar": float(tr["/exo/muscles"]["p2_bar"][k])}, indent=1).encode()))
    path = raw_log(tmp_path / "spaced.mcap", msgs)
    calls = []
    real = V1JsonDecoder.parse
    monkeypatch.setattr(V1JsonDecoder, "parse",
                        lambda self, g: calls.append(self.topic) or real(self, g))
    log = read_log(path)
    assert set(calls) <= {"/exo/session"}  # data topics never went the general way
    for f in ("angle_rad", "velocity_rad_s"):
        np.testing.assert_array_equal(log.signals[f], tr["/exo/joint"][f])
    np.testing.assert_array_equal(log.signals["p2_bar"], tr["/exo/muscles"]["p2_bar"])


def test_deeply_nested_payload_is_a_bad_sample(tmp_path: Path) -> None:
    deep = b'{"angle_rad": ' + b"[" * 5000 + b"]" * 5000 + b"}"
    medium = b'{"angle_rad": ' + b"[" * 30 + b"]" * 30 + b"}"  # read: a non-number
    msgs = [session_msg(), *joint_msgs(50)]
    msgs[11] = ("/exo/joint", msgs[11][1], deep)
    msgs[21] = ("/exo/joint", msgs[21][1], medium)
    log = read_log(raw_log(tmp_path / "deep.mcap", msgs))
    a = log.signals["angle_rad"]
    assert np.isnan(a[10]) and np.isnan(a[20]) and np.isfinite(a).sum() == 48
    assert any("1 messages nested deeper" in w for w in log.warnings)
    assert any("1 of them non-numeric" in w for w in log.warnings)


# ----------------------------------------------------------------------------- non-files


def test_devices_and_fifos_are_refused(tmp_path: Path) -> None:
    import os
    import threading

    with pytest.raises(LogError, match="not a regular file") as ei:
        read_log("/dev/zero")
    assert str(ei.value).startswith("/dev/zero: ")
    fifo = tmp_path / "pipe.mcap"
    os.mkfifo(fifo)
    done = threading.Event()
    out = []

    def run() -> None:
        try:
            read_log(fifo)
        except LogError as exc:
            out.append(str(exc))
        done.set()

    threading.Thread(target=run, daemon=True).start()
    assert done.wait(10), "reading a FIFO hung"
    assert out and "not a regular file" in out[0] and str(fifo) in out[0]
    with pytest.raises(LogError, match="not a regular file"):
        from exolog.io import open_log
        open_log(fifo, facts={"load_kg": 2.0})


# ----------------------------------------------------------------------------- truncation


def test_cut_inside_a_single_block_zstd_chunk_keeps_whole_chunks(tmp_path: Path) -> None:
    full = write(tmp_path / "full.mcap", streams(n=3000), chunk_size=8192)
    data = full.read_bytes()
    chunks = [(s, e) for op, s, e in records(data) if op == 0x06]
    assert len(chunks) > 5
    s, e = chunks[-2]
    p = tmp_path / "cut.mcap"
    p.write_bytes(data[:(s + e) // 2])
    log = read_log(p)
    assert log.truncated and log.topics["/exo/joint"].count >= _linear_joint_count(
        data[:s]) > 0


def test_sample_log_cut_inside_its_only_block_says_why(tmp_path: Path) -> None:
    data = (REPO / "sample_logs" / "fig3.mcap").read_bytes()
    (s, e), = [(s, e) for op, s, e in records(data) if op == 0x06]
    p = tmp_path / "fig3cut.mcap"
    p.write_bytes(data[:(s + e) // 2])
    msg = bad(p, LogError, "truncated", "zstd block", "nothing to recover")
    assert msg.count(str(p)) == 1


# ----------------------------------------------------------------------------- writers


def test_writer_refuses_stamps_mcap_cannot_hold(tmp_path: Path) -> None:
    for t in (np.array([-5, 10]), np.array([0.0, math.inf]), np.array([0, 2**63], np.uint64)):
        with pytest.raises(LogError, match="outside 1970..2262"):
            write_log(tmp_path / "o.mcap", SessionInfo(),
                      [Stream("/exo/joint", t, {"angle_rad": np.zeros(2)})], START,
                      source=tmp_path / "in.tdms")
    assert not list(tmp_path.iterdir())


def test_resim_copy_of_a_truncated_unchunked_log(tmp_path: Path) -> None:
    from types import SimpleNamespace

    from exolog.io.convert import write_resim_mcap

    data = write(tmp_path / "u.mcap", compression="none", use_chunking=False).read_bytes()
    for cut in range(len(data) // 2, len(data) // 2 + 31):  # every place inside a record
        p = tmp_path / "cut.mcap"
        p.write_bytes(data[:cut])
        log = read_log(p)
        res = write_resim_mcap(tmp_path / "out.mcap", log,
                               SimpleNamespace(open_loop=None, closed_loop=None))
        assert res.copied_messages > 0
