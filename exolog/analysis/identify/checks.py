"""Uncertainty and checks: jackknife covariance, whiteness, fit %, widening, choices.

Standard deviations come from a delete-one-block jackknife (:func:`jackknife_cov`).
They cover noise, not model error; where the data show model error, the reported
std is widened by :func:`widen_std`, a rule stated there and tested.
"""

from __future__ import annotations

import math

import numpy as np

from .names import TYPICAL
from .results import MethodResult, Whiteness

# -- covariance --------------------------------------------------------------------------
def jackknife_cov(Hb: np.ndarray, gb: np.ndarray) -> np.ndarray:
    """Delete-one-block jackknife covariance of a least-squares estimate, linearised.

    ``Hb[b] = X_b' X_b`` and ``gb[b] = X_b' r_b`` per block of consecutive rows (or
    segments). Leaving block ``b`` out moves the estimate by ``(H - H_b)^-1 g_b``
    (exact for a linear problem, one Gauss-Newton step for a nonlinear one); the
    spread of those moves, times ``(B - 1)/B``, is the covariance. Unlike the plain
    sandwich (which it resembles, with each block's own leverage taken out) it does
    not shrink when a few blocks carry most of the information, and it makes no
    assumption about the correlation *within* a block.
    """
    H = Hb.sum(axis=0)
    B = len(gb)
    try:  # all blocks in one batched solve
        d = np.linalg.solve(H[None, :, :] - Hb, gb[:, :, None])[:, :, 0]
    except np.linalg.LinAlgError:
        # A parameter the data do not excite (a singular H): the least-norm moves, all
        # blocks in one batched pseudo-inverse (lstsq's answer, without its loop).
        d = (np.linalg.pinv(H[None, :, :] - Hb) @ gb[:, :, None])[:, :, 0]
    d -= d.mean(axis=0)
    return (B - 1) / B * (d.T @ d)


def correlation(cov: np.ndarray) -> np.ndarray:
    d = np.sqrt(np.clip(np.diag(cov), 1e-300, None))
    return cov / np.outer(d, d)


def whiteness_test(name: str, r: np.ndarray, max_lags: int = 10) -> Whiteness | None:
    r = r[np.isfinite(r)]
    n = len(r)
    if n < 20:
        return None
    m = int(min(max_lags, n // 5))
    r = r - r.mean()
    c0 = float(r @ r)
    if c0 <= 0:
        return None
    rho = np.array([float(r[:-l] @ r[l:]) / c0 for l in range(1, m + 1)])
    Q = n * (n + 2) * float(np.sum(rho**2 / (n - np.arange(1, m + 1))))
    from scipy.special import chdtrc  # lazy: scipy.special (not stats), this test only

    pval = float(chdtrc(m, Q))
    # White only when the test cannot reject it at the 5 % level.
    return Whiteness(name, n, m, float(np.max(np.abs(rho))), 2.576 / math.sqrt(n), pval,
                     pval >= 0.05, [float(x) for x in rho])


def fit_percent(y: np.ndarray, yhat: np.ndarray) -> float:
    """``100 (1 - ||y - yhat|| / ||y - mean(y)||)``."""
    spread = _norm(y - y.mean()) if len(y) else 0.0
    if spread <= 0:
        return float("nan")
    return 100.0 * (1.0 - _norm(y - yhat) / spread)


def _norm(d: np.ndarray) -> float:
    # A plain sum of squares: BLAS's dot spins its own threads, which on a loaded
    # machine (and beside DIDIM's threads) cost milliseconds per call.
    return math.sqrt(float(np.sum(d * d)))



#: Two methods "disagree" when their estimates differ by more than this many combined stds.
DISAGREE_STDS = 2.0
#: Largest lag-1 residual autocorrelation the whiteness correction uses.
MAX_RHO = 0.95


def lag1_autocorrelation(r: np.ndarray) -> float:
    """Lag-1 autocorrelation of a residual series (0 when too short)."""
    r = r[np.isfinite(r)]
    if len(r) < 3:
        return 0.0
    r = r - r.mean()
    c0 = float(r @ r)
    return float(r[:-1] @ r[1:]) / c0 if c0 > 0 else 0.0


def widen_std(std: float, rho: float | None, other: tuple[float, float, float] | None
              ) -> tuple[float, list[str]]:
    """The reported std widened for the model error the data show, and why.

    Two corrections, in this order:

    * residuals not white (``rho`` is then the lag-1 autocorrelation of the
      validation residuals): ``std * sqrt((1 + rho) / (1 - rho))``, the variance
      inflation of a mean of AR(1) errors; ``rho`` is clipped to ``[0, 0.95]``;
    * the two methods disagree (``other = (value, other_value, other_std)``): where
      ``|value - other_value| > 2 hypot(std, other_std)``, the difference is added
      in quadrature, ``hypot(std, value - other_value)``: either method may be the
      one the model error pulls, so the spread between them is part of the error.

    Returns the std and the reasons applied (empty: unchanged).
    """
    why = []
    out = float(std)
    if rho is not None:
        r = min(max(rho, 0.0), MAX_RHO)
        factor = math.sqrt((1.0 + r) / (1.0 - r))
        if factor > 1.0:
            out *= factor
            why.append(f"residuals not white (lag-1 autocorrelation {rho:.2f}: x{factor:.2f})")
    if other is not None:
        a, b, sb = other
        if abs(a - b) > DISAGREE_STDS * math.hypot(std, sb):
            out = math.hypot(out, a - b)
            why.append(f"IDIM and DIDIM disagree by {abs(a - b):.3g} (added in quadrature)")
    return out, why


def information_criterion(rss: float, n_eff: int, k: int) -> float:
    """Bayesian information criterion ``n ln(RSS/n) + k ln n`` on ``n_eff`` independent residuals.

    The residuals of filtered data are correlated; ``n_eff`` counts one per filter
    period, so that the penalty of an extra parameter is not drowned by the sheer
    number of samples.
    """
    n = max(int(n_eff), k + 2)
    return float(n * math.log(max(rss, 1e-300) / n) + k * math.log(n))


def pick_method(idim: MethodResult, didim: MethodResult) -> tuple[MethodResult, str]:
    """``both``: the method with the smaller mean relative std on the shared parameters.

    Which is the more precise depends on the session: on a light excitation run IDIM
    (filtered, 100 Hz) pins the inertia to 0.5 % and DIDIM, whose 0.4 s segments lose
    their start state to the projection, to 2–5 %; on a 5 kg lift it is the other way
    round. ``tau_p`` comes from DIDIM either way (IDIM does not see it).
    """
    shared = [n for n in idim.free if n in didim.free]

    def score(r: MethodResult) -> float:
        rel = [r.stds[n] / max(abs(r.values[n]), TYPICAL[n]) for n in shared]
        return float(np.mean(rel)) if rel else math.inf

    if score(idim) >= score(didim):
        return didim, "didim"
    vals = dict(didim.values)
    vals.update({n: idim.values[n] for n in idim.free})
    free = list(idim.free) + [n for n in didim.free if n not in idim.free]
    stds = {n: (idim.stds[n] if n in idim.free else didim.stds[n]) for n in free}
    cov = np.zeros((len(free), len(free)))
    ni = len(idim.free)
    cov[:ni, :ni] = idim.covariance
    for a, n in enumerate(free[ni:], start=ni):
        j = didim.free.index(n)
        cov[a, a] = didim.covariance[j, j]
    merged = MethodResult("idim (tau_p from didim)", vals, stds, cov, free,
                          idim.condition_number, {})
    merged.whiteness = idim.whiteness
    merged.residual_rho = idim.residual_rho
    return merged, "idim"
