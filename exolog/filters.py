"""Zero-phase low-pass filters for logged series, safe at any sample time.

A cut-off chosen for 100 Hz logs (10 Hz, 20 Hz) sits at or above the Nyquist
frequency of a 20 Hz log (the paper's 50 ms simulation), where scipy refuses to
place a digital filter. :func:`lowpass_sos` caps the cut-off at 0.4 of the
sampling rate instead.
"""

from __future__ import annotations

import numpy as np
from scipy.signal import butter

#: Highest cut-off used, as a fraction of the sampling rate (Nyquist is 0.5).
MAX_CUTOFF_FRACTION = 0.4


def cutoff_Hz(wanted_Hz: float, ts: float) -> float:
    """``wanted_Hz``, or 0.4 of the sampling rate ``1/ts`` if that is lower."""
    return min(float(wanted_Hz), MAX_CUTOFF_FRACTION / ts)


def lowpass_sos(order: int, wanted_Hz: float, ts: float) -> np.ndarray:
    """Butterworth low-pass in second-order sections for ``sosfiltfilt``."""
    return butter(order, cutoff_Hz(wanted_Hz, ts), fs=1.0 / ts, output="sos")
