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
from exolog.analysis.session import session_model
from exolog.io import read_log


@pytest.mark.parametrize("model", ["linear", "mckibben"])
def test_sensitivity_jacobian_matches_central_differences(sim_logs, model):
    session = read_log(sim_logs["excitation"])
    base = session_model(session).model.replace(
        muscle_model=model, muscle_beta=0.3, muscle_contraction_per_rad=0.12,
        muscle_precontraction=0.02, pressure_time_constant_s=0.03)
    L = prepare_log(session, base, None, 0.3, True)
    assert (L.cross_frac >= 0).sum() >= 3  # the split step is in the segments
    free = [n for n in PV_INDEX if model == "mckibben" or not n.startswith("muscle_")]
    assert_jacobian_is_central_differences(L, base, free, model)


def assert_jacobian_is_central_differences(L, base, free: list[str], model: str) -> None:
    """DIDIM's Jacobian over ``free`` at the prior of ``base`` against central differences
    of its residual, on the training segments of the prepared log ``L``."""
    seg_len = segment_length(L.ts)
    sg = make_segments(L, seg_len, "train", dead_ticks=1)
    values = prior(base)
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


@pytest.mark.parametrize("model", ["linear", "mckibben"])
def test_segment_states_do_not_depend_on_the_directions(model):
    """The residual runs the segments kernel with no directions, the Jacobian with all:
    both must simulate the same states, bit for bit (random segments, gate crossings,
    three RK4 steps a tick so the split step and the lag's table are exercised)."""
    from exolog.analysis.identify.sensitivity import segments_tangent_kernel
    from exolog.dynamics import params as P
    from exolog.dynamics.params import ModelParams

    rng = np.random.default_rng(3)
    pv = ModelParams.paper(muscle_model=model, pressure_time_constant_s=0.03).as_vector()
    n, ns, L = 600, 12, 30
    starts = np.sort(rng.choice(n - L - 1, ns, replace=False)).astype(np.int64)
    x0 = np.column_stack([rng.uniform(0.2, 1.5, ns), rng.normal(0, 1, ns),
                          rng.uniform(0, 5, ns), rng.uniform(0, 5, ns)])
    gate = (rng.random(n) < 0.5) * 1.0
    cross = np.where(rng.random(n) < 0.3, rng.random(n), -1.0)
    pc1, pc2, u3 = rng.uniform(0, 6, n), rng.uniform(0, 6, n), rng.normal(0, 1, n)
    states = []
    for codes in (np.empty(0, dtype=np.int64),
                  np.array(sorted(PV_INDEX.values()), dtype=np.int64)):
        nd = len(codes)
        th, pp = np.empty((ns, L + 1)), np.empty((ns, L + 1, 2))
        segments_tangent_kernel(pv, starts, L, x0, rng.normal(size=(ns, 4, nd)), gate, cross,
                                pc1, pc2, u3, 3, 0.01, codes, np.ones(nd), th, pp,
                                np.empty((ns, L + 1, nd)), np.empty((ns, L + 1, 2, nd)))
        states.append((th, pp))
    assert np.isfinite(states[0][0]).all() and np.ptp(states[0][0]) > 0.01
    assert pv[P.TAUP] == 0.03  # the lag and its derivative in tau_p are exercised
    np.testing.assert_array_equal(states[0][0], states[1][0])
    np.testing.assert_array_equal(states[0][1], states[1][1])
