"""Continuous joint angles: a joint that turns full circles keeps every sample, whether
its encoder wraps (detected, or a mapping's ``wrap = true``) or counts turns."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from exolog.errors import ConfigError
from exolog.io import open_log
from exolog.io.align import session_from_topics, wrap_jumps

TS = 0.01
N = 3000  # 30 s


def _circles() -> np.ndarray:
    """A swing-up that ends turning full circles: 3.5 turns over 30 s, speed varying."""
    t = np.arange(N) * TS
    return 0.8 * np.sin(1.5 * t) * np.minimum(t / 10, 1) + 2 * math.pi * 3.5 * (t / 30) ** 2


def _wrapped(theta: np.ndarray) -> np.ndarray:
    return (theta + math.pi) % (2 * math.pi) - math.pi


def _session(angle: np.ndarray, wrap: bool | None = None):
    stamps = 1_767_603_600_000_000_000 + np.arange(N, dtype=np.int64) * 10_000_000
    return session_from_topics("circles.csv", None, {"/exo/joint": (stamps, {
        "angle_rad": angle})}, wrap_angle=wrap)


def test_full_circles_keep_every_sample():
    truth = _circles()
    assert truth.max() > 3 * 2 * math.pi  # many turns: far beyond ±pi
    log = _session(_wrapped(truth))
    a = log.signals["angle_rad"]
    assert np.isfinite(a).all() and log.valid["angle_rad"].all()
    # unwrapped up to the turn the first sample sits in
    np.testing.assert_allclose(a - a[0], truth - truth[0], atol=1e-9)
    said = [w for w in log.warnings if "unwrapped" in w]
    assert len(said) == 1 and "jumps of about 2π detected" in said[0], log.warnings
    assert log.topics["/exo/joint"].out_of_range["angle_rad"] == 0


def test_a_continuous_angle_beyond_pi_is_kept_as_it_is():
    truth = _circles()
    log = _session(truth)
    np.testing.assert_array_equal(log.signals["angle_rad"], truth)
    assert not any("unwrapped" in w for w in log.warnings)


def test_wrap_false_keeps_the_jumps():
    w = _wrapped(_circles())
    log = _session(w, wrap=False)
    np.testing.assert_array_equal(log.signals["angle_rad"], w)


def test_wrap_detection_ignores_ordinary_motion_and_spikes():
    t = np.arange(N) * TS
    fast = 1.2 * np.sin(2 * math.pi * 2 * t)  # 15 rad/s peaks: 0.15 rad a tick
    assert len(wrap_jumps(fast)) == 0
    spike = fast.copy()
    spike[100] = 50.0  # a glitch far outside a turn's span: not a wrapped signal
    assert len(wrap_jumps(spike)) == 0
    nan = _wrapped(_circles())
    nan[::7] = np.nan  # NaN between the two sides of a wrap: still found
    assert len(wrap_jumps(nan)) == len(wrap_jumps(_wrapped(_circles())))


def test_mapping_wrap_true_on_a_csv(tmp_path: Path):
    truth = _circles()
    # an encoder reporting [0, 2 pi): one wrap every turn
    w = np.mod(truth, 2 * math.pi)
    path = tmp_path / "pend.csv"
    path.write_text("t,pos\n" + "".join(f"{k * TS:.2f},{w[k]:.9f}\n" for k in range(N)))
    mp = tmp_path / "pend.toml"
    mp.write_text('format = "csv"\ntime = "t"\nstart_time = "2026-01-05T09:00:00Z"\n'
                  '[session]\nsample_time_s = 0.01\n'
                  '[signals.angle_rad]\ncolumn = "pos"\nwrap = true\n')
    log = open_log(path, mp)
    a = log.signals["angle_rad"]
    assert np.isfinite(a).all()
    np.testing.assert_allclose(a - a[0], truth - truth[0], atol=1e-8)
    assert any("wrap = true" in x for x in log.warnings), log.warnings


def test_mapping_wrap_is_for_the_angle_only(tmp_path: Path):
    mp = tmp_path / "bad.toml"
    mp.write_text('format = "csv"\ntime = "t"\n[signals.p1_bar]\ncolumn = "p"\nwrap = true\n')
    path = tmp_path / "x.csv"
    path.write_text("t,p\n0,1\n")
    with pytest.raises(ConfigError, match="angle_rad only"):
        open_log(path, mp)
