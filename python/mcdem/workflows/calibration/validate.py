"""How the calibration transfers to packings it was not fitted to (two or more packings).

* **In-sample**: the stored lines gamma(nu), E(nu)/E, MPR(nu) (fitted on every packing) run
  on every packing; its error per packing.
* **Out-of-sample (leave one packing out)**: for each packing k the whole fit is redone
  without it — per nu the response surface of the other packings' ensemble NRMSE^2 (their
  common E scale), its optimum and bootstrap errors, the weighted lines in nu — and the
  lines of that fold run on packing k. The grid runs are shared with the full fit; each
  fold adds one evaluation per (nu, held-out packing).
* **What limits the transfer**: the per-packing optimum of each nu (the surface of one
  packing alone: how much the best gamma and E differ between packings, against their
  bootstrap errors), the packing-to-packing spread of the reference itself, and whether the
  MPR switch fired.

Aggregates over packings are RMS values (the ensemble NRMSE of the fit's objective) with
standard errors from a bootstrap over packings.
"""

from __future__ import annotations

import numpy as np

from ...analysis.stats import bootstrap_rms, linear_fit
from ...engine.calibration import parameters_from_fits
from .evaluator import dem_params
from .fit import EnsembleResult
from .surface import bootstrap_optimum, curve_optimum, ensemble_nrmse

__all__ = ["fold_optimum", "fit_lines", "table_from_optima", "validate"]

MODELS = ("hertz", "mc", "amc")


def fold_optimum(spec, nu: float, evals: list, ensembles: list, keep: list[int]) -> dict | None:
    """The optimum and bootstrap errors of one nu from the grid ``ensembles`` restricted to the
    packings ``keep`` (indices); ``None`` with fewer than 3 finite grid points."""
    pts, sub = [], []
    for e, r in zip(evals, ensembles):
        s = EnsembleResult([r.results[i] for i in keep], [r.refs[i] for i in keep])
        sc, err, _ = s.scaled()
        pts.append({"gamma": e["gamma"], "mpr": e["mpr"], "e_scale": sc, "nrmse": err})
        sub.append(s)
    ok = [k for k, p in enumerate(pts) if np.isfinite(p["nrmse"])]
    if len(ok) < 3:
        return None
    srefs = sub[0].refs
    g, m, s, _ = curve_optimum(
        spec,
        [pts[k]["gamma"] for k in ok],
        [pts[k]["mpr"] for k in ok],
        [np.array([sub[k].curves[i] for k in ok], float) for i in range(len(keep))],
        srefs,
    )
    boot = bootstrap_optimum(spec, pts, [r.replica_curves for r in sub], srefs, nu)
    best = min((pts[k] for k in ok), key=lambda p: p["nrmse"])
    return {
        "gamma_opt": g,
        "mpr_opt": m,
        "e_scale_opt": s,
        **boot,
        "best_grid": {k: float(best[k]) for k in ("gamma", "mpr", "e_scale", "nrmse")},
    }


def table_from_optima(nus, optima: list[dict]) -> list[dict]:
    """The ``table`` parametrisation: per nu the best measured grid setting (gamma and MPR on
    the grid, E in closed form over the packings of the fit), no fit across nu."""
    return [
        {"poisson": float(nu), **{k: o["best_grid"][k] for k in ("gamma", "e_scale", "mpr")}}
        for nu, o in zip(nus, optima)
    ]


def fit_lines(nus, optima: list[dict], mpr_active: list[bool], mpr0: float) -> dict:
    """The calibration's lines through per-nu optima (weighted by their bootstrap errors;
    MPR: the optimum where the switch fired, else max(optimum, the default))."""
    mpr = [o["mpr_opt"] if act else max(o["mpr_opt"], mpr0) for o, act in zip(optima, mpr_active)]
    return {
        "gamma_fit": linear_fit(
            nus, [o["gamma_opt"] for o in optima], [o.get("gamma_se") for o in optima]
        ),
        "E_fit": linear_fit(
            nus, [o["e_scale_opt"] for o in optima], [o.get("e_scale_se") for o in optima]
        ),
        "mpr_fit": linear_fit(nus, mpr),
    }


def validate(spec, ctx: dict, rows: list[dict], works: list[dict], fits: dict, ev, nus) -> dict:
    """The in-sample and leave-one-packing-out errors of the calibrated lines (module
    docstring); submits the runs it needs to ``ev`` and waits for them."""
    P = ctx["packings"]
    n_pk = len(P)
    base_spec = {"spec": {"mpr_bounds": list(spec.mpr_bounds)}}

    def submit(p, nu, prm):
        return ev.submit(
            dem_params(
                spec,
                nu,
                p["sha"],
                p["heights"],
                ctx["dt"][(p["sha"], nu)],
                "amc",
                gamma=prm["gamma"],
                mpr=prm["mpr"],
                e_scale=prm["e_scale"],
            ),
            list(p["phi"]),
        )

    # in-sample: the full lines on every packing, and the full table
    full = {nu: parameters_from_fits({**base_spec, **fits}, nu) for nu in nus}
    in_futs = {(i, nu): submit(p, nu, full[nu]) for i, p in enumerate(P) for nu in nus}
    all_optima = [
        fold_optimum(spec, nu, w["evals"], w["ensembles"], list(range(n_pk)))
        for nu, w in zip(nus, works)
    ]
    table = table_from_optima(nus, all_optima) if all(o is not None for o in all_optima) else None
    tab_in = (
        {(i, nu): submit(p, nu, t) for i, p in enumerate(P) for nu, t in zip(nus, table)}
        if table
        else {}
    )
    # out-of-sample: one fold per held-out packing (lines and table of the fold)
    folds, out_futs, tab_out = [], {}, {}
    active = [bool(r.get("mpr_active")) for r in rows]
    for k in range(n_pk):
        keep = [i for i in range(n_pk) if i != k]
        optima = [
            fold_optimum(spec, nu, w["evals"], w["ensembles"], keep) for nu, w in zip(nus, works)
        ]
        if any(o is None for o in optima):
            folds.append({"held_out": P[k]["name"], "failed": "fewer than 3 finite grid points"})
            continue
        lines = fit_lines(nus, optima, active, spec.mpr0)
        prm = {nu: parameters_from_fits({**base_spec, **lines}, nu) for nu in nus}
        folds.append(
            {
                "held_out": P[k]["name"],
                **lines,
                "optima": [{"poisson": nu, **o} for nu, o in zip(nus, optima)],
                "parameters": [{"poisson": nu, **prm[nu]} for nu in nus],
            }
        )
        ftab = table_from_optima(nus, optima)
        folds[-1]["table"] = ftab
        for nu, t in zip(nus, ftab):
            out_futs[(k, nu)] = submit(P[k], nu, prm[nu])
            tab_out[(k, nu)] = submit(P[k], nu, t)
    rng = np.random.default_rng(20261215)
    per_nu = []
    for j, (nu, w) in enumerate(zip(nus, works)):
        srefs = w["srefs"]
        per = {m: w["base"][m].nrmse_per_packing() for m in MODELS}
        per["amc_cal"] = [
            EnsembleResult([in_futs[(i, nu)].result()], [srefs[i]]).nrmse() for i in range(n_pk)
        ]
        per["amc_cal_out_of_sample"] = [
            EnsembleResult([out_futs[(i, nu)].result()], [srefs[i]]).nrmse()
            if (i, nu) in out_futs
            else float("nan")
            for i in range(n_pk)
        ]
        if table:
            per["amc_table"] = [
                EnsembleResult([tab_in[(i, nu)].result()], [srefs[i]]).nrmse() for i in range(n_pk)
            ]
            per["amc_table_out_of_sample"] = [
                EnsembleResult([tab_out[(i, nu)].result()], [srefs[i]]).nrmse()
                if (i, nu) in tab_out
                else float("nan")
                for i in range(n_pk)
            ]
        agg = {m: bootstrap_rms(v, rng) for m, v in per.items()}
        # the best parameters of each packing alone, against their bootstrap errors
        own = [fold_optimum(spec, nu, w["evals"], w["ensembles"], [i]) for i in range(n_pk)]
        ref = np.asarray(srefs, float)
        span = np.nanmax(ref, axis=1) - np.nanmin(ref, axis=1)
        per_nu.append(
            {
                "poisson": nu,
                "nrmse": {m: a[0] for m, a in agg.items()},
                "nrmse_se": {m: a[1] for m, a in agg.items()},
                "nrmse_packings": per,
                "ratio_out_in": (
                    agg["amc_cal_out_of_sample"][0] / agg["amc_cal"][0]
                    if agg["amc_cal"][0]
                    else None
                ),
                **(
                    {
                        "table_ratio_out_in": agg["amc_table_out_of_sample"][0]
                        / agg["amc_table"][0]
                        if agg["amc_table"][0]
                        else None
                    }
                    if table
                    else {}
                ),
                "parameters": full[nu],
                "packing_optima": [
                    None
                    if o is None
                    else {
                        "gamma": o["gamma_opt"],
                        "e_scale": o["e_scale_opt"],
                        "mpr": o["mpr_opt"],
                        "gamma_se": o.get("gamma_se"),
                        "e_scale_se": o.get("e_scale_se"),
                    }
                    for o in own
                ],
                # the reference itself: s.d. over packings of the stress at each phi, over the
                # mean reference range (how different the packings' ground truths are)
                "reference_spread": float(
                    np.nanmax(np.nanstd(ref, axis=0, ddof=1)) / np.nanmean(span)
                )
                if n_pk > 1
                else None,
                "mpr_active": rows[j].get("mpr_active"),
                "max_correction": rows[j].get("max_correction"),
            }
        )
    summary = {
        **_summary(per_nu, "amc_cal_out_of_sample", ""),
        **(_summary(per_nu, "amc_table_out_of_sample", "table_") if table else {}),
    }
    # the parametrisation that transfers better: the lower out-of-sample NRMSE over every nu
    lines_out = summary["nrmse_out_of_sample_overall"]
    table_out = summary.get("table_nrmse_out_of_sample_overall")
    chosen = (
        "table"
        if table_out is not None and (lines_out is None or table_out < lines_out)
        else "lines"
    )
    return {
        "method": "leave-one-packing-out",
        "packings": [p["name"] for p in P],
        "per_nu": per_nu,
        "folds": folds,
        "summary": summary,
        "table": table,
        "parametrisation": chosen,
    }


def _summary(per_nu: list[dict], key: str, prefix: str) -> dict:
    """Of the out-of-sample column ``key`` (names ``prefix``-ed): does it beat standard MC and
    Hertz at every nu, its largest out/in ratio (``PREFIXratio_out_in`` of each row) and its
    overall NRMSE over nu and packings."""
    vals = [r["nrmse"].get(key) for r in per_nu]
    return {
        f"{prefix}beats_mc_everywhere": all(
            v is not None and v < r["nrmse"]["mc"] for v, r in zip(vals, per_nu)
        ),
        f"{prefix}beats_hertz_everywhere": all(
            v is not None and v < r["nrmse"]["hertz"] for v, r in zip(vals, per_nu)
        ),
        f"{prefix}max_ratio_out_in": max(
            (r[f"{prefix}ratio_out_in"] for r in per_nu if r.get(f"{prefix}ratio_out_in")),
            default=None,
        ),
        f"{prefix}nrmse_out_of_sample_overall": ensemble_nrmse([v for v in vals if v is not None])
        if any(v is not None for v in vals)
        else None,
    }
