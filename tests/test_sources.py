"""Logs from other loggers: ROS 2 bags, TDMS, CSV/LVM in; convert, export, resim -o out.

The fixtures are written with the real writers (mcap-ros2-support's Writer,
npTDMS's TdmsWriter, pandas) from one simulated session, which must read back
as the same aligned series (and the same identification and energy) as its v1 log.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from exolog.errors import ConfigError, LogContentError, LogError
from exolog.io import read_log
from exolog.io.writer import write_log
from exolog.io.mapping import load_mapping
from exolog.io.ros2bag import JOINT_STATE, header, write_joint_state
from exolog.dynamics.scenarios import START_NS, simulate_scenario
from exolog.io import decode_log, open_log

REPO = Path(__file__).resolve().parent.parent
MAPPINGS = REPO / "examples" / "mappings"
HEADER_DELAY_NS = 1_700_000  # the bag's log_time lags the header stamp (recording latency)

PRESSURES = """std_msgs/Header header
float64 p1_kpa
float64 p2_kpa
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
"""
POWER = """std_msgs/Header header
float64 bus_voltage
float64 motor_current_ma
float64 tank_psi
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
"""
MULTI = """std_msgs/MultiArrayLayout layout
float64[] data
================================================================================
MSG: std_msgs/MultiArrayLayout
MultiArrayDimension[] dim
uint32 data_offset
================================================================================
MSG: std_msgs/MultiArrayDimension
string label
uint32 size
uint32 stride
"""
FLOAT64 = "float64 data\n"
PSI_BAR = 0.0689475729


def write_ros2_bag(path: Path, sim, odd_every: int = 0) -> Path:
    """The session as a ROS 2 bag (see examples/mappings/ros2_jointstate.toml)."""
    from mcap_ros2.writer import Writer

    st = {s.topic: s for s in sim.streams}
    j, mu, cmd, ref, pw = (st[t] for t in ("/exo/joint", "/exo/muscles", "/exo/command",
                                           "/exo/reference", "/exo/power"))
    with open(path, "wb") as fh:
        w = Writer(fh)
        s_js = w.register_msgdef("sensor_msgs/msg/JointState", JOINT_STATE)
        s_p = w.register_msgdef("exo_msgs/msg/MusclePressure", PRESSURES)
        s_pw = w.register_msgdef("exo_msgs/msg/Power", POWER)
        s_m = w.register_msgdef("std_msgs/msg/Float64MultiArray", MULTI)
        s_f = w.register_msgdef("std_msgs/msg/Float64", FLOAT64)
        jt = j.log_time_ns.tolist()
        for i, t in enumerate(jt):
            names = ["shoulder", "elbow", "wrist"]
            pos = [0.1, float(j.fields["angle_rad"][i]), -0.2]
            vel = [0.0, float(j.fields["velocity_rad_s"][i]), 0.0]
            if odd_every and i % odd_every == 0:  # another layout: joints reordered
                names, pos, vel = names[::-1], pos[::-1], vel[::-1]
            write_joint_state(w, s_js, t, names, pos, vel, log_delay_ns=HEADER_DELAY_NS)
            w.write_message("/exo/pressures", s_p,
                            {"header": header(t), "p1_kpa": float(mu.fields["p1_bar"][i]) * 100,
                             "p2_kpa": float(mu.fields["p2_bar"][i]) * 100},
                            log_time=t + HEADER_DELAY_NS)
            w.write_message("/exo/command", s_m,
                            {"layout": {"dim": [{"label": "u", "size": 3, "stride": 3}],
                                        "data_offset": 0},
                             "data": [float(cmd.fields[k][i]) for k in ("u1_N", "u2_N",
                                                                          "u3_Nm")]},
                            log_time=t)
            for topic, k, scale in (("/exo/reference/angle", "angle_rad", 180 / math.pi),
                                    ("/exo/reference/velocity", "velocity_rad_s", 1.0),
                                    ("/exo/reference/joystick", "joystick_rad", 1.0)):
                w.write_message(topic, s_f, {"data": float(ref.fields[k][i]) * scale},
                                log_time=t)
        for i, t in enumerate(pw.log_time_ns.tolist()):
            w.write_message("/exo/power", s_pw, {
                "header": header(t), "bus_voltage": float(pw.fields["bus_voltage_V"][i]),
                "motor_current_ma": float(pw.fields["motor_current_A"][i]) * 1000,
                "tank_psi": float(pw.fields["tank_pressure_bar"][i]) / PSI_BAR},
                log_time=t + HEADER_DELAY_NS)
        w.finish()
    return path


TDMS_ARM = {"Angle": ("/exo/joint", "angle_rad", 180 / math.pi),
            "Velocity": ("/exo/joint", "velocity_rad_s", 180 / math.pi),
            "P1": ("/exo/muscles", "p1_bar", 100.0), "P2": ("/exo/muscles", "p2_bar", 100.0),
            "U1": ("/exo/command", "u1_N", 1.0), "U2": ("/exo/command", "u2_N", 1.0),
            "U3": ("/exo/command", "u3_Nm", 1.0),
            "RefAngle": ("/exo/reference", "angle_rad", 180 / math.pi),
            "RefVelocity": ("/exo/reference", "velocity_rad_s", 180 / math.pi),
            "Joystick": ("/exo/reference", "joystick_rad", 180 / math.pi)}
TDMS_POWER = {"BusVoltage": ("bus_voltage_V", 1.0), "MotorCurrent": ("motor_current_A", 1000.0),
              "Tank": ("tank_pressure_bar", 1 / PSI_BAR)}


def write_tdms(path: Path, sim, segments: int = 4) -> Path:
    """The session as TDMS: groups Arm and Power, each with a timestamp channel."""
    from nptdms import ChannelObject, TdmsWriter

    st = {s.topic: s for s in sim.streams}
    jt = st["/exo/joint"].log_time_ns
    pw = st["/exo/power"]
    with TdmsWriter(str(path)) as w:
        for part in range(segments):  # LabVIEW appends a segment per write
            a = slice(part * len(jt) // segments, (part + 1) * len(jt) // segments)
            b = slice(part * len(pw.log_time_ns) // segments,
                      (part + 1) * len(pw.log_time_ns) // segments)
            chans = [ChannelObject("Arm", "Time", jt[a].astype("datetime64[ns]"))]
            for name, (topic, f, scale) in TDMS_ARM.items():
                chans.append(ChannelObject("Arm", name, st[topic].fields[f][a] * scale))
            chans.append(ChannelObject("Power", "Time",
                                       pw.log_time_ns[b].astype("datetime64[ns]")))
            for name, (f, scale) in TDMS_POWER.items():
                chans.append(ChannelObject("Power", name, pw.fields[f][b] * scale))
            w.write_segment(chans)
    return path


CSV_COLS = {"angle": ("/exo/joint", "angle_rad", "deg", 180 / math.pi),
            "velocity": ("/exo/joint", "velocity_rad_s", "rad/s", 1.0),
            "p1": ("/exo/muscles", "p1_bar", "kPa", 100.0),
            "p2": ("/exo/muscles", "p2_bar", "bar", 1.0),
            "u1": ("/exo/command", "u1_N", "N", 1.0), "u2": ("/exo/command", "u2_N", "N", 1.0),
            "u3": ("/exo/command", "u3_Nm", "Nm", 1.0),
            "ref_angle": ("/exo/reference", "angle_rad", "rad", 1.0),
            "ref_velocity": ("/exo/reference", "velocity_rad_s", "rad/s", 1.0),
            "joystick": ("/exo/reference", "joystick_rad", "rad", 1.0)}


def write_csv(path: Path, sim, start_ns: int) -> Path:
    """The session as CSV with a unit row; the 10 Hz power columns are empty between samples."""
    import pandas as pd

    st = {s.topic: s for s in sim.streams}
    jt = st["/exo/joint"].log_time_ns
    pw = st["/exo/power"]
    t_all = np.union1d(jt, pw.log_time_ns)
    df = pd.DataFrame({"t": [repr(x) for x in ((t_all - start_ns) / 1e9).tolist()]})
    ij = np.searchsorted(t_all, jt)
    ip = np.searchsorted(t_all, pw.log_time_ns)
    for col, (topic, f, _u, scale) in CSV_COLS.items():
        c = np.full(len(t_all), "", dtype=object)
        c[ij] = [repr(x) for x in (st[topic].fields[f] * scale).tolist()]
        df[col] = c
    for col, f, scale in (("bus_voltage", "bus_voltage_V", 1.0),
                          ("motor_current", "motor_current_A", 1000.0),
                          ("tank", "tank_pressure_bar", 1 / PSI_BAR)):
        c = np.full(len(t_all), "", dtype=object)
        c[ip] = [repr(x) for x in (pw.fields[f] * scale).tolist()]
        df[col] = c
    units = {"t": "s", **{c: u for c, (_t, _f, u, _s) in CSV_COLS.items()},
             "bus_voltage": "V", "motor_current": "mA", "tank": "psi"}
    with open(path, "w") as fh:
        fh.write(",".join(df.columns) + "\n")
        fh.write(",".join(units[c] for c in df.columns) + "\n")
        df.to_csv(fh, index=False, header=False)
    return path


def _with_session(path: Path, sim, **kw) -> object:
    """The example mapping with the simulated session's own facts."""
    m = load_mapping(path)
    i = sim.info
    session = {"load_kg": i.load_kg, "theta0_rad": i.theta0_rad,
               "sample_time_s": i.sample_time_s, "controller": i.controller,
               "controller_params": dict(i.controller_params), "device_id": i.device_id,
               "geometry": dataclasses.asdict(i.geometry)}
    return dataclasses.replace(m, session=session, **kw)


@pytest.fixture(scope="module")
def session(tmp_path_factory: pytest.TempPathFactory) -> dict:
    d = tmp_path_factory.mktemp("sources")
    sim = simulate_scenario("excitation", seed=5, duration_s=20)
    for s in sim.streams:  # LabVIEW timestamps are written to the microsecond
        s.log_time_ns = (s.log_time_ns + 500) // 1000 * 1000
    v1 = write_log(d / "v1.mcap", sim.info, sim.streams, start_ns=START_NS)
    return {"dir": d, "sim": sim, "v1": v1,
            "bag": write_ros2_bag(d / "bag.mcap", sim),
            "tdms": write_tdms(d / "run.tdms", sim),
            "csv": write_csv(d / "run.csv", sim, START_NS),
            "m_bag": _with_session(MAPPINGS / "ros2_jointstate.toml", sim),
            "m_tdms": _with_session(MAPPINGS / "labview_tdms.toml", sim),
            "m_csv": _with_session(MAPPINGS / "csv_unit_row.toml", sim,
                                   start_time_ns=START_NS)}


@pytest.fixture(scope="module")
def logs(session: dict) -> dict:
    return {"v1": read_log(session["v1"]),
            "bag": open_log(session["bag"], session["m_bag"]),
            "tdms": open_log(session["tdms"], session["m_tdms"]),
            "csv": open_log(session["csv"], session["m_csv"])}


def _same_series(a, b) -> None:
    assert a.start_ns == b.start_ns
    assert a.sample_time_s == b.sample_time_s
    np.testing.assert_array_equal(a.t_s, b.t_s)
    assert sorted(a.signals) == sorted(b.signals)
    for k in a.signals:
        np.testing.assert_allclose(b.signals[k], a.signals[k], rtol=1e-12, atol=1e-12,
                                   equal_nan=True, err_msg=k)
    assert dataclasses.replace(a.info, notes="") == dataclasses.replace(b.info, notes="")


@pytest.mark.parametrize("kind", ["bag", "tdms", "csv"])
def test_same_session_same_series(logs: dict, kind: str) -> None:
    _same_series(logs["v1"], logs[kind])
    assert logs[kind].missing_topics == []
    assert not logs[kind].truncated


@pytest.mark.parametrize("kind", ["bag", "tdms", "csv"])
def test_same_identification_and_energy(logs: dict, kind: str) -> None:
    energy = pytest.importorskip("exolog.analysis.energy")
    if not hasattr(energy, "session_energy"):
        pytest.skip("exolog.analysis.energy.session_energy not there yet")
    a = energy.session_energy(logs["v1"]).to_dict()
    b = energy.session_energy(logs[kind]).to_dict()
    _close(a, b, ignore={"log", "file", "path", "warnings"})
    identify = pytest.importorskip("exolog.analysis.identify")
    if not hasattr(identify, "identify_logs"):
        pytest.skip("exolog.analysis.identify.identify_logs not there yet")
    kw = dict(free=None, fixed={}, method="idim", validate=0.3, params=None,
              progress=None)
    ia = identify.identify_logs([logs["v1"]], **kw).to_dict()
    ib = identify.identify_logs([logs[kind]], **kw).to_dict()
    _close(ia, ib, ignore={"log", "logs", "file", "files", "path", "warnings"})


def _close(a, b, ignore: set[str], where: str = "") -> None:
    """Recursive comparison of two result dicts (floats to 1e-9 relative)."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and set(a) == set(b), where
        for k in a:
            if k not in ignore:
                _close(a[k], b[k], ignore, f"{where}.{k}")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            _close(x, y, ignore, f"{where}[{i}]")
    elif isinstance(a, float) and isinstance(b, float):
        assert a == pytest.approx(b, rel=1e-9, abs=1e-12, nan_ok=True), where
    elif isinstance(a, str) and isinstance(b, str) and ("/" in a or "\\" in a):
        pass  # a file name
    else:
        assert a == b, where


def test_header_stamp_differs_from_log_time(session: dict, logs: dict) -> None:
    by_log_time = open_log(session["bag"], dataclasses.replace(session["m_bag"],
                                                               time="log_time"))
    assert by_log_time.start_ns == logs["v1"].start_ns + HEADER_DELAY_NS
    assert logs["bag"].start_ns == logs["v1"].start_ns


def test_bag_with_two_layouts_reads_the_same(session: dict, logs: dict,
                                             monkeypatch: pytest.MonkeyPatch) -> None:
    from exolog.io.ros2 import CdrDecoder

    calls = []
    slow = CdrDecoder.slow
    monkeypatch.setattr(CdrDecoder, "slow",
                        lambda self, data: calls.append(1) or slow(self, data))
    odd = write_ros2_bag(session["dir"] / "odd.mcap", session["sim"], odd_every=7)
    _same_series(logs["v1"], open_log(odd, session["m_bag"]))
    # Both layouts are read by template: the full decoder only checks chunk ends.
    assert 0 < len(calls) < 0.05 * 7 * len(logs["v1"].t_s)


def test_json_ros_style_messages(session: dict, logs: dict, tmp_path: Path) -> None:
    """JSON-encoded ROS-style messages (header.stamp, name/position arrays)."""
    import orjson
    from mcap.writer import Writer

    sim = session["sim"]
    j = next(s for s in sim.streams if s.topic == "/exo/joint")
    path = tmp_path / "json.mcap"
    with open(path, "wb") as fh:
        w = Writer(fh)
        w.start()
        sid = w.register_schema("sensor_msgs/msg/JointState", "jsonschema", b"{}")
        cid = w.register_channel("/joint_states", "json", sid)
        for i, t in enumerate(j.log_time_ns.tolist()):
            msg = {"header": header(t), "name": ["shoulder", "elbow"],
                   "position": [0.0, float(j.fields["angle_rad"][i])],
                   "velocity": [0.0, float(j.fields["velocity_rad_s"][i])], "effort": []}
            w.add_message(cid, t + HEADER_DELAY_NS, orjson.dumps(msg), t + HEADER_DELAY_NS)
        w.finish()
    m = dataclasses.replace(session["m_bag"], signals={
        k: v for k, v in session["m_bag"].signals.items() if v.topic == "/joint_states"})
    log = open_log(path, m)
    np.testing.assert_allclose(log.signals["angle_rad"], logs["v1"].signals["angle_rad"],
                               rtol=0, atol=0, equal_nan=True)
    assert log.start_ns == logs["v1"].start_ns


def test_missing_topic_joint_column_are_named(session: dict, tmp_path: Path) -> None:
    m = session["m_bag"]
    bad_topic = dataclasses.replace(m, signals={**m.signals, "p1_bar": dataclasses.replace(
        m.signals["p1_bar"], topic="/exo/pressure")})
    with pytest.raises(LogContentError) as e:
        decode_log(session["bag"], bad_topic)
    assert "/exo/pressure is not in the log" in str(e.value)
    assert "/exo/pressures (1973)" in str(e.value) and "/joint_states" in str(e.value)
    bad_joint = dataclasses.replace(m, signals={**m.signals, "angle_rad": dataclasses.replace(
        m.signals["angle_rad"], joint="elbow_joint")})
    with pytest.raises(LogContentError) as e:
        decode_log(session["bag"], bad_joint)
    msg = str(e.value)
    assert "joint 'elbow_joint'" in msg and "shoulder, elbow, wrist" in msg
    assert "signals.angle_rad" in msg
    c = session["m_csv"]
    bad_col = dataclasses.replace(c, signals={**c.signals, "u2_N": dataclasses.replace(
        c.signals["u2_N"], column="u_2")})
    with pytest.raises(LogContentError) as e:
        decode_log(session["csv"], bad_col)
    assert "column 'u_2' is not in the file" in str(e.value) and "u1, u2, u3" in str(e.value)
    td = session["m_tdms"]
    bad_ch = dataclasses.replace(td, signals={**td.signals, "p1_bar": dataclasses.replace(
        td.signals["p1_bar"], channel="Pressure1")})
    with pytest.raises(LogContentError) as e:
        decode_log(session["tdms"], bad_ch)
    assert "'Pressure1'" in str(e.value) and "P1, P2" in str(e.value)


def test_encoding_without_decoder_is_named(tmp_path: Path) -> None:
    from mcap.writer import Writer

    path = tmp_path / "proto.mcap"
    with open(path, "wb") as fh:
        w = Writer(fh)
        w.start(profile="ros2")
        sid = w.register_schema("exo.Joint", "protobuf", b"\x00")
        cid = w.register_channel("/joint_states", "protobuf", sid)
        for i in range(10):
            w.add_message(cid, START_NS + i * 10_000_000, b"\x08\x01", START_NS)
        w.finish()
    m = load_mapping(MAPPINGS / "ros2_jointstate.toml")
    m = dataclasses.replace(m, signals={"angle_rad": m.signals["angle_rad"]})
    with pytest.raises(LogError) as e:
        decode_log(path, m)
    assert "message encoding 'protobuf'" in str(e.value) and "/joint_states" in str(e.value)


def test_mapping_file_errors(tmp_path: Path) -> None:
    cases = {
        'format = "hdf5"\n[signals.angle_rad]\ncolumn = "a"\n': "format = 'hdf5'",
        'format = "csv"\ntime = "t"\n[signals.elbow]\ncolumn = "a"\n': "signals.elbow: not an",
        'format = "csv"\ntime = "t"\n[signals.angle_rad]\ncolumn = "a"\nunit = "kPa"\n':
            "not a unit of angle",
        'format = "csv"\ntime = "t"\n[signals.angle_rad]\ncolumn = "a"\ncolour = 1\n':
            "unknown key 'colour'",
        'format = "mcap"\n[signals.angle_rad]\ncolumn = "a"\n': "needs topic",
        'format = "csv"\ntime = "t"\n[signals.p1_bar]\ncolumn = "a"\n': "angle_rad is not mapped",
    }
    for i, (text, expect) in enumerate(cases.items()):
        p = tmp_path / f"m{i}.toml"
        p.write_text(text)
        with pytest.raises(ConfigError) as e:
            load_mapping(p)
        assert expect in str(e.value) and str(p) in str(e.value)


def test_units_counts_and_current_loop() -> None:
    from exolog.io.mapping import SignalSource

    assert SignalSource("p1_bar", unit="psi").convert(np.array([14.5037738]))[0] == \
        pytest.approx(1.0)
    assert SignalSource("angle_rad", unit="counts", scale=2 * math.pi / 8000).convert(
        np.array([2000]))[0] == pytest.approx(math.pi / 2)
    loop = SignalSource("p1_bar", unit="mA", range=(0.0, 10.0))
    np.testing.assert_allclose(loop.convert(np.array([4.0, 12.0, 20.0])), [0.0, 5.0, 10.0])
    assert SignalSource("motor_current_A", unit="mA").convert(np.array([250.0]))[0] == 0.25
    assert SignalSource("p2_bar", unit="kPa", absolute=True).convert(
        np.array([201.325]))[0] == pytest.approx(1.0)


def test_tdms_cut_in_half_is_read_with_a_warning(session: dict, tmp_path: Path) -> None:
    whole = session["tdms"]
    cut = tmp_path / "cut.tdms"
    data = whole.read_bytes()
    cut.write_bytes(data[:len(data) // 2])
    log = open_log(cut, session["m_tdms"])
    assert log.truncated
    assert any("incomplete" in w for w in log.warnings)
    n = len(log.t_s)
    assert 0.3 * len(session_ts(session)) < n < 0.75 * len(session_ts(session))
    ref = read_log(session["v1"])
    np.testing.assert_allclose(log.signals["angle_rad"], ref.signals["angle_rad"][:n],
                               rtol=1e-12, atol=1e-12, equal_nan=True)


def session_ts(session: dict) -> np.ndarray:
    return next(s for s in session["sim"].streams if s.topic == "/exo/joint").log_time_ns


def test_tdms_waveform_time(tmp_path: Path) -> None:
    from nptdms import ChannelObject, TdmsWriter

    path = tmp_path / "wf.tdms"
    start = np.datetime64(START_NS, "ns")
    angle = np.radians(20 + 10 * np.sin(np.arange(500) * 0.01))
    with TdmsWriter(str(path)) as w:
        w.write_segment([ChannelObject("Arm", "Angle", np.degrees(angle), properties={
            "wf_start_time": start, "wf_increment": 0.01, "unit_string": "deg"})])
    mp = tmp_path / "wf.toml"
    mp.write_text('format = "tdms"\ntime = "waveform"\n[session]\nsample_time_s = 0.01\n'
                  '[signals.angle_rad]\nchannel = "Angle"\n')
    log = open_log(path, mp)
    assert log.start_ns == START_NS and len(log.t_s) == 500
    np.testing.assert_allclose(log.signals["angle_rad"], angle, rtol=1e-12)  # unit_string
    assert any("defaults apply" in w for w in log.warnings)


def test_lvm_text_file(tmp_path: Path) -> None:
    path = tmp_path / "run.lvm"
    head = ("LabVIEW Measurement\t\nWriter_Version\t2\nSeparator\tTab\nDecimal_Separator\t,\n"
            "Date\t2024/05/01\nTime\t10:00:00,5\n***End_of_Header***\t\n\nChannels\t1\n"
            "***End_of_Header***\t\n")
    rows = "".join(f"{i * 0.01:.2f}\t{20 + i * 0.1:.3f}\n".replace(".", ",") for i in range(300))
    path.write_text(head + "X_Value\tAngle\n" + rows)
    mp = tmp_path / "lvm.toml"
    mp.write_text('format = "lvm"\n[session]\nsample_time_s = 0.01\nload_kg = 1\n'
                  'theta0_deg = 15\n[signals.angle_rad]\ncolumn = "Angle"\nunit = "deg"\n')
    log = open_log(path, mp)
    assert len(log.t_s) == 300
    assert log.signals["angle_rad"][10] == pytest.approx(math.radians(21.0))
    assert log.start_ns == 1714557600_500_000_000


def test_convert_then_read_is_the_same(session: dict, logs: dict, tmp_path: Path) -> None:
    from exolog.io.convert import convert_log

    out = tmp_path / "from_bag.mcap"
    res = convert_log(session["bag"], out, session["m_bag"])
    assert res.messages["/exo/joint"] == 1973
    _same_series(logs["v1"], read_log(out))


def test_export_csv_and_parquet(logs: dict, tmp_path: Path) -> None:
    import pandas as pd

    from exolog.io.convert import export_log

    log = logs["tdms"]
    export_log(log, tmp_path / "a.csv", "csv")
    df = pd.read_csv(tmp_path / "a.csv")
    assert list(df.columns[:2]) == ["t_s", "log_time_ns"] and len(df) == len(log.t_s)
    np.testing.assert_allclose(df["p1_bar"], log.signals["p1_bar"], rtol=1e-15)
    export_log(log, tmp_path / "a.parquet", "parquet")
    pq = pd.read_parquet(tmp_path / "a.parquet")
    np.testing.assert_array_equal(pq["angle_rad"].to_numpy(), log.signals["angle_rad"])
    assert not list(tmp_path.glob(".*.tmp"))


def test_resim_output_has_extra_channels(session: dict, logs: dict, tmp_path: Path) -> None:
    import orjson
    from mcap.reader import make_reader

    from exolog.io.convert import RESIM_TOPICS, write_resim_mcap
    from exolog.analysis.resim import resimulate

    log = logs["v1"]
    result = resimulate(log)
    out = tmp_path / "resim.mcap"
    write_resim_mcap(out, log, result)
    seen: dict[str, list] = {}
    schemas = {}
    with open(out, "rb") as fh:
        for schema, channel, msg in make_reader(fh).iter_messages(log_time_order=False):
            seen.setdefault(channel.topic, []).append((msg.log_time, msg.data))
            schemas[channel.topic] = (schema.name, schema.encoding, channel.message_encoding)
    assert set(RESIM_TOPICS) <= set(seen)
    assert schemas[RESIM_TOPICS[1]] == ("exolog.ResimState", "jsonschema", "json")
    j = next(s for s in session["sim"].streams if s.topic == "/exo/joint")
    assert len(seen["/exo/joint"]) == len(j.log_time_ns)  # the session is copied
    cl = seen[RESIM_TOPICS[1]]
    stamps = np.array([t for t, _ in cl])
    np.testing.assert_array_equal(stamps, j.log_time_ns[len(j.log_time_ns) - len(cl):])
    first = orjson.loads(cl[-1][1])
    assert all(isinstance(v, float) for v in first.values())
    np.testing.assert_allclose([orjson.loads(d)["angle_rad"] for _, d in cl],
                               result.closed_loop.trajectory.theta_rad)
    # From a ROS 2 bag the bag's own messages are copied.
    out2 = tmp_path / "resim_bag.mcap"
    write_resim_mcap(out2, logs["bag"], resimulate(logs["bag"]))
    with open(out2, "rb") as fh:
        topics = {c.topic for _s, c, _m in make_reader(fh).iter_messages()}
    assert "/joint_states" in topics and RESIM_TOPICS[0] in topics


def test_cli_mapping_convert_export_resim(session: dict, runner, tmp_path: Path) -> None:
    from exolog.cli import main

    r = runner.invoke(main, ["info", str(session["bag"]), "--mapping",
                             str(MAPPINGS / "ros2_jointstate.toml"), "--json"])
    assert r.exit_code == 0, r.output
    r = runner.invoke(main, ["convert", str(session["csv"]), "-o", str(tmp_path / "c.mcap"),
                             "--mapping", str(MAPPINGS / "csv_unit_row.toml"),
                             "--fact", "load_kg=1.5"])
    assert r.exit_code == 0, r.output
    assert read_log(tmp_path / "c.mcap").info.load_kg == 1.5
    r = runner.invoke(main, ["export", str(tmp_path / "c.mcap"), "--to", "parquet",
                             "-o", str(tmp_path / "c.parquet")])
    assert r.exit_code == 0, r.output and (tmp_path / "c.parquet").exists()
    r = runner.invoke(main, ["resim", str(session["v1"]), "-o", str(tmp_path / "r.mcap")])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "r.mcap").exists()
    r = runner.invoke(main, ["info", str(session["csv"])])
    assert r.exit_code == 2 and "--mapping" in r.stderr
    bad = tmp_path / "bad.toml"
    bad.write_text('format = "mcap"\n[signals.angle_rad]\ntopic = "/nope"\nfield = "x"\n')
    r = runner.invoke(main, ["info", str(session["bag"]), "--mapping", str(bad)])
    assert r.exit_code == 4 and "/nope is not in the log" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert isinstance(r.exception, (SystemExit, type(None))), r.exception


# --------------------------------------------------------------------------- real loggers


JITTER_MAPPING = """format = "mcap"
time = "header"
[session]
load_kg = 2.0
theta0_deg = 15.0
[signals.angle_rad]
topic = "/joint_states"
joint = "elbow"
field = "position"
unit = "rad"
[signals.velocity_rad_s]
topic = "/joint_states"
joint = "elbow"
field = "velocity"
"""


def _jittered_bag(path: Path, seconds: float = 120.0, **kw) -> tuple[Path, np.ndarray]:
    """A 48 Hz JointState bag whose stamps wander ±30 ms; the elbow follows a known sine."""
    from exolog.io.ros2bag import logger_stamps, write_jointstate_bag

    t = logger_stamps(48.25, seconds, START_NS, jitter_s=0.030, seed=4)
    ts = (t - START_NS) / 1e9
    angle = 0.6 + 0.4 * np.sin(2 * math.pi * 0.2 * ts)
    speed = 0.4 * 2 * math.pi * 0.2 * np.cos(2 * math.pi * 0.2 * ts)
    zeros = np.zeros(len(t))
    write_jointstate_bag(path, t, ["shoulder", "elbow"], np.column_stack([zeros, angle]),
                         np.column_stack([zeros, speed]), **kw)
    return path, t


def test_jittered_48hz_bag_has_no_gaps_or_duplicates(tmp_path: Path) -> None:
    bag, t = _jittered_bag(tmp_path / "arm.mcap")
    d = np.diff(t) / 1e6
    assert d.min() < 15 and d.max() > 28  # really jittered: 48 Hz is 20.7 ms
    assert np.abs((t - START_NS) / 1e9 - np.arange(len(t)) / 48.25).max() > 0.02
    mp = tmp_path / "arm.toml"
    mp.write_text(JITTER_MAPPING)
    log = open_log(bag, mp)
    q = log.topics["/exo/joint"]
    assert q.gap_slots == 0 and q.gap_runs == 0 and q.duplicates == 0 and q.resampled
    assert q.rate_hz == pytest.approx(48.25, rel=0.01)
    assert q.interval_s["max"] > 0.028 and q.max_jitter_s > 0.005  # jitter stays in info
    assert not any("missing samples" in w or "duplicate" in w for w in log.warnings)
    # The grid is the log's own median period; every slot inside the stamps is valid and
    # interpolated from the neighbouring stamps (a 0.2 Hz sine: error well under 1 mrad).
    assert log.sample_time_s == pytest.approx(1 / 48.25, abs=1e-4)
    ok = log.valid["angle_rad"]
    assert ok.mean() >= 0.995
    tt = (log.start_ns - START_NS) / 1e9 + log.t_s
    truth = 0.6 + 0.4 * np.sin(2 * math.pi * 0.2 * tt)
    assert np.abs(log.signals["angle_rad"][ok] - truth[ok]).max() < 1e-3


def test_jittered_bag_real_silence_is_one_gap(tmp_path: Path) -> None:
    from exolog.io.ros2bag import logger_stamps, write_jointstate_bag

    t = logger_stamps(48.25, 30.0, START_NS, seed=1)
    keep = np.ones(len(t), bool)
    keep[700:710] = False  # the node stalls for about 0.2 s
    t = t[keep]
    write_jointstate_bag(tmp_path / "stall.mcap", t, ["elbow"],
                         np.full((len(t), 1), 0.5))
    mp = tmp_path / "m.toml"
    mp.write_text(JITTER_MAPPING.split("[signals.velocity_rad_s]")[0])
    log = open_log(tmp_path / "stall.mcap", mp)
    q = log.topics["/exo/joint"]
    assert q.gap_runs == 1 and 8 <= q.gap_slots <= 12 and q.duplicates == 0
    assert q.longest_gap_s == pytest.approx(0.2, abs=0.05)


def test_commands_are_held_state_interpolated(tmp_path: Path) -> None:
    """Off-grid stamps: angle interpolated, command held from the previous sample."""
    from exolog.io import session_from_topics
    from exolog.io.logformat import SessionInfo

    n = 400
    tj = START_NS + np.arange(n) * 10_000_000
    tc = START_NS + 3_000_000 + np.arange(n // 2) * 20_000_000 + \
        np.tile([0, 4_000_000], n // 4)  # a 50 Hz command node with its own clock
    log = session_from_topics(
        "x.mcap", SessionInfo(), {
            "/exo/joint": (tj, {"angle_rad": 0.001 * np.arange(n)}),
            "/exo/command": (tc, {"u3_Nm": np.arange(n // 2, dtype=float)}),
        })
    assert log.topics["/exo/command"].resampled and not log.topics["/exo/joint"].resampled
    u = log.signals["u3_Nm"]
    g = log.start_ns + np.rint(log.t_s * 1e9).astype(np.int64)
    j = np.searchsorted(tc, g, side="right") - 1
    inside = (j >= 0) & (g < tc[-1] + 10_000_000)
    np.testing.assert_array_equal(u[inside], j[inside].astype(float))  # zero-order hold
    assert np.isnan(u[~inside]).all() and log.topics["/exo/command"].gap_slots == 0


def test_a_string_field_is_a_mapping_error_naming_entry_and_type(tmp_path: Path) -> None:
    from mcap_ros2.writer import Writer

    from exolog.cli import main

    path = tmp_path / "s.mcap"
    with open(path, "wb") as fh:
        w = Writer(fh)
        sid = w.register_msgdef("std_msgs/msg/String", "string data\n")
        for i in range(20):
            w.write_message("/angle", sid, {"data": "0.5"}, log_time=START_NS + i * 10**7)
        w.finish()
    mp = tmp_path / "m.toml"
    mp.write_text('format = "mcap"\n[session]\nsample_time_s = 0.01\n'
                  '[signals.angle_rad]\ntopic = "/angle"\nfield = "data"\n')
    with pytest.raises(ConfigError) as e:
        open_log(path, mp)
    msg = str(e.value)
    assert msg.startswith(f"{mp}: signals.angle_rad:") and "text (a string)" in msg
    assert msg.count(str(mp)) == 1
    from click.testing import CliRunner

    res = CliRunner().invoke(main, ["info", str(path), "--mapping", str(mp)])
    assert res.exit_code == 6 and res.exception is not None
    assert isinstance(res.exception, SystemExit)


def test_an_empty_velocity_array_is_not_logged(tmp_path: Path) -> None:
    from exolog.io.ros2bag import write_jointstate_bag

    t = START_NS + np.arange(300) * 10_000_000
    write_jointstate_bag(tmp_path / "e.mcap", t, ["elbow"], np.full((300, 1), 0.4))
    mp = tmp_path / "m.toml"
    mp.write_text(JITTER_MAPPING)
    log = open_log(tmp_path / "e.mcap", mp)
    assert "velocity_rad_s" not in log.signals and log.valid["angle_rad"].all()
    assert any("velocity" in w and "not logged" in w for w in log.warnings)
    assert not any("NaN samples" in w for w in log.warnings)


def test_convert_of_a_bag_without_mapping_says_give_a_mapping(session: dict,
                                                              tmp_path: Path) -> None:
    from exolog.io.convert import convert_log

    with pytest.raises((LogError, LogContentError)) as e:  # a v1 topic name, CDR inside
        convert_log(session["bag"], tmp_path / "out.mcap")
    assert "not a v1 log" in str(e.value) and "--mapping" in str(e.value)
    assert "sample_time_s" not in str(e.value) and not (tmp_path / "out.mcap").exists()
    bag, _t = _jittered_bag(tmp_path / "arm.mcap", seconds=5.0)  # no v1 topic names at all
    with pytest.raises(LogContentError) as e:
        convert_log(bag, tmp_path / "out.mcap")
    assert "not a v1 log" in str(e.value) and "/joint_states" in str(e.value)
    assert e.value.exit_code == 4 and "sample_time_s" not in str(e.value)


def _relative_tdms(path: Path, start: object) -> np.ndarray:
    from nptdms import ChannelObject, TdmsWriter

    angle = np.radians(20 + 10 * np.sin(np.arange(300) * 0.01))
    props = {"wf_increment": 0.01, "unit_string": "deg"}
    if start is not None:
        props["wf_start_time"] = start
    with TdmsWriter(str(path)) as w:
        w.write_segment([ChannelObject("Arm", "Angle", np.degrees(angle), properties=props)])
    return angle


@pytest.mark.parametrize("start", ["relative", "absent"])
def test_tdms_relative_waveform_time_gets_a_real_start(tmp_path: Path, start: str) -> None:
    from exolog.io.convert import convert_log

    rel = np.datetime64("1904-01-01T00:00:02", "ns")  # LabVIEW's zero time + 2 s
    path = tmp_path / "wf.tdms"
    angle = _relative_tdms(path, rel if start == "relative" else None)
    base = 'format = "tdms"\ntime = "waveform"\n[session]\nsample_time_s = 0.01\n' \
           '[signals.angle_rad]\nchannel = "Angle"\n'
    mp = tmp_path / "wf.toml"
    mp.write_text(base)
    log = open_log(path, mp)  # no start_time: the file's own time
    assert abs(log.start_ns - (path.stat().st_mtime_ns + (2 * 10**9 if start == "relative"
                                                         else 0))) < 10**6
    assert any("file's own time" in w for w in log.warnings)
    mp.write_text('start_time = "2025-03-01T10:00:00Z"\n' + base)
    log = open_log(path, mp)
    want = 1_740_823_200 * 10**9 + (2 * 10**9 if start == "relative" else 0)
    assert log.start_ns == want
    np.testing.assert_allclose(log.signals["angle_rad"], angle, rtol=1e-12)
    out = convert_log(path, tmp_path / "wf.mcap", mapping=mp).output
    assert read_log(out).start_ns == want


def test_tdms_unit_and_group_errors_name_file_and_entry_once(tmp_path: Path) -> None:
    from nptdms import ChannelObject, TdmsWriter

    path = tmp_path / "v.tdms"
    with TdmsWriter(str(path)) as w:
        w.write_segment([ChannelObject("A", "Angle", np.ones(10), properties={
            "wf_increment": 0.01, "wf_start_time": np.datetime64(START_NS, "ns"),
            "unit_string": "Volts"}), ChannelObject("B", "X", np.ones(10))])
    mp = tmp_path / "m.toml"
    mp.write_text('format = "tdms"\n[session]\nsample_time_s = 0.01\n'
                  '[signals.angle_rad]\ngroup = "A"\nchannel = "Angle"\n')
    with pytest.raises(ConfigError) as e:
        open_log(path, mp)
    msg = str(e.value)
    assert "'Volts'" in msg and "unit_string" in msg and str(path) in msg
    assert msg.startswith(f"{mp}: signals.angle_rad:") and msg.count(str(mp)) == 1
    mp.write_text('format = "tdms"\n[session]\nsample_time_s = 0.01\n'
                  '[signals.angle_rad]\nchannel = "Angle"\nunit = "rad"\n')
    with pytest.raises(ConfigError) as e:
        open_log(path, mp)
    msg = str(e.value)
    assert "give group" in msg and msg.count(str(mp)) == 1 and str(path) in msg


def test_csv_long_line_and_garbage_times_fail_fast(tmp_path: Path) -> None:
    import time

    mp = tmp_path / "m.toml"
    mp.write_text('format = "csv"\ntime = "t"\n[session]\nsample_time_s = 0.01\n'
                  '[signals.angle_rad]\ncolumn = "a"\n')
    long = tmp_path / "long.csv"
    long.write_text("t,a\n0,0.1\n" + ",".join(["1"] * 200_000) + "\n0.02,0.1\n")
    t0 = time.perf_counter()
    with pytest.raises(LogError, match="line 3 is longer"):
        open_log(long, mp)
    garbage = tmp_path / "garbage.csv"
    rows = ["t,a"] + [f"{i * 0.01},0.1" for i in range(50)] + \
        ["t,a"] * 30 + [f"x{i},0.1" for i in range(100)]
    garbage.write_text("\n".join(rows) + "\n")
    with pytest.raises(LogContentError) as e:
        open_log(garbage, mp)
    assert "line 52" in str(e.value) and "'t'" in str(e.value) and e.value.exit_code == 4
    huge = tmp_path / "huge.csv"
    huge.write_text("t,a\n0,0.1\n1e300,0.2\n")
    with pytest.raises(LogContentError, match="outside 1970..2262"):
        open_log(huge, mp)
    assert time.perf_counter() - t0 < 10


def test_csv_text_column_is_a_mapping_error(tmp_path: Path) -> None:
    mp = tmp_path / "m.toml"
    mp.write_text('format = "csv"\ntime = "t"\n[session]\nsample_time_s = 0.01\n'
                  '[signals.angle_rad]\ncolumn = "a"\n')
    p = tmp_path / "t.csv"
    p.write_text("t,a\n" + "".join(f"{i * 0.01},open\n" for i in range(20)))
    with pytest.raises(ConfigError, match="signals.angle_rad: column 'a'.*holds text"):
        open_log(p, mp)


def test_mapping_size_and_array_limits(tmp_path: Path) -> None:
    big = tmp_path / "big.toml"
    big.write_text('format = "csv"\ntime = "t"\n[session]\ncontroller_params = {Q = ['
                   + ",".join(["1"] * 5000) + ']}\n[signals.angle_rad]\ncolumn = "a"\n')
    with pytest.raises(ConfigError, match="session.controller_params.Q: an array of 5000"):
        load_mapping(big)
    huge = tmp_path / "huge.toml"
    huge.write_text("# " + "x" * (2 * 1024 * 1024) + "\n")
    with pytest.raises(ConfigError, match="larger than a mapping file"):
        load_mapping(huge)


JITTER_AXIS_MAPPING = JITTER_MAPPING.replace("load_kg = 2.0", "load_kg = 0.0") + """
[signals.u3_Nm]
topic = "/joint_states"
joint = "elbow"
field = "effort"
"""


def test_identify_uses_nearly_all_of_a_jittered_48hz_bag(tmp_path: Path) -> None:
    """A motor-driven axis logged by a jittered 48 Hz logger: identify keeps >= 95 %."""
    from exolog import identify
    from exolog.io.ros2bag import logger_stamps, write_jointstate_bag

    t = logger_stamps(48.25, 60.0, START_NS, jitter_s=0.030, seed=5)
    rng = np.random.default_rng(5)
    # The torque the logger saw, held from one stamp to the next; the axis (horizontal:
    # no gravity) integrated finely under it. A soft centring spring (not in the model)
    # keeps it in range: this test is about how much of the log identify uses.
    tau = np.repeat(rng.uniform(-1.5, 1.5, len(t) // 10 + 1), 10)[:len(t)]
    J, b, fc, dt = 0.05, 0.05, 0.05, 1e-4
    th, om = [0.8], [0.0]
    for i in range(1, len(t)):
        x, w = th[-1], om[-1]
        for _ in range(int(round((t[i] - t[i - 1]) / 1e9 / dt))):
            acc = (tau[i - 1] - b * w - fc * math.tanh(w / 0.01) - 2.0 * (x - 0.8)) / J
            w += dt * acc
            x += dt * w
        th.append(x)
        om.append(w)
    zeros = np.zeros(len(t))
    bag = tmp_path / "axis.mcap"
    write_jointstate_bag(bag, t, ["shoulder", "elbow"], np.column_stack([zeros, th]),
                         np.column_stack([zeros, om]), np.column_stack([zeros, tau]))
    mp = tmp_path / "axis.toml"
    mp.write_text(JITTER_AXIS_MAPPING)
    log = open_log(bag, mp)
    assert log.topics["/exo/joint"].gap_slots == 0
    r = identify([log], method="idim", fixed={"gravity_moment_Nm": 0.0})
    used = r.logs[0].used_s / r.logs[0].duration_s
    assert used >= 0.95, (r.logs[0].used_s, r.logs[0].duration_s)


# -- the fast CDR path's use of mcap-ros2-support's internals -----------------------------
def test_the_installed_mcap_ros2_has_the_internals_the_fast_path_reads() -> None:
    # Fails loudly on a release that renames them: the pin in pyproject.toml is then
    # to be moved only with exolog/io/ros2_internals.py.
    from exolog.io.ros2_internals import layout_internals

    internals, why = layout_internals()
    assert internals is not None, why


def test_without_the_internals_a_bag_reads_the_same_and_says_why(tmp_path: Path,
                                                                  monkeypatch) -> None:
    import exolog.io.ros2 as ros2

    bag, _t = _jittered_bag(tmp_path / "arm.mcap", seconds=10.0)
    mp = tmp_path / "arm.toml"
    mp.write_text(JITTER_MAPPING)
    fast = open_log(bag, mp)
    assert not any("message by message" in w for w in fast.warnings)
    monkeypatch.setattr(ros2, "layout_internals",
                        lambda: (None, "mcap-ros2-support 9.9 lacks mcap_ros2._cdr"))
    slow = open_log(bag, mp)
    np.testing.assert_array_equal(slow.signals["angle_rad"], fast.signals["angle_rad"])
    said = [w for w in slow.warnings if "message by message" in w]
    assert len(said) == 1 and "9.9 lacks mcap_ros2._cdr" in said[0], slow.warnings
