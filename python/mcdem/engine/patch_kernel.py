"""The tables of the ``sphere_patch`` multi-contact kernel (``MultiContact(kernel=
"sphere_patch")``; physics and grids: ``PatchKernelTable`` in ``multicontact.hpp``).

``mcdem/data/patch_kernel.npz`` holds the patch-averaged finite-sphere coupling G(theta, alpha)
and the own-patch term at the Poisson ratios of the reference FEM's kernel table (recomputed
by ``reference/data/make_patch_kernel.py``); :func:`patch_table` interpolates them to one nu
with a not-a-knot cubic spline across nu (exact for the Boussinesq part, which is quadratic
in nu once multiplied by sin(theta/2)), as the reference's ``SphereKernel`` does.
"""

from __future__ import annotations

import functools
from importlib import resources

import numpy as np
from scipy.interpolate import CubicSpline

from ..errors import InputError

__all__ = ["PatchTable", "patch_table", "load_patch_data"]


@functools.lru_cache(maxsize=1)
def load_patch_data() -> dict:
    """The stored tables as a dict of arrays (theta, alpha, nu, coupling, self_reg, c_log)."""
    with resources.files("mcdem.data").joinpath("patch_kernel.npz").open("rb") as fh:
        with np.load(fh) as z:
            return {k: z[k] for k in z.files}


class PatchTable:
    """One material's table: ``coupling`` (n_theta, n_alpha), ``self_reg`` (n_alpha),
    ``c_log``, uniform steps ``dtheta``, ``dalpha`` (grids from 0)."""

    __slots__ = ("coupling", "self_reg", "c_log", "dtheta", "dalpha", "poisson_ratio")

    def __init__(self, poisson_ratio, coupling, self_reg, c_log, dtheta, dalpha):
        self.poisson_ratio = poisson_ratio
        self.coupling = np.ascontiguousarray(coupling, dtype=float)
        self.self_reg = np.ascontiguousarray(self_reg, dtype=float)
        self.c_log = float(c_log)
        self.dtheta = float(dtheta)
        self.dalpha = float(dalpha)

    def coupling_at(self, theta, alpha) -> float:
        """Bilinear G(theta, alpha), the engine's arithmetic (clamped as in the engine)."""
        t = max(theta, max(np.radians(2.0), alpha)) / self.dtheta
        u = min(max(alpha, 0.0) / self.dalpha, self.coupling.shape[1] - 1.0)
        it = min(int(t), self.coupling.shape[0] - 2)
        ia = min(int(u), self.coupling.shape[1] - 2)
        ft, fa = min(t - it, 1.0), u - ia
        g = self.coupling
        return float(
            (1 - ft) * ((1 - fa) * g[it, ia] + fa * g[it, ia + 1])
            + ft * ((1 - fa) * g[it + 1, ia] + fa * g[it + 1, ia + 1])
        )


@functools.lru_cache(maxsize=64)
def patch_table(poisson_ratio: float) -> PatchTable:
    """The sphere_patch table at ``poisson_ratio`` (cached per value)."""
    nu = float(poisson_ratio)
    d = load_patch_data()
    grid = d["nu"]
    if not (grid[0] <= nu <= grid[-1]):
        raise InputError(
            f"sphere_patch kernel: poisson_ratio {nu} outside the table's [{grid[0]}, {grid[-1]}]"
        )
    theta, alpha = d["theta"], d["alpha"]
    coupling = CubicSpline(grid, d["coupling"], axis=0)(nu)
    self_reg = CubicSpline(grid, d["self_reg"], axis=0)(nu)
    c_log = float(CubicSpline(grid, d["c_log"])(nu))
    return PatchTable(nu, coupling, self_reg, c_log, theta[1] - theta[0], alpha[1] - alpha[0])
