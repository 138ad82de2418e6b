"""The response surface p*(phi, gamma_dot*, mu, nu) fitted to synthetic data made with known
coefficients: recovered within their errors, continuous at phi_C, with the right limits."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from mcdem.analysis.rheology import PARAMS, fit_surface, rms_relative_error, surface, surface_terms

TRUE = dict(
    c0=0.64,
    c1=-0.12,
    c2=0.02,  # phi_C 0.64 (mu = 0) ... 0.58 (mu = 1)
    a0=-1.8,
    a1=0.6,
    a2=-0.5,
    b0=1.55,
    b1=0.4,
    i0=-1.2,
    i1=0.3,
    n=0.55,
    g0=0.5,
    g1=0.8,
)
THETA = np.array([TRUE[k] for k in PARAMS])


def design(noise, seed=0):
    rng = np.random.default_rng(seed)
    rows = list(
        itertools.product(
            [0.625, 0.65, 0.70, 0.75, 0.80, 0.85, 0.90],
            [1e-4, 3e-4, 1e-3, 3e-3, 1e-2, 1e-1],
            [0.0, 0.3, 1.0],
            [0.3, 0.4, 0.45, 0.5],
        )
    )
    phi, rate, mu, nu = (np.array(c, float) for c in zip(*rows))
    p = surface(THETA, phi, rate, mu, nu) * np.exp(rng.normal(0, noise, phi.size))
    return phi, rate, mu, nu, p


def test_recovers_known_coefficients():
    phi, rate, mu, nu, p = design(0.02)
    fit = fit_surface(phi, rate, mu, nu, p, 0.02 * p)
    assert fit["ok"] and fit["n"] == phi.size
    for k in PARAMS:
        assert abs(fit["coefficients"][k] - TRUE[k]) < 4 * fit["errors"][k] + 1e-9, k
    assert fit["rms_relative_error"] == pytest.approx(0.02, rel=0.3)
    assert fit["chi2_red"] == pytest.approx(1.0, rel=0.3)
    # noise-free data are fitted exactly
    exact = fit_surface(*design(0.0)[:4], surface(THETA, *design(0.0)[:4]))
    assert exact["rms_relative_error"] < 1e-6


def test_held_out_runs_measure_interpolation():
    phi, rate, mu, nu, p = design(0.02, seed=1)
    held = (rate == 3e-3) | (nu == 0.45)
    fit = fit_surface(phi[~held], rate[~held], mu[~held], nu[~held], p[~held], 0.02 * p[~held])
    theta = [fit["coefficients"][k] for k in PARAMS]
    assert rms_relative_error(theta, phi[held], rate[held], mu[held], nu[held], p[held]) < 0.04


def test_branches_and_continuity():
    t = surface_terms(THETA, 0.7, 1e-3, 0.3, 0.4)
    phi_c = float(t["phi_c"])
    # continuous across phi_C: the QS branch vanishes, the Bagnold branch diverges
    lo, hi = (
        surface(THETA, phi_c - 1e-9, 1e-3, 0.3, 0.4),
        surface(THETA, phi_c + 1e-9, 1e-3, 0.3, 0.4),
    )
    assert lo == pytest.approx(hi, rel=1e-5)
    # above phi_C and slow: rate independent (quasi-static); below phi_C and fast: ~ rate^2
    q1, q2 = surface(THETA, 0.8, [1e-9, 1e-8], 0.3, 0.4)
    assert q2 / q1 == pytest.approx(1.0, rel=1e-2)
    b1, b2 = surface(THETA, phi_c - 0.05, [1e-7, 1e-6], 0.3, 0.4)
    assert b2 / b1 == pytest.approx(100.0, rel=1e-2)
