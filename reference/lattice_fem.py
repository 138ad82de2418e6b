"""A sphere in a cubic lattice with several kinds of contact: the FEM ground truth for the
body-centred-cubic lattice under isotropic compression and for the simple-cubic one under
uniaxial compression (and, through the same code, the isotropic simple-cubic one as a
cross-check of :func:`mcdem.reference.compression.sphere_compression`).

Dimensionless: E = R = 1, forces in E R^2. In a lattice whose point group contains the
mirror of every pair (simple cubic compressed isotropically or along a cube axis, body-centred
cubic compressed isotropically), each neighbour sits on the other side of a plane that is a
mirror of the pair, so each contact is a rigid frictionless plane and one sphere between those
planes is the exact problem. (A body-centred lattice compressed along a cube axis is not of
this kind: the bisector plane of a <111> pair, normal to (a_x, a, a), is then no mirror of the
tetragonal lattice, only the inversion through the pair's midpoint swaps the two spheres, and
the contact surface need not be plane.) Isotropic: the solution has the 48 symmetries of the
cube and only the wedge x >= y >= z >= 0 is modelled (``mesh.graded_ball_wedge``; its corners
on the sphere are the <100>, <110> and <111> directions). Uniaxial along x: the symmetry is a
square prism's, and the octant x, y, z >= 0 is modelled (``mesh.graded_ball_cell``). Mirror
conditions, forms and the contact solve are those of :mod:`mcdem.reference.compression`,
reused unchanged.

Body-centred cubic, cube side L: 8 nearest neighbours along <111> (distance L sqrt(3)/2) and 6
second neighbours along <100> (distance L). The contact planes sit at half distance,

    h_111 = (sqrt 3 / 4) L = 1 - d,        h_100 = L / 2 = (2 / sqrt 3) (1 - d),

with d = h_111 overlap per sphere (the DEM pair overlap is 2 d R), solid fraction
phi = (pi sqrt 3 / 8) / (1 - d)^3 (0.680 at contact, 0.95 at d = 0.105). A rigid sphere never
reaches the <100> planes below phi = 1.047 (h_100 < 1 needs d > 0.134); an elastic one
bulges into the holes between its 8 contacts and touches them earlier. Both are unilateral
candidates: the <111> plane n.x = h_111 on the nodes around n = (1, 1, 1)/sqrt 3 (a platen
shared by 6 wedges) and the <100> plane x = h_100 around e_x (shared by 8). Uniaxial simple
cubic: the planes x = +-(1 - d) move, y, z = +-1 are held (the lateral neighbours just touch);
each platen is shared by 4 octants.

The gap of a surface node at distance r from its contact axis with displacement u is
g = h - sqrt(1 - r^2) - n.u >= 0 (from the exact sphere). The bulk is condensed onto the
candidates and the complementarity problem solved exactly (Lawson-Hanson NNLS), so the load
steps are independent solves that share one factorisation.

``strain="small"`` (the default) is linear elasticity: the force at large d is the
linear-elastic answer, which is what the DEM closures approximate. ``strain="finite"`` solves
the same cell with a neo-Hookean sphere (:mod:`mcdem.reference.hyperelastic`) along the load
path by Newton-SQP (``_newton``), which shows where linear elasticity stops being the
physical answer (``docs/dense.rst``, "Finite strain").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.linalg import cholesky, solve_triangular
from scipy.sparse.linalg import splu

from .compression import (
    _HYDRO_KAPPA0,
    _PERMC,
    _contact_radius,
    _lcp,
    _Model,
    _symmetry_reduction,
    _target_size,
)
from .forms import mixed_bases, mixed_matrix
from .hyperelastic import NeoHookean
from .mesh import graded_ball_cell, graded_ball_wedge, sphere_facets

__all__ = [
    "LATTICES",
    "Platen",
    "LatticeFEMResult",
    "lattice_platens",
    "lattice_phi",
    "lattice_d_for_phi",
    "lattice_fem",
    "equivalent_force",
    "LOADINGS",
    "STRAINS",
]

_N111 = np.ones(3) / math.sqrt(3.0)
_E100 = np.array([1.0, 0.0, 0.0])


@dataclass(frozen=True)
class Platen:
    """One kind of contact of the lattice seen from the symmetry cell: the unit normal
    ``normal`` (a corner of the cell), the number ``count`` of such contacts per sphere, the
    number ``share`` of cells around it (its force is ``share`` x the cell's reaction), the
    plane's distance from the centre ``height(d)`` = ``ratio`` (1 - d) (or ``ratio`` if it does
    not move), and ``weights``: sum over the kind's ``count`` normals of n_i^2 (i = x, y, z), so
    that sigma_ii = sum over kinds of weights_i F h / V_cell."""

    name: str
    normal: tuple
    count: int
    share: int
    ratio: float
    moves: bool = True
    weights: tuple = (2.0, 2.0, 2.0)

    def height(self, d):
        d = np.asarray(d, dtype=float)
        return self.ratio * (1.0 - d) if self.moves else self.ratio + 0.0 * d


#: the loadings of :func:`lattice_fem`
LOADINGS = ("isotropic", "uniaxial")

#: the contact kinds of each lattice and loading, nearest first, and the symmetry cell
#: (``"wedge"``: the 1/48 wedge; ``"octant"``: x, y, z >= 0, for the uniaxial loading, whose
#: symmetry group is only that of a square prism). Isotropic: ``d`` is the nearest contacts'
#: overlap per sphere; uniaxial (sc only): the spacing along x is 2 R (1 - d), the lateral
#: planes y, z = +-R are held.
LATTICES = {
    ("sc", "isotropic"): ("wedge", (Platen("100", tuple(_E100), 6, 8, 1.0),)),
    ("bcc", "isotropic"): (
        "wedge",
        (
            Platen("111", tuple(_N111), 8, 6, 1.0, weights=(8.0 / 3.0,) * 3),
            Platen("100", tuple(_E100), 6, 8, 2.0 / math.sqrt(3.0)),
        ),
    ),
    ("sc", "uniaxial"): (
        "octant",
        (
            Platen("x", (1.0, 0.0, 0.0), 2, 4, 1.0, True, (2.0, 0.0, 0.0)),
            Platen("y", (0.0, 1.0, 0.0), 2, 4, 1.0, False, (0.0, 2.0, 0.0)),
            Platen("z", (0.0, 0.0, 1.0), 2, 4, 1.0, False, (0.0, 0.0, 2.0)),
        ),
    ),
}

#: the octant cell of the isotropic simple-cubic problem (three moving platens, 4 octants
#: each): the same mesh family as the uniaxial cell, checked against the wedge
_OCTANT_CROSS_CHECK = {
    ("sc", "isotropic"): (
        "octant",
        tuple(
            Platen(n, tuple(np.eye(3)[i]), 2, 4, 1.0, True, tuple(2.0 * np.eye(3)[i]))
            for i, n in enumerate("xyz")
        ),
    )
}

#: solid fraction at contact of the nearest neighbours: pi/6 (sc), pi sqrt(3)/8 (bcc)
_PHI_CONTACT = {"sc": math.pi / 6.0, "bcc": math.pi * math.sqrt(3.0) / 8.0}


def _check(lattice, loading="isotropic"):
    if lattice not in _PHI_CONTACT:
        raise ValueError(f"lattice must be one of {sorted(_PHI_CONTACT)}, got {lattice!r}")
    if (lattice, loading) not in LATTICES:
        raise ValueError(
            f"loading must be one of {[lo for la, lo in LATTICES if la == lattice]} for "
            f"lattice {lattice!r}, got {loading!r}"
        )
    return lattice, loading


def lattice_platens(lattice, loading="isotropic"):
    """The contact kinds (:class:`Platen`) of ``lattice`` under ``loading``, nearest first."""
    return LATTICES[_check(lattice, loading)][1]


def lattice_phi(lattice, d, loading="isotropic"):
    """Solid fraction of ``lattice`` at nearest-neighbour overlap d (per sphere, R = 1);
    uniaxial: compressed along x only."""
    _check(lattice, loading)
    shrink = 3 if loading == "isotropic" else 1
    return _PHI_CONTACT[lattice] / (1.0 - np.asarray(d, dtype=float)) ** shrink


def equivalent_force(lattice, forces, loading="isotropic"):
    """The force a DEM model's nearest contacts are compared with, from the FEM forces per kind
    ``forces`` ({name: array}): isotropic, the nearest-contact force that gives the same mean
    stress with the nearest contacts alone, F_near + sum_k (count_k h_k / (count_1 h_1)) F_k (a
    DEM sphere overlaps only its nearest neighbours in these lattices); uniaxial, the axial
    contact force."""
    plat = lattice_platens(lattice, loading)
    if loading == "uniaxial":
        return np.asarray(forces[plat[0].name], dtype=float)
    c1 = plat[0].count * plat[0].ratio
    return sum((p.count * p.ratio / c1) * np.asarray(forces[p.name], dtype=float) for p in plat)


def lattice_d_for_phi(lattice, phi, loading="isotropic"):
    """Inverse of :func:`lattice_phi`."""
    _check(lattice, loading)
    shrink = 3 if loading == "isotropic" else 1
    return 1.0 - (_PHI_CONTACT[lattice] / np.asarray(phi, dtype=float)) ** (1.0 / shrink)


@dataclass(frozen=True)
class LatticeFEMResult:
    """Contact forces of a sphere in a lattice, dimensionless (E = R = 1).

    ``force[name]`` and ``contact_radius[name]``: F / (E R^2) and a / R of one contact of kind
    ``name`` (a platen of :data:`LATTICES`) at each overlap of ``displacements`` (zero where
    that kind is open); ``stress`` (n, 3): the principal stresses sigma_xx, sigma_yy, sigma_zz
    of the lattice (compressive positive, in E), sum over kinds of weights x F x h / V_cell
    (V_cell = (4 pi / 3) / phi per sphere); ``pressure``: their mean; ``energy``: the elastic
    energy of the sphere, U / (E R^3) = 1/2 lambda.C.lambda over the cells (its derivative
    dU/dd = sum over the moving kinds of count x F x ratio is the work identity the tests
    check).
    """

    lattice: str
    loading: str
    poisson_ratio: float
    displacements: np.ndarray
    force: dict
    contact_radius: dict
    stress: np.ndarray
    pressure: np.ndarray
    energy: np.ndarray
    refinement: int
    n_dofs: int
    n_candidates: int
    strain: str = "small"
    iterations: np.ndarray | None = None


def _wedge_nodes(ub):
    """(3, n_nodes) dof indices of every displacement node (x, y, z rows)."""
    nodes = np.hstack(
        [
            getattr(ub, a)
            for a in ("nodal_dofs", "edge_dofs", "facet_dofs", "interior_dofs")
            if getattr(ub, a).size
        ]
    )
    assert nodes.shape[0] == 3 and np.unique(nodes).size == ub.N
    return nodes


class _LatticeModel:
    """The assembled symmetry cell with one candidate group per platen."""

    def __init__(self, lattice, loading, nu, refinement, d_min, d_max, cap=0.6, cell=None):
        if cell is None or cell == LATTICES[(lattice, loading)][0]:
            cell, self.platens = LATTICES[(lattice, loading)]
        elif (lattice, loading) in _OCTANT_CROSS_CHECK and cell == "octant":
            cell, self.platens = _OCTANT_CROSS_CHECK[(lattice, loading)]
        else:
            raise ValueError(f"cell {cell!r} is not available for {lattice} {loading}")
        centres = np.array([p.normal for p in self.platens])
        rho0 = min(0.08, 0.5 * math.sqrt(d_min))
        h = _target_size(centres, _HYDRO_KAPPA0 * 2.0**-refinement, rho0, 0.3)
        mesh, planes = graded_ball_wedge(h) if cell == "wedge" else graded_ball_cell(3, h)
        self.n_cells = 48 if cell == "wedge" else 8
        ub, pb = mixed_bases(mesh, False)
        K = mixed_matrix(ub, pb, nu, False)
        T = _symmetry_reduction(ub, pb.N, planes)
        self.K = (T.T @ K @ T).tocsc()
        self.nu, self.ub, self.pb, self.T = nu, ub, pb, T.tocsc()
        nodes = _wedge_nodes(ub)
        surf = np.isin(nodes[0], ub.get_dofs(facets=sphere_facets(mesh, planes)).all())
        X = ub.doflocs[:, nodes[0]]
        X2 = np.sum(X**2, axis=0)
        # the cap: a chord radius around each contact centre, off the wedge's other corners
        self.rho_cap = min(cap, 2.0 * math.sqrt(2.0 * d_max) + 0.1)
        Tr = T.tocsr()
        G, shape, group, rho = [], [], [], []
        for k, p in enumerate(self.platens):
            n = np.asarray(p.normal)
            # r: the node's distance from the contact axis; the gap is measured from the exact
            # sphere at that r (P2 mid-edge nodes lie slightly inside it), as in .compression
            along = n @ X
            r = np.sqrt(np.clip(X2 - along**2, 0.0, None))
            sel = np.nonzero(surf & (along > 0) & (r < self.rho_cap))[0]
            # u.n of each candidate in the reduced dofs
            Gk = sum(n[i] * Tr[nodes[i, sel]] for i in range(3) if n[i] != 0.0)
            G.append(Gk)
            shape.append(1.0 - np.sqrt(np.clip(1.0 - r[sel] ** 2, 0.0, None)))
            group.append(np.full(sel.size, k))
            rho.append(r[sel])
        G = sp.vstack(G).tocsr()
        keep = G.getnnz(axis=1) > 0
        self.G = G[keep]
        self.g_shape = np.concatenate(shape)[keep]
        self.group = np.concatenate(group)[keep]
        self.rho = np.concatenate(rho)[keep]
        self.n_dofs = self.K.shape[0]

    def gap0(self, d):
        """Gap of each candidate at zero displacement at load d."""
        h = np.array([p.height(d) for p in self.platens])
        return self.g_shape + (h[self.group] - 1.0)

    #: C = G K^-1 G^T, the six-platen model's own (it reads only K and G)
    compliance = _Model.compliance


def _small_strain(model, d):
    """Per load d: (reaction lambda, energy of the sphere, 0 iterations); one factorisation."""
    L = cholesky(model.compliance(), lower=True)
    for di in d:
        g0 = model.gap0(di)
        lam = _lcp(L, solve_triangular(L, g0, lower=True))
        # the cells' 1/2 l.C.l, and l.C.l = -g0.l at the solution of the LCP
        yield lam, -0.5 * model.n_cells * float(g0 @ lam), 0


class _NoConvergence(Exception):
    pass


#: the augmentation rho of the finite-strain step, in units of the tangent's largest diagonal
#: entry (:func:`_newton`; 0 gives the plain condensation, where that exists)
_AUGMENT = 10.0


def _newton(model, solid, Gt, z, active, d, tol, max_iter):
    """Equilibrium of the finite-strain cell at load d from the state z (reduced dofs), by
    sequential quadratic programming: each iteration linearises the residual (exact tangent),
    condenses it onto the contact candidates and solves that step's complementarity problem
    exactly (the same NNLS as the small-strain solve), so the active set is exact at every
    iterate.

    The condensation needs a tangent that is positive definite by itself, and a compressed
    nearly incompressible sphere loses that under its contact forces held as dead loads (at
    nu 0.49 from d ~ 0.07 on the simple-cubic lattice) while it stays stable against the
    rigid planes. So the step is taken on the augmented tangent K + rho G_a^T G_a with the
    shifted residual R - rho G_a^T g_a (a: the candidates in contact at the last iterate,
    g_a their gaps): a spring of stiffness rho that pulls each onto its plane and does
    nothing there, so that a converged state with every candidate of ``a`` on its plane
    solves the unaugmented problem exactly. ``solid``: the cell's
    :class:`~.hyperelastic.NeoHookean`; ``Gt``: ``model.G.T`` as a dense array (both built
    once per load path). Returns (z, lambda, active, iterations)."""
    T, G = model.T, model.G
    g0 = model.gap0(d)
    for it in range(1, max_iter + 1):
        K, R = solid.assemble(T @ z)
        if not np.all(np.isfinite(R)):
            raise _NoConvergence(f"an element inverted (J <= 0) at iteration {it}")
        Kr, r = T.T @ K @ T, T.T @ R
        gap = g0 - G @ z
        Ga = G[active]
        rho = _AUGMENT * float(np.abs(Kr.diagonal()).max())
        lu = splu((Kr + rho * (Ga.T @ Ga)).tocsc(), permc_spec=_PERMC)
        s = lu.solve(r - rho * (Ga.T @ gap[active]))
        W = lu.solve(Gt)
        C = G @ W
        try:
            L = cholesky(0.5 * (C + C.T), lower=True)
        except np.linalg.LinAlgError as e:
            raise _NoConvergence(f"the contact compliance lost definiteness ({e})") from e
        lam = _lcp(L, solve_triangular(L, gap + G @ s, lower=True))
        dz = -s - W @ lam
        z = z + dz
        scale = tol * max(1.0, np.max(np.abs(z)))
        on_plane = np.all(np.abs(g0 - G @ z)[active] <= scale)
        active = lam > 1e-12 * max(lam.max(), 1e-300)
        if np.max(np.abs(dz)) <= scale and on_plane:
            return z, lam, active, it
    raise _NoConvergence(
        f"no convergence in {max_iter} iterations (last |dz| {np.abs(dz).max():.2e})"
    )


def _finite_strain(model, d, tol=1e-9, max_iter=30, max_step=0.02, min_step=1e-4):
    """Per load d: (lambda, energy, Newton iterations) of the neo-Hookean cell, loaded from the
    undeformed state in increments of at most ``max_step`` (halved where Newton does not
    converge, down to ``min_step``; a finite-strain problem is solved along its load path)."""
    solid = NeoHookean(model.ub, model.pb, model.nu)
    Gt = model.G.T.toarray()
    z = np.zeros(model.n_dofs)
    active = np.zeros(model.G.shape[0], dtype=bool)
    done, step = 0.0, max_step
    for target in d:
        iters = 0
        while done < target:
            trial = target if target - done <= step * (1.0 + 1e-9) else done + step
            try:
                z_new, lam, act, it = _newton(model, solid, Gt, z, active, trial, tol, max_iter)
            except _NoConvergence as e:
                step *= 0.5
                if step < min_step:
                    raise RuntimeError(
                        f"lattice_fem (finite strain): no equilibrium found beyond d/R = {done:g} "
                        f"towards {target:g}: {e}"
                    ) from e
                continue
            z, active, done, iters = z_new, act, trial, iters + it
            step = min(max_step, 2.0 * step)
        yield lam, model.n_cells * solid.energy(model.T @ z), iters


#: the constitutive choices of :func:`lattice_fem`
STRAINS = ("small", "finite")


def lattice_fem(
    lattice,
    poisson_ratio,
    displacements,
    refinement=0,
    loading="isotropic",
    cell=None,
    strain="small",
):
    """FEM contact forces of a sphere in ``lattice`` (``"sc"`` or ``"bcc"``) under ``loading``
    (``"isotropic"``, or ``"uniaxial"`` for sc: compressed along x, the lateral planes held) at
    displacements ``displacements`` (d / R per sphere, strictly increasing, in (0, 0.3)).
    ``strain``: ``"small"`` (linear elasticity, ``mcdem.reference.forms``) or ``"finite"``
    (neo-Hookean with the same E and nu at small strain, :mod:`.hyperelastic`: exact large
    deformation of the sphere against the same rigid frictionless planes; the node-to-plane gap
    h - n.(X + u) is linear in u in both, so only the bulk differs). ``cell="octant"`` solves
    the isotropic simple-cubic problem on the octant (the uniaxial cell) instead of the wedge,
    as a cross-check of that cell. Raises ``RuntimeError`` naming d where a contact reaches
    its candidate cap (the contact regions of two kinds would meet there) or, at finite
    strain, where no equilibrium is found along the load path."""
    _check(lattice, loading)
    nu = float(poisson_ratio)
    if not (math.isfinite(nu) and 0.0 <= nu <= 0.5):
        raise ValueError(f"poisson_ratio must be in [0, 0.5], got {poisson_ratio!r}")
    d = np.atleast_1d(np.asarray(displacements, dtype=float))
    if d.ndim != 1 or d.size == 0 or np.any(~np.isfinite(d) | (d <= 0) | (d >= 0.3)):
        raise ValueError(f"displacements must be finite, in (0, 0.3); got {displacements!r}")
    if np.any(np.diff(d) <= 0):
        raise ValueError("displacements must be strictly increasing")
    if isinstance(refinement, bool) or int(refinement) != refinement or refinement < 0:
        raise ValueError(f"refinement must be a non-negative integer, got {refinement!r}")
    if strain not in STRAINS:
        raise ValueError(f"strain must be one of {STRAINS}, got {strain!r}")
    model = _LatticeModel(lattice, loading, nu, int(refinement), d[0], d[-1], cell=cell)
    plat = model.platens
    force = {p.name: [] for p in plat}
    radius = {p.name: [] for p in plat}
    stress, energies, iterations = [], [], []
    states = (_small_strain if strain == "small" else _finite_strain)(model, d)
    for di, (lam, u_el, iters) in zip(d, states):
        energies.append(u_el)
        iterations.append(iters)
        active = lam > 1e-12 * max(lam.max(), 1e-300)
        sig = np.zeros(3)
        for k, p in enumerate(plat):
            sel = model.group == k
            f = p.share * float(lam[sel].sum())
            force[p.name].append(f)
            radius[p.name].append(_contact_radius(model, active, k))
            sig += np.asarray(p.weights) * f * float(p.height(di))
            if np.any(active & sel) and model.rho[active & sel].max() >= model.rho[sel].max():
                raise RuntimeError(
                    f"lattice_fem: the {p.name} contact reached its candidate cap at d/R = {di}"
                )
        v_cell = (4.0 * math.pi / 3.0) / float(lattice_phi(lattice, di, loading))
        stress.append(sig / v_cell)
    stress = np.asarray(stress)
    return LatticeFEMResult(
        lattice,
        loading,
        nu,
        d,
        {k: np.asarray(v, dtype=float) for k, v in force.items()},
        {k: np.asarray(v, dtype=float) for k, v in radius.items()},
        stress,
        stress.mean(axis=1),
        np.asarray(energies),
        int(refinement),
        model.n_dofs,
        int(model.G.shape[0]),
        strain,
        np.asarray(iterations, dtype=int),
    )
