"""Zero-phase low-pass filters for logged series, safe at any sample time.

A cut-off chosen for 100 Hz logs (10 Hz, 20 Hz) sits at or above the Nyquist
frequency of a 20 Hz log (the paper's 50 ms simulation), where scipy refuses to
place a digital filter. :func:`lowpass_sos` caps the cut-off at 0.4 of the
sampling rate instead.

Why not ``scipy.signal``: importing it takes 0.5-1 s (it imports scipy.stats,
interpolate and optimize with it), more than filtering an hour of log, and every
analysis command would pay that. The two things exolog uses from it are small and
exactly specified: the Butterworth design (analog prototype, pre-warped bilinear
transform, conjugate pole pairs as second-order sections) and ``sosfiltfilt``
(odd extension of ``3 (2 sections + 1)`` samples at each end, the steady-state
initial conditions of ``sosfilt_zi``, the transposed direct form II). They are
written here with scipy's order of operations, so they give its numbers (bit for
bit on this project's machines); ``tests/test_filters.py`` holds them to
``scipy.signal``.
"""

from __future__ import annotations

import math

import numpy as np

from ._native import BOOLA, F64, F64A, I64, native

#: Highest cut-off used, as a fraction of the sampling rate (Nyquist is 0.5).
MAX_CUTOFF_FRACTION = 0.4


def cutoff_Hz(wanted_Hz: float, ts: float) -> float:
    """``wanted_Hz``, or 0.4 of the sampling rate ``1/ts`` if that is lower."""
    return min(float(wanted_Hz), MAX_CUTOFF_FRACTION / ts)


def butter_lowpass_sos(order: int, cutoff_Hz_: float, fs_Hz: float) -> np.ndarray:
    """``scipy.signal.butter(order, cutoff, fs=fs, output="sos")`` for an even ``order``.

    Poles of the analog prototype ``-exp(i pi m / 2N)``, ``m = -N+1, -N+3, ..., N-1``,
    scaled to the pre-warped cut-off ``4 tan(pi Wn / 2)`` (``Wn`` the cut-off over
    Nyquist), mapped by the bilinear transform ``z = (4 + s) / (4 - s)``; the ``N``
    zeros go to ``z = -1``. Each conjugate pair is one section ``[1, 2, 1, 1, a1, a2]``,
    the pairs farthest from the unit circle first and the gain in the first, as
    ``zpk2sos`` orders them.
    """
    if order < 2 or order % 2:
        raise ValueError(f"order must be even and at least 2, got {order}")
    wn = 2.0 * cutoff_Hz_ / fs_Hz
    if not 0.0 < wn < 1.0:
        raise ValueError(f"cut-off {cutoff_Hz_:g} Hz must lie between 0 and Nyquist "
                         f"({fs_Hz / 2:g} Hz)")
    m = np.arange(-order + 1, order, 2)
    warped = 4.0 * float(np.tan(math.pi * wn / 2.0))
    p = -np.exp(1j * math.pi * m / (2 * order)) * warped
    k = warped**order
    pz = (4.0 + p) / (4.0 - p)
    k = k * float(np.real(1.0 / np.prod(4.0 - p)))
    upper = pz[np.imag(pz) > 0]
    upper = upper[np.argsort(-np.abs(1.0 - np.abs(upper)))]  # farthest from |z| = 1 first
    sos = np.empty((len(upper), 6))
    for i, q in enumerate(upper):
        sos[i] = (1.0, 2.0, 1.0, 1.0, -2.0 * q.real, q.real * q.real + q.imag * q.imag)
    sos[0, :3] *= k
    return sos


def lowpass_sos(order: int, wanted_Hz: float, ts: float) -> np.ndarray:
    """Butterworth low-pass in second-order sections for :func:`sosfiltfilt`."""
    return butter_lowpass_sos(order, cutoff_Hz(wanted_Hz, ts), 1.0 / ts)


def sosfilt_zi(sos: np.ndarray) -> np.ndarray:
    """Initial states for a step response's steady state (``scipy.signal.sosfilt_zi``)."""
    zi = np.empty((len(sos), 2))
    scale = 1.0
    for s, row in enumerate(np.asarray(sos, dtype=np.float64)):
        b, a = row[:3] / row[3], row[3:] / row[3]
        # zi = A zi + B, A the companion matrix's transpose (lfilter_zi's own solve:
        # at a low cut-off 1 + a1 + a2 is tiny and the order of operations shows)
        i_minus_a = np.array([[1.0 + a[1], -1.0], [a[2], 1.0]])
        zi[s] = scale * np.linalg.solve(i_minus_a, b[1:] - a[1:] * b[0])
        scale *= b.sum() / a.sum()
    return zi


# -- kernels: C (exolog/_native/filters.c), each with its Python tier ---------------------
@native("exo_sosfilt", None, [F64A, I64, F64A, I64, F64A])
def _sosfilt_inplace_py(sos: np.ndarray, ns: int, x: np.ndarray, n: int,
                        zi: np.ndarray) -> None:
    """Transposed direct form II, section by section; ``x`` and ``zi`` overwritten.

    ``sos`` is ``(ns, 6)``, ``zi`` ``(ns, 2)``, ``x`` ``n`` samples, all C-contiguous.
    """
    rows = [tuple(r) for r in sos.tolist()]
    z = zi.tolist()
    out = x.tolist()
    for s, (b0, b1, b2, _a0, a1, a2) in enumerate(rows):  # section by section: no carry
        z0, z1 = z[s]
        for i, xc in enumerate(out):
            xn = b0 * xc + z0
            z0 = b1 * xc - a1 * xn + z1
            z1 = b2 * xc - a2 * xn
            out[i] = xn
        z[s] = [z0, z1]
    x[:] = out
    zi[:] = z


def _sosfilt_inplace(sos: np.ndarray, x: np.ndarray, zi: np.ndarray) -> None:
    """Filter ``x`` in place by the sections ``sos`` from the states ``zi`` (updated)."""
    _sosfilt_inplace_py(sos, sos.shape[0], x, x.shape[0], zi)


#: Elements :func:`_reverse` swaps at a time (two blocks stay in cache).
_REVERSE_BLOCK = 4096


def _reverse(a: np.ndarray) -> None:
    """Reverse the 1-D array ``a`` in place, block by block (no array-long copy)."""
    n = len(a)
    half = n // 2
    for i in range(0, half, _REVERSE_BLOCK):
        j = min(i + _REVERSE_BLOCK, half)
        lo = a[i:j].copy()
        a[i:j] = a[n - j:n - i][::-1]
        a[n - j:n - i] = lo[::-1]


def _filtfilt_1d(sos: np.ndarray, x: np.ndarray, zi: np.ndarray, edge: int) -> np.ndarray:
    """Forward then backward over ``x`` extended at both ends, in ONE buffer.

    The backward pass runs on the buffer reversed in place, which is reversed back
    after: one log-long buffer besides ``x`` (8 h: 23 MB), not two. The result is a
    view of that buffer.
    """
    n = len(x)
    ext = np.empty(n + 2 * edge)
    ext[edge:edge + n] = x
    ext[:edge] = 2.0 * x[0] - x[edge:0:-1]
    ext[edge + n:] = 2.0 * x[-1] - x[-2:-edge - 2:-1]
    _sosfilt_inplace(sos, ext, zi * ext[0])
    _reverse(ext)
    _sosfilt_inplace(sos, ext, zi * ext[0])
    _reverse(ext)
    return ext[edge:edge + n]


def sosfiltfilt(sos: np.ndarray, x: np.ndarray, axis: int = -1) -> np.ndarray:
    """Zero-phase filtering, forward then backward (``scipy.signal.sosfiltfilt`` defaults).

    Raises
    ------
    ValueError
        ``x`` is not longer than the padding, ``3 (2 sections + 1)`` samples.
    """
    sos = np.ascontiguousarray(sos, dtype=np.float64)
    x = np.asarray(x, dtype=np.float64)
    ntaps = 2 * len(sos) + 1 - min(int((sos[:, 2] == 0).sum()), int((sos[:, 5] == 0).sum()))
    edge = 3 * ntaps
    if x.shape[axis] <= edge:
        raise ValueError(f"the input must be longer than the padding ({edge} samples), "
                         f"got {x.shape[axis]}")
    zi = sosfilt_zi(sos)
    if x.ndim == 1:
        return _filtfilt_1d(sos, x, zi, edge)
    moved = np.moveaxis(x, axis, -1)
    out = np.empty(moved.shape)
    for idx in np.ndindex(moved.shape[:-1]):
        out[idx] = _filtfilt_1d(sos, np.ascontiguousarray(moved[idx]), zi, edge)
    return np.moveaxis(out, -1, axis)


# -- the valve's first-order lag ----------------------------------------------------------
#: Below this a lag's output is zero; far under any sensor's resolution. A muscle at rest
#: decays into subnormal numbers otherwise, and those make the loop 100 times slower.
_TINY = 1e-30


def lag_gain(tau_s: float, ts: float) -> float:
    """``a = 1 - exp(-ts/tau)`` of a first-order lag over one tick (1: no lag)."""
    return 1.0 - math.exp(-ts / tau_s) if tau_s > 0 else 1.0


@native("exo_lag", None, [F64A, I64, F64, F64, I64, F64A])
def _lag_kernel(u: np.ndarray, n: int, a: float, p0: float, delay: int,
                y: np.ndarray) -> None:
    """:func:`first_order_lag` of the ``n`` samples ``u`` into ``y``, in Python floats."""
    src = [p0] * min(delay, n) + u[:max(n - delay, 0)].tolist()
    out = [0.0] * n
    cur = p0
    for k, v in enumerate(src):
        out[k] = cur
        cur = cur + a * (v - cur)
        if abs(cur) < _TINY:
            cur = 0.0
    y[:] = out


@native("exo_lag_mse", F64, [F64A, F64A, BOOLA, I64, F64, F64, I64])
def _lag_mse_kernel(u: np.ndarray, y_meas: np.ndarray, ok: np.ndarray, n: int, a: float,
                    p0: float, delay: int) -> float:
    """:func:`first_order_lag_mse` of the ``n`` samples, in Python floats."""
    src = [p0] * min(delay, n) + u[:max(n - delay, 0)].tolist()
    cur = p0
    s = 0.0
    m = 0
    for v, ym, good in zip(src, y_meas.tolist(), ok.tolist()):
        if good:
            r = ym - cur
            s += r * r
            m += 1
        cur = cur + a * (v - cur)
        if abs(cur) < _TINY:
            cur = 0.0
    return s / m if m else 0.0


def first_order_lag(u: np.ndarray, a: float, p0: float, delay: int = 0) -> np.ndarray:
    """``y[0] = p0``, ``y[k+1] = y[k] + a (u[k - delay] - y[k])``, ``u`` before 0 = ``p0``.

    A valve's pressure following its command held over each tick, sampled before
    that tick's command acts (as the device logs it), ``delay`` ticks late.
    """
    u = np.ascontiguousarray(u, dtype=np.float64)
    y = np.empty(u.shape[0])
    _lag_kernel(u, u.shape[0], float(a), float(p0), int(delay), y)
    return y


def first_order_lag_mse(u: np.ndarray, y_meas: np.ndarray, ok: np.ndarray, a: float,
                        p0: float, delay: int = 0) -> float:
    """Mean of ``(y_meas - first_order_lag(u, a, p0, delay))**2`` over the ``ok`` ticks.

    One pass, no array: a fit evaluates it about a hundred times over the whole log.
    """
    u = np.ascontiguousarray(u, dtype=np.float64)
    return _lag_mse_kernel(u, np.ascontiguousarray(y_meas, dtype=np.float64),
                           np.ascontiguousarray(ok, dtype=np.bool_), u.shape[0], float(a),
                           float(p0), int(delay))
