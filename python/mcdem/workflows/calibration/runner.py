"""Running a calibration: the cluster, the evaluations of every nu, the linear fits in nu
and the result file."""

from __future__ import annotations

import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict
from pathlib import Path

import numpy as np

from ...analysis.stats import linear_fit
from ...engine.calibration import SCHEMA
from ...io.files import to_jsonable, write_json
from ..cluster import make_client
from .evaluator import Evaluator, dem_params, ref_params
from .fit import calibrate_nu
from .report import make_plots
from .spec import CalibrationSpec, dem_dt, load_packing
from .tasks import code_hash, code_kind

__all__ = ["run_calibration"]


def _git_commit() -> str | None:
    try:
        return subprocess.run(["git", "rev-parse", "HEAD"], cwd=Path(__file__).parent,
                              capture_output=True, text=True, timeout=5).stdout.strip() or None
    except Exception:  # noqa: BLE001
        return None


def run_calibration(spec: CalibrationSpec, out: str | Path, scheduler: str | None = None,
                    n_workers: int = 2, progress: bool = True, plots: bool = True,
                    recompute_stale: bool = False) -> dict:
    """Run (or resume) a calibration; writes ``OUT/calibration.json`` (+ PNGs) and returns
    its content."""
    t0 = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    kernel = spec.kernel
    pk = load_packing(spec)
    nus = [float(v) for v in spec.poisson]
    ctx = {"heights": pk["heights"], "sha": pk["sha"], "phi": pk["phi"],
           "dt": {nu: dem_dt(spec, pk["radii"], nu) for nu in nus}}
    n_grid = len(spec.gamma_grid) * len(spec.mpr_grid) if spec.optimizer == "surface" else spec.max_evals
    total = len(nus) * (1 + (3 + n_grid + 2) * spec.replicas)
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=total, unit="eval", desc="calibrate", dynamic_ncols=True)
    client, cluster = make_client(scheduler, n_workers)
    try:
        ev = Evaluator(out / "cache", pk, client, bar, recompute_stale)
        refs = {nu: ev.submit(ref_params(spec, nu, pk["sha"], pk["heights"])) for nu in nus}
        phi = pk["phi"].tolist()  # the reference phi grid (same definition), known up front
        base_futs = {}
        for nu in nus:
            dp = lambda model, **kw: dem_params(spec, nu, pk["sha"], pk["heights"],  # noqa: E731
                                                 ctx["dt"][nu], model, **kw)
            base_futs[nu] = {"hertz": ev.submit(dp("hertz"), phi),
                             "mc": ev.submit(dp("mc", gamma=spec.gamma0), phi),
                             "amc": ev.submit(dp("amc", gamma=spec.gamma0, mpr=spec.mpr0), phi)}
        with ThreadPoolExecutor(max_workers=len(nus)) as pool:
            rows = list(pool.map(lambda nu: calibrate_nu(spec, nu, ev, ctx, refs[nu],
                                                          base_futs[nu]), nus))
        ref_res = {nu: refs[nu].result() for nu in nus}
    finally:
        if bar is not None:
            bar.close()
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
    fits = {}
    if len(nus) >= 2:
        # with replicas the lines go through the response-surface optima (the estimator the
        # bootstrap errors belong to); the per-nu winner of the verification runs (lowest
        # NRMSE among optimum / best grid point / default) can jump between nearly equal
        # candidates by noise and is what the table's calibrated curve shows
        ens = spec.replicas > 1 and all(r.get("gamma_opt") is not None for r in rows)
        gk, ek = ("gamma_opt", "e_scale_opt") if ens else ("gamma", "e_scale")
        fits = {"gamma_fit": linear_fit(nus, [r[gk] for r in rows],
                                        [r.get("gamma_se") for r in rows] if ens else None),
                "E_fit": linear_fit(nus, [r[ek] for r in rows],
                                    [r.get("e_scale_se") for r in rows] if ens else None),
                "fit_of": "parameters_opt" if ens else "parameters",
                "mpr_fit": linear_fit(nus, [r["mpr"] for r in rows])}
    wall = time.perf_counter() - t0
    ref_wall = sum(r.get("wall_time_s", 0.0) for r in ref_res.values())
    result = {
        "schema": SCHEMA,
        "description": "MC-DEM (advanced, MPR switch) parameters fitted per Poisson ratio to the "
                       "nonlocal quasi-static reference; E_fit is E_eff/E (e_scale) vs nu.",
        "provenance": {"created": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "git_commit": _git_commit(),
                       "command": " ".join(sys.argv), "packing": spec.packing,
                       "packing_sha": pk["sha"], "n_particles": int(pk["radii"].size),
                       "wall_time_s": wall, "evaluations_computed": ev.computed,
                       "evaluations_cached": ev.cached, "evaluations_stale": ev.stale,
                       "code": {k: code_hash(k) for k in ("dem", code_kind({"kind": "reference",
                                                                               "kernel": kernel}))},
                       "reference_cpu_s": ref_wall,
                       "dt": {str(k): v for k, v in ctx["dt"].items()},
                       "scheduler": scheduler or f"LocalCluster({n_workers}x1)"},
        "spec": asdict(spec),
        "mode": spec.mode,
        "kernel": kernel,
        "per_nu": rows,
        **fits,
        "nrmse": dict(rows[int(np.argmax(nus))]["nrmse"]),
        "nrmse_nu": max(nus),
    }
    result = to_jsonable(result)
    write_json(out / "calibration.json", result)
    if plots:
        make_plots(result, out)
    return result
