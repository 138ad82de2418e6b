"""Multi-contact influence kernels: the half-space (Boussinesq) kernel of Brodu et al.

An *influence kernel* answers: by how much does a unit normal force at contact ``k`` of a
particle increase the effective overlap at another contact ``c`` of the same particle?
Every kernel follows one interface (shared with
:class:`~mcdem.reference.sphere_kernel.SphereKernel`):

``kernel(n_k, n_c, x_k, x_c, radius, youngs_modulus, poisson_ratio) -> (m,) [m/N]``
    ``n_k, n_c`` (m, 3) unit normals pointing **into** the particle (the direction of the
    compressive load), ``x_k, x_c`` (m, 3) the contact points relative to the particle
    centre, ``radius`` (m,), ``E, nu`` scalars or (m,).  The value is
    ``delta_{k->c} / F_k``: positive increases the effective overlap of ``c``.
``kernel.self_term(radius, youngs_modulus, poisson_ratio) -> (m,) [m/N]``
    the regular finite-size part of a contact's response to its *own* load (zero for the
    half-space, whose own-load response is the Hertz law itself).
``kernel.name``
    a short identifier (``"halfspace"``, ``"sphere"``).

Half-space kernel (Brodu, Dijksman & Behringer, PRE 91, 032201)::

    delta_{k->c} = -gamma (1+nu) F_k / (2 pi E d) * [ (n_k.u)(n_c.u) + (3-4nu) n_k.n_c
                   - (1-2nu) ((n_k + u).n_c) / (1 + n_k.u) ]

with ``u`` the unit vector from contact point ``k`` to contact point ``c`` and ``d`` their
distance.  On a sphere of radius R with contacts at angle theta, s = sin(theta/2):
``delta = -gamma (1+nu) F B / (4 pi E R s)``, ``B = 2 - 2nu + 2(1-2nu)s - (7-8nu)s^2``.

Degenerate geometry (decisions, each tested in ``tests/reference/test_kernels.py``):

* ``d -> 0`` (coincident contact points): the point-load kernel is ``O(1/d)`` and has no
  meaningful finite limit (the real response is set by the contact patch size, which the
  point-load model does not know).  Two contacts of a particle at the same point means
  two neighbours occupy the same place, i.e. corrupted input.  We **raise**
  :class:`KernelGeometryError` (a ``ValueError``) naming the offending rows when
  ``d <= min_distance * radius`` (``min_distance = 1e-9`` by default).  Nothing is clipped.
* ``1 + n_k.u -> 0`` (point ``c`` seen from ``k`` straight out of the body along
  ``-n_k``): the last term is ``0/0`` whose limit depends on the direction of approach
  (it diverges like ``2 t.n_c / alpha``), i.e. a genuine singularity of the Boussinesq
  formula, which assumes ``c`` on the surface plane of ``k``.  It cannot occur for contact
  points on (or at the middle of shallow lenses of) a convex particle: on a sphere
  ``n_k.u = sin(theta/2) >= 0``.  When ``nu != 0.5`` and ``1 + n_k.u <= min_denominator``
  (``1e-6`` by default) we **raise** :class:`KernelGeometryError`.
* ``nu = 0.5``: the factor ``(1 - 2nu)`` is exactly zero and the last term is skipped
  (never evaluated as ``0 * inf``), so the singular denominator is harmless there.
* zero-force contacts: the kernel is per unit force and does not depend on ``F_k``; a
  contact with ``F_k = 0`` contributes ``K F_k = 0`` exactly.  It still *receives* the
  influence of the other contacts (its effective overlap can become positive), which
  the packing solver needs for contact activation.
"""

from __future__ import annotations

import numpy as np

__all__ = ["HalfSpaceKernel", "KernelGeometryError", "sphere_closed_form"]


class KernelGeometryError(ValueError):
    """Raised when a kernel is evaluated on geometry where it is singular.

    Attributes:
        rows: indices (into the m evaluated pairs) of the offending pairs.
    """

    def __init__(self, message: str, rows: np.ndarray):
        super().__init__(message)
        self.rows = np.asarray(rows)


def _as_m(value, m: int, name: str) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    if a.ndim == 0:
        a = np.full(m, float(a))
    if a.shape != (m,):
        raise ValueError(f"{name}: expected a scalar or shape ({m},), got {a.shape}")
    return a


def _validate_material(E: np.ndarray, nu: np.ndarray) -> None:
    bad = np.flatnonzero(~(E > 0))
    if bad.size:
        raise ValueError(f"youngs_modulus must be > 0 (row {bad[0]}: {E[bad[0]]})")
    bad = np.flatnonzero(~((nu > -1.0) & (nu <= 0.5)))
    if bad.size:
        raise ValueError(f"poisson_ratio must be in (-1, 0.5] (row {bad[0]}: {nu[bad[0]]})")


class HalfSpaceKernel:
    """Boussinesq half-space influence kernel (Brodu et al. 2015) with prefactor ``gamma``.

    Args:
        gamma: empirical geometric prefactor (1 in the Boussinesq limit; LIGGGHTS uses
            1.125 by default).
        min_distance: coincident-point threshold, relative to the particle radius.
        min_denominator: threshold on ``1 + n_k.u`` (see the module docstring).
    """

    name = "halfspace"

    def __init__(
        self, gamma: float = 1.0, *, min_distance: float = 1e-9, min_denominator: float = 1e-6
    ):
        gamma = float(gamma)
        if not np.isfinite(gamma) or gamma < 0:
            raise ValueError(f"gamma must be finite and >= 0, got {gamma}")
        self.gamma = gamma
        self.min_distance = float(min_distance)
        self.min_denominator = float(min_denominator)

    def __repr__(self) -> str:
        return f"HalfSpaceKernel(gamma={self.gamma})"

    def __call__(self, n_k, n_c, x_k, x_c, radius, youngs_modulus, poisson_ratio) -> np.ndarray:
        n_k = np.asarray(n_k, dtype=float)
        n_c = np.asarray(n_c, dtype=float)
        x_k = np.asarray(x_k, dtype=float)
        x_c = np.asarray(x_c, dtype=float)
        if n_k.ndim != 2 or n_k.shape[1] != 3:
            raise ValueError(f"n_k must have shape (m, 3), got {n_k.shape}")
        m = n_k.shape[0]
        for name, a in (("n_c", n_c), ("x_k", x_k), ("x_c", x_c)):
            if a.shape != (m, 3):
                raise ValueError(f"{name} must have shape ({m}, 3), got {a.shape}")
        radius = _as_m(radius, m, "radius")
        E = _as_m(youngs_modulus, m, "youngs_modulus")
        nu = _as_m(poisson_ratio, m, "poisson_ratio")
        _validate_material(E, nu)
        if m == 0:
            return np.zeros(0)

        r = x_c - x_k
        d = np.sqrt(np.einsum("ij,ij->i", r, r))
        bad = np.flatnonzero(~(d > self.min_distance * radius))
        if bad.size:
            raise KernelGeometryError(
                f"half-space kernel: coincident contact points (d = {d[bad[0]]:.3e} m, "
                f"radius {radius[bad[0]]:.3e} m) in {bad.size} pair(s), first rows "
                f"{bad[:10].tolist()}; the point-load kernel is singular as 1/d",
                bad,
            )
        u = r / d[:, None]
        nk_u = np.einsum("ij,ij->i", n_k, u)
        nc_u = np.einsum("ij,ij->i", n_c, u)
        nk_nc = np.einsum("ij,ij->i", n_k, n_c)
        bracket = nk_u * nc_u + (3.0 - 4.0 * nu) * nk_nc
        coef = 1.0 - 2.0 * nu
        has_last = coef != 0.0
        if np.any(has_last):
            den = 1.0 + nk_u[has_last]
            bad = np.flatnonzero(has_last)[~(den > self.min_denominator)]
            if bad.size:
                raise KernelGeometryError(
                    f"half-space kernel: 1 + n_k.u_kc = {1.0 + nk_u[bad[0]]:.3e} <= "
                    f"{self.min_denominator:g} in {bad.size} pair(s), first rows "
                    f"{bad[:10].tolist()}: contact point c lies outside the body straight "
                    "above k, where the Boussinesq formula is singular",
                    bad,
                )
            num = nk_nc[has_last] + nc_u[has_last]
            bracket[has_last] -= coef[has_last] * num / den
        return -self.gamma * (1.0 + nu) / (2.0 * np.pi * E * d) * bracket

    def self_term(self, radius, youngs_modulus, poisson_ratio) -> np.ndarray:
        """Own-load finite-size correction: zero for the half-space (shape of ``radius``)."""
        return np.zeros(np.shape(np.atleast_1d(np.asarray(radius, dtype=float))))


def sphere_closed_form(theta, radius, youngs_modulus, poisson_ratio, gamma: float = 1.0):
    """Half-space kernel for two contacts at angle ``theta`` [rad] on a sphere [m/N].

    ``-gamma (1+nu) B(theta) / (4 pi E R s)``, ``s = sin(theta/2)``,
    ``B = 2 - 2nu + 2(1-2nu)s - (7-8nu)s^2`` (the kernel above, both contacts on the sphere).
    """
    s = np.sin(0.5 * np.asarray(theta, dtype=float))
    nu = np.asarray(poisson_ratio, dtype=float)
    B = 2.0 - 2.0 * nu + 2.0 * (1.0 - 2.0 * nu) * s - (7.0 - 8.0 * nu) * s**2
    return -gamma * (1.0 + nu) * B / (4.0 * np.pi * youngs_modulus * radius * s)
