"""DIDIM's Jacobian by forward sensitivities against central differences of its residual.

The sensitivity pass (:mod:`exolog.analysis.identify.sensitivity`) differentiates the
segments kernel by hand; central differences of the residual itself are the
independent truth. On the excitation session both muscles work and the M1 gate
flips inside ticks (the split step), and the McKibben shape is away from its
bounds, so every branch of the derivative is exercised, every parameter free.
"""

from __future__ import annotations

import numpy as np
import pytest

from exolog.analysis.identify.core import prior
from exolog.analysis.identify.data import prepare_log
from exolog.analysis.identify.didim import DidimProblem, make_segments, segment_length
from exolog.analysis.identify.sensitivity import PV_INDEX
from exolog.analysis.resim import session_model
from exolog.io import read_log


@pytest.mark.parametrize("model", ["linear", "mckibben"])
def test_sensitivity_jacobian_matches_central_differences(sim_logs, model):
    session = read_log(sim_logs["excitation"])
    base = session_model(session).model.replace(
        muscle_model=model, muscle_beta=0.3, muscle_contraction_per_rad=0.12,
        muscle_precontraction=0.02, pressure_time_constant_s=0.03)
    L = prepare_log(session, base, None, 0.3, True)
    assert (L.cross_frac >= 0).sum() >= 3  # the split step is in the segments
    seg_len = segment_length(L.ts)
    sg = make_segments(L, seg_len, "train", dead_ticks=1)
    values = prior(base)
    free = [n for n in PV_INDEX if model == "mckibben" or not n.startswith("muscle_")]
    prob = DidimProblem([sg], free, values, seg_len, model)
    x = np.array([values[n] for n in free])
    prob.set_basis(x)
    jac = prob.jacobian(x)
    assert jac.shape == (len(prob.residual(x)), len(free))
    for i, name in enumerate(free):
        h = 1e-6 * max(abs(x[i]), 1e-2)
        xp, xm = x.copy(), x.copy()
        xp[i] += h
        xm[i] -= h
        fd = (prob.residual(xp) - prob.residual(xm)) / (2 * h)
        assert np.linalg.norm(fd) > 0, name
        err = np.linalg.norm(jac[:, i] - fd) / np.linalg.norm(fd)
        assert err < 1e-6, f"{name}: relative error {err:.2g}"
