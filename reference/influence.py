"""Finite-sphere influence function by one axisymmetric FEM solve (scikit-fem).

A unit point force F = 1 acts at the north pole, pointing into the sphere (-e_z), and is
balanced by the uniform body force b = +e_z / V (V = 4 pi R^3 / 3), so the load is
self-equilibrated; rigid translation is removed by taking the volume mean of u_z to be
zero (axisymmetry already removes the other rigid modes).  Superposition of such
responses is exact for any equilibrated set of normal contact loads (the body forces
cancel).

Output: the normal surface displacement

    g(theta) = u(theta) . e_out(theta)   [F / (E R)],

positive outwards (i.e. positive = increases the overlap of a contact at theta), at the
P2 surface nodes, theta the angle from the loaded pole.  Close to the load g follows
the Boussinesq half-space closed form on the sphere (reference/kernels.py),

    g_B(theta) = -(1 + nu) B(theta) / (4 pi s),  s = sin(theta/2),
    B = 2 - 2 nu + 2 (1 - 2 nu) s - (7 - 8 nu) s^2,

and remainder(theta) = g - g_B is the finite-size part that is tabulated.
Dimensionless: E = R = 1.  Mixed P2-P1 u-p (no locking at nu = 1/2).
"""

import math

import numpy as np
from scipy.sparse.linalg import spsolve
from skfem import LinearForm, asm

from .forms import dof_components, mixed_bases, mixed_matrix
from .mesh import graded_ball_cell, sphere_facets

__all__ = ["boussinesq_sphere", "influence_function"]


def boussinesq_sphere(theta, poisson_ratio):
    """Half-space (Boussinesq) normal displacement g_B(theta) on the unit sphere per unit
    force, E = 1, sign as :func:`influence_function` (negative near the load)."""
    s = np.sin(0.5 * np.asarray(theta, dtype=float))
    nu = poisson_ratio
    b = 2.0 - 2.0 * nu + 2.0 * (1.0 - 2.0 * nu) * s - (7.0 - 8.0 * nu) * s**2
    return -(1.0 + nu) * b / (4.0 * math.pi * s)


def influence_mesh(kappa=0.08, rho_min=2e-5, hmax=0.12):
    """Half disc r >= 0, |z| <= 1 graded geometrically towards the north pole:
    h = min(hmax, kappa max(rho, rho_min)), rho = distance to the pole."""

    def h(x):
        rho = np.hypot(x[0], x[1] - 1.0)
        return np.minimum(hmax, kappa * np.maximum(rho, rho_min))

    return graded_ball_cell(2, h, full_z=True, max_passes=80)


@LinearForm
def _unit_body_force_z(v, w):
    return v[1] * w.x[0]


def influence_function(poisson_ratio, kappa=0.08, rho_min=2e-5):
    """FEM influence function of a unit pole load on the unit sphere (E = 1).

    Returns
    -------
    theta : ndarray, sorted, (0, pi]
    g : ndarray, normal surface displacement (outward positive) per unit force.
    n_dofs : int
    """
    mesh, planes = influence_mesh(kappa, rho_min)
    ub, pb = mixed_bases(mesh, axisymmetric=True)
    K = mixed_matrix(ub, pb, poisson_ratio, axisymmetric=True)
    comp = dof_components(ub)
    x = ub.doflocs
    N = K.shape[0]
    f = np.zeros(N)
    bz = asm(_unit_body_force_z, ub)
    f[: ub.N] = bz / bz.sum() / (2.0 * np.pi)  # total +1 (exactly discrete)
    pole = np.nonzero((comp == 1) & (np.hypot(x[0], x[1] - 1.0) < 1e-12))[0]
    centre = np.nonzero((comp == 1) & (np.hypot(x[0], x[1]) < 1e-12))[0]
    f[pole] -= 1.0 / (2.0 * np.pi)  # ring weight r: 2 pi r -> 2 pi
    fixed = np.concatenate([np.nonzero((comp == 0) & (np.abs(x[0]) < 1e-12))[0], centre])
    free = np.setdiff1d(np.arange(N), fixed)
    u = np.zeros(N)
    u[free] = spsolve(K[free][:, free].tocsc(), f[free])
    uz = u[: ub.N][comp == 1]
    wz = bz[comp == 1]
    u[np.nonzero(comp == 1)[0]] -= np.dot(wz, uz) / wz.sum()  # volume mean u_z = 0
    surf = ub.get_dofs(facets=sphere_facets(mesh, planes)).all()
    sr, sz = surf[comp[surf] == 0], surf[comp[surf] == 1]
    order = np.lexsort((x[1, sr], x[0, sr]))
    sr = sr[order]
    sz = sz[np.lexsort((x[1, sz], x[0, sz]))]
    theta = np.arctan2(x[0, sr], x[1, sr])
    g = u[sr] * np.sin(theta) + u[sz] * np.cos(theta)
    keep = theta > 0
    i = np.argsort(theta[keep])
    return theta[keep][i], g[keep][i], N
