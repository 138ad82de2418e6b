"""Statistics and fits shared by the workflows: least-squares lines with standard errors,
the optimal scale factor, the normalised RMS error of a curve against a reference, and
Flyvbjerg–Petersen blocking errors of correlated time series."""

from __future__ import annotations

import math

import numpy as np

from ..errors import InputError

__all__ = [
    "linear_fit",
    "optimal_scale",
    "nrmse",
    "blocking_error",
    "block_mean",
    "ratio_mean",
    "bootstrap_rms",
]


def linear_fit(x, y, sigma=None) -> dict:
    """Least squares y = a x + b with standard errors and R^2.

    Returns ``{"slope", "intercept", "slope_se", "intercept_se", "r2", "n"}``; the standard
    errors use the residual variance s^2 = SSR / (n - 2) (NaN for n = 2, where the line
    interpolates), R^2 = 1 - SSR/SST (1 when y is constant and fitted exactly).

    With ``sigma`` (the standard error of each y): weighted least squares, weights 1/sigma^2,
    over the points with a finite error > 0 when there are >= 3 of them (else unweighted over
    all points); the covariance (X^T W X)^-1 is scaled by the reduced
    chi^2 when that exceeds 1 (scatter beyond the stated errors widens the errors, never
    narrows them), R^2 is the weighted one; ``chi2_red`` is added.
    """
    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = np.isfinite(x) & np.isfinite(y)
    if sigma is not None:
        sg = np.array([np.nan if v is None else v for v in sigma], float)
        w_ok = ok & np.isfinite(sg) & (sg > 0)
        if w_ok.sum() >= 3 and np.ptp(x[w_ok]) > 0:
            return _weighted_linear_fit(x[w_ok], y[w_ok], sg[w_ok])
        # fewer than 3 points with a usable error (zero or missing s.e.): unweighted, all points
    x, y = x[ok], y[ok]
    n = x.size
    if n < 2 or np.ptp(x) == 0:
        raise InputError(f"linear_fit: need >= 2 distinct x values, got {n}")
    xm, ym = x.mean(), y.mean()
    sxx = float(np.sum((x - xm) ** 2))
    a = float(np.sum((x - xm) * (y - ym)) / sxx)
    b = float(ym - a * xm)
    res = y - (a * x + b)
    ssr, sst = float(np.sum(res**2)), float(np.sum((y - ym) ** 2))
    if n > 2:
        s2 = ssr / (n - 2)
        a_se = math.sqrt(s2 / sxx)
        b_se = math.sqrt(s2 * (1.0 / n + xm**2 / sxx))
    else:
        a_se = b_se = float("nan")
    r2 = 1.0 - ssr / sst if sst > 0 else 1.0
    return {"slope": a, "intercept": b, "slope_se": a_se, "intercept_se": b_se, "r2": r2, "n": n}


def _weighted_linear_fit(x, y, sigma) -> dict:
    w = 1.0 / sigma**2
    X = np.stack([x, np.ones_like(x)], -1)
    cov = np.linalg.inv(X.T @ (w[:, None] * X))
    a, b = cov @ (X.T @ (w * y))
    res = y - (a * x + b)
    n = x.size
    chi2_red = float(np.sum(w * res**2) / (n - 2))
    cov = cov * max(1.0, chi2_red)
    ym = float(np.sum(w * y) / np.sum(w))
    sst = float(np.sum(w * (y - ym) ** 2))
    r2 = 1.0 - float(np.sum(w * res**2)) / sst if sst > 0 else 1.0
    return {
        "slope": float(a),
        "intercept": float(b),
        "slope_se": float(math.sqrt(cov[0, 0])),
        "intercept_se": float(math.sqrt(cov[1, 1])),
        "r2": r2,
        "n": int(n),
        "chi2_red": chi2_red,
        "weighted": True,
    }


def optimal_scale(model, reference) -> float:
    """The factor s minimising RMS(s model - reference) over the finite pairs."""
    m, r = np.asarray(model, float), np.asarray(reference, float)
    ok = np.isfinite(m) & np.isfinite(r)
    den = float(np.sum(m[ok] ** 2))
    return float(np.sum(m[ok] * r[ok]) / den) if den > 0 else float("nan")


def nrmse(model, reference) -> float:
    """RMS(model - reference) / (max reference - min reference), ignoring NaN pairs."""
    m, r = np.asarray(model, float), np.asarray(reference, float)
    ok = np.isfinite(m) & np.isfinite(r)
    if ok.sum() < 2:
        return float("nan")
    span = np.max(r[ok]) - np.min(r[ok])
    return float(np.sqrt(np.mean((m[ok] - r[ok]) ** 2)) / span)


def blocking_error(x, min_blocks: int = 16) -> tuple[float, int]:
    """Standard error of the mean of a correlated series by Flyvbjerg–Petersen blocking
    (J. Chem. Phys. 91 (1989) 461): the series is halved repeatedly by averaging
    neighbours; at each level l the naive estimate s_l^2 / (n_l - 1) is computed. It grows
    with l until blocks are longer than the correlation time, then plateaus. We return the
    largest estimate over levels that still have >= ``min_blocks`` blocks (a conservative
    reading of the plateau) and the number of levels used. Series shorter than
    ``min_blocks`` get the naive estimate."""
    a = np.asarray(x, dtype=float)
    a = a[np.isfinite(a)]
    n = a.size
    if n < 2:
        return (math.nan, 0)
    best = float(np.std(a, ddof=1) / math.sqrt(n))
    levels = 0
    while a.size >= 2 * min_blocks:
        m = a.size // 2
        a = 0.5 * (a[: 2 * m : 2] + a[1 : 2 * m : 2])
        levels += 1
        best = max(best, float(np.std(a, ddof=1) / math.sqrt(a.size)))
    return best, levels


def block_mean(x) -> tuple[float, float]:
    """(mean, blocking standard error)."""
    a = np.asarray(x, dtype=float)
    return float(np.mean(a)), blocking_error(a)[0]


def ratio_mean(num, den) -> tuple[float, float]:
    """<num>/<den> with the delta-method error: the blocking error of num - r den divided by
    <den> (keeps the correlation of numerator and denominator)."""
    num, den = np.asarray(num, float), np.asarray(den, float)
    r = float(np.mean(num) / np.mean(den))
    return r, blocking_error(num - r * den)[0] / abs(float(np.mean(den)))


def bootstrap_rms(values, rng, n: int = 1000) -> tuple[float | None, float | None]:
    """(RMS, bootstrap standard error over the entries) of ``values`` (e.g. per-packing
    errors; non-finite entries dropped): ``n`` resamples with replacement drawn from ``rng``
    (a ``numpy.random.Generator``). ``(None, None)`` for no finite entry, ``(value,
    None)`` for one."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return None, None
    if v.size == 1:
        return float(v[0]), None
    draws = rng.integers(0, v.size, (n, v.size))
    boots = np.sqrt(np.mean(v[draws] ** 2, axis=1))
    return float(np.sqrt(np.mean(v**2))), float(np.std(boots, ddof=1))
