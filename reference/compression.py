"""Single linear-elastic sphere compressed by rigid frictionless platens (scikit-fem).

Dimensionless: E = R = 1, so a displacement is d/R and a force is F/(E R^2).

Modes (each platen moves ``d`` towards the centre):

* ``"simple"``: two opposite platens z = +-(1 - d).  Axisymmetric, quarter disc
  r >= 0, z >= 0 with the symmetry plane z = 0 (u_z = 0) and the axis (u_r = 0).
* ``"die"``: as ``"simple"`` plus a rigid frictionless lateral cylinder r = 1 that
  touches the undeformed equator (radial gap 1 - r - u_r >= 0).  Axisymmetric.
* ``"hydrostatic"``: six platens x, y, z = +-(1 - d).  3D octant x, y, z >= 0 with
  three symmetry planes (u_i = 0 on x_i = 0) -- the model is exact, cubic symmetry is
  not imposed further.  STATUS: implemented but not yet verified -- the condensed
  compliance needs one 3D back-substitution per contact candidate (L=0: 29,084 dofs,
  1,068 candidates) and did not finish within the session on a loaded 2-core box;
  no test covers it and its default refinement is not yet calibrated.

Unilateral frictionless contact, node-to-rigid-plane on every P2 surface node (vertex
and edge midpoint), with the gap measured from the exact sphere surface

    g = (1 - d) - sqrt(1 - |x_t|^2) - u_n >= 0,    lambda >= 0,    g lambda = 0,

(x_t: the node's coordinates tangential to the platen, u_n: the normal displacement
component).  It is solved exactly (no penalty): the bulk is condensed onto the
contact candidates, g = g0(d) + C lambda with the SPD contact compliance
C = (K^-1)_cc (one sparse LU, one back-substitution per candidate), and the linear
complementarity problem g >= 0, lambda >= 0, g.lambda = 0 is solved at each load step by
the finite active-set algorithm of Lawson-Hanson (NNLS on the Cholesky factor of C).
The frictionless linear problem is path-independent, so the quasi-static load steps are
independent solves that share the factorisation; lambda is the nodal reaction.

Bulk: Taylor-Hood P2-P1 mixed u-p elasticity (``forms.py``), free of locking up to and
including nu = 1/2.  Small-strain linear elasticity: at large d the sphere is stiffer
than Hertz (finite size) but geometric nonlinearity is not modelled.
"""

import enum
import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import cholesky, solve_triangular
from scipy.optimize import nnls
from scipy.sparse.linalg import splu

from .forms import dof_components, mixed_bases, mixed_matrix
from .mesh import graded_ball_cell, sphere_facets

__all__ = ["Mode", "CompressionResult", "sphere_compression", "default_refinement",
           "compression_mesh"]


class Mode(str, enum.Enum):
    """Platen arrangement of :func:`sphere_compression`."""

    SIMPLE = "simple"
    DIE = "die"
    HYDROSTATIC = "hydrostatic"


#: default ``refinement`` level per mode: within 1% of the mesh limit for d/R >= 0.01
_DEFAULT_REFINEMENT = {Mode.SIMPLE: 3, Mode.DIE: 3, Mode.HYDROSTATIC: 1}


def default_refinement(mode):
    """Default refinement level of a mode (see the module docstring of the tests)."""
    return _DEFAULT_REFINEMENT[_check_mode(mode)]


@dataclass(frozen=True)
class CompressionResult:
    """Platen forces of a compressed sphere, all dimensionless (E = R = 1).

    Attributes
    ----------
    mode : str
    poisson_ratio : float
    displacements : ndarray
        d/R, displacement of each platen towards the centre.
    force : ndarray
        F/(E R^2), normal force on one platen at each displacement.
    contact_radius : ndarray
        a/R of one platen contact (mid-way between the outermost active node and the
        next inactive surface node; uncertainty +- half the local mesh size).
    lateral_force : ndarray
        ``"die"``: total radial reaction of the cylinder wall on the whole sphere,
        integral of the wall pressure over the contact band, F/(E R^2); zero otherwise.
    refinement : int
    n_dofs : int
        displacement + pressure unknowns of the (symmetry-reduced) model.
    """

    mode: str
    poisson_ratio: float
    displacements: np.ndarray
    force: np.ndarray
    contact_radius: np.ndarray
    lateral_force: np.ndarray
    refinement: int
    n_dofs: int


def _check_mode(mode):
    try:
        return Mode(mode.value if isinstance(mode, enum.Enum) else mode)
    except ValueError:
        raise ValueError(f"mode must be one of {[m.value for m in Mode]}, got {mode!r}") from None


def _check_inputs(mode, poisson_ratio, displacements, refinement):
    mode = _check_mode(mode)
    nu = float(poisson_ratio)
    if not (math.isfinite(nu) and 0.0 <= nu <= 0.5):
        raise ValueError(f"poisson_ratio must be in [0, 0.5], got {poisson_ratio!r}")
    d = np.atleast_1d(np.asarray(displacements, dtype=float))
    if d.ndim != 1 or d.size == 0:
        raise ValueError(f"displacements must be a non-empty 1D sequence, got {displacements!r}")
    bad = ~np.isfinite(d) | (d <= 0.0) | (d >= 0.5)
    if bad.any():
        raise ValueError(f"displacements (d/R) must be finite and in (0, 0.5); bad value "
                         f"{d[bad][0]!r} at index {int(np.argmax(bad))}")
    if np.any(np.diff(d) <= 0.0):
        i = int(np.argmax(np.diff(d) <= 0.0)) + 1
        raise ValueError(f"displacements must be strictly increasing; {d[i]!r} at index {i} "
                         f"follows {d[i - 1]!r}")
    if refinement is None:
        refinement = _DEFAULT_REFINEMENT[mode]
    if isinstance(refinement, bool) or not isinstance(refinement, (int, np.integer)) \
            or refinement < 0:
        raise ValueError(f"refinement must be a non-negative integer, got {refinement!r}")
    return mode, nu, d, int(refinement)


def compression_mesh(mode, refinement, d_min=0.01):
    """Graded mesh of the symmetry cell: target size h = kappa max(rho, rho0), where rho
    is the distance to the nearest contact centre (pole(s); for the die also the
    equator), kappa halves with each refinement level and the floor
    rho0 <= sqrt(d_min)/2 keeps ~1/kappa elements inside the smallest (Hertz) contact
    radius a ~ sqrt(R d_min)."""
    mode = _check_mode(mode)
    floor = 0.5 * math.sqrt(d_min)
    if mode is Mode.HYDROSTATIC:
        centres = np.eye(3)
        kappa, rho0, hmax = 0.5 * 2.0 ** -refinement, min(0.08, floor), 0.3
    else:
        centres = np.array([[0.0, 1.0]] + ([[1.0, 0.0]] if mode is Mode.DIE else []))
        kappa, rho0, hmax = 1.0 * 2.0 ** -refinement, min(0.05, floor), 0.25

    def h(x):
        rho = np.min([np.linalg.norm(x - c[:, None], axis=0) for c in centres], axis=0)
        return np.minimum(hmax, kappa * np.maximum(rho, rho0))

    return graded_ball_cell(centres.shape[1], h)


class _Model:
    """Assembled symmetry cell with its contact candidates."""

    def __init__(self, mode, nu, refinement, d_min, d_max):
        self.mode = mode
        self.axi = mode is not Mode.HYDROSTATIC
        mesh, planes = compression_mesh(mode, refinement, d_min)
        ub, pb = mixed_bases(mesh, self.axi)
        self.K = mixed_matrix(ub, pb, nu, self.axi)
        self.N = self.K.shape[0]
        comp = dof_components(ub)
        x = ub.doflocs
        dim = mesh.dim()
        # symmetry: u_i = 0 on the plane x_i = 0
        sym = [np.nonzero((comp == i) & (np.abs(x[i]) < 1e-12))[0] for i in planes]
        self.sym = np.unique(np.concatenate(sym))
        surf = ub.get_dofs(facets=sphere_facets(mesh, planes)).all()
        # candidates: platen normal along axis i = dim-1 (axi) or any axis (3D)
        axes = [dim - 1] if self.axi else list(range(dim))
        # candidates inside a cap twice the rigid-overlap radius sqrt(2 d) (the contact
        # radius is ~ sqrt(d)); reaching the cap edge is detected and raises
        self.rho_cap = min(0.8, 2.0 * math.sqrt(2.0 * d_max))
        dofs, g_shape, group, rho = [], [], [], []
        for i in axes:
            s = surf[comp[surf] == i]
            s = s[np.sum(x[:, s] ** 2, axis=0) - x[i, s] ** 2 < self.rho_cap ** 2]
            xt2 = np.sum(x[:, s] ** 2, axis=0) - x[i, s] ** 2
            dofs.append(s)
            g_shape.append(1.0 - np.sqrt(np.clip(1.0 - xt2, 0.0, None)))
            group.append(np.full(s.size, 0 if i == dim - 1 else 2))  # 0: force platen
            rho.append(np.sqrt(xt2))
        if mode is Mode.DIE:          # cylinder r = 1: g = 1 - sqrt(1 - z^2) - u_r
            s = surf[(comp[surf] == 0) & (np.abs(x[1, surf]) < self.rho_cap)]
            dofs.append(s)
            g_shape.append(1.0 - np.sqrt(np.clip(1.0 - x[1, s] ** 2, 0.0, None)))
            group.append(np.full(s.size, 1))
            rho.append(np.abs(x[1, s]))
        self.cdofs = np.concatenate(dofs)
        self.g_shape = np.concatenate(g_shape)
        self.group = np.concatenate(group)
        self.rho = np.concatenate(rho)
        self.moving = self.group != 1        # platens move by d, the die wall does not
        self.n_dofs = self.N

    def gap0(self, d):
        """Gap of each candidate at zero displacement."""
        return self.g_shape - np.where(self.moving, d, 0.0)

    def compliance(self, chunk=256):
        """Contact compliance C = (K^-1)_cc with the symmetry conditions imposed.

        u_n at the candidates due to nodal forces f at the candidates is C f; with the
        contact reaction lambda = -f >= 0 the gap is g = g0 + C lambda.  One sparse LU
        of the saddle-point matrix, one back-substitution per candidate."""
        free = np.setdiff1d(np.arange(self.N), self.sym)
        lu = splu(self.K[free][:, free].tocsc())
        pos = np.searchsorted(free, self.cdofs)
        n = pos.size
        C = np.empty((n, n))
        for j in range(0, n, chunk):
            cols = np.arange(j, min(n, j + chunk))
            rhs = np.zeros((free.size, cols.size))
            rhs[pos[cols], np.arange(cols.size)] = 1.0
            C[:, cols] = lu.solve(rhs)[pos]
        return 0.5 * (C + C.T)


def _lcp(L, Linv_g0):
    """lambda >= 0 minimising 1/2 l.C.l + g0.l with C = L L^T (Lawson-Hanson NNLS):
    the exact solution of g = g0 + C lambda >= 0, lambda >= 0, g.lambda = 0."""
    lam, _ = nnls(L.T, -Linv_g0, maxiter=50 * L.shape[0])
    return lam


def _contact_radius(model, active, group):
    sel = model.group == group
    if not np.any(active & sel):
        return 0.0
    r_act = model.rho[active & sel].max()
    r_in = model.rho[~active & sel]
    r_in = r_in[r_in > r_act]
    return 0.5 * (r_act + r_in.min()) if r_in.size else r_act


def sphere_compression(mode, poisson_ratio, displacements, refinement=None):
    """Platen force and contact radius of a linear-elastic sphere (E = R = 1).

    Parameters
    ----------
    mode : {"simple", "die", "hydrostatic"} or :class:`Mode`
    poisson_ratio : float in [0, 0.5] (0.5 exactly is allowed: mixed u-p)
    displacements : sequence of float
        d/R per platen, finite, positive, strictly increasing, < 0.5.
    refinement : int, optional
        Mesh level (element size halves per level near the contacts); default
        :func:`default_refinement`.

    Returns
    -------
    CompressionResult
    """
    mode, nu, d, refinement = _check_inputs(mode, poisson_ratio, displacements, refinement)
    model = _Model(mode, nu, refinement, d[0], d[-1])
    L = cholesky(model.compliance(), lower=True)
    scale = 2.0 * np.pi if model.axi else 4.0      # axisymmetric ring / octant quarter
    force, radius, lateral = [], [], []
    for di in d:
        lam = _lcp(L, solve_triangular(L, model.gap0(di), lower=True))
        active = lam > 1e-12 * max(lam.max(), 1e-300)
        force.append(scale * lam[model.group == 0].sum())
        lateral.append(2.0 * scale * lam[model.group == 1].sum())
        radius.append(_contact_radius(model, active, 0))
        for grp in (0, 1):
            sel = model.group == grp
            if np.any(active & sel) and model.rho[active & sel].max() >= model.rho[sel].max():
                raise RuntimeError(f"contact reached the candidate cap at d/R = {di}")
    arr = lambda v: np.asarray(v, dtype=float)  # noqa: E731
    return CompressionResult(mode.value, nu, d, arr(force), arr(radius), arr(lateral),
                             refinement, model.n_dofs)
