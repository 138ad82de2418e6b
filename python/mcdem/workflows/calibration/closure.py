"""The calibration of the patch closure (``mcdem calibrate --closure sphere_patch``).

The patch-averaged finite-sphere closure (``MultiContact(kernel="sphere_patch")``, no MPR
switch) is calibrated where the ground truth is known and checked where it is not:

* **Fit: the lattice FEM** (:func:`mcdem.reference.lattice.fit_closure`). gamma and E_fit/E
  per nu, least squares on the relative force error against the stored linear-elastic FEM of
  the simple-cubic and body-centred-cubic lattices under isotropic compression and the
  simple-cubic lattice under uniaxial compression (28 points per nu to phi 0.935), with 95 %
  bootstrap intervals over the points. The engine's ``mc_patch`` equals the closure on these
  lattices to 1e-4 (``tests/workflows/test_lattice_dem.py``), so the fit is the engine's.
* **Check: the compression ensemble, out of sample.** The packings of the spec (default the
  measured hydrogel514 and the five generated ones) never enter the fit: per nu of the spec
  (default the six of the advanced calibration, 0.3 ... 0.5)
  the calibrated closure (gamma and E_fit interpolated in nu from the lattice table) is run
  with the spec's DEM protocol and replicas against the spec's nonlocal reference (the same
  evaluations, caches and NRMSE as ``mcdem calibrate``: :mod:`.evaluator`), and its error per
  packing and over the ensemble (RMS, bootstrap s.e. over packings) is set beside the
  out-of-sample error of the stored advanced calibration on the same packings (leave one
  packing out, in the parametrisation it stores: ``amc_table_out_of_sample`` of
  ``mcdem/data/calibration.json``). The common E scale that the
  packings alone would ask for (closed form, :func:`.surface.ensemble_scaled`) is reported,
  not used: the nonlocal reference is itself a model (its point kernel is 3-17 % high on the
  lattice in this range, docs/dense.rst), the lattice FEM is not.

The result (``OUT/calibration_patch.json``, schema
:data:`mcdem.engine.calibration.PATCH_SCHEMA`) records the closure, the action (``none``: no
switch), the mode, the table, both halves and the provenance; ``--store`` makes it the
package's calibration (:func:`mcdem.calibrated`).
"""

from __future__ import annotations

import sys
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from ...analysis.stats import bootstrap_rms
from ...engine.calibration import (
    DATA_PATH,
    PATCH_SCHEMA,
    interpolate_table,
    load_calibration,
)
from ...errors import InputError
from ...io.files import source_commit, to_jsonable, write_json
from ...reference.lattice import SMALL_STRAIN_TABLES, fit_closure
from ..cluster import close_client, make_client
from .evaluator import Evaluator, dem_params, ref_params
from .spec import CalibrationSpec, dem_dt, load_packing
from .surface import curve_nrmse, ensemble_scaled
from .tasks import code_hash, code_kind, hash_sources

__all__ = [
    "LATTICE_CASES",
    "LATTICE_POISSON",
    "lattice_fit",
    "run_closure_calibration",
    "format_closure",
]

#: the Poisson ratios of the stored lattice FEM tables (0.4999: the incompressible limit)
LATTICE_POISSON = (0.3, 0.4, 0.45, 0.49, 0.4999)
#: the lattice references of the fit: (lattice, loading)
LATTICE_CASES = (("sc", "isotropic"), ("bcc", "isotropic"), ("sc", "uniaxial"))


def lattice_fit(
    closure: str = "sphere_patch", poisson=LATTICE_POISSON, n_boot: int = 1000
) -> list[dict]:
    """The lattice half: per nu the fit of :func:`~mcdem.reference.lattice.fit_closure`
    (gamma, e_scale, their 95 % intervals, the RMS at the fit and at gamma = 1, E as given)."""
    return [
        {"poisson": float(nu), **fit_closure(closure, nu, cases=LATTICE_CASES, n_boot=n_boot)}
        for nu in poisson
    ]


def _stored_advanced() -> dict:
    """``{nu: out-of-sample NRMSE}`` of the stored advanced calibration in the
    parametrisation it stores (``amc_table_out_of_sample`` for the per-nu table,
    ``amc_cal_out_of_sample`` for the lines; empty if it has no leave-one-packing-out
    validation)."""
    try:
        d = load_calibration()
    except InputError:
        return {}
    v = d.get("validation") or {}
    key = "amc_table" if d.get("parametrisation") == "table" else "amc_cal"
    return {
        float(r["poisson"]): r["nrmse"].get(f"{key}_out_of_sample") for r in v.get("per_nu", [])
    }


def run_closure_calibration(
    spec: CalibrationSpec,
    out: str | Path,
    closure: str = "sphere_patch",
    n_boot: int = 1000,
    scheduler: str | None = None,
    n_workers: int = 2,
    progress: bool = True,
    recompute_stale: bool = False,
) -> dict:
    """Run (or resume: every evaluation is cached under ``OUT/cache``) the calibration of the
    patch closure (module docstring); writes ``OUT/calibration_patch.json`` and returns its
    content."""
    if closure != "sphere_patch":
        raise InputError(f"closure calibration: unknown closure {closure!r} (known: sphere_patch)")
    t0 = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    lattice = lattice_fit(closure, n_boot=n_boot)
    table = [{k: r[k] for k in ("poisson", "gamma", "e_scale")} for r in lattice]
    packings = [load_packing(spec, name, out / "packings") for name in spec.packings]
    nus = [float(v) for v in spec.poisson]
    params = {nu: interpolate_table(table, nu, ("gamma", "e_scale")) for nu in nus}
    bar = None
    if progress:
        from tqdm.auto import tqdm

        total = len(nus) * len(packings) * (1 + spec.replicas)
        bar = tqdm(total=total, unit="eval", desc="closure check", dynamic_ncols=True)
    client, cluster = make_client(scheduler, n_workers)
    try:
        ev = Evaluator(out / "cache", packings, client, bar, recompute_stale)
        futs = {}
        for nu in nus:
            for p in packings:
                dt = dem_dt(spec, p["radii"], nu)
                futs[(nu, p["sha"])] = (
                    ev.submit(ref_params(spec, nu, p["sha"], p["heights"])),
                    ev.submit(
                        dem_params(
                            spec,
                            nu,
                            p["sha"],
                            p["heights"],
                            dt,
                            "mc_patch",
                            gamma=params[nu]["gamma"],
                            e_scale=params[nu]["e_scale"],
                        ),
                        p["phi"].tolist(),
                    ),
                )
        results = {k: (r.result(), d.result()) for k, (r, d) in futs.items()}
    finally:
        if bar is not None:
            bar.close()
        close_client(client, cluster)
    stored = _stored_advanced()
    rng = np.random.default_rng(0)
    check = []
    for nu in nus:
        refs, curves, rows = [], [], []
        for p in packings:
            ref, dem = results[(nu, p["sha"])]
            err, n = curve_nrmse(dem["stress"], ref["stress"])
            refs.append(ref["stress"])
            curves.append(dem["stress"])
            rows.append(
                {
                    "packing": p["name"],
                    "nrmse": err,
                    "points": n,
                    "reference_lost": ref["lost"],
                    "failures": dem.get("failures", int(bool(dem.get("failure")))),
                    "max_correction": dem.get("max_correction"),
                    "phi": p["phi"].tolist(),
                    "reference": ref["stress"],
                    "stress": dem["stress"],
                    "stress_sem": dem.get("stress_sem"),
                    "reference_cpu_s": ref.get("cpu_time_s"),
                    "dem_cpu_s": dem.get("cpu_time_s"),
                }
            )
        rms, se = bootstrap_rms([r["nrmse"] for r in rows], rng)
        s_pk, e_pk, _ = ensemble_scaled(curves, refs)
        check.append(
            {
                "poisson": nu,
                **params[nu],
                "nrmse": rms,
                "nrmse_se": se,
                "advanced_out_of_sample": stored.get(nu),
                "e_scale_packings": s_pk,
                "nrmse_at_e_scale_packings": e_pk,
                "per_packing": rows,
            }
        )
    result = {
        "schema": PATCH_SCHEMA,
        "description": "The patch-averaged finite-sphere multi-contact closure "
        "(MultiContact(kernel='sphere_patch'), no switch): gamma(nu) and E_fit(nu)/E fitted to "
        "the lattice FEM references; checked out of sample on the compression ensemble "
        "against the nonlocal reference.",
        "closure": closure,
        "action": "none",
        "mode": spec.mode,
        "parametrisation": "table",
        "table": table,
        "lattice": {
            "cases": [list(c) for c in LATTICE_CASES],
            "per_nu": lattice,
            "tables": {
                f"{lat}_{load}": {
                    "file": Path(SMALL_STRAIN_TABLES[(lat, load)]).name,
                    "sha": hash_sources([SMALL_STRAIN_TABLES[(lat, load)]]),
                }
                for lat, load in LATTICE_CASES
            },
        },
        "packings": {
            "method": "out of sample (the packings never enter the fit)",
            "kernel": spec.kernel,
            "per_nu": check,
        },
        "provenance": {
            "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "git_commit": source_commit(),
            "command": " ".join(sys.argv),
            "packings": [
                {"name": p["name"], "sha": p["sha"], "n_particles": int(p["radii"].size)}
                for p in packings
            ],
            "advanced_calibration": str(DATA_PATH.name),
            "wall_time_s": time.perf_counter() - t0,
            "evaluations_computed": ev.computed,
            "evaluations_cached": ev.cached,
            "evaluations_stale": ev.stale,
            "code": {
                k: code_hash(k)
                for k in ("dem", code_kind({"kind": "reference", "kernel": spec.kernel}))
            },
            "scheduler": scheduler or f"LocalCluster({n_workers}x1)",
        },
        "spec": asdict(spec),
    }
    result = to_jsonable(result)
    write_json(out / "calibration_patch.json", result)
    return result


def format_closure(result: dict) -> str:
    """The two halves as text tables (the command's output)."""
    nan = float("nan")
    lines = [
        "lattice FEM fit (sc + bcc isotropic, sc uniaxial; 95 % bootstrap intervals)",
        f"{'nu':>7} {'gamma':>22} {'E_fit/E':>22} {'RMS fit':>8} {'RMS g=1':>8}",
    ]
    for r in result["lattice"]["per_nu"]:
        g, e = r["gamma_ci"], r["e_scale_ci"]
        lines.append(
            f"{r['poisson']:7.4g} {r['gamma']:7.3f} [{g[0]:.3f}, {g[1]:.3f}] "
            f"{r['e_scale']:7.3f} [{e[0]:.3f}, {e[1]:.3f}] {100 * r['rms']:7.2f}% "
            f"{100 * r['rms_at_1']:7.2f}%"
        )
    lines += [
        "",
        f"compression ensemble, out of sample (reference kernel {result['packings']['kernel']})",
        f"{'nu':>7} {'NRMSE':>14} {'advanced oos':>12} {'E the packings ask':>19}",
    ]
    for r in result["packings"]["per_nu"]:
        se, adv = (nan if v is None else v for v in (r["nrmse_se"], r["advanced_out_of_sample"]))
        lines.append(
            f"{r['poisson']:7.4g} {r['nrmse']:7.4f} +- {se:.4f} {adv:12.4f} "
            f"{r['e_scale_packings']:19.3f}"
        )
    return "\n".join(lines)
