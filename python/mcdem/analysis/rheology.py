"""The response surface of the pressure of a sheared dense bed, p*(phi, gamma_dot*, mu, nu),
per contact model: its closed form, the least-squares fit with errors, and its quality.

Closed form (after Chialvo, Sun & Sundaresan, PRE 85 (2012) 021305), with
mu' = mu / (1 + mu) and dnu = nu - 0.4:

    phi_C  = c0 + c1 mu' + c2 dnu                      (critical solid fraction)
    p_QS   = a_QS (phi - phi_C)^beta,  ln a_QS = a0 + a1 mu' + a2 dnu,  beta = b0 + b1 dnu
    p_int  = a_int gamma_dot*^n,       ln a_int = i0 + i1 mu'          (intermediate branch)
    p_I    = b_I gamma_dot*^2 / (phi_C - phi)^2,  ln b_I = g0 + g1 mu'  (Bagnold, inertial)

    p* = p_QS + p_int                  (phi > phi_C)
    p* = 1 / (1/p_I + 1/p_int)         (phi <= phi_C)

which is continuous at phi_C (p_QS -> 0, p_I -> infinity). The 13 coefficients are fitted
per model to ln p* with weights from the runs' relative errors (:func:`fit_surface`); the
covariance is (J^T W J)^-1 scaled by the reduced chi^2 when that exceeds 1, and the quality is
the RMS relative error ``|p_fit / p - 1|`` over the fitted runs and over held-out runs.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import least_squares

from ..errors import InputError

__all__ = ["PARAMS", "surface", "fit_surface", "rms_relative_error", "surface_terms"]

#: the coefficients of the closed form, in order
PARAMS = ("c0", "c1", "c2", "a0", "a1", "a2", "b0", "b1", "i0", "i1", "n", "g0", "g1")
_NU0 = 0.4


def _mu(mu, mu_scale: float = 1.0):
    mu = np.asarray(mu, float)
    return mu / (mu_scale + mu)


def surface_terms(theta, phi, rate, mu, nu, mu_scale: float = 1.0) -> dict:
    """phi_C, a_QS, beta, p_QS, p_int, p_I of the closed form (arrays broadcast);
    ``mu_scale`` mu_s of the friction variable mu' = mu / (mu_s + mu) (1: the module's form)."""
    c0, c1, c2, a0, a1, a2, b0, b1, i0, i1, n, g0, g1 = (float(v) for v in theta)
    phi, rate = np.asarray(phi, float), np.asarray(rate, float)
    m, dn = _mu(mu, mu_scale), np.asarray(nu, float) - _NU0
    phi_c = c0 + c1 * m + c2 * dn
    a_qs = np.exp(a0 + a1 * m + a2 * dn)
    beta = b0 + b1 * dn
    above = phi > phi_c
    gap = np.where(above, phi - phi_c, 1.0)
    p_qs = np.where(above, a_qs * gap**beta, 0.0)
    p_int = np.exp(i0 + i1 * m) * rate**n
    below = np.where(above, 1.0, phi_c - phi)
    p_i = np.where(above, np.inf, np.exp(g0 + g1 * m) * rate**2 / np.maximum(below, 1e-12) ** 2)
    return {"phi_c": phi_c, "a_qs": a_qs, "beta": beta, "p_qs": p_qs, "p_int": p_int, "p_i": p_i}


def surface(theta, phi, rate, mu, nu, mu_scale: float = 1.0) -> np.ndarray:
    """p* of the closed form (module docstring) for coefficients ``theta`` (order PARAMS)."""
    t = surface_terms(theta, phi, rate, mu, nu, mu_scale)
    above = np.asarray(phi, float) > t["phi_c"]
    with np.errstate(divide="ignore"):
        below = 1.0 / (1.0 / t["p_i"] + 1.0 / t["p_int"])
    return np.where(above, t["p_qs"] + t["p_int"], below)


def rms_relative_error(theta, phi, rate, mu, nu, p, mu_scale: float = 1.0) -> float:
    """RMS of p_fit / p - 1 over the given runs."""
    pred = surface(theta, phi, rate, mu, nu, mu_scale)
    return float(np.sqrt(np.mean((pred / np.asarray(p, float) - 1.0) ** 2)))


def _start(phi, rate, mu, nu, p) -> np.ndarray:
    """A starting point: phi_C 0.6, beta 1.5, the QS prefactor from the densest slow runs,
    the intermediate branch through the fastest runs, Bagnold from the dilute fast ones."""
    slow = rate <= np.quantile(rate, 0.3)
    dense = phi >= np.quantile(phi, 0.6)
    sel = slow & dense if np.any(slow & dense) else slow
    a0 = float(np.median(np.log(p[sel]) - 1.5 * np.log(np.maximum(phi[sel] - 0.6, 1e-3))))
    fast = rate >= np.quantile(rate, 0.7)
    i0 = float(np.median(np.log(p[fast]) - 0.5 * np.log(rate[fast])))
    return np.array([0.6, -0.05, 0.0, a0, 0.0, 0.0, 1.5, 0.0, i0, 0.0, 0.5, 0.0, 0.0])


def fit_surface(
    phi,
    rate,
    mu,
    nu,
    p,
    p_err=None,
    rel_floor: float = 0.01,
    theta0=None,
    fixed=None,
    mu_scale: float = 1.0,
) -> dict:
    """Fit the closed form to runs (arrays: phi, gamma_dot*, mu, nu, p*, p*_err) by weighted
    least squares on ln p* (sigma = max(p_err / p, rel_floor)). ``fixed``: coefficients held
    at the given values ({name: value}, e.g. ``{"i1": 0.0}``: an intermediate branch that
    does not depend on friction); their errors are 0 and they do not count as fitted.
    ``mu_scale``: mu_s of the friction variable mu / (mu_s + mu) (1: the module's form; a
    smaller mu_s saturates at lower friction).

    Returns ``{"ok", "coefficients" {name: value}, "errors" {name: s.e.}, "covariance",
    "chi2_red", "n", "n_free", "rms_relative_error", "message"}``."""
    fixed = dict(fixed or {})
    unknown = set(fixed) - set(PARAMS)
    if unknown:
        raise InputError(f"fit_surface: unknown fixed coefficients {sorted(unknown)}")
    free = np.array([k not in fixed for k in PARAMS])
    held = np.array([fixed.get(k, 0.0) for k in PARAMS], float)
    phi, rate, mu, nu, p = (np.asarray(v, float) for v in (phi, rate, mu, nu, p))
    ok = np.isfinite(p) & (p > 0) & np.isfinite(phi) & np.isfinite(rate) & (rate > 0)
    if p_err is None:
        sig = np.full(p.shape, rel_floor)
    else:
        e = np.asarray(p_err, float)
        sig = np.maximum(
            np.where(np.isfinite(e), e / np.where(p > 0, p, 1.0), rel_floor), rel_floor
        )
    phi, rate, mu, nu, p, sig = (v[ok] for v in (phi, rate, mu, nu, p, sig))
    n_free = int(free.sum())
    if p.size < n_free + 2:
        raise InputError(f"fit_surface: {p.size} usable runs for {n_free} coefficients")
    lnp = np.log(p)

    def full(x):
        theta = held.copy()
        theta[free] = x
        return theta

    def resid(x):
        with np.errstate(all="ignore"):
            r = (np.log(surface(full(x), phi, rate, mu, nu, mu_scale)) - lnp) / sig
        return np.where(np.isfinite(r), r, 1e3)

    lo = np.array([0.45, -0.5, -0.5, -20, -20, -20, 0.2, -10, -20, -20, 0.05, -30, -30])
    hi = np.array([0.80, 0.5, 0.5, 20, 20, 20, 6.0, 10, 20, 20, 3.0, 30, 30])
    if theta0 is None:
        # phi_C decides which runs lie on the quasi-static and which on the Bagnold branch, so
        # the cost has a local minimum per such split: start from several phi_C
        base = _start(phi, rate, mu, nu, p)
        starts = [np.concatenate([[c0], base[1:]]) for c0 in (0.56, 0.59, 0.62, 0.65, 0.68)]
    else:
        starts = [np.asarray(theta0, float)]
    lo, hi = lo[free], hi[free]
    res = None
    for x0 in starts:
        x0 = np.asarray(x0, float)[free]
        r = least_squares(
            resid, np.clip(x0, lo + 1e-9, hi - 1e-9), bounds=(lo, hi), method="trf", max_nfev=20000
        )  # x_scale="jac" crawls here: 20x the evaluations
        if res is None or r.cost < res.cost:
            res = r
    dof = max(1, p.size - n_free)
    chi2_red = float(np.sum(res.fun**2) / dof)
    J = res.jac
    JTJ = J.T @ J
    rank = int(np.linalg.matrix_rank(JTJ))
    cov_free = np.linalg.pinv(JTJ) * max(1.0, chi2_red)
    err_free = np.sqrt(np.clip(np.diag(cov_free), 0, None))
    if rank < n_free:  # some coefficient the data do not constrain (e.g. no run below phi_C)
        null = np.linalg.svd(JTJ)[2][rank:]
        err_free[np.any(np.abs(null) > 1e-3, axis=0)] = np.inf
    theta = full(res.x)
    cov = np.zeros((len(PARAMS), len(PARAMS)))
    cov[np.ix_(free, free)] = cov_free
    err = np.zeros(len(PARAMS))
    err[free] = err_free
    names = [k for k, f in zip(PARAMS, free) if f]
    at_bound = [
        names[k]
        for k in range(n_free)
        if math.isclose(res.x[k], lo[k], abs_tol=1e-6)
        or math.isclose(res.x[k], hi[k], abs_tol=1e-6)
    ]
    return {
        "ok": bool(res.success),
        "message": str(res.message),
        "coefficients": dict(zip(PARAMS, map(float, theta))),
        "errors": dict(zip(PARAMS, map(float, err))),
        "covariance": cov.tolist(),
        "chi2_red": chi2_red,
        "chi2": float(np.sum(res.fun**2)),
        "n": int(p.size),
        "n_free": n_free,
        "at_bounds": at_bound,
        "rank": rank,
        "rms_relative_error": rms_relative_error(theta, phi, rate, mu, nu, p, mu_scale),
        "mu_scale": float(mu_scale),
    }
