"""Memory held while reading a log (not a timed test: allocations are counted).

``tracemalloc`` counts numpy's buffers, so this sees what the reader holds,
independent of machine load. Between a short and a long log, the reader's peak
grows by about what it returns (the aligned series; the decoded samples become
them without a copy where a topic fills every slot): 0.93 bytes per aligned byte
here. The reader before it joined topics field by field and aligned in blocks
held 1.30 (grid-long temporaries while every series was built); each further
log-long array held at the peak adds about 0.07.
"""

from __future__ import annotations

import math
from typing import Any
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from exolog.dynamics.scenarios import START_NS
from exolog.io import SessionLog, align, read_log
from exolog.io.session import ValidMasks
from exolog.io.logformat import TOPICS, SessionInfo
from exolog.io.writer import Stream, write_log

#: Extra bytes traced while reading, per extra aligned byte (measured 0.93).
READ_SLOPE = 1.15


def _write(path: Path, n: int) -> Path:
    """A v1 log of ``n`` ticks on every topic (power at 10 Hz), smooth made-up motion."""
    ts_ns = 10_000_000
    t = np.arange(n) * ts_ns + START_NS
    x = np.arange(n) * 0.01
    vals = {"angle_rad": 0.8 + 0.5 * np.sin(x), "velocity_rad_s": 0.5 * np.cos(x),
            "p1_bar": 2 + np.sin(x), "p2_bar": 2 - np.sin(x), "u1_N": 400 + 50 * np.sin(x),
            "u2_N": 400 - 50 * np.sin(x), "u3_Nm": 0.1 * np.cos(x),
            "joystick_rad": 0.8 + 0.5 * np.sin(x)}
    streams = [Stream("/exo/joint", t, {f: vals[f] for f in TOPICS["/exo/joint"].fields}),
               Stream("/exo/muscles", t, {f: vals[f] for f in TOPICS["/exo/muscles"].fields}),
               Stream("/exo/command", t, {f: vals[f] for f in TOPICS["/exo/command"].fields}),
               Stream("/exo/reference", t, {"angle_rad": vals["angle_rad"],
                                            "velocity_rad_s": vals["velocity_rad_s"],
                                            "joystick_rad": vals["joystick_rad"]}),
               Stream("/exo/power", t[::10], {"bus_voltage_V": np.full(len(t[::10]), 24.0),
                                              "motor_current_A": 0.5 * np.cos(x[::10]),
                                              "tank_pressure_bar": 8 - 1e-5 * x[::10]})]
    return write_log(path, SessionInfo(), streams, start_ns=START_NS)


def _aligned_bytes(log: SessionLog) -> int:
    return (sum(v.nbytes for v in log.signals.values()) + log.t_s.nbytes
            + log.joint_stamp_ns.nbytes)


def _read_peak(path: Path) -> tuple[int, int]:
    """(tracemalloc peak while reading ``path``, aligned bytes of the result)."""
    tracemalloc.start()
    try:
        log = read_log(path)
        _cur, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    return peak, _aligned_bytes(log)


@pytest.fixture(scope="module")
def two_logs(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    d = tmp_path_factory.mktemp("mem")
    return _write(d / "short.mcap", 12_000), _write(d / "long.mcap", 48_000)


# Two logs traced by tracemalloc: a long check.
@pytest.mark.slow
def test_reading_holds_the_series_not_a_second_copy(two_logs, monkeypatch) -> None:
    # Small blocks: the blockwise steps' fixed working set then does not hide the slope.
    monkeypatch.setattr(align, "_BLOCK", 2048)
    short, long = two_logs
    read_log(short)  # kernels compiled, caches filled: not counted
    p1, a1 = _read_peak(short)
    p2, a2 = _read_peak(long)
    slope = (p2 - p1) / (a2 - a1)
    assert 0.8 <= slope <= READ_SLOPE, f"{slope:.2f} traced bytes per aligned byte"


def test_valid_masks_are_made_on_access(two_logs) -> None:
    log = read_log(two_logs[0])
    assert set(log.valid) == set(log.signals)
    for k, v in log.signals.items():
        np.testing.assert_array_equal(log.valid[k], np.isfinite(v))
    assert isinstance(log.valid, ValidMasks)
    assert log.valid["angle_rad"] is not log.valid["angle_rad"]  # made when asked, not held


def test_keeping_shares_the_kept_signals(two_logs) -> None:
    log = read_log(two_logs[0])
    few = log.keeping(["angle_rad", "u3_Nm", "no_such_signal"])
    assert set(few.signals) == {"angle_rad", "u3_Nm"}
    assert few.signals["angle_rad"] is log.signals["angle_rad"]  # no copy
    assert few.warnings == log.warnings and few.missing_topics == log.missing_topics
    assert few.joint_stamp_ns is None and log.joint_stamp_ns is not None
    assert math.isclose(few.duration_s, log.duration_s)
    assert set(log.signals) > set(few.signals)  # the original is untouched


def _other_bytes(tr: Any) -> int:
    """Bytes of a trajectory's per-tick arrays besides its simulated angle."""
    return sum(v.nbytes for k, v in vars(tr).items()
               if isinstance(v, np.ndarray) and k != "theta_rad")


def test_resimulate_keep_angles_same_angles_and_less_held(sim_logs, monkeypatch) -> None:
    """``keep="angles"``: the same angles and scores, bit for bit, and the open loop's
    other arrays already gone when the closed loop starts."""
    from exolog.analysis import resim
    from exolog.errors import UsageError

    at_closed: list[int] = []
    real = resim.closed_loop

    def probe(*args: Any, **kw: Any) -> Any:
        at_closed.append(tracemalloc.get_traced_memory()[0])
        return real(*args, **kw)

    monkeypatch.setattr(resim, "closed_loop", probe)
    log = read_log(sim_logs["lift"])
    held = {}
    tracemalloc.start()
    try:
        for keep in ("angles", "all"):
            before = tracemalloc.get_traced_memory()[0]
            held[keep] = (resim.resimulate(log, keep=keep), at_closed[-1] - before
                          if at_closed else None)
    finally:
        tracemalloc.stop()
    (lean, lean_held), (full, full_held) = held["angles"], held["all"]
    assert full.open_loop is not None and full.closed_loop is not None
    for run in ("open_loop", "closed_loop"):
        a, b = getattr(lean, run).trajectory, getattr(full, run).trajectory
        np.testing.assert_array_equal(a.theta_rad, b.theta_rad)
        assert _other_bytes(a) == 0 < _other_bytes(b)
    assert lean.to_dict() == full.to_dict()
    assert full_held - lean_held >= 0.9 * _other_bytes(full.open_loop.trajectory)
    with pytest.raises(UsageError, match="keep"):
        resim.resimulate(log, keep="everything")
