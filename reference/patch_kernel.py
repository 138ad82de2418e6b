"""The finite-sphere kernel averaged over the contact patches, for the nonlocal solver
(interface of :class:`~.sphere_kernel.SphereKernel`, plus the patch radii).

    K(k -> c) = gamma / (E R) G(theta_kc, alpha_eff),   alpha_eff^2 = (alpha_k^2 + alpha_c^2)/2,
    own load:   gamma / (E R) S(alpha_c),               alpha = a / R,

G the double Hertz-pressure-weighted mean of the finite-sphere kernel over two patches whose
axes make the angle theta, S the same mean of its finite-size remainder over one patch
(:func:`~.lattice.patch_coupling`, :func:`~.lattice.patch_self_term`; why: docs/dense.rst).
The kernel depends on the contact forces through the Hertz contact radii a, so it is
``force_dependent``: the solver passes the radii of the current forces (``alpha_k``,
``alpha_c``) and asks :meth:`PatchSphereKernel.self_term` with the contact radius.

The tables are the engine's (``mcdem/data/patch_kernel.npz``, written from this package's
quadrature by ``reference/data/make_patch_kernel.py``), read here without importing the
engine; interpolation: cubic spline in nu across the table's values, bilinear in (theta,
alpha) as in the engine, theta clamped to [max(2 deg, alpha_eff), pi].
"""

from __future__ import annotations

import math
from importlib import resources

import numpy as np
from scipy.interpolate import CubicSpline

__all__ = ["PatchSphereKernel", "load_patch_tables"]

_MIN_THETA = math.radians(2.0)


def load_patch_tables() -> dict:
    """The stored tables (theta, alpha, nu, coupling[nu, theta, alpha], self_reg[nu, alpha],
    c_log[nu])."""
    with resources.files("mcdem").joinpath("data", "patch_kernel.npz").open("rb") as fh:
        with np.load(fh) as z:
            return {k: z[k] for k in z.files}


class PatchSphereKernel:
    """Patch-averaged finite-sphere multi-contact kernel, ``delta_{k->c} = K F_k`` [m/N]."""

    name = "sphere_patch"
    force_dependent = True

    def __init__(self, gamma=1.0, tables=None):
        gamma = float(gamma)
        if not np.isfinite(gamma) or gamma < 0:
            raise ValueError(f"gamma must be finite and >= 0, got {gamma!r}")
        self.gamma = gamma
        t = load_patch_tables() if tables is None else tables
        self.dtheta = float(t["theta"][1] - t["theta"][0])
        self.dalpha = float(t["alpha"][1] - t["alpha"][0])
        self._g = CubicSpline(t["nu"], t["coupling"], axis=0)
        self._s = CubicSpline(t["nu"], t["self_reg"], axis=0)
        self._c = CubicSpline(t["nu"], t["c_log"])
        self._per_nu = {}

    def __repr__(self):
        return f"PatchSphereKernel(gamma={self.gamma!r})"

    def _at(self, nu):
        hit = self._per_nu.get(nu)
        if hit is None:
            hit = (self._g(nu), self._s(nu), float(self._c(nu)))
            self._per_nu[nu] = hit
        return hit

    def coupling(self, theta, alpha, poisson_ratio):
        """G(theta, alpha) (E = R = gamma = 1), arrays of one shape."""
        theta, alpha = np.broadcast_arrays(np.asarray(theta, float), np.asarray(alpha, float))
        nu = np.broadcast_to(np.asarray(poisson_ratio, float), theta.shape)
        out = np.empty(theta.shape)
        for v in np.unique(nu):
            sel = nu == v
            g = self._at(float(v))[0]
            nt, na = g.shape
            a = alpha[sel]
            t = np.maximum(theta[sel], np.maximum(_MIN_THETA, a)) / self.dtheta
            u = np.minimum(np.maximum(a, 0.0) / self.dalpha, na - 1.0)
            it = np.minimum(t.astype(np.int64), nt - 2)
            ia = np.minimum(u.astype(np.int64), na - 2)
            ft, fa = np.minimum(t - it, 1.0), u - ia
            out[sel] = (1 - ft) * ((1 - fa) * g[it, ia] + fa * g[it, ia + 1]) + ft * (
                (1 - fa) * g[it + 1, ia] + fa * g[it + 1, ia + 1]
            )
        return out

    def own(self, alpha, poisson_ratio):
        """(S(alpha), dS/dalpha) (E = R = gamma = 1)."""
        alpha = np.atleast_1d(np.asarray(alpha, float))
        nu = np.broadcast_to(np.asarray(poisson_ratio, float), alpha.shape)
        s, ds = np.empty(alpha.shape), np.empty(alpha.shape)
        for v in np.unique(nu):
            sel = nu == v
            _, sreg, clog = self._at(float(v))
            na = sreg.size
            a = np.maximum(alpha[sel], 1e-4)
            u = np.minimum(a / self.dalpha, na - 1.0)
            ia = np.minimum(u.astype(np.int64), na - 2)
            fa = u - ia
            s[sel] = (1 - fa) * sreg[ia] + fa * sreg[ia + 1] + clog * np.log(a)
            ds[sel] = (sreg[ia + 1] - sreg[ia]) / self.dalpha + clog / a
        return s, ds

    def __call__(
        self, n_k, n_c, x_k, x_c, radius, youngs_modulus, poisson_ratio, alpha_k=None, alpha_c=None
    ):
        if alpha_k is None or alpha_c is None:
            raise ValueError("PatchSphereKernel needs the patch radii alpha_k, alpha_c")
        n_k = np.atleast_2d(np.asarray(n_k, dtype=float))
        n_c = np.atleast_2d(np.asarray(n_c, dtype=float))
        cosang = np.einsum("ij,ij->i", n_k, n_c) / (
            np.linalg.norm(n_k, axis=1) * np.linalg.norm(n_c, axis=1)
        )
        theta = np.arccos(np.clip(cosang, -1.0, 1.0))
        ae = np.sqrt(0.5 * (np.asarray(alpha_k) ** 2 + np.asarray(alpha_c) ** 2))
        R = np.asarray(radius, dtype=float)
        E = np.asarray(youngs_modulus, dtype=float)
        return self.gamma * self.coupling(theta, ae, poisson_ratio) / (E * R)

    def self_term(
        self, radius, youngs_modulus, poisson_ratio, contact_radius=None, derivative=False
    ):
        """gamma S(a / R) / (E R) (and, ``derivative``, its derivative by a)."""
        if contact_radius is None:
            raise ValueError("PatchSphereKernel.self_term needs the contact radius")
        R, E, a = np.broadcast_arrays(
            np.atleast_1d(np.asarray(radius, float)),
            np.asarray(youngs_modulus, float),
            np.asarray(contact_radius, float),
        )
        s, ds = self.own(a / R, poisson_ratio)
        pre = self.gamma / (E * R)
        return (pre * s, pre * ds / R) if derivative else pre * s
