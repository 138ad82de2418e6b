"""Finite-sphere influence kernel (interface of ``kernels.HalfSpaceKernel``).

Normal surface displacement at contact c per unit normal force at contact k of the
same sphere (radius R, E, nu), positive = increases the effective overlap at c:

    K(theta) = gamma / (E R) [ g_B(theta) + c_log(nu) ln s + smooth(theta, nu) ],
    g_B = -(1 + nu) B(theta) / (4 pi s),  s = sin(theta / 2),
    B = 2 - 2 nu + 2 (1 - 2 nu) s - (7 - 8 nu) s^2,

theta the angle between n_k and n_c.  g_B is the Boussinesq half-space kernel written
on the sphere (reference/kernels.py); c_log ln s + smooth is the finite-size remainder of an
axisymmetric FEM solve per nu (reference/influence.py, table in
reference/data/sphere_kernel.npz, see its README).  The fitted c_log agrees with
(1 + nu)(1 - 2 nu)^2 / (2 pi) to 3 digits (it vanishes at nu = 1/2).  Valid for
self-equilibrated normal loads (sum_k F_k n_k = 0), for which the superposition is
exact.

Self term: the regular finite-size part of a contact's own load,
S = gamma/(E R) [smooth(0) + c_log ln(a / 2R)], a the contact radius; without a the
log part is left out (exact at nu = 1/2, where c_log = 0).

Interpolation: cubic spline in theta on the table grid, cubic (not-a-knot) in nu
across NU_GRID, both C^2.
"""

import os

import numpy as np
from scipy.interpolate import CubicSpline

from .influence import boussinesq_sphere

__all__ = ["SphereKernel", "load_table"]

_TABLE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "data", "sphere_kernel.npz")


def load_table(path=_TABLE):
    """The cached table as a dict of arrays (theta [rad], nu, smooth, c_log, ...)."""
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


class SphereKernel:
    """Finite-sphere multi-contact kernel, ``delta_{k->c} = K F_k`` [m/N]."""

    name = "sphere"

    def __init__(self, gamma=1.0, table=None):
        gamma = float(gamma)
        if not np.isfinite(gamma) or gamma < 0:
            raise ValueError(f"gamma must be finite and >= 0, got {gamma!r}")
        self.gamma = gamma
        t = load_table() if table is None else table
        self.theta_grid, self.nu_grid = t["theta"], t["nu"]
        self._smooth_nu = CubicSpline(self.nu_grid, t["smooth"], axis=0)
        self._clog_nu = CubicSpline(self.nu_grid, t["c_log"])
        self._per_nu = {}  # nu -> (spline in theta, c_log, smooth(0)): built once per value

    def _at_nu(self, v):
        hit = self._per_nu.get(v)
        if hit is None:
            sm = self._smooth_nu(v)
            hit = (CubicSpline(self.theta_grid, sm), float(self._clog_nu(v)), float(sm[0]))
            self._per_nu[v] = hit
        return hit

    def __repr__(self):
        return f"SphereKernel(gamma={self.gamma!r})"

    @staticmethod
    def _nu(poisson_ratio, m):
        nu = np.broadcast_to(np.asarray(poisson_ratio, dtype=float), (m,))
        if not np.all(np.isfinite(nu)) or np.any((nu < 0) | (nu > 0.5)):
            bad = nu[~(np.isfinite(nu) & (nu >= 0) & (nu <= 0.5))][0]
            raise ValueError(f"poisson_ratio must be in [0, 0.5], got {bad!r}")
        return nu

    def remainder(self, theta, poisson_ratio):
        """Finite-size remainder c_log ln s + smooth (E = R = 1, gamma = 1)."""
        theta = np.atleast_1d(np.asarray(theta, dtype=float))
        nu = self._nu(poisson_ratio, theta.size)
        out = np.empty(theta.size)
        for v in np.unique(nu):
            sel = nu == v
            spline, clog, _ = self._at_nu(float(v))
            out[sel] = spline(theta[sel]) + clog * np.log(np.sin(0.5 * theta[sel]))
        return out

    def dimensionless(self, theta, poisson_ratio):
        """g(theta) = K E R / gamma: Boussinesq part + remainder."""
        theta = np.atleast_1d(np.asarray(theta, dtype=float))
        nu = self._nu(poisson_ratio, theta.size)
        return boussinesq_sphere(theta, nu) + self.remainder(theta, nu)

    def __call__(self, n_k, n_c, x_k, x_c, radius, youngs_modulus, poisson_ratio):
        n_k = np.atleast_2d(np.asarray(n_k, dtype=float))
        n_c = np.atleast_2d(np.asarray(n_c, dtype=float))
        m = n_k.shape[0]
        R = np.broadcast_to(np.asarray(radius, dtype=float), (m,))
        E = np.broadcast_to(np.asarray(youngs_modulus, dtype=float), (m,))
        if np.any(~(R > 0)) or np.any(~(E > 0)):
            raise ValueError("radius and youngs_modulus must be > 0")
        cosang = np.einsum("ij,ij->i", n_k, n_c) / (
            np.linalg.norm(n_k, axis=1) * np.linalg.norm(n_c, axis=1)
        )
        theta = np.arccos(np.clip(cosang, -1.0, 1.0))
        if np.any(theta == 0.0):
            raise ValueError(
                "coincident contacts (theta = 0): use self_term for a contact's own load"
            )
        return self.gamma * self.dimensionless(theta, poisson_ratio) / (E * R)

    def self_term(self, radius, youngs_modulus, poisson_ratio, contact_radius=None):
        R, E, nu = np.broadcast_arrays(
            np.atleast_1d(np.asarray(radius, dtype=float)),
            np.asarray(youngs_modulus, dtype=float),
            np.asarray(poisson_ratio, dtype=float),
        )
        nu = self._nu(nu, R.size)
        uniq, inv = np.unique(nu, return_inverse=True)
        out = np.array([self._at_nu(float(v))[2] for v in uniq])[inv.reshape(-1)]
        if contact_radius is not None:
            a = np.broadcast_to(np.asarray(contact_radius, dtype=float), R.shape)
            out = out + self._clog_nu(nu) * np.log(a / (2.0 * R))
        return self.gamma * out / (E * R)
