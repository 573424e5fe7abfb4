"""exolog's own threads (:func:`exolog.analysis.blas.in_threads`): same numbers, any count.

Identification filters its regressor columns two at a time on two threads, and DIDIM
splits its segments among threads; inside a batch's session (``one_thread``) all of
it stays on the calling thread. The prepared log must be the same bit for bit either
way, and whatever order the columns are made in.
"""

from __future__ import annotations

import threading

import numpy as np
import pytest

from exolog.analysis.blas import in_threads, kernel_threads, one_thread
from exolog.analysis.identify import data
from exolog.analysis.identify.data import COL_B, COL_J, COL_M2_XX, prepare_log
from exolog.analysis.session import session_model
from exolog.io import read_log


def test_in_threads_keeps_the_order_and_one_thread_keeps_the_caller() -> None:
    barrier = threading.Barrier(2, timeout=10)

    def call(k: int):
        def run() -> tuple[int, int, int]:
            barrier.wait()  # both calls running at once, or this times out
            return k, threading.get_ident(), kernel_threads(4)
        return run

    caller = threading.get_ident()
    (k0, t0, _), (k1, t1, lim1) = in_threads([call(0), call(1)], 2)
    assert (k0, k1) == (0, 1) and t0 == caller and t1 != caller and lim1 == 4
    with one_thread():
        got = in_threads([lambda: (threading.get_ident(), kernel_threads(4))] * 3, 2)
    assert got == [(caller, 1)] * 3


def test_an_error_in_a_thread_reaches_the_caller() -> None:
    def boom() -> None:
        raise ValueError("from a thread")

    with pytest.raises(ValueError, match="from a thread"):
        in_threads([lambda: None, boom], 2)


def _prepared(path):
    session = read_log(path)
    return prepare_log(session, session_model(session).model, None, 0.3, True)


def _same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal bit for bit (NaN where NaN, the sign of every zero)."""
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


@pytest.mark.parametrize("name", ["excitation", "lift"])
def test_prepared_log_is_the_same_on_one_thread_and_on_two(sim_logs, monkeypatch, name):
    seen: list[int] = []
    filt = data.sosfiltfilt

    def recording(sos, x):
        seen.append(threading.get_ident())
        return filt(sos, x)

    monkeypatch.setattr(data, "sosfiltfilt", recording)
    two = _prepared(sim_logs[name])
    assert threading.get_ident() in seen and len(set(seen)) >= 2  # and on other threads
    seen.clear()
    with one_thread():
        one = _prepared(sim_logs[name])
    assert set(seen) == {threading.get_ident()}
    assert np.isfinite(two.columns[two.usable]).all()
    for field in ("columns", "theta_f", "theta_gate", "gate_start", "cross_frac"):
        assert _same_bits(getattr(two, field), getattr(one, field)), field
    assert two.idim_cutoff_Hz == one.idim_cutoff_Hz


@pytest.mark.parametrize("m2", ["absent", "shut"])
def test_columns_made_by_blocks_are_the_columns_made_whole(sim_logs, monkeypatch, m2):
    # The derivatives, the offset and the zero columns of a muscle that is absent (the
    # simulated lift's M2 has no pressure) or whose gate never opens (given one, M2
    # still never works: the lift stays above theta0) are made block by block as they
    # are stored; made whole and checked for zeros instead, as every other column
    # is, they must come out the same, every zero with its sign.
    session = read_log(sim_logs["lift"])
    if m2 == "shut":
        session.signals["p2_bar"] = np.asarray(session.signals["p2_bar"]) + 0.5

    def prepared():
        return prepare_log(session, session_model(session).model, None, 0.3, True)

    first = prepared()
    g1 = data.gate_weights(first.gate_start, first.cross_frac)[np.isfinite(first.theta_f)]
    assert COL_M2_XX in data._unfiltered_columns(first.actuators, g1)
    assert first.actuators.muscle2 == (m2 == "shut")
    assert not first.columns[first.usable][:, COL_M2_XX].any()
    monkeypatch.setattr(data, "_unfiltered_columns", lambda act, g1: set())
    monkeypatch.setattr(data, "_STORE_ROWS", 1000)  # blocks of other sizes, and ends
    again = prepared()
    assert _same_bits(first.columns, again.columns)
    # The derivatives against the whole run's central differences of the filtered angle.
    ts = again.ts
    for a, b in data.runs(np.isfinite(again.theta_f)):
        tf = again.theta_f[a:b]
        acc = (tf[2:] - 2 * tf[1:-1] + tf[:-2]) / ts**2
        speed = (tf[2:] - tf[:-2]) / (2 * ts)
        assert _same_bits(again.columns[a:b, COL_J], -np.r_[acc[0], acc, acc[-1]])
        assert _same_bits(again.columns[a:b, COL_B], -np.r_[speed[0], speed, speed[-1]])


def test_block_grams_are_the_same_on_one_thread_and_on_two() -> None:
    from exolog.analysis.identify.idim import _block_grams

    rng = np.random.default_rng(5)
    C = rng.normal(size=(5000, 12))
    C[rng.random(C.shape) < 0.2] = 0.0  # zero entries, which the kernel skips
    idx = np.sort(rng.choice(5000, size=3001, replace=False))
    ids = idx // 70  # blocks of rows with gaps between them (no rows: no block)
    two = _block_grams(C, idx, ids)
    with one_thread():
        one = _block_grams(C, idx, ids)
    assert _same_bits(one, two)
    uniq = np.unique(ids)
    assert two.shape == (len(uniq), 12, 12)
    for k, u in enumerate(uniq):
        Z = C[idx[ids == u]]
        np.testing.assert_allclose(two[k], Z.T @ Z, rtol=1e-12, atol=1e-12)
