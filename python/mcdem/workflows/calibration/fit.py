"""The fit of one nu over the spec's packings: baseline models, the grid (or Powell) search over
gamma and MPR, the verification runs of the candidates, the chosen parameters and the noise
floor.

Every DEM evaluation is a set of curves, one per packing (each the mean of its replicas). Its
error is the ensemble NRMSE sqrt(mean_p NRMSE_p^2) at one common E scale (closed form,
:func:`~mcdem.workflows.calibration.surface.ensemble_scaled`); with a single packing these are
that packing's NRMSE and optimal scale. The optimum between the grid runs comes from the
interpolated curves (:func:`~mcdem.workflows.calibration.surface.curve_optimum`).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import minimize

from ...errors import InputError
from .evaluator import Evaluator, dem_params
from .surface import bootstrap_optimum, curve_nrmse, curve_optimum, ensemble_nrmse, ensemble_scaled

__all__ = ["calibrate_nu", "EnsembleResult"]


class EnsembleResult:
    """The results of one parameter set on every packing (``results[p]``: the evaluation on
    packing p, a mean over replicas), against the references ``refs[p]``."""

    def __init__(self, results: list[dict], refs: list[np.ndarray]):
        self.results = results
        self.refs = refs

    @property
    def curves(self) -> list:
        return [r["stress"] for r in self.results]

    def nrmse_per_packing(self) -> list[float]:
        return [curve_nrmse(r["stress"], ref)[0] for r, ref in zip(self.results, self.refs)]

    def nrmse(self) -> float:
        return ensemble_nrmse(self.nrmse_per_packing())

    def n_points(self) -> int:
        return min(curve_nrmse(r["stress"], ref)[1] for r, ref in zip(self.results, self.refs))

    def scaled(self) -> tuple[float, float, list]:
        return ensemble_scaled(self.curves, self.refs)

    @property
    def failure(self):
        fails = [r.get("failure") for r in self.results if r.get("failure")]
        return fails[0] if fails else None

    @property
    def max_correction(self):
        """Largest multi-contact correction / radius of any run (one packing: as recorded)."""
        if len(self.results) == 1:
            return self.results[0].get("max_correction")
        v = [r.get("max_correction") for r in self.results]
        v = [float(x) for x in v if x is not None and math.isfinite(float(x))]
        return max(v) if v else float("nan")

    @property
    def replica_curves(self) -> list:
        return [r.get("stress_replicas") for r in self.results]

    def floor(self) -> float | None:
        """RMS standard error of the ensemble means over each reference range (the noise
        floor of the NRMSE), combined over packings like the NRMSE."""
        per = []
        for r, ref in zip(self.results, self.refs):
            sem = np.asarray(r.get("stress_sem") or [np.nan], float)
            rng_ref = float(np.nanmax(ref) - np.nanmin(ref))
            if not (np.any(np.isfinite(sem)) and rng_ref > 0):
                return None
            per.append(float(np.sqrt(np.nanmean(sem**2)) / rng_ref))
        return ensemble_nrmse(per)


def calibrate_nu(
    spec, nu, ev: Evaluator, ctx: dict, refs: dict, futures: dict
) -> tuple[dict, dict]:
    """The fit of one nu (runs in a client thread; blocks on its own futures only).

    ``ctx["packings"]``: the packing dicts (``sha``, ``heights``, ``phi``, ``name``) with
    ``ctx["dt"][(sha, nu)]``; ``refs[sha]`` the reference futures; ``futures[model][p]`` the
    baseline evaluations. Returns ``(row, work)``: the result row of this nu, and the grid's
    ensembles (for the leave-one-packing-out validation)."""
    P = ctx["packings"]

    def submit(model, **kw):
        return [
            ev.submit(
                dem_params(
                    spec, nu, p["sha"], p["heights"], ctx["dt"][(p["sha"], nu)], model, **kw
                ),
                list(p["phi"]),
            )
            for p in P
        ]

    def gather(futs) -> EnsembleResult:
        return EnsembleResult([f.result() for f in futs], srefs)

    if spec.optimizer == "surface":  # the grid does not need the reference: submit it first
        grid = [(g, m) for g in spec.gamma_grid for m in spec.mpr_grid]
        grid_futs = [submit("amc", gamma=g, mpr=m) for g, m in grid]
    ref_res = [refs[p["sha"]].result() for p in P]
    srefs = [np.asarray(r["stress"], float) for r in ref_res]
    base = {k: gather(fs) for k, fs in futures.items()}
    p0 = P[0]
    row = {
        "poisson": nu,
        "phi": np.asarray(p0["phi"], float).tolist(),
        "reference": srefs[0].tolist(),
        "reference_lost": ref_res[0].get("lost"),
        "curves": {},
        "nrmse": {},
        "n_points": {},
        "failure": {},
    }
    for k, r in base.items():
        row["curves"][k] = r.curves[0]
        row["nrmse"][k], row["n_points"][k] = r.nrmse(), r.n_points()
        row["failure"][k] = r.failure
    evals, ensembles = [], []

    def record(r: EnsembleResult, gamma, mpr):
        s, e, per = r.scaled()
        evals.append(
            {
                "gamma": gamma,
                "mpr": mpr,
                "e_scale": s,
                "nrmse": e,
                "nrmse_unscaled": r.nrmse(),
                "failure": r.failure,
                **({"nrmse_packings": per} if len(P) > 1 else {}),
            }
        )
        ensembles.append(r)
        return e

    if spec.optimizer == "surface":
        for (g, m), fs in zip(grid, grid_futs):
            record(gather(fs), g, m)
        ok = [e for e in evals if np.isfinite(e["nrmse"])]
        if len(ok) < 3:
            raise InputError(
                f"calibrate: nu = {nu}: fewer than 3 finite evaluations "
                f"({[e['failure'] for e in evals]}); reference lost: "
                f"{[r.get('lost') for r in ref_res]}"
            )
        keep = [k for k, e in enumerate(evals) if np.isfinite(e["nrmse"])]
        g_opt, m_opt, s_opt, sinfo = curve_optimum(
            spec,
            [evals[k]["gamma"] for k in keep],
            [evals[k]["mpr"] for k in keep],
            [np.array([ensembles[k].curves[i] for k in keep], float) for i in range(len(P))],
            srefs,
        )
        k_opt = {"gamma": g_opt, "mpr": m_opt}
        row["surface"] = sinfo
        row["gamma_opt"], row["e_scale_opt"], row["mpr_opt"] = g_opt, s_opt, m_opt
        row.update(bootstrap_optimum(spec, evals, [r.replica_curves for r in ensembles], srefs, nu))
    else:
        cache = {}

        def objective(v):
            g, m = float(v[0]), float(math.exp(v[1]))
            key = (round(g, 6), round(m, 8))
            if key not in cache:
                cache[key] = record(gather(submit("amc", gamma=g, mpr=m)), g, m)
                if len(cache) >= spec.max_evals:
                    raise _Budget
            v_ = cache[key]
            return v_**2 if np.isfinite(v_) else 1e3

        try:
            minimize(
                objective,
                [spec.gamma0, math.log(spec.mpr0)],
                method="Powell",
                bounds=[spec.gamma_bounds, tuple(map(math.log, spec.mpr_bounds))],
                options={"xtol": 1e-2, "ftol": 1e-4, "maxfev": spec.max_evals},
            )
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
    cands = [
        ("optimum", k_opt["gamma"], k_opt["mpr"], s_opt),
        ("best_evaluation", best_eval["gamma"], best_eval["mpr"], best_eval["e_scale"]),
    ]
    futs = [submit("amc", gamma=g, mpr=m, e_scale=s) for _, g, m, s in cands]
    tried = []
    for (name, g, m, s), fs in zip(cands, futs):
        r = gather(fs)
        tried.append(
            {
                "candidate": name,
                "gamma": g,
                "mpr": m,
                "e_scale": s,
                "nrmse": r.nrmse(),
                "result": r,
                "failure": r.failure,
                "max_correction": r.max_correction,
            }
        )
    tried.append(
        {
            "candidate": "default",
            "gamma": spec.gamma0,
            "mpr": spec.mpr0,
            "e_scale": 1.0,
            "nrmse": row["nrmse"]["amc"],
            "result": base["amc"],
            "failure": base["amc"].failure,
            "max_correction": base["amc"].max_correction,
        }
    )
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
    row.update(
        gamma=win["gamma"],
        mpr=mpr,
        e_scale=win["e_scale"],
        chosen=win["candidate"],
        candidates=[{k: v for k, v in t.items() if k != "result"} for t in tried],
        evaluations=evals,
        n_evaluations=len(evals) + len(cands),
    )
    wr: EnsembleResult = win["result"]
    row["curves"]["amc_cal"] = wr.curves[0]
    row["nrmse_floor"] = wr.floor()
    row["nrmse"]["amc_cal"] = win["nrmse"]
    row["n_points"]["amc_cal"] = wr.n_points()
    row["failure"]["amc_cal"] = win["failure"]
    # sensitivity of the fitted E to the model: hertz scaled as well (for the report)
    row["e_scale_hertz"] = base["hertz"].scaled()[0]
    if len(P) > 1:
        row["packings"] = [
            {
                "name": p["name"],
                "sha": p["sha"],
                "phi": np.asarray(p["phi"], float).tolist(),
                "reference": srefs[i].tolist(),
                "reference_lost": ref_res[i].get("lost"),
                "curves": {k: r.curves[i] for k, r in (*base.items(), ("amc_cal", wr))},
                "nrmse": {k: r.nrmse_per_packing()[i] for k, r in (*base.items(), ("amc_cal", wr))},
            }
            for i, p in enumerate(P)
        ]
    return row, {"evals": evals, "ensembles": ensembles, "srefs": srefs, "base": base}


class _Budget(Exception):
    pass
