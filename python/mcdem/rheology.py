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

Example:
    >>> import mcdem.rheology as rh
    >>> p = rh.pressure(0.8, 1e-3, friction=0.3, poisson_ratio=0.5)   # doctest: +SKIP
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np

from .analysis.rheology import PARAMS, surface
from .errors import InputError

__all__ = ["pressure", "load_study", "DATA_PATH", "SCHEMA"]

DATA_PATH = Path(__file__).resolve().parent / "data" / "rheology.json"
SCHEMA = "mcdem.rheology/2"
#: schema 1 named the calibrated advanced model "amc" (the name of the uncalibrated preset)
_LEGACY_NAMES = {"mcdem.rheology/1": {"amc": "amc_cal"}}
_CACHE: dict = {}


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


def _renamed(d: dict, names: dict) -> dict:
    """A study document of an older schema with its model names brought up to date."""
    d = dict(d, schema=SCHEMA)
    d["points"] = [dict(p, model=names.get(p["model"], p["model"])) for p in d.get("points", [])]
    d["fit"] = {names.get(k, k): v for k, v in d.get("fit", {}).items()}
    if isinstance(d.get("findings"), dict) and "models" in d["findings"]:
        models = d["findings"]["models"]
        d["findings"] = dict(d["findings"], models={names.get(k, k): v for k, v in models.items()})
    return d


def pressure(phi, shear_rate_star, friction, poisson_ratio, model: str = "amc_cal", path=None):
    """p* of the fitted surface at (phi, gamma_dot*, mu, nu) for ``model`` (module docstring);
    scalars or arrays (broadcast; a scalar in, a float out).

    Raises :class:`~mcdem.InputError` for an unknown model or any point outside the fitted
    domain (the ranges of phi, gamma_dot*, mu and nu the study covered), naming the variable."""
    study = load_study(path)
    fits = study["fit"]
    if model == "amc" and "amc" not in fits:
        warnings.warn(
            'rheology.pressure: the calibrated advanced model is now called "amc_cal" ("amc" is '
            "the uncalibrated preset, which the study did not run)",
            FutureWarning,
            stacklevel=2,
        )
        model = "amc_cal"
    if model not in fits:
        raise InputError(f"rheology.pressure: unknown model {model!r} (fitted: {', '.join(fits)})")
    f = fits[model]
    args = {
        "phi": phi,
        "shear_rate_star": shear_rate_star,
        "friction": friction,
        "poisson_ratio": poisson_ratio,
    }
    arrs = {}
    for name, v in args.items():
        a = np.asarray(v, dtype=float)
        if not np.all(np.isfinite(a)):
            raise InputError(f"rheology.pressure: {name} must be finite, got {v!r}")
        lo, hi = f["domain"][name]
        if np.any(a < lo * (1 - 1e-12)) or np.any(a > hi * (1 + 1e-12)):
            raise InputError(
                f"rheology.pressure: {name} = {v!r} is outside the fitted domain "
                f"[{lo:g}, {hi:g}] of model {model!r}"
            )
        arrs[name] = a
    theta = [f["coefficients"][k] for k in PARAMS]
    out = surface(
        theta, arrs["phi"], arrs["shear_rate_star"], arrs["friction"], arrs["poisson_ratio"]
    )
    return float(out) if np.ndim(out) == 0 else out
