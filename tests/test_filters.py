"""exolog's Butterworth design and zero-phase filter against scipy.signal's."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from exolog.filters import butter_lowpass_sos, lowpass_sos, sosfilt_zi, sosfiltfilt

#: (order, cut-off Hz, sampling Hz): every filter exolog uses, and the extremes.
CASES = [(2, 0.2, 100.0), (2, 5.0, 100.0), (2, 10.0, 100.0), (4, 3.3, 100.0),
         (4, 8.0, 20.0), (2, 0.004, 1000.0), (6, 45.0, 100.0), (4, 390.0, 1000.0)]


@pytest.mark.parametrize("order,fc,fs", CASES)
def test_design_is_scipys(order: int, fc: float, fs: float) -> None:
    ours = butter_lowpass_sos(order, fc, fs)
    theirs = signal.butter(order, fc, fs=fs, output="sos")
    np.testing.assert_allclose(ours, theirs, rtol=1e-13, atol=1e-300)
    np.testing.assert_allclose(sosfilt_zi(ours), signal.sosfilt_zi(theirs), rtol=1e-12)


@pytest.mark.parametrize("order,fc,fs", CASES)
def test_zero_phase_filter_is_scipys(order: int, fc: float, fs: float) -> None:
    rng = np.random.default_rng(order)
    x = np.cumsum(rng.normal(size=3000)) + rng.normal(size=3000)
    sos = signal.butter(order, fc, fs=fs, output="sos")
    scale = np.abs(x).max()
    np.testing.assert_allclose(sosfiltfilt(sos, x), signal.sosfiltfilt(sos, x),
                               rtol=0, atol=1e-11 * scale)
    X = np.column_stack([x, -2 * x[::-1], np.sin(np.arange(3000) / 50.0)])
    for axis, data in ((0, X), (1, X.T)):
        np.testing.assert_allclose(sosfiltfilt(sos, data, axis=axis),
                                   signal.sosfiltfilt(sos, data, axis=axis),
                                   rtol=0, atol=1e-11 * scale)


def test_a_constant_passes_unchanged_and_a_short_input_is_refused() -> None:
    sos = lowpass_sos(4, 2.0, 0.01)
    np.testing.assert_allclose(sosfiltfilt(sos, np.full(200, 3.5)), 3.5, rtol=1e-12)
    with pytest.raises(ValueError, match="longer than the padding"):
        sosfiltfilt(sos, np.ones(15))  # two sections: 3 (2 * 2 + 1) = 15 samples of padding
    with pytest.raises(ValueError, match="even"):
        butter_lowpass_sos(3, 1.0, 100.0)


def test_the_cut_off_is_capped_below_nyquist() -> None:
    # 20 Hz wanted at 20 Hz sampling (the paper's 50 ms) is placed at 0.4 fs = 8 Hz
    np.testing.assert_allclose(lowpass_sos(2, 20.0, 0.05),
                               signal.butter(2, 8.0, fs=20.0, output="sos"), rtol=1e-13)
