"""The stored calibrations of the multi-contact closures (read side).

Two calibrations are stored, one per closure (``closure=`` of the readers):

* ``"sphere_patch"`` (the default of :func:`mcdem.calibrated`): the patch-averaged
  finite-sphere closure (``MultiContact(kernel="sphere_patch")``, no switch), gamma(nu) and
  E_fit(nu)/E fitted to the lattice FEM references (the dense regime's ground truth, to
  phi 0.935) and checked out of sample on the compression ensemble:
  ``mcdem/data/calibration_patch.json``, written by ``mcdem calibrate --closure
  sphere_patch --store`` (:mod:`mcdem.workflows.calibration.closure`);
* ``"advanced"``: the advanced half-space model with the MPR switch (Ghods et al. 2022),
  gamma(nu), E_fit(nu)/E and MPR(nu) fitted to the nonlocal reference of the compression
  ensemble to phi 0.70 (the model the shear study ran, preset ``amc_cal``):
  ``mcdem/data/calibration.json``, written by ``mcdem calibrate --store``
  (:mod:`mcdem.workflows.calibration`).

This module only reads them: :func:`load_calibration` / :func:`load_closure_calibration`
(the whole files) and :func:`calibrated_parameters` (the stored parametrisation evaluated at
one nu), which :meth:`mcdem.MultiContact.calibrated` and :func:`mcdem.calibrated` use.

Example:
    >>> import mcdem
    >>> p = mcdem.calibrated_parameters(0.5, closure="advanced")
    >>> p["kernel"], p["action"], p["mpr"]
    ('halfspace', 'fallback', 0.1)
    >>> p = mcdem.calibrated_parameters(0.45)
    >>> p["kernel"], round(p["gamma"], 2), p["mpr"]
    ('sphere_patch', 0.99, None)
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..io.files import read_document

__all__ = [
    "CLOSURES",
    "Closure",
    "DATA_PATH",
    "PATCH_DATA_PATH",
    "PATCH_SCHEMA",
    "SCHEMA",
    "load_calibration",
    "interpolate_table",
    "load_closure_calibration",
    "calibrated_parameters",
    "parameters_from_fits",
]

#: the package copy of the stored fit of the advanced half-space model
DATA_PATH = Path(__file__).resolve().parents[1] / "data" / "calibration.json"
#: the schema tag of calibration files (the advanced half-space model)
SCHEMA = "mcdem.calibration/1"
#: the package copy of the stored fit of the patch closure
PATCH_DATA_PATH = Path(__file__).resolve().parents[1] / "data" / "calibration_patch.json"
#: the schema tag of closure calibration files (the patch closure)
PATCH_SCHEMA = "mcdem.closure_calibration/1"


@dataclass(frozen=True)
class Closure:
    """A calibrated closure: ``kernel`` of its :class:`~mcdem.MultiContact`, ``path`` of its
    stored calibration, ``preset`` the calibrated preset that runs it (:mod:`mcdem.engine.presets`)
    and ``base`` the preset that runs it with the calibrated values given explicitly."""

    kernel: str
    path: Path
    preset: str
    base: str


#: the calibrated closures by name (``closure=`` of the readers and of :func:`mcdem.calibrated`)
CLOSURES = {
    "sphere_patch": Closure("sphere_patch", PATCH_DATA_PATH, "mc_patch_cal", "mc_patch"),
    "advanced": Closure("halfspace", DATA_PATH, "amc_cal", "amc"),
}


def load_calibration(path: str | Path | None = None) -> dict:
    """The stored calibration (``path``, default the package copy :data:`DATA_PATH`) as a
    dict: ``per_nu`` (one row per calibrated nu, with ``nrmse`` per model in-sample),
    ``gamma_fit``, ``E_fit``, ``mpr_fit`` (lines in nu with standard errors), ``spec`` and
    ``provenance``. Raises :class:`~mcdem.InputError` for a missing file or another schema."""
    d = read_document(
        DATA_PATH if path is None else path,
        SCHEMA,
        "stored calibration",
        "mcdem calibrate --store",
        "calibration schema",
    )
    return _current_names(d)


def load_closure_calibration(path: str | Path | None = None) -> dict:
    """The stored calibration of the patch closure (``path``, default the package copy
    :data:`PATCH_DATA_PATH`): ``closure``, ``action``, ``mode``, ``table`` (per nu: gamma
    and e_scale, what :func:`calibrated_parameters` interpolates), ``lattice`` (the fit to
    the lattice FEM per nu, with 95 % bootstrap intervals and RMS errors), ``packings`` (the
    out-of-sample check on the compression ensemble) and ``provenance``.
    :class:`~mcdem.InputError` for a missing file or another schema."""
    return read_document(
        PATCH_DATA_PATH if path is None else path,
        PATCH_SCHEMA,
        "stored closure calibration",
        "mcdem calibrate --closure sphere_patch --store",
        "closure calibration schema",
    )


def interpolate_table(table: list[dict], nu: float, keys) -> dict:
    """Piecewise-linear interpolation in nu of ``keys`` of the rows ``table`` (``poisson``
    and the keys), linear extrapolation from the end segment outside them."""
    t = sorted(table, key=lambda r: r["poisson"])
    x = np.array([r["poisson"] for r in t], float)
    if x.size == 1:
        return {k: float(t[0][k]) for k in keys}
    j = int(np.clip(np.searchsorted(x, nu) - 1, 0, x.size - 2))
    w = (nu - x[j]) / (x[j + 1] - x[j])
    return {k: float((1.0 - w) * t[j][k] + w * t[j + 1][k]) for k in keys}


def _current_names(obj):
    """Files written before the model presets had one spelling name the calibrated model
    ``amc_calibrated`` (and ``amc_calibrated_out_of_sample``): read them as ``amc_cal...``."""
    if isinstance(obj, dict):
        return {
            ("amc_cal" + k[len("amc_calibrated") :] if k.startswith("amc_calibrated") else k): (
                _current_names(v)
            )
            for k, v in obj.items()
        }
    if isinstance(obj, list):
        return [_current_names(v) for v in obj]
    return obj


def parameters_from_fits(d: dict, nu: float) -> dict:
    """``{"gamma", "e_scale", "mpr"}`` of a calibration dict ``d`` at ``nu``.

    ``d["parametrisation"] == "table"``: piecewise-linear interpolation in nu of the per-nu
    parameters ``d["table"]`` (``[{"poisson", "gamma", "e_scale", "mpr"}, ...]``, the best
    measured setting of each calibrated nu), linear extrapolation from the end segment
    outside them. Otherwise (``"lines"``, the default): the ``gamma_fit``, ``E_fit``,
    ``mpr_fit`` lines at ``nu``, MPR clipped into the spec's bounds."""
    if d.get("parametrisation") == "table":
        return interpolate_table(d["table"], nu, ("gamma", "e_scale", "mpr"))
    line = lambda f: f["slope"] * nu + f["intercept"]  # noqa: E731
    lo, hi = d["spec"]["mpr_bounds"]
    return {
        "gamma": line(d["gamma_fit"]),
        "e_scale": line(d["E_fit"]),
        "mpr": float(np.clip(line(d["mpr_fit"]), lo, hi)),
    }


def calibrated_parameters(
    poisson_ratio: float, path: str | Path | None = None, closure: str = "sphere_patch"
) -> dict:
    """``{"gamma", "mpr", "e_scale", "kernel", "action", "mode", "extrapolated"}`` of the
    stored fit of ``closure`` at one nu (``path``: another file of that closure's schema).

    ``gamma`` is the multi-contact prefactor, ``e_scale`` the factor on the particles' Young's
    modulus (E_fit / E), ``kernel`` the :class:`~mcdem.MultiContact` kernel, ``mpr`` and
    ``action`` the switch (MPR = delta_max / r; ``None`` and ``"none"`` for the patch
    closure, which has none), ``mode`` the multi-contact mode the fit was made in;
    ``extrapolated`` is True (with a warning) outside the calibrated nu range. The patch
    closure is calibrated on [0.3, 0.4999] and its last segment covers nu up to 0.5 without
    a warning (the FEM at 0.4999 is the incompressible limit: gamma and E at 0.49 and 0.4999
    agree to 0.001). :class:`~mcdem.InputError` for a nu outside [0, 0.5], an unknown
    closure, or where the extrapolation leaves the valid models (gamma, MPR or E scale <= 0),
    naming nu and the range."""
    nu = float(poisson_ratio)
    if not (0.0 <= nu <= 0.5):
        raise InputError(f"calibrated: poisson_ratio must lie in [0, 0.5], got {poisson_ratio}")
    if closure not in CLOSURES:
        raise InputError(f"calibrated: unknown closure {closure!r} (known: {', '.join(CLOSURES)})")
    c = CLOSURES[closure]
    if closure == "sphere_patch":
        d = load_closure_calibration(c.path if path is None else path)
        nus = [r["poisson"] for r in d["table"]]
        hi = 0.5 if max(nus) >= 0.4999 else max(nus)
        params = {**interpolate_table(d["table"], nu, ("gamma", "e_scale")), "mpr": None}
        extra = {"kernel": d["closure"], "action": d["action"], "mode": d["mode"]}
    else:
        d = load_calibration(c.path if path is None else path)
        nus = [r["poisson"] for r in d["per_nu"]]
        hi = max(nus)
        if "gamma_fit" not in d:
            raise InputError("the stored calibration has a single nu and no fit")
        if d.get("parametrisation") == "table" and not d.get("table"):
            raise InputError(
                "the stored calibration names the table parametrisation but has no table"
            )
        params = parameters_from_fits(d, nu)
        action = d.get("spec", {}).get("action", "fallback")
        extra = {"kernel": c.kernel, "action": action, "mode": d["mode"]}
    lo = min(nus)
    extrap = not (lo - 1e-12 <= nu <= hi + 1e-12)
    if extrap:
        warnings.warn(
            f"calibrated: nu = {nu} is outside the calibrated range [{lo}, {hi}] (linear "
            "extrapolation)",
            stacklevel=3,
        )
    bad = [k for k in ("gamma", "mpr", "e_scale") if params.get(k) is not None and params[k] <= 0]
    if bad:
        raise InputError(
            f"calibrated: poisson_ratio {nu} is outside the calibrated range "
            f"[{lo}, {hi}] and the stored fit extrapolated there gives "
            + ", ".join(f"{k} = {params[k]:.3g}" for k in bad)
            + " (not a valid model): use a poisson_ratio in the range, or set the "
            "MultiContact parameters yourself"
        )
    return {**params, **extra, "extrapolated": extrap}
