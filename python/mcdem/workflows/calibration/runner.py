"""Running a calibration: the cluster, the evaluations of every nu, the linear fits in nu
and the result file."""

from __future__ import annotations

import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict
from pathlib import Path

import numpy as np

from ...analysis.stats import linear_fit
from ...engine.calibration import SCHEMA
from ...errors import InputError
from ...io.files import source_commit, to_jsonable, write_json
from ..cluster import close_client, make_client
from .evaluator import Evaluator, dem_params, ref_params
from .fit import calibrate_nu
from .report import make_plots
from .spec import CalibrationSpec, dem_dt, load_packing
from .tasks import code_hash, code_kind
from .validate import validate

__all__ = ["run_calibration"]


def run_calibration(
    spec: CalibrationSpec,
    out: str | Path,
    scheduler: str | None = None,
    n_workers: int = 2,
    progress: bool = True,
    plots: bool = True,
    recompute_stale: bool = False,
) -> dict:
    """Run (or resume) a calibration; writes ``OUT/calibration.json`` (+ PNGs) and returns
    its content."""
    t0 = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    kernel = spec.kernel
    packings = [load_packing(spec, name, out / "packings") for name in spec.packings]
    if len({p["sha"] for p in packings}) != len(packings):
        raise InputError(f"packings {spec.packings}: two of them are the same packing")
    nus = [float(v) for v in spec.poisson]
    ctx = {
        "packings": packings,
        "dt": {(p["sha"], nu): dem_dt(spec, p["radii"], nu) for p in packings for nu in nus},
    }
    n_grid = (
        len(spec.gamma_grid) * len(spec.mpr_grid) if spec.optimizer == "surface" else spec.max_evals
    )
    n_pk = len(packings)
    total = len(nus) * n_pk * (1 + (3 + n_grid + 2 + (2 if n_pk > 1 else 0)) * spec.replicas)
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=total, unit="eval", desc="calibrate", dynamic_ncols=True)
    client, cluster = make_client(scheduler, n_workers)
    try:
        ev = Evaluator(out / "cache", packings, client, bar, recompute_stale)
        refs = {
            nu: {
                p["sha"]: ev.submit(ref_params(spec, nu, p["sha"], p["heights"])) for p in packings
            }
            for nu in nus
        }
        base_futs = {}
        for nu in nus:

            def submit(model, nu=nu, **kw):
                # the reference phi grid (same definition) is known up front
                return [
                    ev.submit(
                        dem_params(
                            spec, nu, p["sha"], p["heights"], ctx["dt"][(p["sha"], nu)], model, **kw
                        ),
                        p["phi"].tolist(),
                    )
                    for p in packings
                ]

            base_futs[nu] = {
                "hertz": submit("hertz"),
                "mc": submit("mc", gamma=spec.gamma0),
                "amc": submit("amc", gamma=spec.gamma0, mpr=spec.mpr0),
            }
        with ThreadPoolExecutor(max_workers=len(nus)) as pool:
            fitted = list(
                pool.map(lambda nu: calibrate_nu(spec, nu, ev, ctx, refs[nu], base_futs[nu]), nus)
            )
        rows = [r for r, _ in fitted]
        ref_res = {(nu, sha): f.result() for nu in nus for sha, f in refs[nu].items()}
        fits = {}
        if len(nus) >= 2:
            # with replicas or several packings the lines go through the response-surface
            # optima (the estimator the bootstrap errors belong to); the per-nu winner of the
            # verification runs (lowest NRMSE among optimum / best grid point / default) can
            # jump between nearly equal candidates by noise and is what the table's
            # calibrated curve shows
            ens = (spec.replicas > 1 or n_pk > 1) and all(
                r.get("gamma_opt") is not None for r in rows
            )
            gk, ek = ("gamma_opt", "e_scale_opt") if ens else ("gamma", "e_scale")
            fits = {
                "gamma_fit": linear_fit(
                    nus, [r[gk] for r in rows], [r.get("gamma_se") for r in rows] if ens else None
                ),
                "E_fit": linear_fit(
                    nus, [r[ek] for r in rows], [r.get("e_scale_se") for r in rows] if ens else None
                ),
                "fit_of": "parameters_opt" if ens else "parameters",
                "mpr_fit": linear_fit(nus, [r["mpr"] for r in rows]),
            }
        validation = None
        if n_pk > 1 and fits and spec.optimizer == "surface":
            validation = validate(spec, ctx, rows, [w for _, w in fitted], fits, ev, nus)
    finally:
        if bar is not None:
            bar.close()
        close_client(client, cluster)
    wall = time.perf_counter() - t0
    ref_wall = sum(r.get("wall_time_s", 0.0) for r in ref_res.values())
    result = {
        "schema": SCHEMA,
        "description": "MC-DEM (advanced, MPR switch) parameters fitted per Poisson ratio to the "
        "nonlocal quasi-static reference; E_fit is E_eff/E (e_scale) vs nu.",
        "provenance": {
            "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "git_commit": source_commit(),
            "command": " ".join(sys.argv),
            "packing": spec.packings[0],
            "packing_sha": packings[0]["sha"],
            "n_particles": int(packings[0]["radii"].size),
            "packings": [
                {
                    "name": p["name"],
                    "sha": p["sha"],
                    "n_particles": int(p["radii"].size),
                    "phi0": float(p["phi"][0]),
                }
                for p in packings
            ],
            "wall_time_s": wall,
            "evaluations_computed": ev.computed,
            "evaluations_cached": ev.cached,
            "evaluations_stale": ev.stale,
            "code": {
                k: code_hash(k) for k in ("dem", code_kind({"kind": "reference", "kernel": kernel}))
            },
            "reference_cpu_s": ref_wall,
            "dt": {str(nu): ctx["dt"][(packings[0]["sha"], nu)] for nu in nus},
            "scheduler": scheduler or f"LocalCluster({n_workers}x1)",
        },
        "spec": asdict(spec),
        "mode": spec.mode,
        "kernel": kernel,
        "per_nu": rows,
        **fits,
        **({"validation": validation} if validation is not None else {}),
        # what calibrated_parameters evaluates: the per-nu table where it transfers better
        # to held-out packings than the lines (validate), else the lines
        **(
            {"parametrisation": "table", "table": validation["table"]}
            if validation is not None and validation.get("parametrisation") == "table"
            else {"parametrisation": "lines"}
        ),
        "nrmse": dict(rows[int(np.argmax(nus))]["nrmse"]),
        "nrmse_nu": max(nus),
    }
    result = to_jsonable(result)
    write_json(out / "calibration.json", result)
    if plots:
        make_plots(result, out)
    return result
