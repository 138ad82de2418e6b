"""Running the atlas: the plan (every setting of every knob, the default's repeats, the
stability cells), one cached task each on dask, then the points, the Pareto front, the
stability rows, ``tradeoff.json`` and the figures."""

from __future__ import annotations

import os
import sys
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from ...engine.timestep import contact_time
from ...errors import InputError
from ...io.files import source_commit, stable_hash, to_jsonable, write_json
from ...scenes.packing import cached_arrays
from ..calibration import Evaluator, dem_dt, load_packing
from ..cluster import close_client, make_client
from . import evaluation as ev_
from .knobs import KNOBS, SCENES, apply, default_settings, knob_names, knob_values
from .report import recommend, stability_limits
from .spec import COMPRESS_DEFAULTS, TradeoffSpec, default_dt_over_tc
from .stability import MODELS, UncaughtNonFinite, make_packing, stability_task
from .tasks import code_of, dem_task_quiet, fem_task, sphere_task

__all__ = ["run_tradeoff", "SCHEMA", "COST_MEASURE"]

SCHEMA = "mcdem.tradeoff/1"

COST_MEASURE = (
    "CPU time (time.process_time) of the measured part only — the DEM run "
    "(scene set-up and protocol), the FEM solve, the nonlocal solve — in a "
    "single-threaded worker (OMP_NUM_THREADS=1), relative to the default setting "
    "of the same scene measured in the same campaign (DEM scenes: the mean of the "
    "default's repeats; single-sphere runs and short FEM solves: the median of "
    "repeated identical runs). A cached result keeps the cost it was measured with."
)


def _selected_knobs(spec: TradeoffSpec):
    if spec.knobs is None:
        return list(KNOBS)
    names = knob_names()
    bad = [k for k in spec.knobs if k not in names]
    if bad:
        raise InputError(f"unknown knob(s) {', '.join(bad)} (known: {', '.join(names)})")
    unknown_values = [k for k in spec.values if k not in names]
    if unknown_values:
        raise InputError(f"values given for unknown knob(s) {', '.join(unknown_values)}")
    return [k for k in KNOBS if k.name in spec.knobs]


def plan(spec: TradeoffSpec) -> dict:
    """What an atlas run evaluates: ``entries`` (one per knob value: scene, knob, value,
    setting, its id, default flag), the ``settings`` to evaluate per scene (id -> setting)
    and the ``stability`` cells."""
    defaults = default_settings(spec)
    entries = []
    for k in _selected_knobs(spec):
        for v in knob_values(k, spec, defaults):
            s = apply(k, defaults[k.scene], v)
            entries.append(
                {
                    "scene": k.scene,
                    "knob": k.name,
                    "label": k.label,
                    "value": v,
                    "setting": s,
                    "id": stable_hash({"scene": k.scene, **s}),
                    "default": s == defaults[k.scene],
                }
            )
    scenes = list(dict.fromkeys(e["scene"] for e in entries))
    settings = {sc: {stable_hash({"scene": sc, **defaults[sc]}): defaults[sc]} for sc in scenes}
    for e in entries:
        settings[e["scene"]].setdefault(e["id"], e["setting"])
    cells = [
        (m, nu, r)
        for m in spec.stability_models
        for nu in spec.stability_poisson
        for r in spec.stability_dt
    ]
    bad = [m for m in spec.stability_models if m not in MODELS]
    if bad:
        raise InputError(f"unknown stability model(s) {bad} (known: {', '.join(MODELS)})")
    return {"defaults": defaults, "entries": entries, "settings": settings, "stability": cells}


def run_tradeoff(
    spec: TradeoffSpec,
    out: str | Path,
    scheduler: str | None = None,
    n_workers: int = 2,
    progress: bool = True,
    plots: bool = True,
    recompute_stale: bool = False,
    stability: bool = True,
) -> dict:
    """Run (or resume) the atlas of ``spec`` in ``out``; writes ``OUT/tradeoff.json``,
    ``tradeoff.png`` and ``stability.png`` and returns the JSON's content. Finished
    evaluations are cached in ``OUT/cache`` (one JSON each, named by the stable hash of its
    parameters): a second call computes nothing, an interrupted one resumes. The result's
    ``bugs`` lists non-finite states that escaped the engine's guard (never hidden)."""
    t0 = time.perf_counter()
    load0 = os.getloadavg()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    calspec = spec.calibration_spec()
    pk = load_packing(calspec, spec.packing, out / "packings")
    ctx = {
        "calspec": calspec,
        "packing": pk,
        "dt": dem_dt(calspec, pk["radii"], spec.poisson),
        "tc": contact_time(float(np.min(pk["radii"])), spec.material()),
    }
    P = plan(spec)
    stab_pk = None
    if stability and P["stability"]:
        z = cached_arrays(
            out / "packings" / f"periodic_{spec.stability_n}_{spec.stability_phi0:g}_"
            f"{spec.stability_seed}.npz",
            lambda: make_packing(spec.stability_n, spec.stability_phi0, spec.stability_seed),
        )
        stab_pk = {
            "name": "periodic",
            "positions": z["positions"],
            "radii": z["radii"],
            "length": float(z["length"]),
        }
        stab_pk["sha"] = stable_hash(
            {
                "periodic": [spec.stability_n, spec.stability_phi0, spec.stability_seed],
                "x": np.round(z["positions"], 12).tolist(),
            }
        )
    packings = [pk] + ([stab_pk] if stab_pk is not None else [])

    # ---- every evaluation, long ones first (dask runs them in submission order); the
    # default's repeats spread over the campaign, so that they sample its load drift --------
    evals = []  # (scene, setting id, repeat, params, extra args)
    repeats = []
    scenes = P["settings"]
    needs_ref = "compression" in scenes or "nonlocal" in scenes
    kernels = ["sphere"] if needs_ref else []
    if "nonlocal" in scenes:
        kernels += [s["kernel"] for s in scenes["nonlocal"].values() if s["kernel"] != "sphere"]
    for k in dict.fromkeys(kernels):
        evals.append(("nonlocal", k, 0, ev_.nonlocal_params(spec, ctx, k), ()))
    phi_grid = (list(pk["phi"]),)
    if "compression" in scenes:
        d_id = next(iter(scenes["compression"]))
        items = sorted(scenes["compression"].items(), key=lambda kv: kv[1]["mode"] != "implicit")
        for sid, s in items:
            evals.append(("compression", sid, 0, ev_.compression_params(spec, ctx, s), phi_grid))
        for r in range(1, spec.repeats):
            repeats.append(
                (
                    "compression",
                    d_id,
                    r,
                    ev_.compression_params(spec, ctx, scenes["compression"][d_id], repeat=r),
                    phi_grid,
                )
            )
    if "fem" in scenes:
        levels = {int(s["level"]) for s in scenes["fem"].values()} | {spec.fem_finest}
        for lv in sorted(levels, reverse=True):
            evals.append(("fem", lv, 0, ev_.fem_params(spec, lv), ()))
    if stab_pk is not None:
        for cell in P["stability"]:
            evals.append(
                ("stability", cell, 0, ev_.stability_params(spec, stab_pk["sha"], *cell), ())
            )
    if "single_sphere" in scenes:
        d_id = next(iter(scenes["single_sphere"]))
        for sid, s in scenes["single_sphere"].items():
            evals.append(("single_sphere", sid, 0, ev_.sphere_params(spec, s), ()))
        for r in range(1, spec.repeats):
            repeats.append(
                (
                    "single_sphere",
                    d_id,
                    r,
                    ev_.sphere_params(spec, scenes["single_sphere"][d_id], repeat=r),
                    (),
                )
            )
    for i, e in enumerate(repeats):  # repeat r of R at r/R of the way
        at = int(round(len(evals) * e[2] / spec.repeats)) + i
        evals.insert(min(at, len(evals)), e)

    tasks = {
        "dem": dem_task_quiet,
        "sphere": sphere_task,
        "fem": fem_task,
        "stability": stability_task,
    }
    probe = Evaluator(
        out / "cache", packings, None, None, recompute_stale, tasks=tasks, code_of=code_of
    )
    total = sum(len(probe.expand(p)) for *_, p, _a in evals)
    todo = sum(probe.pending(p) for *_, p, _a in evals)
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=total, unit="eval", desc="tradeoff", dynamic_ncols=True)
    client = cluster = None
    if todo:  # a run with everything cached starts no cluster
        client, cluster = make_client(scheduler, n_workers)
    results, errors, bugs = {}, [], []
    try:
        ev = Evaluator(
            out / "cache", packings, client, bar, recompute_stale, tasks=tasks, code_of=code_of
        )
        futs = [(sc, key, rep, p, ev.submit(p, *a)) for sc, key, rep, p, a in evals]
        for sc, key, rep, _, f in futs:
            try:
                results[(sc, key, rep)] = f.result()
            except UncaughtNonFinite as exc:
                bugs.append({"scene": sc, "cell": key, "message": str(exc)})
            except Exception as exc:  # noqa: BLE001 - reported, not cached; a rerun retries
                errors.append(
                    {
                        "scene": sc,
                        "key": str(key),
                        "repeat": rep,
                        "message": f"{type(exc).__name__}: {exc}",
                    }
                )
    finally:
        if bar is not None:
            bar.close()
        close_client(client, cluster)
    result = _assemble(spec, ctx, P, results, errors, bugs)
    result["provenance"] = {
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "git_commit": source_commit(),
        "command": " ".join(sys.argv),
        "wall_time_s": time.perf_counter() - t0,
        "evaluations": total,
        "evaluations_computed": ev.computed,
        "evaluations_cached": ev.cached,
        "evaluations_stale": ev.stale,
        "task_cpu_s": _task_cpu(results),
        "load_average_start": list(load0),
        "load_average_end": list(os.getloadavg()),
        "cpu_count": os.cpu_count(),
        "scheduler": scheduler or f"LocalCluster({n_workers}x1)",
        "packing": {"name": pk["name"], "sha": pk["sha"], "n_particles": int(pk["radii"].size)},
    }
    result = to_jsonable(result)
    if plots:
        from .plot import make_plots

        result["figures"] = [p.name for p in make_plots(result, out)]
    write_json(out / "tradeoff.json", result)
    return result


def _task_cpu(results: dict) -> float:
    """The CPU time the atlas's tasks measured, summed (cached ones included): divided by the
    cores, an estimate of the wall time on an idle machine."""
    tot = 0.0
    for r in results.values():
        c = r.get("cpu_time_s")
        if c is not None and np.isfinite(c):
            tot += float(c) * (
                len(r.get("cpu_times_s") or [1]) if r.get("kind") in ("sphere", "fem") else 1
            )
    return tot


def _outcome(scene, r, results, spec, ref_sphere):
    if scene == "compression":
        return ev_.compression_outcome(r, ref_sphere["stress"])
    if scene == "single_sphere":
        return ev_.sphere_outcome(r)
    if scene == "fem":
        return ev_.fem_outcome(r, results[("fem", spec.fem_finest, 0)])
    return ev_.nonlocal_outcome(r, ref_sphere)


def _assemble(spec, ctx, P, results, errors, bugs) -> dict:
    refs = ev_.references(spec, ctx)
    ref_sphere = results.get(("nonlocal", "sphere", 0))
    defaults = P["defaults"]
    scenes_out, base = {}, {}
    for sc, settings in P["settings"].items():
        d_id = next(iter(settings))
        if sc in ("compression", "single_sphere"):
            reps = [results.get((sc, d_id, r)) for r in range(spec.repeats)]
            costs = [
                _outcome(sc, r, results, spec, ref_sphere)["cpu_s"] for r in reps if r is not None
            ]
        elif sc == "fem":
            r = results.get(("fem", int(defaults["fem"]["level"]), 0))
            costs = [r["cpu_time_s"]] if r else []
        else:
            costs = (
                [ref_sphere["cpu_time_s"]] if ref_sphere and ref_sphere.get("cpu_time_s") else []
            )
        costs = [float(c) for c in costs if c is not None and np.isfinite(c)]
        base[sc] = float(np.mean(costs)) if costs else float("nan")
        noise = {
            "repeats": len(costs),
            "cost_s": costs,
            "cost_ratios": [c / base[sc] for c in costs],
            "rel_sd": float(np.std(costs, ddof=1) / base[sc]) if len(costs) > 1 else None,
        }
        scenes_out[sc] = {
            **SCENES[sc],
            "reference": refs[sc],
            "default": defaults[sc],
            "default_cost_s": base[sc],
            "cost_noise": noise,
        }
        if sc == "compression" and ref_sphere is not None:
            errs = [ev_.compression_outcome(r, ref_sphere["stress"])["error"] for r in reps if r]
            errs = [e for e in errs if e is not None]
            scenes_out[sc]["error_noise"] = {
                "repeats": len(errs),
                "errors": errs,
                "sd": float(np.std(errs, ddof=1)) if len(errs) > 1 else None,
                "note": f"NRMSE of independent {spec.replicas}-replica ensembles of the default "
                "(perturbed starts): differences between settings below ~2 sd are noise",
            }
    key_of = {
        "compression": lambda e: e["id"],
        "single_sphere": lambda e: e["id"],
        "fem": lambda e: int(e["setting"]["level"]),
        "nonlocal": lambda e: e["setting"]["kernel"],
    }
    points, failed = [], []
    for e in P["entries"]:
        sc = e["scene"]
        r = results.get((sc, key_of[sc](e), 0))
        if r is None or (sc in ("compression", "nonlocal") and ref_sphere is None):
            failed.append(
                {
                    "scene": sc,
                    "knob": e["knob"],
                    "value": e["value"],
                    "stop_kind": "error",
                    "message": "the evaluation or its reference raised (see errors)",
                }
            )
            continue
        if sc == "fem" and e["setting"]["level"] == spec.fem_finest:
            continue  # the reference itself
        o = _outcome(sc, r, results, spec, ref_sphere)
        if o["failure"] is not None or o["error"] is None:
            fl = o["failure"] or {}
            failed.append(
                {
                    "scene": sc,
                    "knob": e["knob"],
                    "value": e["value"],
                    "stop_kind": fl.get("kind", "unknown"),
                    "message": fl.get("message"),
                    "phi_reached": fl.get("phi"),
                }
            )
            continue
        points.append(
            {
                "knob": e["knob"],
                "value": e["value"],
                "cost_ratio": float(o["cpu_s"]) / base[sc],
                "error": float(o["error"]),
                "reference": refs[sc],
                "scene": sc,
                "label": e["label"],
                "default": bool(e["default"]),
                "setting": e["id"],
                "cost_s": o["cpu_s"],
                "error_se": o["error_se"],
            }
        )
    floor = [
        p["error_se"]
        for p in points
        if p["scene"] == "compression" and p["default"] and p["error_se"] is not None
    ]
    if "compression" in scenes_out:
        scenes_out["compression"]["error_floor"] = floor[0] if floor else None
    stability = []
    for cell in P["stability"]:
        r = results.get(("stability", cell, 0))
        if r is None:
            continue
        m, nu, ratio = cell
        stability.append(
            {
                "model": m,
                "nu": nu,
                "dt_over_tc": ratio,
                "phi_reached": r["phi_reached"],
                "stop_kind": r["stop_kind"],
                "max_mc_ratio": r["max_mc_ratio"],
                "steps": r["steps"],
                "message": r["message"],
            }
        )
    return {
        "schema": SCHEMA,
        "size": spec.size,
        "cost_measure": COST_MEASURE,
        "points": points,
        "pareto": ev_.pareto_front(points),
        "stability": stability,
        "recommended": recommend(points),
        "stability_limits": stability_limits(stability),
        "failed": failed,
        "errors": errors,
        "bugs": bugs,
        "scenes": scenes_out,
        "knobs": [
            {
                "name": k.name,
                "scene": k.scene,
                "label": k.label,
                "doc": k.doc,
                "exhaustive": k.exhaustive,
            }
            for k in _selected_knobs(spec)
        ],
        "stability_setup": {
            "models": {m: MODELS[m][1] for m in spec.stability_models},
            "n": spec.stability_n,
            "seed": spec.stability_seed,
            "phi0": spec.stability_phi0,
            "phi_target": spec.stability_phi1,
            "dphi": 0.01,
            "relax_tc": 2.0,
            "t_c": "mcdem.engine.timestep.contact_time(0.5, Material(1, nu, 1)): two equal "
            "spheres of diameter 1 at 1 % overlap",
            "amc": "gamma 1, MPR 0.1 (mcdem compress --model amc defaults)",
        },
        "default_dt_over_tc": default_dt_over_tc(),
        "compress_defaults": dict(COMPRESS_DEFAULTS),
        "spec": asdict(spec),
    }
