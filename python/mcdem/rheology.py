"""The pressure of a sheared dense bed of soft spheres, from the package's shear study.

The study (``mcdem campaign shear paper``, analysed by ``mcdem analyze shear``; results in
docs/results_shear.rst) sheared monodisperse Hertz, standard multi-contact and calibrated
advanced multi-contact spheres in a Lees–Edwards box over phi, the shear rate, the friction
and the Poisson ratio; a closed form (:mod:`mcdem.analysis.rheology`: the quasi-static law
a_QS (phi - phi_C)^beta blended with an intermediate and a Bagnold branch, coefficients smooth
in mu and nu) was fitted per model. This module evaluates that surface and returns the
study's table, so that a user can calibrate their own DEM parameters against it.

Units: p* = p d / k with k = E d (E the particles' Young's modulus, d the diameter);
gamma_dot* = gamma_dot sqrt(rho d^3 / k). Models: ``"hertz"`` (pairwise Hertz–Mindlin),
``"mc"`` (standard multi-contact, gamma = 1), ``"amc_cal"`` (advanced multi-contact with the
stored calibration gamma(nu), E(nu), MPR(nu): the particles' modulus is E_fit = e_scale E, p*
stays relative to the nominal E) -- the names of :mod:`mcdem.engine.presets`. Files of schema
``mcdem.rheology/1`` called the calibrated model ``"amc"``: :func:`load_study` renames it, and
``model="amc"`` is read as ``"amc_cal"`` with a ``FutureWarning``.

Uncertainty: ``pressure(..., return_std=True)`` adds the standard deviation of p* at the
point, sqrt(s_fit^2 + s_model^2) p* with s_fit the fit's own (the coefficient covariance,
scaled by chi^2_red, propagated through the closed form in ln p*) and s_model the misfit the
runs show: per phi value of the study the RMS of ln(p_fit / p_run) over the model's runs less
their own measured variance, interpolated linearly in phi. The inverse, "which friction (or
phi) does my DEM need to give the pressure I measured": :func:`solve_friction`,
:func:`solve_phi`, each with the standard deviation that the surface's uncertainty gives.

Example:
    >>> import mcdem.rheology as rh
    >>> p, sd = rh.pressure(0.8, 1e-3, friction=0.3, poisson_ratio=0.5, return_std=True)
    >>> mu, sd_mu = rh.solve_friction(p, 0.8, 1e-3, poisson_ratio=0.5)  # mu ~ 0.3
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
from scipy.optimize import brentq

from .analysis.rheology import PARAMS, surface
from .errors import InputError
from .io.files import read_document

__all__ = [
    "pressure",
    "solve_friction",
    "solve_phi",
    "model_error",
    "load_study",
    "load_dense",
    "DATA_PATH",
    "SCHEMA",
    "DENSE_PATH",
    "DENSE_SCHEMA",
]

DATA_PATH = Path(__file__).resolve().parent / "data" / "rheology.json"
SCHEMA = "mcdem.rheology/2"
#: schema 1 named the calibrated advanced model "amc" (the name of the uncalibrated preset)
_LEGACY_NAMES = {"mcdem.rheology/1": {"amc": "amc_cal"}}
_CACHE: dict = {}
#: the study's dense points rerun with the calibrated set-up (mcdem.calibrated: the patch
#: closure), issue #24; written by ``mcdem analyze dense DIR --store``
DENSE_PATH = Path(__file__).resolve().parent / "data" / "rheology_dense.json"
DENSE_SCHEMA = "mcdem.rheology_dense/1"


def load_study(path: str | Path | None = None) -> dict:
    """The shear study shipped with the package: ``{"points": [...], "fit": {...}, ...}``.

    ``points``: one dict per run with at least ``model``, ``phi``, ``shear_rate_star``,
    ``friction``, ``poisson_ratio``, ``p_star``, ``p_star_err``, ``p_k_star``, ``z``,
    ``mu_eff``, ``steady`` (and ``status``: ``done`` or ``stopped`` for a run that ran away,
    with its ``failure``). ``fit``: per model the surface's ``coefficients``, ``errors``,
    ``domain`` and ``quality`` (RMS relative error over the fitted and the held-out runs)."""
    p = Path(path) if path is not None else DATA_PATH
    key = str(p)
    if key not in _CACHE:
        if not p.is_file():
            raise InputError(
                f"no shear study at {p} (run: mcdem campaign shear paper, then "
                "mcdem analyze shear DIR --store)"
            )
        d = json.loads(p.read_text())
        if d.get("schema") in _LEGACY_NAMES:
            d = _renamed(d, _LEGACY_NAMES[d["schema"]])
        if d.get("schema") != SCHEMA:
            raise InputError(f"{p}: unknown rheology schema {d.get('schema')!r}")
        _CACHE[key] = d
    return _CACHE[key]


def load_dense(path: str | Path | None = None) -> dict:
    """The study's points at phi >= 0.8 rerun with the calibrated set-up
    (:func:`mcdem.calibrated`: ``mc_patch_cal``, the patch closure fitted to the lattice FEM),
    beside the shipped study's ``amc_cal`` and ``hertz`` runs of the same states
    (:mod:`mcdem.workflows.campaign.dense`): ``points`` (the rerun's runs, as
    :func:`load_study`'s), ``states`` (p*, p_k*, Z of each model per state and p* over
    ``amc_cal``'s), ``kinetic`` (p_k*(3e-4) / p_k*(3e-3) per phi, mu, nu and model),
    ``nu_effect`` (rows of model, phi, nu: p_QS(nu) / p_QS(0.3), and beyond the contact
    modulus),
    ``cost``. The surface of :func:`pressure` is not refitted on it (the rerun covers
    phi >= 0.8 only)."""
    return read_document(
        DENSE_PATH if path is None else path,
        DENSE_SCHEMA,
        "dense rerun",
        "mcdem campaign shear dense, then mcdem analyze dense DIR --store",
        "schema",
    )


def _renamed(d: dict, names: dict) -> dict:
    """A study document of an older schema with its model names brought up to date."""
    d = dict(d, schema=SCHEMA)
    d["points"] = [dict(p, model=names.get(p["model"], p["model"])) for p in d.get("points", [])]
    d["fit"] = {names.get(k, k): v for k, v in d.get("fit", {}).items()}
    if isinstance(d.get("findings"), dict) and "models" in d["findings"]:
        models = d["findings"]["models"]
        d["findings"] = dict(d["findings"], models={names.get(k, k): v for k, v in models.items()})
    return d


def _fit_of(model: str, path, who: str, warn: bool = True) -> tuple[str, dict]:
    fits = load_study(path)["fit"]
    if model == "amc" and "amc" not in fits:
        if warn:
            warnings.warn(
                f'rheology.{who}: the calibrated advanced model is now called "amc_cal" ("amc" '
                "is the uncalibrated preset, which the study did not run)",
                FutureWarning,
                stacklevel=3,
            )
        model = "amc_cal"
    if model not in fits:
        raise InputError(f"rheology.{who}: unknown model {model!r} (fitted: {', '.join(fits)})")
    return model, fits[model]


def _checked(f: dict, model: str, who: str, **args) -> dict:
    arrs = {}
    for name, v in args.items():
        a = np.asarray(v, dtype=float)
        if not np.all(np.isfinite(a)):
            raise InputError(f"rheology.{who}: {name} must be finite, got {v!r}")
        lo, hi = f["domain"][name]
        if np.any(a < lo * (1 - 1e-12)) or np.any(a > hi * (1 + 1e-12)):
            raise InputError(
                f"rheology.{who}: {name} = {v!r} is outside the fitted domain "
                f"[{lo:g}, {hi:g}] of model {model!r}"
            )
        arrs[name] = a
    return arrs


def pressure(
    phi,
    shear_rate_star,
    friction,
    poisson_ratio,
    model: str = "amc_cal",
    path=None,
    return_std: bool = False,
):
    """p* of the fitted surface at (phi, gamma_dot*, mu, nu) for ``model`` (module docstring);
    scalars or arrays (broadcast; a scalar in, a float out). ``return_std``: ``(p_star, std)``
    with std the standard deviation of p* there (module docstring: the fit's and the misfit
    the runs show, combined).

    Raises :class:`~mcdem.InputError` for an unknown model or any point outside the fitted
    domain (the ranges of phi, gamma_dot*, mu and nu the study covered), naming the variable."""
    model, f = _fit_of(model, path, "pressure")
    a = _checked(
        f,
        model,
        "pressure",
        phi=phi,
        shear_rate_star=shear_rate_star,
        friction=friction,
        poisson_ratio=poisson_ratio,
    )
    theta = np.array([f["coefficients"][k] for k in PARAMS], dtype=float)
    cols = (a["phi"], a["shear_rate_star"], a["friction"], a["poisson_ratio"])
    out = surface(theta, *cols)
    scalar = lambda v: float(v) if np.ndim(v) == 0 else v  # noqa: E731
    if not return_std:
        return scalar(out)
    s_fit = _fit_std_ln(theta, np.asarray(f["covariance"], dtype=float), cols)
    s_mod = model_error(a["phi"], model, path)
    return scalar(out), scalar(out * np.sqrt(s_fit**2 + s_mod**2))


def _fit_std_ln(theta, cov, cols) -> np.ndarray:
    """sqrt(J C J^T) of ln p* (J by central differences in each coefficient)."""
    jac = []
    for k in range(theta.size):
        h = 1e-6 * max(1.0, abs(theta[k]))
        tp, tm = theta.copy(), theta.copy()
        tp[k] += h
        tm[k] -= h
        with np.errstate(all="ignore"):
            jac.append((np.log(surface(tp, *cols)) - np.log(surface(tm, *cols))) / (2 * h))
    J = np.stack(jac, axis=-1)  # (..., n_params)
    cov = np.where(np.isfinite(cov), cov, 0.0)
    return np.sqrt(np.clip(np.einsum("...i,ij,...j->...", J, cov, J), 0.0, None))


def model_error(phi, model: str = "amc_cal", path=None):
    """The misfit of the surface the study's runs show, as a relative standard deviation of p*
    at ``phi``: per phi value of the study, sqrt(max(0, mean r^2 - mean s^2)) over the model's
    runs that entered the fit, r = ln(p_fit / p_run) and s their measured relative errors;
    linear in phi between those values (constant beyond)."""
    model, f = _fit_of(model, path, "model_error", warn=False)
    key = (str(path), model)
    if key not in _MODEL_ERROR:
        pts = [
            q
            for q in load_study(path)["points"]
            if q["model"] == model
            and q["status"] == "done"
            and q.get("steady") is True
            and q.get("preparation", "grow") == "grow"
            and q["p_star"] > 0
        ]
        theta = [f["coefficients"][k] for k in PARAMS]
        col = lambda k: np.array([q[k] for q in pts], dtype=float)  # noqa: E731
        ph, p = col("phi"), col("p_star")
        fit = surface(theta, ph, col("shear_rate_star"), col("friction"), col("poisson_ratio"))
        r2 = np.log(fit / p) ** 2
        s2 = (np.nan_to_num(col("p_star_err"), nan=0.0) / p) ** 2
        grid = np.unique(ph)
        err = [np.sqrt(max(0.0, r2[ph == g].mean() - s2[ph == g].mean())) for g in grid]
        _MODEL_ERROR[key] = (grid, np.asarray(err))
    grid, err = _MODEL_ERROR[key]
    return np.interp(np.asarray(phi, dtype=float), grid, err)


_MODEL_ERROR: dict = {}


def _solve(who, name, p_star, fixed: dict, model, path, n_grid=401):
    """The value of variable ``name`` in its domain where the surface gives ``p_star``, with the
    standard deviation std(p*) / |dp*/d name| there."""
    model, f = _fit_of("amc_cal" if model == "amc" else model, path, who)
    _checked(f, model, who, **fixed)
    p_star = float(p_star)
    if not (np.isfinite(p_star) and p_star > 0):
        raise InputError(f"rheology.{who}: p_star must be finite and > 0, got {p_star!r}")
    lo, hi = f["domain"][name]

    def p_at(x, std=False):
        return pressure(**{**fixed, name: x}, model=model, path=path, return_std=std)

    xs = np.linspace(lo, hi, n_grid)
    ps = np.asarray(p_at(xs))
    r = ps - p_star
    roots = np.nonzero(np.sign(r[:-1]) * np.sign(r[1:]) <= 0)[0]
    if roots.size == 0:
        raise InputError(
            f"rheology.{who}: no {name} in the fitted domain [{lo:g}, {hi:g}] of model "
            f"{model!r} gives p_star = {p_star:.4g} at "
            + ", ".join(f"{k} = {v:g}" for k, v in fixed.items())
            + f" (the surface spans p_star {ps.min():.4g} ... {ps.max():.4g} there)"
        )
    distinct = roots[np.concatenate([[True], np.diff(roots) > 1])]
    if distinct.size > 1:
        warnings.warn(
            f"rheology.{who}: {distinct.size} values of {name} give p_star = {p_star:.4g} "
            f"(p_star is not monotone in {name} here); the smallest is returned",
            stacklevel=3,
        )
    k = int(roots[0])
    x = xs[k] if r[k] == 0 else brentq(lambda v: p_at(v) - p_star, xs[k], xs[k + 1], xtol=1e-12)
    h = 1e-4 * (hi - lo)
    a, b = max(lo, x - h), min(hi, x + h)
    slope = (p_at(b) - p_at(a)) / (b - a)
    _, sd = p_at(x, std=True)
    return float(x), float(sd / abs(slope)) if slope != 0 else float("inf")


def solve_friction(p_star, phi, shear_rate_star, poisson_ratio, model="amc", path=None):
    """The friction coefficient mu for which the surface of ``model`` gives ``p_star`` at
    (phi, gamma_dot*, nu): ``(friction, std)``, std the standard deviation that the
    surface's uncertainty at the solution gives (std(p*) divided by the slope of p* in mu;
    the uncertainty of a measured p_star adds in the same way). ``model="amc"`` is the
    study's calibrated advanced model (``"amc_cal"``). :class:`~mcdem.InputError` naming
    ``p_star`` when no mu in the fitted domain gives it (with the range the surface spans
    there), or naming the input outside the domain."""
    fixed = dict(phi=phi, shear_rate_star=shear_rate_star, poisson_ratio=poisson_ratio)
    return _solve("solve_friction", "friction", p_star, fixed, model, path)


def solve_phi(p_star, shear_rate_star, friction, poisson_ratio, model="amc", path=None):
    """The solid fraction phi for which the surface of ``model`` gives ``p_star`` at
    (gamma_dot*, mu, nu): ``(phi, std)`` as :func:`solve_friction`."""
    fixed = dict(shear_rate_star=shear_rate_star, friction=friction, poisson_ratio=poisson_ratio)
    return _solve("solve_phi", "phi", p_star, fixed, model, path)
