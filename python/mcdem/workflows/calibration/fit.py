"""The fit of one nu: baseline models, the grid (or Powell) search over gamma and MPR, the
verification runs of the candidates, the chosen parameters and the noise floor."""

from __future__ import annotations

import math

import numpy as np

from ...analysis.stats import optimal_scale
from ...errors import InputError
from .evaluator import Evaluator, dem_params
from .surface import best_scaled, bootstrap_optimum, curve_nrmse, surface_optimum

__all__ = ["calibrate_nu"]


def calibrate_nu(spec, nu, ev: Evaluator, ctx: dict, ref: dict, futures: dict) -> dict:
    """The fit of one nu (runs in a client thread; blocks on its own futures only)."""
    heights, dt, sha = ctx["heights"], ctx["dt"][nu], ctx["sha"]
    phi = np.asarray(ctx["phi"], float)
    dp = lambda model, **kw: dem_params(spec, nu, sha, heights, dt, model, **kw)  # noqa: E731
    if spec.optimizer == "surface":  # the grid does not need the reference: submit it first
        grid = [(g, m) for g in spec.gamma_grid for m in spec.mpr_grid]
        grid_futs = [ev.submit(dp("amc", gamma=g, mpr=m), list(phi)) for g, m in grid]
    ref = ref.result()
    sref = np.asarray(ref["stress"], float)
    base = {k: f.result() for k, f in futures.items()}
    row = {"poisson": nu, "phi": phi.tolist(), "reference": sref.tolist(),
           "reference_lost": ref.get("lost"), "curves": {}, "nrmse": {}, "n_points": {},
           "failure": {}}
    for k, r in base.items():
        row["curves"][k] = r["stress"]
        row["nrmse"][k], row["n_points"][k] = curve_nrmse(r["stress"], sref)
        row["failure"][k] = r.get("failure")
    evals = []

    replica_curves = []

    def record(r, gamma, mpr):
        s, e = best_scaled(r["stress"], sref)
        evals.append({"gamma": gamma, "mpr": mpr, "e_scale": s, "nrmse": e,
                      "nrmse_unscaled": curve_nrmse(r["stress"], sref)[0], "failure": r.get("failure")})
        replica_curves.append(r.get("stress_replicas"))
        return e

    if spec.optimizer == "surface":
        for (g, m), f in zip(grid, grid_futs):
            record(f.result(), g, m)
        ok = [e for e in evals if np.isfinite(e["nrmse"])]
        if len(ok) < 3:
            raise InputError(f"calibrate: nu = {nu}: fewer than 3 finite evaluations "
                             f"({[e['failure'] for e in evals]}); reference lost: {ref.get('lost')}")
        g_opt, m_opt, s_opt, sinfo = surface_optimum(
            [e["gamma"] for e in ok], [e["mpr"] for e in ok], [e["nrmse"] ** 2 for e in ok],
            [e["e_scale"] for e in ok], spec)
        k_opt = {"gamma": g_opt, "mpr": m_opt}
        row["surface"] = sinfo
        row["gamma_opt"], row["e_scale_opt"], row["mpr_opt"] = g_opt, s_opt, m_opt
        row.update(bootstrap_optimum(spec, evals, replica_curves, sref, nu))
    else:
        from scipy.optimize import minimize

        cache = {}

        def objective(v):
            g, m = float(v[0]), float(math.exp(v[1]))
            key = (round(g, 6), round(m, 8))
            if key not in cache:
                cache[key] = record(ev.submit(dp("amc", gamma=g, mpr=m), list(phi)).result(), g, m)
                if len(cache) >= spec.max_evals:
                    raise _Budget
            v_ = cache[key]
            return v_ ** 2 if np.isfinite(v_) else 1e3

        try:
            minimize(objective, [spec.gamma0, math.log(spec.mpr0)], method="Powell",
                     bounds=[spec.gamma_bounds, tuple(map(math.log, spec.mpr_bounds))],
                     options={"xtol": 1e-2, "ftol": 1e-4, "maxfev": spec.max_evals})
        except _Budget:
            pass
        ok = [e for e in evals if np.isfinite(e["nrmse"])]
        best = min(ok, key=lambda e: e["nrmse"])
        k_opt = {"gamma": best["gamma"], "mpr": best["mpr"]}
        s_opt = best["e_scale"]
    # candidates actually run: surrogate optimum, best evaluation with its E, the default
    best_eval = min(ok, key=lambda e: e["nrmse"])
    if not np.isfinite(s_opt):
        k_opt, s_opt = {"gamma": best_eval["gamma"], "mpr": best_eval["mpr"]}, best_eval["e_scale"]
    cands = [("optimum", k_opt["gamma"], k_opt["mpr"], s_opt),
             ("best_evaluation", best_eval["gamma"], best_eval["mpr"], best_eval["e_scale"])]
    futs = [ev.submit(dp("amc", gamma=g, mpr=m, e_scale=s), list(phi)) for _, g, m, s in cands]
    tried = []
    for (name, g, m, s), f in zip(cands, futs):
        r = f.result()
        tried.append({"candidate": name, "gamma": g, "mpr": m, "e_scale": s,
                      "nrmse": curve_nrmse(r["stress"], sref)[0], "stress": r["stress"],
                      "stress_sem": r.get("stress_sem"),
                      "failure": r.get("failure"), "max_correction": r.get("max_correction")})
    tried.append({"candidate": "default", "gamma": spec.gamma0, "mpr": spec.mpr0, "e_scale": 1.0,
                  "nrmse": row["nrmse"]["amc"], "stress": base["amc"]["stress"],
                  "failure": base["amc"].get("failure"),
                  "max_correction": base["amc"].get("max_correction")})
    fin = [t for t in tried if np.isfinite(t["nrmse"])]
    win = min(fin, key=lambda t: t["nrmse"]) if fin else tried[-1]
    # the MPR switch acts only where a correction exceeds MPR r: if it never did, the data
    # bound MPR from below only (any value above max_correction gives the same curve)
    # (the run with MPR = max(fitted, default) is then bitwise the same run): store that value,
    # so the calibrated model keeps the default switch beyond the calibrated phi range
    mca = win.get("max_correction")
    row["mpr_active"] = bool(mca is None or mca > 0.9 * win["mpr"])  # sampled: 10 % margin
    row["max_correction"] = mca
    row["mpr_fitted"] = win["mpr"]
    mpr = win["mpr"] if row["mpr_active"] else max(win["mpr"], spec.mpr0)
    row.update(gamma=win["gamma"], mpr=mpr, e_scale=win["e_scale"], chosen=win["candidate"],
               candidates=[{k: v for k, v in t.items() if k not in ("stress", "stress_sem")}
                           for t in tried],
               evaluations=evals, n_evaluations=len(evals) + len(cands))
    row["curves"]["amc_calibrated"] = win["stress"]
    # noise floor: RMS standard error of the calibrated ensemble mean over the reference range
    sem = np.asarray(win.get("stress_sem") or [np.nan], float)
    rng_ref = float(np.nanmax(sref) - np.nanmin(sref))
    row["nrmse_floor"] = float(np.sqrt(np.nanmean(sem**2)) / rng_ref) \
        if np.any(np.isfinite(sem)) and rng_ref > 0 else None
    row["nrmse"]["amc_calibrated"] = win["nrmse"]
    row["n_points"]["amc_calibrated"] = curve_nrmse(win["stress"], sref)[1]
    row["failure"]["amc_calibrated"] = win["failure"]
    # sensitivity of the fitted E to the model: mc and hertz scaled as well (for the report)
    row["e_scale_hertz"] = optimal_scale(base["hertz"]["stress"], sref)
    return row


class _Budget(Exception):
    pass
