"""Single linear-elastic sphere compressed by rigid frictionless platens (scikit-fem).

Dimensionless: E = R = 1, so a displacement is d/R and a force is F/(E R^2).

Modes (each platen moves ``d`` towards the centre):

* ``"simple"``: two opposite platens z = +-(1 - d).  Axisymmetric, quarter disc
  r >= 0, z >= 0 with the symmetry plane z = 0 (u_z = 0) and the axis (u_r = 0).
* ``"die"``: as ``"simple"`` plus a rigid frictionless lateral cylinder r = 1 that
  touches the undeformed equator (radial gap 1 - r - u_r >= 0).  Axisymmetric.
* ``"hydrostatic"``: six platens x, y, z = +-(1 - d).  The problem (ball, loads,
  linear elasticity, frictionless unilateral contact: a strictly convex minimisation
  with a unique solution) is invariant under the 48 symmetries of the cube, so its
  solution is too, and only the 1/48 wedge x >= y >= z >= 0 of the ball is modelled
  (``mesh.graded_ball_wedge``; it holds one pole, e_x).  Mirror conditions u.m = 0 on
  its planes z = 0, y = z and x = y: the displacement of a node on one plane is kept
  in a local orthonormal tangential basis (2 dofs, 1 on the line where two planes meet,
  0 at the origin), u = T u_red, K_red = T^T K T (pressure dofs untouched).  The
  platen x = 1 - d touches the 8 wedges around e_x, so its force is 8 x the wedge's
  reaction.  Checked against the octant cell (three contacts, coordinate planes, 4
  octants per platen; ``_Model(..., cell="octant")``): at level 0, nu = 0.3,
  d = 0.01, 0.02, 0.05, 0.1 the two agree to 0.05, 0.38, 0.27, 0.04 % (different
  meshes), the wedge with 5,002 dofs / 147 candidates (4 s) instead of 27,521 / 1,068
  (30-120 s).  Candidates stay inside rho < 0.68 (the plane x = y, where the
  neighbouring platen acts too, is at rho >= 1/sqrt 2).  Default level 0 (5,002 dofs
  at d_min = 0.01, ~1-4 s per call on 2 cores); against level 1 (33,184 dofs,
  96-120 s) the force differs by at most 0.16 % (nu = 0.3) and 0.46 % (nu = 0.5)
  for d = 0.01, 0.05, 0.1 (table: ``benchmarks/README_reference.md``); level 2
  (~2.5e5 dofs) exceeds the memory of SuperLU on the dev machine.

Unilateral frictionless contact, node-to-rigid-plane on every P2 surface node (vertex
and edge midpoint), with the gap measured from the exact sphere surface::

    g = (1 - d) - sqrt(1 - |x_t|^2) - u_n >= 0,    lambda >= 0,    g lambda = 0,

(x_t: the node's coordinates tangential to the platen, u_n: the normal displacement
component).  It is solved exactly (no penalty): the bulk is condensed onto the
contact candidates, g = g0(d) + C lambda with the SPD contact compliance
C = G K_red^-1 G^T (G: the candidates' normal displacement in the reduced dofs; one
sparse LU, one back-substitution per candidate), and the linear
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
import scipy.sparse as sp
from scipy.linalg import cholesky, solve_triangular
from scipy.optimize import nnls
from scipy.sparse.linalg import splu

from .forms import dof_components, mixed_bases, mixed_matrix
from .mesh import graded_ball_cell, graded_ball_wedge, plane_normals, sphere_facets

__all__ = [
    "Mode",
    "SphereCompressionResult",
    "sphere_compression",
    "default_refinement",
    "compression_mesh",
]


class Mode(str, enum.Enum):
    """Platen arrangement of :func:`sphere_compression`."""

    SIMPLE = "simple"
    DIE = "die"
    HYDROSTATIC = "hydrostatic"


#: default ``refinement`` level per mode: within 1% of the mesh limit for d/R >= 0.01
_DEFAULT_REFINEMENT = {Mode.SIMPLE: 3, Mode.DIE: 3, Mode.HYDROSTATIC: 0}

#: hydrostatic: kappa of level 0 (kappa halves per level)
_HYDRO_KAPPA0 = 0.5

#: column ordering of the sparse LU
_PERMC = "COLAMD"


def default_refinement(mode):
    """Default refinement level of a mode (see the module docstring of the tests)."""
    return _DEFAULT_REFINEMENT[_check_mode(mode)]


@dataclass(frozen=True)
class SphereCompressionResult:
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
        raise ValueError(
            f"displacements (d/R) must be finite and in (0, 0.5); bad value "
            f"{d[bad][0]!r} at index {int(np.argmax(bad))}"
        )
    if np.any(np.diff(d) <= 0.0):
        i = int(np.argmax(np.diff(d) <= 0.0)) + 1
        raise ValueError(
            f"displacements must be strictly increasing; {d[i]!r} at index {i} follows {d[i - 1]!r}"
        )
    if refinement is None:
        refinement = _DEFAULT_REFINEMENT[mode]
    if (
        isinstance(refinement, bool)
        or not isinstance(refinement, (int, np.integer))
        or refinement < 0
    ):
        raise ValueError(f"refinement must be a non-negative integer, got {refinement!r}")
    return mode, nu, d, int(refinement)


def _target_size(centres, kappa, rho0, hmax):
    def h(x):
        rho = np.min([np.linalg.norm(x - c[:, None], axis=0) for c in centres], axis=0)
        return np.minimum(hmax, kappa * np.maximum(rho, rho0))

    return h


def compression_mesh(mode, refinement, d_min=0.01):
    """Graded mesh of the symmetry cell: target size h = kappa max(rho, rho0), where rho
    is the distance to the nearest contact centre (pole(s); for the die also the
    equator), kappa halves with each refinement level and the floor
    rho0 <= sqrt(d_min)/2 keeps ~1/kappa elements inside the smallest (Hertz) contact
    radius a ~ sqrt(R d_min).

    Returns ``(mesh, planes)``: ``planes`` are the symmetry planes, axis indices i of
    x_i = 0 (axisymmetric modes) or, for ``"hydrostatic"``, the (3, 3) unit normals of
    the mirror planes of the 1/48 wedge x >= y >= z >= 0 (pole e_x)."""
    mode = _check_mode(mode)
    if mode is Mode.HYDROSTATIC:
        return graded_ball_wedge(_hydrostatic_size(np.eye(3)[:1], refinement, d_min))
    centres = np.array([[0.0, 1.0]] + ([[1.0, 0.0]] if mode is Mode.DIE else []))
    rho0 = min(0.05, 0.5 * math.sqrt(d_min))
    return graded_ball_cell(2, _target_size(centres, 2.0**-refinement, rho0, 0.25))


def _hydrostatic_size(centres, refinement, d_min):
    """Target size of the 3D cells (wedge and octant grade alike)."""
    return _target_size(
        centres, _HYDRO_KAPPA0 * 2.0**-refinement, min(0.08, 0.5 * math.sqrt(d_min)), 0.3
    )


def _octant_mesh(refinement, d_min=0.01):
    """The previous hydrostatic cell, the octant with three contacts (cross-check)."""
    return graded_ball_cell(3, _hydrostatic_size(np.eye(3), refinement, d_min))


#: basis vectors tried first for the tangential space of a node on mirror planes, so
#: that u_x stays one reduced dof wherever possible
_PREFERRED = np.array(
    [
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
        [1.0, 1.0, 0.0],
        [0.0, 1.0, 1.0],
        [1.0, 0.0, 1.0],
        [1.0, 1.0, 1.0],
    ]
)


def _tangent_basis(normals):
    """Orthonormal basis (3, k) of the vectors orthogonal to all ``normals`` (m, 3)."""
    k = 3 - (np.linalg.matrix_rank(normals) if len(normals) else 0)
    basis = []
    for v in _PREFERRED / np.linalg.norm(_PREFERRED, axis=1)[:, None]:
        if len(basis) == k:
            break
        if all(abs(v @ m) < 1e-12 for m in normals) and all(abs(v @ b) < 1e-12 for b in basis):
            basis.append(v)
    if len(basis) < k:  # not reached for the planes used here
        raise ValueError("no preferred tangential basis for these mirror planes")
    return np.array(basis).reshape(k, 3).T


def _symmetry_reduction(ub, pb_n, planes, tol=1e-12):
    """Sparse T (N, N_red), u = T u_red, imposing u.m = 0 on every mirror plane m.x = 0.

    Each displacement node on one or more mirror planes keeps only its tangential
    components (in an orthonormal local basis: 2 dofs on a plane, 1 on the line where two
    planes meet, 0 where three meet); all other dofs, pressure included, are kept as is.
    For coordinate planes x_i = 0 this is the elimination of u_i."""
    dim = ub.mesh.dim()
    normals = plane_normals(planes, dim)
    nodes = np.hstack(
        [
            getattr(ub, a)
            for a in ("nodal_dofs", "edge_dofs", "facet_dofs", "interior_dofs")
            if getattr(ub, a).size
        ]
    )
    assert nodes.shape[0] == dim and np.unique(nodes).size == ub.N  # (dim, n_nodes)
    x = ub.doflocs[:, nodes[0]]
    on = np.abs(normals @ x) < tol  # (n_planes, n_nodes)
    key = on.T @ (2 ** np.arange(normals.shape[0]))
    rows, cols, vals = [], [], []
    ncol = 0
    for k in np.unique(key):
        sel = np.nonzero(key == k)[0]
        mask = ((int(k) >> np.arange(normals.shape[0])) & 1).astype(bool)
        if dim == 3:
            Q = _tangent_basis(normals[mask])
        else:  # 2D: coordinate lines only
            Q = np.eye(dim)[:, ~np.any(np.abs(normals[mask]) > 0.5, axis=0)]
        for j in range(Q.shape[1]):
            c = ncol + np.arange(sel.size)
            for i in range(dim):
                if Q[i, j] != 0.0:
                    rows.append(nodes[i, sel])
                    cols.append(c)
                    vals.append(np.full(sel.size, Q[i, j]))
            ncol += sel.size
    nu_ = ub.N
    rows.append(nu_ + np.arange(pb_n))
    cols.append(ncol + np.arange(pb_n))
    vals.append(np.ones(pb_n))
    return sp.csc_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
        shape=(nu_ + pb_n, ncol + pb_n),
    )


class _Model:
    """Assembled symmetry cell with its contact candidates.

    ``cell``: for ``"hydrostatic"``, ``"wedge"`` (the 1/48 cubic-symmetry wedge, one
    contact, 8 wedges share a platen) or ``"octant"`` (three contacts, 4 octants share a
    platen; kept as an independent cross-check)."""

    def __init__(self, mode, nu, refinement, d_min, d_max, cell="wedge"):
        self.mode = mode
        self.axi = mode is not Mode.HYDROSTATIC
        octant = not self.axi and cell == "octant"
        if octant:
            mesh, planes = _octant_mesh(refinement, d_min)
        else:
            mesh, planes = compression_mesh(mode, refinement, d_min)
        ub, pb = mixed_bases(mesh, self.axi)
        K = mixed_matrix(ub, pb, nu, self.axi)
        self.T = _symmetry_reduction(ub, pb.N, planes)
        self.K = (self.T.T @ K @ self.T).tocsc()
        comp = dof_components(ub)
        x = ub.doflocs
        dim = mesh.dim()
        surf = ub.get_dofs(facets=sphere_facets(mesh, planes)).all()
        # candidates: platen normal along axis i = dim-1 (axi), x (wedge) or any (octant)
        axes = [dim - 1] if self.axi else (list(range(dim)) if octant else [0])
        # candidates inside a cap twice the rigid-overlap radius sqrt(2 d) (the contact
        # radius is ~ sqrt(d)); reaching the cap edge is detected and raises.  In the
        # wedge the cap stays off the plane x = y (rho >= 1/sqrt 2 there), where the
        # neighbouring platen y = 1 - d would act as well.
        cap_max = 0.8 if (self.axi or octant) else 0.68
        self.rho_cap = min(cap_max, 2.0 * math.sqrt(2.0 * d_max))
        dofs, g_shape, group, rho = [], [], [], []
        for i in axes:
            s = surf[comp[surf] == i]
            s = s[np.sum(x[:, s] ** 2, axis=0) - x[i, s] ** 2 < self.rho_cap**2]
            xt2 = np.sum(x[:, s] ** 2, axis=0) - x[i, s] ** 2
            dofs.append(s)
            g_shape.append(1.0 - np.sqrt(np.clip(1.0 - xt2, 0.0, None)))
            group.append(np.full(s.size, 0 if i == axes[-1] else 2))  # 0: force platen
            rho.append(np.sqrt(xt2))
        if mode is Mode.DIE:  # cylinder r = 1: g = 1 - sqrt(1 - z^2) - u_r
            s = surf[(comp[surf] == 0) & (np.abs(x[1, surf]) < self.rho_cap)]
            dofs.append(s)
            g_shape.append(1.0 - np.sqrt(np.clip(1.0 - x[1, s] ** 2, 0.0, None)))
            group.append(np.full(s.size, 1))
            rho.append(np.abs(x[1, s]))
        cdofs = np.concatenate(dofs)
        # u_n at the candidates = G u_red; rows that vanish are dofs fixed by symmetry
        G = self.T[cdofs].tocsr()
        keep = G.getnnz(axis=1) > 0
        self.G = G[keep]
        self.g_shape = np.concatenate(g_shape)[keep]
        self.group = np.concatenate(group)[keep]
        self.rho = np.concatenate(rho)[keep]
        self.moving = self.group != 1  # platens move by d, the die wall does not
        self.n_dofs = self.K.shape[0]
        # platen force = scale x (sum of the cell's candidate reactions)
        self.scale = 2.0 * np.pi if self.axi else (4.0 if octant else 8.0)

    def gap0(self, d):
        """Gap of each candidate at zero displacement."""
        return self.g_shape - np.where(self.moving, d, 0.0)

    def compliance(self, chunk=256):
        """Contact compliance C = G K_red^-1 G^T with the symmetry conditions imposed.

        u_n at the candidates due to nodal forces f at the candidates is C f; with the
        contact reaction lambda = -f >= 0 the gap is g = g0 + C lambda.  One sparse LU
        of the (symmetry-reduced) saddle-point matrix, one back-substitution per
        candidate."""
        lu = splu(self.K, permc_spec=_PERMC)
        Gt = self.G.T.tocsc()
        n = self.G.shape[0]
        C = np.empty((n, n))
        for j in range(0, n, chunk):
            cols = slice(j, min(n, j + chunk))
            C[:, cols] = self.G @ lu.solve(Gt[:, cols].toarray())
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
    poisson_ratio : float
        In [0, 0.5]; 0.5 exactly is allowed (mixed u-p).
    displacements : list of float
        d/R per platen (any sequence), finite, positive, strictly increasing, < 0.5.
    refinement : int, optional
        Mesh level (element size halves per level near the contacts); default
        :func:`default_refinement`.

    Returns
    -------
    SphereCompressionResult
    """
    mode, nu, d, refinement = _check_inputs(mode, poisson_ratio, displacements, refinement)
    return _solve(_Model(mode, nu, refinement, d[0], d[-1]), mode, nu, d, refinement)


def _solve(model, mode, nu, d, refinement):
    L = cholesky(model.compliance(), lower=True)
    scale = model.scale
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
    return SphereCompressionResult(
        mode.value, nu, d, arr(force), arr(radius), arr(lateral), refinement, model.n_dofs
    )
