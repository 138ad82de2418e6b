"""Mixed u-p (Taylor-Hood P2-P1) finite-strain neo-Hookean elasticity: the geometrically and
materially nonlinear counterpart of ``mcdem.reference.forms``, free of locking as nu -> 1/2.

Deformation gradient F = I + grad u (reference configuration X, E = 1), J = det F,
I_1 = tr(F^T F). The decoupled compressible neo-Hookean solid with an independent pressure p
(Simo & Taylor, Comput. Methods Appl. Mech. Eng. 85 (1991) 273; Bonet & Wood, *Nonlinear
Continuum Mechanics for Finite Element Analysis*, 2nd ed., sec. 6.6 and 8.6) is the saddle point
of

    Pi(u, p) = int [ mu / 2 (J^(-2/3) I_1 - 3) + p (J - 1) - p^2 / (2 kappa) ] dV,

    mu = E / (2 (1 + nu)),   kappa = E / (3 (1 - 2 nu))   (1/kappa = 0 at nu = 1/2),

whose stationarity in p gives p = kappa (J - 1) (the volumetric energy kappa/2 (J - 1)^2; at
nu = 1/2 the constraint J = 1). The first Piola-Kirchhoff stress is

    P = mu J^(-2/3) F - (mu / 3) I_1 J^(-5/3) cof F + p cof F,        cof F = J F^-T,

and at infinitesimal strain Pi is the linear-elastic functional of ``mcdem.reference.forms``
with the same E and nu (sigma = 2 mu dev eps + p I, p = kappa tr eps), so the two references
agree as the load goes to zero (``tests/reference/test_hyperelastic.py``).

Residual and tangent (rows u then p, the layout of ``mcdem.reference.forms.mixed_matrix``):

    R_u(v) = int P : grad v,          R_p(q) = int q (J - 1 - p / kappa),
    K = [[A, B^T], [B, -M / kappa]],  A = dP/dF (with p fixed),  B(u, q) = int q cof F : grad u.

The material tangent dP/dF is taken by complex-step differentiation of the closed-form P at
each quadrature point (Squire & Trapp, SIAM Rev. 40 (1998) 110): exact to rounding (no
subtractive cancellation), so Newton converges quadratically, and the stress is never
differentiated by hand. Three-dimensional bases only (the lattice cells).
"""

import numpy as np
import scipy.sparse as sp
from skfem import BilinearForm, Functional, LinearForm, asm

from .forms import lame

__all__ = ["cofactor", "neo_hookean_stress", "neo_hookean_tangent", "NeoHookean"]

#: complex step [dimensionless]: far below rounding of F, above the smallest normal double
_STEP = 1e-30


def cofactor(F):
    """cof F = J F^-T of a (3, 3, ...) array (any dtype), and J = det F."""
    c = np.empty_like(F)
    for i in range(3):
        i1, i2 = (i + 1) % 3, (i + 2) % 3
        for j in range(3):
            j1, j2 = (j + 1) % 3, (j + 2) % 3
            c[i, j] = F[i1, j1] * F[i2, j2] - F[i1, j2] * F[i2, j1]
    return c, F[0, 0] * c[0, 0] + F[0, 1] * c[0, 1] + F[0, 2] * c[0, 2]


def neo_hookean_stress(F, p, mu):
    """First Piola-Kirchhoff stress P (3, 3, ...) at deformation gradient F and pressure p."""
    cof, J = cofactor(F)
    i1 = np.einsum("ij...,ij...->...", F, F)
    return mu * J ** (-2.0 / 3.0) * F + (p - (mu / 3.0) * i1 * J ** (-5.0 / 3.0)) * cof


def neo_hookean_tangent(F, p, mu):
    """dP/dF (3, 3, 3, 3, ...) at fixed p, by complex step (exact to rounding)."""
    A = np.empty((3, 3) + F.shape)
    Fc = F.astype(complex)
    for k in range(3):
        for m in range(3):
            Fc[k, m] += 1j * _STEP
            A[:, :, k, m] = neo_hookean_stress(Fc, p, mu).imag / _STEP
            Fc[k, m] = F[k, m]
    return A


@BilinearForm
def _c_pp(p, q, w):
    return p * q * w.inv_kappa


@LinearForm
def _r_p(q, w):
    return q * (w.Jm1 - w.pr * w.inv_kappa)


@Functional
def _energy(w):
    return (
        0.5 * w.mu * (w.i1 * w.J ** (-2.0 / 3.0) - 3.0)
        + w.pr * (w.J - 1.0)
        - 0.5 * w.pr**2 * w.inv_kappa
    )


class NeoHookean:
    """The assembled neo-Hookean solid on the Taylor-Hood bases ``ub`` (vector P2 on
    tetrahedra) and ``pb`` (P1), E = ``youngs_modulus``, nu = ``poisson_ratio``.

    The displacement blocks are assembled element by element with one tensor contraction per
    block over (local dofs, components, quadrature points) from the scalar P2 shape-function
    gradients (skfem orders the dofs of ``ElementVector`` as 3 s + c for scalar dof s and
    component c), nine times fewer products than a form evaluated per pair of vector basis
    functions, whose gradients are zero outside one row; the pressure mass and the volumetric
    residual use skfem forms. ``tests/reference/test_hyperelastic.py`` checks the result
    against finite differences of the residual and of the energy."""

    def __init__(self, ub, pb, poisson_ratio, youngs_modulus=1.0):
        if ub.mesh.dim() != 3 or ub.Nbfun != 30:
            raise ValueError("NeoHookean needs a vector P2 basis on tetrahedra")
        self.ub, self.pb = ub, pb
        self.mu, self.inv_kappa = lame(youngs_modulus, poisson_ratio)
        self.dphi = np.array([ub.basis[3 * a][0].grad[0] for a in range(10)])  # (10, 3, e, q)
        self.psi = np.array([np.asarray(pb.basis[a][0]) for a in range(pb.Nbfun)])  # (4, e, q)
        self.dx = ub.dx
        self.udofs = ub.element_dofs  # (30, e): local 3 a + c
        self.pdofs = pb.element_dofs + ub.N
        # the sparsity of [[A, B^T], [B, -C]] in coordinate form: A (a c, b e, element), B and
        # B^T (pressure a, b e, element), then the constant pressure block -C
        ud, pd, ne = self.udofs, self.pdofs, self.udofs.shape[1]
        C = (
            asm(_c_pp, pb, inv_kappa=self.inv_kappa).tocoo()
            if self.inv_kappa > 0
            else sp.coo_matrix((pb.N, pb.N))
        )
        self._rows = np.concatenate(
            [
                np.broadcast_to(ud[:, None, :], (30, 30, ne)).ravel(),
                np.broadcast_to(pd[:, None, :], (4, 30, ne)).ravel(),
                np.broadcast_to(ud[None, :, :], (4, 30, ne)).ravel(),
                C.row + ub.N,
            ]
        )
        self._cols = np.concatenate(
            [
                np.broadcast_to(ud[None, :, :], (30, 30, ne)).ravel(),
                np.broadcast_to(ud[None, :, :], (4, 30, ne)).ravel(),
                np.broadcast_to(pd[:, None, :], (4, 30, ne)).ravel(),
                C.col + ub.N,
            ]
        )
        self._c_data = -C.data
        self._n = ub.N + pb.N

    def _fields(self, x):
        F = self.ub.interpolate(x[: self.ub.N]).grad + np.eye(3)[:, :, None, None]
        return F, np.asarray(self.pb.interpolate(x[self.ub.N :]))

    def energy(self, x):
        """Pi at the state ``x`` = [u (ub.N); p (pb.N)] (the elastic energy at equilibrium,
        where p = kappa (J - 1) in the discrete sense)."""
        F, pr = self._fields(x)
        J = cofactor(F)[1]
        i1 = np.einsum("ij...,ij...->...", F, F)
        return float(asm(_energy, self.pb, mu=self.mu, i1=i1, J=J, pr=pr, inv_kappa=self.inv_kappa))

    def assemble(self, x):
        """Tangent K (CSR, the saddle-point layout of ``forms.mixed_matrix``) and residual
        R = dPi/dx at the state ``x`` = [u (ub.N); p (pb.N)]."""
        F, pr = self._fields(x)
        cof, J = cofactor(F)
        P = neo_hookean_stress(F, pr, self.mu)
        A = neo_hookean_tangent(F, pr, self.mu)
        g, dx = self.dphi, self.dx
        # A_uu local (a c, b e) = int A_cjel dphi_b,l dphi_a,j
        Ae = np.einsum("cjelxq,blxq,ajxq,xq->acbex", A, g, g, dx, optimize=True)
        Be = np.einsum("elxq,blxq,axq,xq->abex", cof, g, self.psi, dx, optimize=True)
        Re = np.einsum("cjxq,ajxq,xq->acx", P, g, dx, optimize=True)
        Be = Be.reshape(4, 30, -1)
        data = np.concatenate([Ae.ravel(), Be.ravel(), Be.ravel(), self._c_data])
        K = sp.coo_matrix((data, (self._rows, self._cols)), shape=(self._n,) * 2).tocsr()
        R = np.concatenate(
            [
                np.bincount(self.udofs.ravel(), Re.ravel(), minlength=self.ub.N),
                asm(_r_p, self.pb, Jm1=J - 1.0, pr=pr, inv_kappa=self.inv_kappa),
            ]
        )
        return K, R
