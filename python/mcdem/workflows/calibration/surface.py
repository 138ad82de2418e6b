"""Where the best (gamma, MPR, E) lies between the grid runs, and how sure that is.

The estimator (:func:`curve_optimum`): the DEM stress curves, not their errors, are
interpolated between the grid points — per packing and per phi point a quadratic in
(gamma, ln MPR) through the grid's ensemble means — and the ensemble NRMSE of the
interpolated curves, at its closed-form common E scale, is minimised in the sampled box. The
curves are smooth in gamma while their error is V-shaped around the optimum (with different
slopes on the two sides), so a quadratic fitted to NRMSE^2 itself (the estimator before,
until 2026-12-15) is biased towards the shallower side: on a synthetic reference made by
the engine at gamma = 1.3, E x 0.9 it returned 1.13 and 0.96, the curve surrogate 1.32 and
0.895. A paired bootstrap over replicas (and packings) gives the standard errors.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
from scipy.optimize import minimize

from ...analysis.stats import nrmse, optimal_scale

__all__ = [
    "curve_nrmse",
    "best_scaled",
    "bootstrap_optimum",
    "ensemble_nrmse",
    "ensemble_scaled",
    "curve_optimum",
]


def curve_nrmse(stress, ref) -> tuple[float, int]:
    """(NRMSE of ``stress`` against ``ref``, number of points both curves have)."""
    s, r = np.asarray(stress, float), np.asarray(ref, float)
    return nrmse(s, r), int(np.sum(np.isfinite(s) & np.isfinite(r)))


def best_scaled(stress, ref) -> tuple[float, float]:
    """(e_scale, NRMSE of e_scale * stress)."""
    s = optimal_scale(stress, ref)
    return s, curve_nrmse(s * np.asarray(stress, float), ref)[0]


def _grid_basis(ug_n: int, um_n: int):
    """The quadratic basis in (gamma, ln MPR) the grid supports (as quadratic_surface)."""

    def basis(gg, ll):
        cols = [np.ones_like(gg), gg]
        if ug_n >= 3:
            cols.append(gg**2)
        if um_n >= 2:
            cols.append(ll)
            cols.append(gg * ll)
        if um_n >= 3:
            cols.append(ll**2)
        return np.stack(cols, -1)

    return basis


def curve_optimum(spec, g, m, curves, srefs, start=None) -> tuple[float, float, float, dict]:
    """``(gamma, mpr, e_scale, info)`` minimising the ensemble NRMSE of the stress curves
    interpolated between the grid points (module docstring).

    ``g``, ``m``: the grid points (k); ``curves[p]``: (k, n_phi) ensemble-mean stress of
    packing p at each grid point (NaN where a run stopped); ``srefs[p]``: its reference.
    ``start``: index of the grid point to start from (default: the best one)."""
    g, m = np.asarray(g, float), np.asarray(m, float)
    lm = np.log(m)
    basis = _grid_basis(np.unique(g).size, np.unique(lm).size)
    A = basis(g, lm)
    coefs = []
    for C in curves:
        C = np.asarray(C, float)
        coef = np.full((A.shape[1], C.shape[1]), np.nan)
        for j in range(C.shape[1]):
            ok = np.isfinite(C[:, j])
            if ok.sum() >= A.shape[1]:
                coef[:, j] = np.linalg.lstsq(A[ok], C[ok, j], rcond=None)[0]
        coefs.append(coef)

    def predict(v):
        b = basis(np.array([v[0]]), np.array([v[1]]))[0]
        return [b @ c for c in coefs]

    def objective(v):
        e = ensemble_scaled(predict(v), srefs)[1]
        return e * e if np.isfinite(e) else 1e6

    lo_g, hi_g = max(spec.gamma_bounds[0], g.min()), min(spec.gamma_bounds[1], g.max())
    lo_m, hi_m = (
        max(math.log(spec.mpr_bounds[0]), lm.min()),
        min(math.log(spec.mpr_bounds[1]), lm.max()),
    )
    if start is None:
        errs = [
            ensemble_scaled([np.asarray(C, float)[k] for C in curves], srefs)[1]
            for k in range(g.size)
        ]
        start = int(np.nanargmin(np.where(np.isfinite(errs), errs, np.inf)))
    x0 = np.array([np.clip(g[start], lo_g, hi_g), np.clip(lm[start], lo_m, hi_m)])
    opt = minimize(objective, x0, method="L-BFGS-B", bounds=[(lo_g, hi_g), (lo_m, hi_m)])
    s, e, _ = ensemble_scaled(predict(opt.x), srefs)
    # how well the quadratic carries the curves: R^2 of the fit over all (packing, phi, grid)
    res = tot = 0.0
    for C, coef in zip(curves, coefs):
        C = np.asarray(C, float)
        pred = A @ coef
        ok = np.isfinite(C) & np.isfinite(pred)
        res += float(np.sum((C - pred)[ok] ** 2))
        tot += float(np.sum((C - np.nanmean(C, axis=0))[ok] ** 2))
    info = {
        "method": "curve surrogate (quadratic in gamma, ln MPR per phi point)",
        "predicted_nrmse": float(e),
        "r2_curves": 1.0 - res / tot if tot > 0 else 1.0,
    }
    return float(opt.x[0]), float(math.exp(opt.x[1])), float(s), info


def ensemble_nrmse(per_packing) -> float:
    """The ensemble error sqrt(mean_p NRMSE_p^2) (one packing: its NRMSE itself)."""
    e = np.asarray(per_packing, float)
    return float(e[0]) if e.size == 1 else float(np.sqrt(np.mean(e**2)))


def ensemble_scaled(stresses, refs) -> tuple[float, float, list]:
    """``(e_scale, ensemble NRMSE, per-packing NRMSE)`` of one common E scale s for the
    curves of several packings: the s minimising sum_p NRMSE_p(s sigma_p)^2, in closed form
    s = sum_p w_p sum sigma r / sum_p w_p sum sigma^2 with w_p = 1 / (n_p range_p^2) over each
    packing's finite pairs (one packing: :func:`best_scaled`)."""
    if len(stresses) == 1:
        s, e = best_scaled(stresses[0], refs[0])
        return s, e, [e]
    num = den = 0.0
    for st, rf in zip(stresses, refs):
        m, r = np.asarray(st, float), np.asarray(rf, float)
        ok = np.isfinite(m) & np.isfinite(r)
        if ok.sum() < 2:
            return float("nan"), float("nan"), [float("nan")] * len(stresses)
        w = 1.0 / (ok.sum() * float(np.ptp(r[ok])) ** 2)
        num += w * float(np.sum(m[ok] * r[ok]))
        den += w * float(np.sum(m[ok] ** 2))
    s = num / den if den > 0 else float("nan")
    per = [curve_nrmse(s * np.asarray(st, float), rf)[0] for st, rf in zip(stresses, refs)]
    return s, ensemble_nrmse(per), per


def _mean_curves(S, idx):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmean(S[idx], axis=0)


def bootstrap_optimum(spec, evals, replica_curves, srefs, nu) -> dict:
    """Per-nu uncertainty of the response-surface optimum by a paired bootstrap.

    One packing: the replicas of every grid point are resampled with replacement (paired:
    replica k of every grid point started from the same perturbed packing). Several packings:
    the packings are resampled with replacement, and within each drawn packing its replicas
    (paired across grid points), so the errors carry the packing-to-packing spread. For each
    resample the ensemble means and their :func:`curve_optimum` are recomputed; the standard
    deviations over ``spec.bootstrap`` resamples are the standard errors of gamma, e_scale (and
    log MPR).

    ``replica_curves[k]``: per packing, the (replicas, n_phi) stress curves of grid point k."""
    ok = [
        k
        for k, e in enumerate(evals)
        if np.isfinite(e["nrmse"])
        and replica_curves[k] is not None
        and all(c is not None for c in replica_curves[k])
    ]
    if spec.bootstrap < 2 or len(ok) < 3:
        return {"gamma_se": None, "e_scale_se": None, "mpr_log_se": None, "bootstrap": 0}
    S = [[np.asarray(c, float) for c in replica_curves[k]] for k in ok]
    n_pk = len(srefs)
    reps = [S[0][p].shape[0] for p in range(n_pk)]
    g = [evals[k]["gamma"] for k in ok]
    mpr = [evals[k]["mpr"] for k in ok]
    rng = np.random.default_rng([int(round(1000 * nu)), 7])
    out = []
    for _ in range(spec.bootstrap):
        if n_pk == 1:
            draws = [(0, rng.integers(0, reps[0], reps[0]))]
        else:
            draws = [(p, rng.integers(0, reps[p], reps[p])) for p in rng.integers(0, n_pk, n_pk)]
        curves = [np.array([_mean_curves(Sk[p], idx) for Sk in S]) for p, idx in draws]
        gb, mb, sb, _ = curve_optimum(spec, g, mpr, curves, [srefs[p] for p, _ in draws])
        if not (np.isfinite(gb) and np.isfinite(sb)):
            continue
        out.append((gb, sb, math.log(mb)))
    if len(out) < 2:
        return {"gamma_se": None, "e_scale_se": None, "mpr_log_se": None, "bootstrap": len(out)}
    o = np.asarray(out)
    sd = o.std(axis=0, ddof=1)
    return {
        "gamma_se": float(sd[0]),
        "e_scale_se": float(sd[1]),
        "mpr_log_se": float(sd[2]),
        "bootstrap": len(out),
        "gamma_boot_range": [float(np.percentile(o[:, 0], 5)), float(np.percentile(o[:, 0], 95))],
    }
