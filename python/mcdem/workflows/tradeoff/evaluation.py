"""From settings to task parameters, and from results to atlas points: cost ratio, error,
reference, the Pareto front.

Task parameters reuse the calibration's: a compression setting becomes
:func:`~mcdem.workflows.calibration.evaluator.dem_params` of the scene's
:class:`~mcdem.workflows.calibration.CalibrationSpec` (with the multi-contact options of
:data:`~mcdem.workflows.calibration.tasks.MC_OPTION_DEFAULTS` where they differ), a nonlocal
reference :func:`~mcdem.workflows.calibration.evaluator.ref_params`; the error of a
compression is the calibration's :func:`~mcdem.workflows.calibration.surface.curve_nrmse`.
"""

from __future__ import annotations

import math

import numpy as np

from ...engine.timestep import contact_time, hertz_dt
from ...scenes import hydrogel514
from ..calibration import MC_OPTION_DEFAULTS, curve_nrmse, dem_params, ref_params
from .spec import COMPRESS_DEFAULTS, TradeoffSpec, default_dt_over_tc
from .tasks import FIXED_POINT_TOLERANCE

__all__ = [
    "engine_model",
    "compression_params",
    "sphere_params",
    "fem_params",
    "nonlocal_params",
    "stability_params",
    "references",
    "compression_outcome",
    "sphere_outcome",
    "fem_outcome",
    "nonlocal_outcome",
    "pareto_front",
    "FEM_DISPLACEMENTS",
]

#: d/R of the FEM knob's solves
FEM_DISPLACEMENTS = (0.01, 0.05, 0.1)


def _is_default_dt(ratio: float) -> bool:
    return abs(ratio - default_dt_over_tc()) < 1e-12


def engine_model(setting: dict) -> tuple[str, float | None, float | None]:
    """``(model, gamma, mpr)`` of the engine for a setting: ``hertz``, ``mc`` or ``amc``
    (the calibrated model with ``action = "off"`` is standard MC with its gamma)."""
    m = setting["model"]
    if m == "hertz":
        return "hertz", None, None
    if m == "amc_cal":
        m = "mc" if setting["action"] == "off" else "amc"
    return m, float(setting["gamma"]), float(setting["mpr"]) if m == "amc" else None


def _mc_options(name: str, setting: dict) -> dict:
    """The multi-contact keys that differ from the defaults (absent at the defaults, so the
    keys of the default setting are the calibration's)."""
    out = {}
    if name == "hertz":
        return out
    for k, d in MC_OPTION_DEFAULTS.items():
        v = setting[k]
        if k == "action" and name != "amc":
            continue
        if k == "tolerance" and setting["mode"] != "implicit":
            continue
        if v != d:
            out[k] = v
    return out


def compression_params(spec: TradeoffSpec, ctx: dict, setting: dict, repeat: int = 0) -> dict:
    """The DEM evaluation of one compression setting (replicas fan out in the evaluator);
    ``repeat`` r > 0: a second ensemble of the same setting from other perturbed starts
    (replicas r R, ..., r R + R - 1): its cost gives the cost noise and its error the error
    noise of an R-replica mean (the compression is chaotic)."""
    name, gamma, mpr = engine_model(setting)
    pk = ctx["packing"]
    ratio = float(setting["dt_over_tc"])
    dt = ctx["dt"] if _is_default_dt(ratio) else ratio * ctx["tc"]
    p = dem_params(
        ctx["calspec"],
        spec.poisson,
        pk["sha"],
        pk["heights"],
        dt,
        name,
        gamma=gamma,
        mpr=mpr,
        e_scale=float(setting["e_scale"]),
    )
    p["speed"] = float(setting["speed"])
    if name != "hertz":
        p["mode"] = setting["mode"]
    p.update(_mc_options(name, setting))
    if repeat:
        p.update(
            replicas=int(spec.replicas),
            replica_offset=int(repeat) * int(spec.replicas),
            replica_jitter=float(ctx["calspec"].replica_jitter),
        )
    return p


def sphere_params(spec: TradeoffSpec, setting: dict, repeat: int = 0) -> dict:
    """The single-sphere evaluation of one setting: the spec's sphere, platens at the strain
    rate of the setting's piston speed on hydrogel514 (platen speed = speed R / H0);
    ``repeat`` > 0: an identical rerun (deterministic: only its cost differs)."""
    name, gamma, mpr = engine_model(setting)
    mat, R = spec.material(), spec.sphere_radius
    ratio = float(setting["dt_over_tc"])
    dt = hertz_dt(R, spec.density, mat) if _is_default_dt(ratio) else ratio * contact_time(R, mat)
    p = {
        "kind": "sphere",
        "model": name,
        "gamma": gamma,
        "mpr": mpr,
        "e_scale": float(setting["e_scale"]),
        "mode": setting["mode"] if name != "hertz" else None,
        "radius": R,
        "youngs_modulus": spec.youngs_modulus,
        "poisson": spec.poisson,
        "density": spec.density,
        "restitution": COMPRESS_DEFAULTS["restitution"],
        "x_end": spec.sphere_x,
        "dt": float(dt),
        "platen_speed": float(setting["speed"]) * R / hydrogel514.PISTON_START,
        "timing_repeats": spec.timing_repeats,
        **_mc_options(name, setting),
    }
    if repeat:
        p["repeat"] = int(repeat)
    return p


def fem_params(spec: TradeoffSpec, level: int) -> dict:
    return {
        "kind": "fem",
        "mode": "simple",
        "poisson": spec.poisson,
        "displacements": list(FEM_DISPLACEMENTS),
        "refinement": int(level),
        "timing_repeats": spec.timing_repeats,
    }


def nonlocal_params(spec: TradeoffSpec, ctx: dict, kernel: str) -> dict:
    pk = ctx["packing"]
    p = ref_params(ctx["calspec"], spec.poisson, pk["sha"], pk["heights"])
    p["kernel"] = kernel
    return p


def stability_params(spec: TradeoffSpec, sha: str, model: str, nu: float, ratio: float) -> dict:
    return {
        "kind": "stability",
        "packing": sha,
        "model": model,
        "poisson": float(nu),
        "dt_over_tc": float(ratio),
        "n": spec.stability_n,
        "seed": spec.stability_seed,
        "phi0": spec.stability_phi0,
        "phi1": spec.stability_phi1,
    }


def references(spec: TradeoffSpec, ctx: dict) -> dict:
    """The reference each scene's errors are measured against, in words (the ``reference``
    field of every point)."""
    pk = ctx["packing"]
    phi = pk["phi"]
    return {
        "compression": f"nonlocal finite-sphere reference, {pk['name']}, nu {spec.poisson:g}, "
        f"phi {phi[0]:.3f}-{phi[-1]:.3f} ({len(phi)} load steps)",
        "single_sphere": f"quasi-static fixed point of the same model (implicit, tol "
        f"{FIXED_POINT_TOLERANCE:g}), one sphere R = {spec.sphere_radius * 1e3:.3g} mm "
        f"between two platens, delta/R = {spec.sphere_x:g}, nu {spec.poisson:g}",
        "fem": f"FEM simple compression, level {spec.fem_finest} (finest), nu {spec.poisson:g}, "
        f"d/R = {', '.join(f'{d:g}' for d in FEM_DISPLACEMENTS)}",
        "nonlocal": f"nonlocal reference with the finite-sphere kernel, {pk['name']}, "
        f"nu {spec.poisson:g}, phi {phi[0]:.3f}-{phi[-1]:.3f}",
    }


def _finite(x) -> bool:
    return x is not None and math.isfinite(float(x))


def _per_run_cpu(r: dict) -> float:
    n = int(r.get("replicas", 1))
    c = r.get("cpu_time_s")
    return float(c) / n if _finite(c) else float("nan")


def compression_outcome(r: dict, ref_stress) -> dict:
    """``{"error", "cpu_s", "error_se", "failure"}`` of one compression evaluation (an
    ensemble mean when it has replicas): NRMSE over the reference's load steps; a run that
    stopped early or missed a point has no error (``failure``)."""
    s = np.asarray(r["stress"], float)
    ref = np.asarray(ref_stress, float)
    fail = r.get("failure")
    if fail is None and not np.all(np.isfinite(s[np.isfinite(ref)])):
        fail = {"kind": "incomplete", "message": "the curve misses reference points"}
    if fail is not None:
        return {"error": None, "cpu_s": _per_run_cpu(r), "error_se": None, "failure": fail}
    se = None
    sem = np.asarray(r.get("stress_sem") or [np.nan], float)
    if np.any(np.isfinite(sem)):
        se = float(np.sqrt(np.nanmean(sem**2)) / float(np.nanmax(ref) - np.nanmin(ref)))
    return {
        "error": curve_nrmse(s, ref)[0],
        "cpu_s": _per_run_cpu(r),
        "error_se": se,
        "failure": None,
    }


def sphere_outcome(r: dict) -> dict:
    return {
        "error": r.get("error"),
        "cpu_s": r.get("cpu_time_s"),
        "error_se": None,
        "failure": r.get("failure") if r.get("error") is None else None,
    }


def fem_outcome(r: dict, finest: dict) -> dict:
    f, f0 = np.asarray(r["force"], float), np.asarray(finest["force"], float)
    return {
        "error": float(np.max(np.abs(f / f0 - 1.0))),
        "cpu_s": r["cpu_time_s"],
        "error_se": None,
        "failure": None,
    }


def nonlocal_outcome(r: dict, ref: dict) -> dict:
    if r.get("lost"):
        return {
            "error": None,
            "cpu_s": r.get("cpu_time_s"),
            "error_se": None,
            "failure": {"kind": "equilibrium_lost", "message": r["lost"]},
        }
    return {
        "error": curve_nrmse(r["stress"], ref["stress"])[0],
        "cpu_s": r.get("cpu_time_s"),
        "error_se": None,
        "failure": None,
    }


def pareto_front(points: list[dict]) -> list[dict]:
    """The non-dominated points of each scene (lower cost and lower error are better; a
    setting listed under several knobs — the default — counts once)."""
    front = []
    for scene in dict.fromkeys(p["scene"] for p in points):
        uniq: dict = {}
        for p in points:
            if p["scene"] == scene:
                uniq.setdefault(p["setting"], p)
        best = math.inf
        for p in sorted(uniq.values(), key=lambda q: (q["cost_ratio"], q["error"])):
            if p["error"] < best:
                front.append(p)
                best = p["error"]
    return front
