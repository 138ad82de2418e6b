"""Mixed u-p (Taylor-Hood P2-P1) linear elasticity that does not lock as nu -> 1/2.

Stress split into deviatoric and volumetric parts with an independent pressure p:

    sigma = 2 mu dev(eps(u)) - p I,        div u + p / kappa = 0,

    mu = E / (2 (1 + nu)),   kappa = E / (3 (1 - 2 nu))   (1/kappa = 0 at nu = 1/2).

Weak form (saddle point, symmetric indefinite):

    a(u, v) = int 2 mu dev eps(u) : dev eps(v) dV
    b(v, q) = - int q div v dV
    c(p, q) = int p q / kappa dV
    [[A, B^T], [B, -C]] [u; p] = [f; 0].

P2-P1 is inf-sup stable, so the error is uniform in nu, including nu = 1/2 exactly.
Axisymmetric variant: coordinates (r, z), dV = r dr dz (the 2 pi is left out and
restored by the caller), hoop strain eps_tt = u_r / r.
"""

import numpy as np
import scipy.sparse as sp
from skfem import (
    Basis,
    BilinearForm,
    ElementTetP1,
    ElementTetP2,
    ElementTriP1,
    ElementTriP2,
    ElementVector,
    asm,
)

__all__ = ["lame", "mixed_bases", "mixed_matrix", "dof_components"]


def lame(youngs_modulus, poisson_ratio):
    """(mu, 1/kappa) for E, nu in [0, 1/2]."""
    mu = youngs_modulus / (2.0 * (1.0 + poisson_ratio))
    inv_kappa = 3.0 * (1.0 - 2.0 * poisson_ratio) / youngs_modulus
    return mu, inv_kappa


def _eps(u, x, axi):
    """Strain components as a list of (i, j, value) plus the trace."""
    g = u.grad
    if axi:
        err, ezz, ett = g[0][0], g[1][1], u[0] / x[0]
        erz = 0.5 * (g[0][1] + g[1][0])
        return (err, ezz, ett), (erz,), err + ezz + ett
    diag = (g[0][0], g[1][1], g[2][2])
    off = (0.5 * (g[0][1] + g[1][0]), 0.5 * (g[0][2] + g[2][0]), 0.5 * (g[1][2] + g[2][1]))
    return diag, off, diag[0] + diag[1] + diag[2]


def _forms(axi):
    def weight(x):
        return x[0] if axi else 1.0

    @BilinearForm
    def a_dev(u, v, w):
        du, ou, tu = _eps(u, w.x, axi)
        dv, ov, tv = _eps(v, w.x, axi)
        inner = sum(a * b for a, b in zip(du, dv)) + 2.0 * sum(a * b for a, b in zip(ou, ov))
        return 2.0 * w.mu * (inner - tu * tv / 3.0) * weight(w.x)

    @BilinearForm
    def b_div(u, q, w):
        return -q * _eps(u, w.x, axi)[2] * weight(w.x)

    @BilinearForm
    def c_mass(p, q, w):
        return p * q * w.inv_kappa * weight(w.x)

    return a_dev, b_div, c_mass


def mixed_bases(mesh, axisymmetric, intorder=4):
    """(displacement P2 vector basis, pressure P1 basis) on ``mesh``."""
    if mesh.dim() == 2:
        eu, ep = ElementVector(ElementTriP2()), ElementTriP1()
    else:
        eu, ep = ElementVector(ElementTetP2(), 3), ElementTetP1()
    ub = Basis(mesh, eu, intorder=intorder)
    return ub, ub.with_element(ep)


def mixed_matrix(ub, pb, poisson_ratio, axisymmetric, youngs_modulus=1.0):
    """Assembled saddle-point matrix [[A, B^T], [B, -C]] (CSR)."""
    mu, inv_kappa = lame(youngs_modulus, poisson_ratio)
    a_dev, b_div, c_mass = _forms(axisymmetric)
    A = asm(a_dev, ub, mu=mu)
    B = asm(b_div, ub, pb)
    C = asm(c_mass, pb, inv_kappa=inv_kappa) if inv_kappa > 0 else sp.csr_matrix((pb.N, pb.N))
    return sp.bmat([[A, B.T], [B, -C]], format="csr")


def dof_components(ub):
    """Component index (0..dim-1) of each displacement dof of a vector basis."""
    comp = np.empty(ub.N, dtype=int)
    for name in ("nodal_dofs", "edge_dofs", "facet_dofs", "interior_dofs"):
        d = getattr(ub, name)
        if d.size:
            for i in range(d.shape[0]):
                comp[d[i]] = i
    return comp
