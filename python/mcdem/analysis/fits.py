"""Fits of the rheology: the quasi-static law p_QS/k = alpha |phi - phi_C|^beta."""

from __future__ import annotations

import numpy as np

from ..errors import InputError

__all__ = ["qs_law", "fit_quasistatic"]


def qs_law(phi, alpha, phi_c, beta):
    """p_QS / k = alpha |phi - phi_C|^beta."""
    return alpha * np.abs(np.asarray(phi) - phi_c) ** beta


def fit_quasistatic(phi, p, err, rel_floor: float = 0.0) -> dict:
    """Fit p_QS = alpha (phi - phi_C)^beta (phi > phi_C) with scipy curve_fit; the errors
    are the square roots of the covariance diagonal (scaled by the reduced chi^2, as the
    plateau values carry systematic as well as statistical error).

    ``rel_floor`` adds a relative error ``rel_floor * p`` in quadrature to every point (the
    weights the fit uses; ``chi2`` is computed with them). p_QS spans decades from phi_C to
    the densest packing while the statistical errors fall from ~10 % to ~0.1 %: without a
    floor the densest two points fix the curve and any systematic misfit is pushed onto the
    points near phi_C, which carry phi_C."""
    import warnings

    from scipy.optimize import OptimizeWarning, curve_fit

    phi, p, err = (np.asarray(v, float) for v in (phi, p, err))
    if not rel_floor >= 0.0:
        raise InputError(f"fit_quasistatic: rel_floor must be >= 0, got {rel_floor}")
    err = np.sqrt(err**2 + (rel_floor * p) ** 2)
    if phi.size < 3:
        return {"ok": False, "reason": f"{phi.size} plateau points (need >= 3)", "n": int(phi.size)}
    lo_c = 0.3
    hi_c = float(phi.min()) - 1e-4
    beta0 = 1.5
    phic0 = min(0.62, hi_c - 0.01) if hi_c - 0.01 > lo_c else 0.5 * (lo_c + hi_c)
    alpha0 = float(p.max() / (phi.max() - phic0) ** beta0)
    try:
        with warnings.catch_warnings():
            # three points (dof = 0): no covariance; reported in "note" instead
            warnings.simplefilter("ignore", OptimizeWarning)
            popt, pcov = curve_fit(
                qs_law,
                phi,
                p,
                p0=[alpha0, phic0, beta0],
                sigma=err,
                absolute_sigma=False,
                bounds=([0, lo_c, 0.1], [np.inf, hi_c, 6.0]),
                maxfev=20000,
            )
    except (RuntimeError, ValueError) as exc:
        return {"ok": False, "reason": str(exc), "n": int(phi.size)}
    perr = np.sqrt(np.diag(pcov)) if np.all(np.isfinite(pcov)) else np.full(3, np.inf)
    chi2 = float(np.sum(((qs_law(phi, *popt) - p) / err) ** 2))
    notes = []
    if phi.size == 3 or not np.all(np.isfinite(perr)):
        notes.append(f"errors undetermined (dof = {phi.size - 3})")
    at_bound = bool(popt[1] > hi_c - 1e-3 or popt[1] < lo_c + 1e-3)
    if at_bound:
        notes.append(
            f"phi_C at its bound [{lo_c:g}, lowest plateau phi]: the points do not "
            "follow one power law"
        )
    return {
        "ok": True,
        "alpha_qs": popt[0],
        "alpha_qs_err": perr[0],
        "phi_c": popt[1],
        "phi_c_err": perr[1],
        "beta": popt[2],
        "beta_err": perr[2],
        "chi2": chi2,
        "dof": int(phi.size - 3),
        "n": int(phi.size),
        "rel_floor": float(rel_floor),
        "phi_c_at_bound": at_bound,
        "note": "; ".join(notes),
    }
