"""IDIM-LS: least squares on the filtered inverse dynamic model.

The inverse model of one sample is a row of the filtered regressors ``Z`` (see
:mod:`.data`) times a coefficient vector ``w``: ``Z w = 0`` up to noise. ``w`` is
affine in the linear parameters (``J, b, f_c, k1, k2, k_m, G, tau_0``). With the
McKibben force it also depends on the shape ``beta, c, eps0``: a muscle's torque is
``k ((1 - eps0 - c x)^2 - beta)/(1 - beta)`` times its column, a quadratic in the
travel ``x`` whose three coefficients sit in three columns of ``Z`` (the force
column, times ``x``, times ``x^2``, filtered after the product, so the filter keeps
the equation exact).

Everything is computed from per-block Gram matrices ``Z_b' Z_b`` (12 x 12, one per
0.8 s block), built once per log: the fit for given shape parameters is a small
linear solve, the shape is a bounded minimisation of the profiled residual (variable
projection, a grid and then L-BFGS-B), and the jackknife needs no pass over the rows.
"""

from __future__ import annotations

import math
from functools import partial

import numpy as np

from ..._native import F64A, I64, I64A, native
from ...errors import LogContentError
from ..blas import in_threads
from .checks import fit_percent, information_criterion, jackknife_cov
from .data import (COL_FC, COL_G, COL_J, COL_K1, COL_K2, COL_KM, COL_M1_X, COL_M1_XX,
                   COL_M2_X, COL_M2_XX, COL_TAU0, COL_B, N_COLUMNS, PreparedLog, train_mask)
from .names import JACK_BLOCK_S, LINEAR_NAMES, LOWER, SHAPE_NAMES, SPLIT_THREADS, UPPER
from .results import MethodResult

_LINEAR_COL = {"inertia_kgm2": COL_J, "viscous_friction_Nms": COL_B,
               "coulomb_friction_Nm": COL_FC, "motor_gain": COL_KM,
               "gravity_moment_Nm": COL_G, "torque_offset_Nm": COL_TAU0}


def coefficients(vals: dict[str, float], model: str, dJ: float = 0.0, dG: float = 0.0
                 ) -> np.ndarray:
    """The coefficient vector ``w`` of the regressor columns for one log."""
    w = np.zeros(N_COLUMNS)
    for n, col in _LINEAR_COL.items():
        w[col] = vals[n]
    w[COL_J] += dJ
    w[COL_G] += dG
    k1, k2 = vals["muscle1_gain_N_per_bar"], vals["muscle2_gain_N_per_bar"]
    if model == "mckibben":
        beta = vals["muscle_beta"]
        c = vals["muscle_contraction_per_rad"]
        u = 1.0 - vals["muscle_precontraction"]
        den = 1.0 - beta
        a0, a1, a2 = (u * u - beta) / den, -2.0 * u * c / den, c * c / den
        w[COL_K1], w[COL_M1_X], w[COL_M1_XX] = k1 * a0, k1 * a1, k1 * a2
        w[COL_K2], w[COL_M2_X], w[COL_M2_XX] = k2 * a0, k2 * a1, k2 * a2
    else:
        w[COL_K1], w[COL_K2] = k1, k2
    return w


def _jacobian(vals: dict[str, float], free: list[str], model: str) -> np.ndarray:
    """``dw/dtheta`` (12 x k) at ``vals``: exact for the linear parameters, central
    differences for the shape (``w`` is smooth there)."""
    D = np.zeros((N_COLUMNS, len(free)))
    for j, n in enumerate(free):
        h = 1e-6 * max(abs(vals[n]), 1e-3) if n in SHAPE_NAMES else 1.0
        up, dn = dict(vals), dict(vals)
        up[n] += h
        dn[n] -= h
        D[:, j] = (coefficients(up, model) - coefficients(dn, model)) / (2 * h)
    return D


class IdimData:
    """Per-block Gram matrices of the training rows of every log, built once."""

    def __init__(self, logs: list[PreparedLog]) -> None:
        self.logs = logs
        self.blocks: list[np.ndarray] = []   # per log: (nb, 12, 12)
        self.grams: list[np.ndarray] = []    # per log: their sum
        self.rows = 0
        self.n_eff = 0
        for L in logs:
            m = train_mask(L, "train")
            idx = np.flatnonzero(m)
            blk_len = max(1, int(round(JACK_BLOCK_S / L.ts)))
            self.blocks.append(_block_grams(L.columns, idx, idx // blk_len))
            self.grams.append(self.blocks[-1].sum(axis=0))
            self.rows += len(idx)
            self.n_eff += len(idx) // residual_step(L)
        if self.rows == 0:
            raise LogContentError("no usable samples in the part of the logs used for the fit",
                                  logs[0].path)

    def rss(self, vals: dict[str, float], model: str) -> float:
        """Sum of squared equation residuals over the training rows."""
        total = 0.0
        for L, G in zip(self.logs, self.grams):
            w = coefficients(vals, model, L.dJ, L.dG)
            total += float(w @ G @ w)
        return total


def residual_step(L: PreparedLog) -> int:
    """One residual per filter period: the low-pass correlates neighbours, and the
    whiteness check and the information criterion must not mistake the filter's
    memory for model error or for information."""
    return max(L.idim_block_ticks, int(round(1.0 / (L.idim_cutoff_Hz * L.ts))))


def _block_grams(C: np.ndarray, idx: np.ndarray, ids: np.ndarray) -> np.ndarray:
    """``sum Z_k Z_k'`` over the rows ``idx`` of each block ``ids`` (non-decreasing).

    The rows are split at a block's start between two threads (the kernel releases
    the GIL); each block's rows are summed in order by one of them, so the sums are
    the same whatever the number of threads.
    """
    n = len(idx)
    if n == 0:
        return np.zeros((0, N_COLUMNS, N_COLUMNS))
    ids = np.asarray(ids)
    # Block numbers 0, 1, ... in order (np.unique's inverse, without its sort).
    block = np.cumsum(np.r_[True, ids[1:] != ids[:-1]], dtype=np.int64) - 1
    C = np.ascontiguousarray(C, dtype=np.float64)
    idx = np.ascontiguousarray(idx, dtype=np.int64)
    if C.ndim != 2 or C.shape[1] != N_COLUMNS or idx.min() < 0 or idx.max() >= len(C):
        raise ValueError(f"the rows {idx.min()}..{idx.max()} of a {C.shape} array are not "
                         f"{N_COLUMNS} regressor columns")
    out = np.zeros((int(block[-1]) + 1, N_COLUMNS, N_COLUMNS))
    cut = int(np.searchsorted(block, block[n // 2]))  # the first row of the middle block

    def rows(a: int, b: int) -> None:
        first = int(block[a])  # a < b: the parts are 0:cut and cut:n with 0 < cut < n, or 0:n
        _gram_kernel(C, N_COLUMNS, idx[a:b], b - a, block[a:b] - first, out[first:])

    in_threads([partial(rows, 0, cut), partial(rows, cut, n)] if cut > 0
               else [partial(rows, 0, n)], SPLIT_THREADS)
    return out


@native("exo_gram", None, [F64A, I64, I64A, I64, I64A, F64A])
def _gram_kernel(C: np.ndarray, m: int, idx: np.ndarray, n: int, block: np.ndarray,
                 out: np.ndarray) -> None:
    """``out[block[r]] += C[idx[r]] C[idx[r]]'`` over the rows ``r < n`` in order, with
    numpy: the C twin's sums (``exo_gram``, exolog/_native/identify.c) bit for bit.

    ``C`` is ``(rows, m)``, ``out`` ``(blocks, m, m)``, ``block`` non-decreasing. The C
    loop adds each block's rows in order, skipping a row's zero entries. Here step
    ``j`` adds the ``j``-th row of every block to that block's sum at once, so each
    block still adds its rows in order; a product is added, not a reduction summed
    (no pairwise summation), and where C skips a zero entry this adds +0.0, which
    changes no sum of an ``out`` that starts at zeros (such a sum is never -0.0).
    """
    if n == 0:
        return
    idx, block = idx[:n], block[:n]
    start = np.flatnonzero(np.r_[True, block[1:] != block[:-1]])
    rank = np.arange(n) - np.repeat(start, np.diff(np.r_[start, n]))
    order = np.argsort(rank, kind="stable")
    cuts = np.cumsum(np.bincount(rank))
    for sel in np.split(order, cuts[:-1]):
        Z = C[idx[sel], :m]
        P = Z[:, :, None] * Z[:, None, :]
        P[Z == 0.0] = 0.0
        out[block[sel]] += P


def _solve_linear(data: IdimData, vals: dict[str, float], lin: list[str], model: str
                  ) -> tuple[dict[str, float], float]:
    """The linear free parameters minimising the residual at the shape in ``vals``."""
    v = dict(vals)
    for n in lin:
        v[n] = 0.0
    D = _jacobian(v, lin, model)
    A = np.zeros((len(lin), len(lin)))
    rhs = np.zeros(len(lin))
    for L, G in zip(data.logs, data.grams):
        w0 = coefficients(v, model, L.dJ, L.dG)
        A += D.T @ G @ D
        rhs -= D.T @ G @ w0
    sc = np.sqrt(np.clip(np.diag(A), 1e-300, None))
    x = np.linalg.lstsq(A / np.outer(sc, sc), rhs / sc, rcond=None)[0] / sc
    for n, xi in zip(lin, x):
        v[n] = float(xi)
    return v, data.rss(v, model)


def _fit_shape(data: IdimData, vals: dict[str, float], lin: list[str], shape: list[str],
               model: str) -> dict[str, float]:
    """Shape parameters by variable projection: a grid, then L-BFGS-B from its best."""
    lo = np.array([LOWER[n] for n in shape])
    hi = np.array([UPPER[n] for n in shape])
    scale: float  # set below, before the first call of cost

    def cost(x: np.ndarray) -> float:
        v = dict(vals)
        for n, xi in zip(shape, x):
            v[n] = float(xi)
        return _solve_linear(data, v, lin, model)[1] / scale

    grids = {"muscle_beta": np.linspace(0.0, 0.75, 6),
             "muscle_contraction_per_rad": np.array([0.0, 0.04, 0.08, 0.15, 0.25, 0.4]),
             "muscle_precontraction": np.array([vals["muscle_precontraction"]])}
    scale = max(_solve_linear(data, vals, lin, model)[1], 1e-300)
    mesh = np.stack(np.meshgrid(*[grids[n] for n in shape], indexing="ij"), -1)
    cands = mesh.reshape(-1, len(shape))
    costs = [cost(c) for c in cands]
    x0 = cands[int(np.argmin(costs))]
    from scipy import optimize  # 0.5 s to import: only where a fit runs

    sol = optimize.minimize(cost, x0, method="L-BFGS-B", bounds=list(zip(lo, hi)),
                            options={"ftol": 1e-13, "gtol": 1e-10, "maxiter": 200})
    out = dict(vals)
    for n, xi in zip(shape, sol.x):
        out[n] = float(xi)
    return out


def fit_idim(data: IdimData, free: list[str], values: dict[str, float],
             model: str = "linear", score: bool = True) -> MethodResult:
    """Least squares on the filtered inverse model; block-jackknife covariance.

    ``free`` may hold linear parameters and, with ``model = "mckibben"``, shape
    parameters; the rest keep their ``values``.
    """
    lin = [n for n in free if n in LINEAR_NAMES]
    shape = [n for n in free if n in SHAPE_NAMES] if model == "mckibben" else []
    fnames = lin + shape
    if not fnames or data.rows <= len(fnames):
        raise LogContentError("nothing to fit: no free parameter or too few samples",
                              data.logs[0].path)
    vals = dict(values)
    if shape:
        vals = _fit_shape(data, vals, lin, shape, model)
    vals, rss = _solve_linear(data, vals, lin, model)
    D = _jacobian(vals, fnames, model)
    Hb, gb = [], []
    for L, Gb in zip(data.logs, data.blocks):
        w = coefficients(vals, model, L.dJ, L.dG)
        # matmul, not a three-operand einsum (which loops naively: 40 ms against 1 ms)
        Hb.append(D.T @ Gb @ D)
        gb.append((Gb @ w) @ D)
    Hb_all = np.concatenate(Hb)
    H = Hb_all.sum(axis=0)
    cov = jackknife_cov(Hb_all, np.concatenate(gb))
    k = len(fnames)
    naive = rss / max(data.rows - k, 1) * np.linalg.pinv(H)
    sc = np.sqrt(np.clip(np.diag(H), 1e-300, None))
    ev = np.linalg.eigvalsh(H / np.outer(sc, sc))
    cond = float(math.sqrt(ev[-1] / ev[0])) if ev[0] > 0 else float("inf")
    res = MethodResult("idim", vals, {n: float(math.sqrt(max(cov[i, i], 0.0)))
                                      for i, n in enumerate(fnames)}, cov, fnames, cond,
                       {n: float(math.sqrt(max(naive[i, i], 0.0))) for i, n in enumerate(fnames)},
                       muscle_model=model)
    res.information_criterion = information_criterion(
        rss * data.n_eff / max(data.rows, 1), data.n_eff, k)
    if score:  # a pass over the rows; the checks that only need the estimate skip it
        res.fit_percent_train = idim_score(data.logs, vals, "train", model)[0]
    return res


#: Rows of the regressor columns :func:`idim_residuals` takes at a time.
_RESIDUAL_ROWS = 16384


def idim_residuals(L: PreparedLog, vals: dict[str, float], part: str, model: str
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Inertial torque ``J acc`` and its model prediction over ``part`` of one log.

    In chunks of rows: a copy of the twelve columns of the whole part would be
    200 MB for an 8 h log.
    """
    idx = np.flatnonzero(train_mask(L, part))
    w = coefficients(vals, model, L.dJ, L.dG)
    inertial = np.empty(len(idx))
    pred = np.empty(len(idx))
    for a in range(0, len(idx), _RESIDUAL_ROWS):
        rows = idx[a:a + _RESIDUAL_ROWS]
        # Consecutive rows (the usual case: a part is one or a few runs) are read in
        # place; others are gathered. Either way the same rows, in the same layout.
        C = L.columns[rows[0]:rows[-1] + 1] if rows[-1] - rows[0] == len(rows) - 1 \
            else L.columns[rows]
        inertial[a:a + len(C)] = -C[:, COL_J] * w[COL_J]
        pred[a:a + len(C)] = C @ w + inertial[a:a + len(C)]
    return inertial, pred


def idim_score(logs: list[PreparedLog], vals: dict[str, float], part: str, model: str
               ) -> tuple[float, list[float], np.ndarray]:
    """Torque fit % over ``part`` of all logs, per log, and the subsampled residuals."""
    ys, ps, per, res = [], [], [], []
    for L in logs:
        y, pr = idim_residuals(L, vals, part, model)
        ys.append(y)
        ps.append(pr)
        per.append(fit_percent(y, pr))
        res.append((y - pr)[::residual_step(L)])
    y = np.concatenate(ys)
    pr = np.concatenate(ps)
    return fit_percent(y, pr), per, np.concatenate(res) if res else np.zeros(0)
