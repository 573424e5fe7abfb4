"""Percentiles of draws that may be unlimited, against numpy's and by hand."""

from __future__ import annotations

import math

import numpy as np

from exolog.analysis.draws import percentiles


def test_finite_draws_are_numpys_percentiles_to_the_last_bit():
    x = np.random.default_rng(3).gamma(2.0, 1.5, 101)
    np.testing.assert_array_equal(percentiles(x, [10, 50, 90]), np.percentile(x, [10, 50, 90]))


def test_a_percentile_next_to_an_unlimited_draw_is_unlimited():
    x = np.array([1.0, 2.0, 3.0, 4.0, math.inf])
    # P10 interpolates 1 and 2 (rank 0.4); P50 is the middle draw; P90 lies between 4
    # and inf (rank 3.6), so nothing runs out there.
    got = percentiles(x, [10, 50, 90])
    assert got[0] == 1.4 and got[1] == 3.0 and math.isinf(got[2])
    assert np.isinf(percentiles(np.full(7, math.inf), [10, 50, 90])).all()
