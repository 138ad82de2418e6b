"""linear_fit against scipy.stats.linregress / numpy.polyfit on synthetic data."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from mcdem.analysis.stats import linear_fit, optimal_scale
from mcdem.io.files import stable_hash


def test_linear_fit_matches_scipy():
    rng = np.random.default_rng(3)
    x = np.array([0.3, 0.35, 0.4, 0.45, 0.49, 0.5])
    y = 1.7 - 0.8 * x + rng.normal(0, 0.02, x.size)
    f = linear_fit(x, y)
    ref = stats.linregress(x, y)
    assert f["slope"] == pytest.approx(ref.slope, rel=1e-12)
    assert f["intercept"] == pytest.approx(ref.intercept, rel=1e-12)
    assert f["slope_se"] == pytest.approx(ref.stderr, rel=1e-10)
    assert f["intercept_se"] == pytest.approx(ref.intercept_stderr, rel=1e-10)
    assert f["r2"] == pytest.approx(ref.rvalue**2, rel=1e-10)
    # and the covariance of numpy.polyfit (scaled by SSR/(n-2))
    coef, cov = np.polyfit(x, y, 1, cov=True)
    assert f["slope_se"] == pytest.approx(np.sqrt(cov[0, 0]), rel=1e-8)
    assert f["intercept_se"] == pytest.approx(np.sqrt(cov[1, 1]), rel=1e-8)
    assert f["n"] == 6


def test_linear_fit_exact_line_and_two_points():
    f = linear_fit([0, 1, 2], [1, 3, 5])
    assert (f["slope"], f["intercept"], f["r2"]) == pytest.approx((2.0, 1.0, 1.0))
    assert f["slope_se"] == pytest.approx(0.0, abs=1e-12)
    g = linear_fit([0.3, 0.5], [1.0, 2.0])
    assert g["slope"] == pytest.approx(5.0) and np.isnan(g["slope_se"])


def test_optimal_scale_is_least_squares():
    m = np.array([1.0, 2.0, np.nan, 4.0])
    r = np.array([2.1, 3.9, 7.0, 8.2])
    s = optimal_scale(m, r)
    grid = np.linspace(1.5, 2.5, 20001)
    best = grid[np.argmin([np.nansum((g * m - r) ** 2) for g in grid])]
    assert s == pytest.approx(best, abs=1e-4)


def test_stable_hash_ignores_key_order_and_sees_values():
    assert stable_hash({"a": 1.0, "b": [1, 2]}) == stable_hash({"b": [1, 2], "a": 1.0})
    assert stable_hash({"a": 0.1}) != stable_hash({"a": 0.1000000001})


def test_weighted_linear_fit_matches_polyfit_and_widens_with_scatter():
    x = np.array([0.3, 0.35, 0.4, 0.45, 0.49, 0.5])
    sig = np.array([0.01, 0.02, 0.01, 0.05, 0.02, 0.01])
    rng = np.random.default_rng(5)
    y = 0.4 + 1.1 * x + rng.normal(0, 1, x.size) * sig
    f = linear_fit(x, y, sig)
    coef, cov = np.polyfit(x, y, 1, w=1 / sig, cov="unscaled")
    assert (f["slope"], f["intercept"]) == pytest.approx(tuple(coef), rel=1e-10)
    scale = max(1.0, f["chi2_red"])
    assert f["slope_se"] == pytest.approx(np.sqrt(cov[0, 0] * scale), rel=1e-8)
    assert f["intercept_se"] == pytest.approx(np.sqrt(cov[1, 1] * scale), rel=1e-8)
    # ten times the scatter at the same stated errors: chi2 grows, so do the errors
    g = linear_fit(x, 0.4 + 1.1 * x + 10 * (y - 0.4 - 1.1 * x), sig)
    assert g["chi2_red"] > 1 and g["slope_se"] > f["slope_se"]
    # a missing error (None/NaN) drops that point from the weighted fit
    h = linear_fit(x, y, [None, *sig[1:]])
    assert h["n"] == 5
