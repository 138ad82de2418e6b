"""The stored calibration of the advanced multi-contact model (read side).

``mcdem/data/calibration.json`` holds gamma(nu), E_fit(nu)/E and MPR(nu) fitted by the
calibration workflow (``mcdem calibrate --store``, :mod:`mcdem.workflows.calibration`),
with its provenance. This module only reads it: :func:`load_calibration` (the whole file,
``per_nu`` with the in-sample NRMSE) and :func:`calibrated_parameters` (the stored
parametrisation evaluated at one nu: the per-nu table interpolated, or the linear fits),
which :meth:`mcdem.MultiContact.calibrated` uses.

Example:
    >>> import mcdem
    >>> sorted(mcdem.calibrated_parameters(0.5))[:3]
    ['e_scale', 'extrapolated', 'gamma']
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np

from ..errors import InputError

__all__ = [
    "DATA_PATH",
    "SCHEMA",
    "load_calibration",
    "calibrated_parameters",
    "parameters_from_fits",
]

#: the package copy of the stored fit
DATA_PATH = Path(__file__).resolve().parents[1] / "data" / "calibration.json"
#: the schema tag of calibration files
SCHEMA = "mcdem.calibration/1"


def load_calibration(path: str | Path | None = None) -> dict:
    """The stored calibration (``path``, default the package copy :data:`DATA_PATH`) as a
    dict: ``per_nu`` (one row per calibrated nu, with ``nrmse`` per model in-sample),
    ``gamma_fit``, ``E_fit``, ``mpr_fit`` (lines in nu with standard errors), ``spec`` and
    ``provenance``. Raises :class:`~mcdem.InputError` for a missing file or another schema."""
    p = Path(path) if path is not None else DATA_PATH
    if not p.is_file():
        raise InputError(f"no stored calibration at {p} (run: mcdem calibrate --store)")
    d = json.loads(p.read_text())
    if d.get("schema") != SCHEMA:
        raise InputError(f"{p}: unknown calibration schema {d.get('schema')!r}")
    return _current_names(d)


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
        t = sorted(d["table"], key=lambda r: r["poisson"])
        x = np.array([r["poisson"] for r in t], float)
        if x.size == 1:
            return {k: float(t[0][k]) for k in ("gamma", "e_scale", "mpr")}
        j = int(np.clip(np.searchsorted(x, nu) - 1, 0, x.size - 2))
        w = (nu - x[j]) / (x[j + 1] - x[j])
        return {
            k: float((1.0 - w) * t[j][k] + w * t[j + 1][k]) for k in ("gamma", "e_scale", "mpr")
        }
    line = lambda f: f["slope"] * nu + f["intercept"]  # noqa: E731
    lo, hi = d["spec"]["mpr_bounds"]
    return {
        "gamma": line(d["gamma_fit"]),
        "e_scale": line(d["E_fit"]),
        "mpr": float(np.clip(line(d["mpr_fit"]), lo, hi)),
    }


def calibrated_parameters(poisson_ratio: float, path: str | Path | None = None) -> dict:
    """``{"gamma", "mpr", "e_scale", "mode", "extrapolated"}`` of the stored fit at one nu.

    ``gamma`` and ``mpr`` are the advanced multi-contact model's prefactor and switch
    (MPR = delta_max / r), ``e_scale`` the factor on the particles' Young's modulus
    (E_fit / E), ``mode`` the multi-contact mode the fit was made in; ``extrapolated`` is True
    (with a warning) outside the calibrated nu range. :class:`~mcdem.InputError` naming nu and
    the range where the extrapolation leaves the valid models (gamma, MPR or E scale <= 0)."""
    nu = float(poisson_ratio)
    if not (0.0 <= nu <= 0.5):
        raise InputError(f"calibrated: poisson_ratio must lie in [0, 0.5], got {poisson_ratio}")
    d = load_calibration(path)
    nus = [r["poisson"] for r in d["per_nu"]]
    if "gamma_fit" not in d:
        raise InputError("the stored calibration has a single nu and no fit")
    extrap = not (min(nus) - 1e-12 <= nu <= max(nus) + 1e-12)
    if extrap:
        warnings.warn(
            f"calibrated: nu = {nu} is outside the calibrated range "
            f"[{min(nus)}, {max(nus)}] (linear extrapolation)",
            stacklevel=3,
        )
    if d.get("parametrisation") == "table" and not d.get("table"):
        raise InputError("the stored calibration names the table parametrisation but has no table")
    params = parameters_from_fits(d, nu)
    bad = [k for k in ("gamma", "mpr", "e_scale") if params.get(k) is not None and params[k] <= 0]
    if bad:
        raise InputError(
            f"calibrated: poisson_ratio {nu} is outside the calibrated range "
            f"[{min(nus)}, {max(nus)}] and the stored fit extrapolated there gives "
            + ", ".join(f"{k} = {params[k]:.3g}" for k in bad)
            + " (not a valid model): use a poisson_ratio in the range, or set the "
            "MultiContact parameters yourself"
        )
    return {**params, "mode": d["mode"], "extrapolated": extrap}
