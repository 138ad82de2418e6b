"""The response surface of NRMSE^2 over (gamma, ln MPR), its optimum with the interpolated
E scale, and the paired bootstrap over replicas that gives the optimum's standard errors."""

from __future__ import annotations

import math
import warnings

import numpy as np
from scipy.optimize import minimize

from ...analysis.stats import nrmse, optimal_scale

__all__ = ["curve_nrmse", "best_scaled", "quadratic_surface", "surface_optimum",
           "bootstrap_optimum", "ensemble_nrmse", "ensemble_scaled"]


def curve_nrmse(stress, ref) -> tuple[float, int]:
    """(NRMSE of ``stress`` against ``ref``, number of points both curves have)."""
    s, r = np.asarray(stress, float), np.asarray(ref, float)
    return nrmse(s, r), int(np.sum(np.isfinite(s) & np.isfinite(r)))


def best_scaled(stress, ref) -> tuple[float, float]:
    """(e_scale, NRMSE of e_scale * stress)."""
    s = optimal_scale(stress, ref)
    return s, curve_nrmse(s * np.asarray(stress, float), ref)[0]


def quadratic_surface(g, m, y, bounds_g, bounds_m) -> tuple[float, float, dict]:
    """Least-squares quadratic y(g, m) (m on a log scale), minimised in the bounds
    (restricted to the sampled box: no extrapolation)."""

    g, m, y = map(lambda a: np.asarray(a, float), (g, m, y))
    lm = np.log(m)
    ug, um = np.unique(g), np.unique(lm)

    def basis(gg, ll):
        cols = [np.ones_like(gg), gg]
        if ug.size >= 3:
            cols.append(gg**2)
        if um.size >= 2:
            cols.append(ll)
            cols.append(gg * ll)
        if um.size >= 3:
            cols.append(ll**2)
        return np.stack(cols, -1)

    coef, *_ = np.linalg.lstsq(basis(g, lm), y, rcond=None)
    lo_g, hi_g = max(bounds_g[0], ug.min()), min(bounds_g[1], ug.max())
    lo_m, hi_m = max(math.log(bounds_m[0]), um.min()), min(math.log(bounds_m[1]), um.max())
    k = int(np.argmin(y))
    x0 = np.array([np.clip(g[k], lo_g, hi_g), np.clip(lm[k], lo_m, hi_m)])
    fun = lambda v: float((basis(np.array([v[0]]), np.array([v[1]])) @ coef)[0])  # noqa: E731
    opt = minimize(fun, x0, method="L-BFGS-B", bounds=[(lo_g, hi_g), (lo_m, hi_m)])
    pred = basis(g, lm) @ coef
    ss = float(np.sum((y - y.mean()) ** 2))
    info = {"coefficients": coef.tolist(), "predicted_min": float(opt.fun),
            "r2": 1.0 - float(np.sum((y - pred) ** 2)) / ss if ss > 0 else 1.0}
    return float(opt.x[0]), float(math.exp(opt.x[1])), info


def surface_optimum(g, m, nrmse2, scales, spec) -> tuple[float, float, float, dict]:
    """``(gamma, mpr, e_scale, info)`` at the minimum of the quadratic NRMSE^2 surface; the E
    scale there is interpolated from the runs' fitted scales (a plane in gamma, ln MPR:
    they are nearly linear in gamma)."""
    g_opt, m_opt, info = quadratic_surface(g, m, nrmse2, spec.gamma_bounds, spec.mpr_bounds)
    A = np.stack([np.ones(len(g)), np.asarray(g, float), np.log(np.asarray(m, float))], -1)
    cs, *_ = np.linalg.lstsq(A, np.asarray(scales, float), rcond=None)
    return g_opt, m_opt, float(cs @ [1.0, g_opt, math.log(m_opt)]), info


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
    resample the ensemble means, their common E scale and NRMSE, the surface and its optimum
    are recomputed; the standard deviations over ``spec.bootstrap`` resamples are the
    standard errors of gamma, e_scale (and log MPR).

    ``replica_curves[k]``: per packing, the (replicas, n_phi) stress curves of grid point k."""
    ok = [k for k, e in enumerate(evals) if np.isfinite(e["nrmse"]) and replica_curves[k] is not None
          and all(c is not None for c in replica_curves[k])]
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
        sc, y = [], []
        for Sk in S:
            s_, e_, _ = ensemble_scaled([_mean_curves(Sk[p], idx) for p, idx in draws],
                                        [srefs[p] for p, _ in draws])
            sc.append(s_)
            y.append(e_ ** 2)
        y = np.asarray(y)
        if not np.all(np.isfinite(y)):
            continue
        gb, mb, sb, _ = surface_optimum(g, mpr, y, sc, spec)
        out.append((gb, sb, math.log(mb)))
    if len(out) < 2:
        return {"gamma_se": None, "e_scale_se": None, "mpr_log_se": None, "bootstrap": len(out)}
    o = np.asarray(out)
    sd = o.std(axis=0, ddof=1)
    return {"gamma_se": float(sd[0]), "e_scale_se": float(sd[1]), "mpr_log_se": float(sd[2]),
            "bootstrap": len(out),
            "gamma_boot_range": [float(np.percentile(o[:, 0], 5)), float(np.percentile(o[:, 0], 95))]}
