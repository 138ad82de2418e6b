"""Nonlocal quasi-static equilibrium of a packing of soft, frictionless spheres.

Physics (design.md section 1.4).  For positions ``x`` (3N unknowns) every contact ``c``
between particles ``i`` and ``j`` (or between particle ``i`` and a rigid wall) carries a
normal force

    F_c = f(delta_c(x) + w_{i,c} + w_{j,c}),   w_{i,c} = sum_{k in C(i), k != c} K_i(k->c) F_k
                                                        (+ K_i.self_term(a_c) * F_c),

with ``f`` the Hertz law ``(4/3) E* sqrt(R*) max(delta, 0)^{3/2}`` (``E*`` from both
materials; a wall is rigid unless ``wall_youngs_modulus`` is given, with ``R* = r_i``) and
``K_i`` an influence kernel (:class:`~mcdem.reference.kernels.HalfSpaceKernel`,
``SphereKernel``, any object with that interface, or ``None`` for plain Hertz).  The
contact point is the middle of the overlap segment on the line of centres (particle
pair; the middle of the gap for a not-yet-touching candidate) or the wall point closest
to the centre (wall).  Walls get the correction on the particle side only.  Equilibrium:
``sum_c F_c n_c = 0`` for every particle (``n_c`` pointing into the particle).

Method.  The forces are carried as unknowns next to the positions, so each load step is
one smooth nonlinear system ``R(x, F) = 0`` with

    R_x = sum_c F_c n_c                         (3N rows, force balance)
    R_F = F - f(delta(x) + K(x) F)              (M rows, the nonlocal contact law)

(``f`` is C^1 at zero overlap, so the unilateral active set is handled by the ``max``
inside ``f`` and may change freely between iterations).  It is solved by a
**Newton-Krylov** method: GMRES on the Jacobian-vector product (analytic for plain Hertz,
where the analytic Jacobian below is exact; a forward difference of ``R`` with a kernel,
which adds the geometric dependence of the kernel) preconditioned by a block LU of the
analytic Jacobian without that dependence,

    [ A = sum F dn/dx        B = N        ]
    [ Cb = -diag(f') d delta/dx   D = I - diag(f') K ],

in which the force unknowns are eliminated: ``S = A - mu I - B diag(D)^-1 Cb`` is the
3N x 3N stiffness-like Schur complement (sparsity of the contact graph; exact for plain
Hertz, ``D = I``), factorised by SuperLU with a minimum-degree ordering on ``S^T + S``;
the nonlocal off-diagonal of ``D`` is applied by Jacobi sweeps in the back-substitution.
The factor is reused across Newton iterations and load steps (its size does not depend on
the contact list) and refreshed when GMRES needs more than ``refactor_gmres`` iterations
or a step fails.  Globalisation: a **Levenberg-Marquardt shift** ``-mu I`` on the position
block (the force balance Jacobian is negative semi-definite, so the shift moves its
eigenvalues away from zero and tends to the force direction, a descent direction of the
elastic energy) and an Armijo backtracking line search on ``|R|^2``.  Positions and forces are scaled by the mean
radius ``l`` and by ``E l^2``.

Rattlers (particles with fewer than four force-bearing contacts, or none) make the
position block singular.  They are **regularised, not pinned**: the LM shift makes the
linear system non-singular and picks the minimum-motion step in the null directions;
the converged state is a root of the *unshifted* residual (the shift never enters
``R``), so rattlers simply stay where they are (or move until their last contacts
open).  Their number is reported per step.

Convergence (per load step): ``max|R_x| <= rtol * F_ref`` and ``max|R_F| <= rtol * F_ref``,
``F_ref = max(max_c F_c, atol_force)``; ``rtol = 1e-8`` by default, ``atol_force =
1e-12 E l^2``.

Globalisation policy (measured on hydrogel514, plain Hertz: the near-jamming packing makes
Newton steps dominated by soft modes -- particles with four contacts, one of them nearly
open -- up to 100 radii long, so continuation steps stall under the line search and need
FIRE): a Newton phase that does not cut the residual 10x within ``newton_budget``
iterations, or needs more than ``lm_rungs`` shift increases in one iteration, hands over
to FIRE at once; when Newton alone stalled far from the root (relative residual above
``fire_first_rtol`` = 1e-2) the next solve relaxes first, and so on while solves need FIRE
(``fire_first = "auto"``; every fourth solve tries Newton alone again). FIRE starts from
the same predictor either way, so the equilibrium reached is the same; the saving is the
failed Newton phase (hydrogel514, 3 steps: 70 -> 21 LU factorisations).

Load steps are solved from the previous equilibrium (continuation: affine predictor of
the positions, previous forces).  A step that fails is bisected (``max_bisections``).
When even the smallest increment fails -- no solution of the fixed point, divergence,
stagnation -- :class:`EquilibriumLost` is raised, naming the step, the worst contacts
and particles and the residual.  The candidate contact list (pairs closer than
``skin`` and walls) is built with a KD-tree at the start of each step and checked at the
end: a candidate that was missed but would carry force restarts the step.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.spatial import cKDTree

from .packing import Box

__all__ = [
    "EquilibriumLost",
    "EquilibriumState",
    "NonlocalSolver",
    "SolverOptions",
    "wall_code",
]

_AXES = "xyz"


def wall_code(axis: int, upper: bool) -> int:
    """Negative particle index used for walls in ``EquilibriumState.pairs``:
    ``-1 - (2 axis + upper)``: -1 x-lower, -2 x-upper, ..., -6 z-upper (the piston)."""
    return -1 - (2 * axis + int(upper))


def _wall_name(code: int) -> str:
    k = -1 - code
    return f"{_AXES[k // 2]}-{'upper' if k % 2 else 'lower'} wall"


class EquilibriumLost(RuntimeError):
    """No equilibrium could be found at a load step.

    Attributes:
        step: index of the load step (in the caller's list of boxes/heights).
        box: the target :class:`Box` of that step.
        contacts: (k, 2) particle index pairs of the contacts with the largest contact-law
            residual (negative second index: a wall, see :func:`wall_code`).
        particles: indices of the particles with the largest force-balance residual.
        residual: scaled max-norm of the residual at the best iterate.
        reason: what failed (stagnation, divergence, non-finite values, ...).
    """

    def __init__(self, step, box, contacts, particles, residual, reason):
        self.step = step
        self.box = box
        self.contacts = np.asarray(contacts)
        self.particles = np.asarray(particles)
        self.residual = float(residual)
        self.reason = reason
        names = ", ".join(
            f"({i}, {j if j >= 0 else _wall_name(j)})" for i, j in self.contacts[:5]
        )
        super().__init__(
            f"equilibrium lost at load step {step} (box upper {np.round(box.upper, 6).tolist()}): "
            f"{reason}; scaled residual {residual:.3e}; worst contacts [{names}]; worst "
            f"particles {self.particles[:5].tolist()}"
        )


@dataclass(frozen=True)
class SolverOptions:
    """Tolerances and limits of :class:`NonlocalSolver` (see the module docstring)."""

    rtol: float = 1e-8
    atol_force: float = 1e-12  # in units of E l^2
    max_newton: int = 60
    gmres_rtol_max: float = 0.1  # Eisenstat-Walker forcing term bounds
    gmres_rtol_min: float = 1e-10
    gmres_maxiter: int = 200
    mu_initial: float = 1e-10
    mu_max: float = 1e4
    skin: float = 0.15  # candidate-contact skin, in mean radii
    max_bisections: int = 6
    max_overlap: float = 1.0  # effective overlap / smaller radius beyond which a solve diverged
    max_list_rebuilds: int = 4
    fire_max_steps: int = 20000
    fire_sweeps: int = 2
    fire_kernel_refresh: int = 10  # FIRE reuses the kernel values for this many steps
    fire_rtol: float = 1e-3  # first FIRE pass stops at this relative residual, then Newton
    fire_first: str = "auto"  # "auto": FIRE before Newton after a far Newton stall (see the
    #                           module docstring); "always" / "never"
    newton_budget: int = 5  # Newton iterations allowed to cut the residual 10x (else FIRE)
    lm_rungs: int = 2  # Levenberg-Marquardt shift increases per Newton iteration (else FIRE)
    fire_first_rtol: float = 1e-2  # "auto": a Newton stall above this relative residual
    #                                makes the next solve relax first
    ordering: str = "MMD_AT_PLUS_A"  # SuperLU column ordering of the 3N x 3N Schur complement
    mu_jump: float = 1e-4  # first LM shift after a failed step, x median |diag| of the Schur complement
    refactor_gmres: int = 12  # refresh the (reused) LU when GMRES needs more iterations
    d_sweeps: int = 2  # Jacobi sweeps on the nonlocal contact block inside the preconditioner


@dataclass(frozen=True)
class EquilibriumState:
    """A converged equilibrium.

    Attributes:
        positions: (N, 3) [m].
        box: the :class:`Box`.
        pairs: (M, 2) candidate contacts (i, j); j < 0 is a wall (:func:`wall_code`).
        forces: (M,) normal forces [N] (0 for open candidates).
        overlaps: (M,) geometric overlaps [m]; effective_overlaps: (M,) with the nonlocal terms.
        normals: (M, 3) unit normals pointing into particle i.
        wall_forces: (6,) total force on each wall (x-lo, x-hi, ..., z-hi) [N], compressive
            positive.
        n_contacts: force-bearing particle-particle contacts; n_wall_contacts likewise.
        n_rattlers: particles with fewer than 4 force-bearing contacts (walls included).
        iterations: Newton iterations of the last solve; residual: its scaled max-norm.
    """

    positions: np.ndarray
    box: Box
    pairs: np.ndarray
    forces: np.ndarray
    overlaps: np.ndarray
    effective_overlaps: np.ndarray
    normals: np.ndarray
    wall_forces: np.ndarray
    n_contacts: int
    n_wall_contacts: int
    n_rattlers: int
    iterations: int
    residual: float
    gmres_iterations: int = 0
    seconds: float = 0.0
    fire_steps: int = 0

    @property
    def coordination(self) -> float:
        """Mean number of force-bearing contacts per particle (walls included)."""
        n = self.positions.shape[0]
        return (2.0 * self.n_contacts + self.n_wall_contacts) / n


class _StepFailed(Exception):
    def __init__(self, reason, state, divergence=False):
        super().__init__(reason)
        self.reason = reason
        self.divergence = divergence
        self.state = state  # (contacts, z, R) of the best iterate


class _Contacts:
    """Candidate contact list with its side/pair index arrays (fixed during one solve)."""

    def __init__(self, solver: "NonlocalSolver", x: np.ndarray, box: Box):
        s = solver
        n = x.shape[0]
        L = box.lengths
        per = np.array(box.periodic)
        r = s.radii
        cut = 2.0 * r.max() + s.skin
        if np.any(per & (cut >= 0.5 * L)):
            raise ValueError("periodic box is too small for the contact cutoff "
                             f"({cut:.3e} m vs lengths {L.tolist()})")
        if per.any():
            # cKDTree's periodic mode wants coordinates in [0, boxsize) on every axis;
            # non-periodic axes get a boxsize far larger than the data extent
            xt = x - x.min(axis=0)
            xt[:, per] = np.mod(x[:, per] - box.lower[per], L[per])
            big = 4.0 * (float(np.ptp(x, axis=0).max()) + float(L.max()) + cut) + 1.0
            tree = cKDTree(xt, boxsize=np.where(per, L, big))
        else:
            tree = cKDTree(x)
        pij = tree.query_pairs(cut, output_type="ndarray")
        if pij.size == 0:
            pij = np.zeros((0, 2), dtype=np.int64)
        i, j = pij[:, 0], pij[:, 1]
        d = x[i] - x[j]
        shift = np.zeros_like(d)
        if per.any():
            shift[:, per] = L[per] * np.round(d[:, per] / L[per])
            d = d - shift
        gap = np.sqrt(np.einsum("ij,ij->i", d, d)) - r[i] - r[j]
        keep = gap < s.skin
        i, j, shift = i[keep], j[keep], shift[keep]
        # walls
        wi, wc, wa, wu = [], [], [], []
        for a in range(3):
            if per[a]:
                continue
            for upper in (False, True):
                dist = (box.upper[a] - x[:, a]) if upper else (x[:, a] - box.lower[a])
                idx = np.flatnonzero(dist - r < s.skin)
                wi.append(idx)
                wc.append(np.full(idx.size, wall_code(a, upper)))
                wa.append(np.full(idx.size, a))
                wu.append(np.full(idx.size, upper))
        cat = (lambda v, dt: np.concatenate(v).astype(dt) if v else np.zeros(0, dt))
        wi, wc = cat(wi, np.int64), cat(wc, np.int64)
        wa, wu = cat(wa, np.int64), cat(wu, bool)
        self.n_pair = i.size
        self.n_wall = wi.size
        self.pi = np.concatenate([i, wi]).astype(np.int64)
        self.pj = np.concatenate([j, wc]).astype(np.int64)
        self.shift = shift
        self.wall_axis = wa
        self.wall_sign = np.where(wu, -1.0, 1.0)  # inward normal along the axis
        self.wall_plane = np.where(wu, box.upper[wa], box.lower[wa])
        m = self.pi.size
        self.m = m
        npair = self.n_pair
        # sides: pair contacts have an i side (normal +n) and a j side (normal -n)
        self.side_contact = np.concatenate([np.arange(m), np.arange(npair)])
        self.side_particle = np.concatenate([self.pi, j])
        self.side_sign = np.concatenate([np.ones(m), -np.ones(npair)])
        # Hertz prefactors
        E, nu = s.E, s.nu
        ci = self.pi
        inv = (1 - nu[ci] ** 2) / E[ci]
        Rs = np.empty(m)
        inv[:npair] += (1 - nu[j] ** 2) / E[j]
        Rs[:npair] = r[i] * r[j] / (r[i] + r[j])
        if s.wall_E is not None:
            inv[npair:] += (1 - s.wall_nu**2) / s.wall_E
        Rs[npair:] = r[wi]
        self.rstar = Rs
        self.rmin = r[self.pi].copy()
        self.rmin[:npair] = np.minimum(r[i], r[j])
        self.khertz = (4.0 / 3.0) / inv * np.sqrt(Rs)
        # kernel pairs: ordered pairs of distinct sides of the same particle
        if s.kernel is not None:
            sp_ = self.side_particle
            order = np.argsort(sp_, kind="stable")
            counts = np.bincount(sp_, minlength=n)
            starts = np.concatenate([[0], np.cumsum(counts)])
            # for each side, pair with every other side of its particle
            rep = counts[sp_[order]]
            pk = np.repeat(order, rep)
            base = np.repeat(starts[sp_[order]], rep)
            offs = np.arange(pk.size) - np.repeat(np.cumsum(rep) - rep, rep)
            pc = order[base + offs]
            keep = pk != pc
            self.pair_k, self.pair_c = pk[keep], pc[keep]
            self.self_K = np.zeros(m)
            st = np.asarray(s.kernel.self_term(r[sp_], E[sp_], nu[sp_]), dtype=float)
            np.add.at(self.self_K, self.side_contact, st)
            # log-singular part of the own-load term (finite-sphere kernel, nu < 1/2):
            # self(a) = self_K + sum_sides clog_side ln(a / 2 r_side), a the contact radius
            try:
                st_e = s.kernel.self_term(r[sp_], E[sp_], nu[sp_], contact_radius=2.0 * np.e * r[sp_])
                clog = np.asarray(st_e, dtype=float) - st
            except TypeError:   # kernels without a contact-radius dependence (half-space)
                clog = np.zeros(sp_.size)
            self.self_clog = clog if np.any(clog) else None
            self.self_lnr = np.log(2.0 * r[sp_])
        else:
            self.pair_k = self.pair_c = np.zeros(0, dtype=np.int64)
            self.self_K = np.zeros(m)
            self.self_clog = None
        self.pairs = np.stack([self.pi, self.pj], axis=1)

    def geometry(self, s: "NonlocalSolver", x: np.ndarray):
        """Overlaps (M,), normals into i (M,3), pair distances (n_pair,)."""
        npair = self.n_pair
        r = s.radii
        i, j = self.pi[:npair], self.pj[:npair]
        d = x[i] - x[j] - self.shift
        dist = np.sqrt(np.einsum("ij,ij->i", d, d))
        n = np.empty((self.m, 3))
        n[:npair] = d / dist[:, None]
        delta = np.empty(self.m)
        delta[:npair] = r[i] + r[j] - dist
        wi = self.pi[npair:]
        a = self.wall_axis
        sgn = self.wall_sign
        wdist = sgn * (x[wi, a] - self.wall_plane)
        delta[npair:] = r[wi] - wdist
        n[npair:] = 0.0
        n[npair + np.arange(self.n_wall), a] = sgn
        return delta, n, dist, wdist

    def kernel_values(self, s: "NonlocalSolver", delta, n, wdist):
        if s.kernel is None or self.pair_k.size == 0:
            return np.zeros(0)
        npair = self.n_pair
        sc = self.side_contact
        sp_ = self.side_particle
        nside = n[sc] * self.side_sign[:, None]
        r = s.radii[sp_]
        if s.contact_points == "surface":
            depth = r  # undeformed surface (linear-elastic reference configuration)
        else:  # "lens": middle of the overlap segment / wall plane
            depth = r - 0.5 * delta[sc]
            wall_side = sc >= npair
            depth[wall_side] = wdist[sc[wall_side] - npair]
        pts = -nside * depth[:, None]
        pk, pc = self.pair_k, self.pair_c
        pp = sp_[pc]
        return s.kernel(nside[pk], nside[pc], pts[pk], pts[pc], s.radii[pp], s.E[pp], s.nu[pp])

    def self_terms(self, F):
        """``(S, dS/dF)`` of the own-load term ``S(F) F`` per contact: constant, plus (when the
        kernel has one) the log term ``clog ln(a / 2r)`` with the Hertz contact radius
        ``a = sqrt(R*) (F / k_H)^(1/3)`` of the current force (floored at 1e-4 of the smaller
        radius, where the term times F vanishes anyway)."""
        if self.self_clog is None:
            return self.self_K, None
        a_min = 1e-4 * self.rmin
        a = np.sqrt(self.rstar) * np.cbrt(np.maximum(F, 0.0) / self.khertz)
        live = a > a_min
        a = np.where(live, a, a_min)
        sc = self.side_contact
        S = self.self_K + np.bincount(sc, weights=self.self_clog * (np.log(a[sc]) - self.self_lnr),
                                      minlength=self.m)
        csum = np.bincount(sc, weights=self.self_clog, minlength=self.m)
        dS = np.where(live, csum / (3.0 * np.maximum(F, 1e-300)), 0.0)  # d ln a / dF = 1/(3F)
        return S, dS

    def w(self, kv, F):
        """Nonlocal overlap increments sum_k K(k->c) F_k (+ self term)."""
        out = self.self_terms(F)[0] * F
        if kv.size:
            sc = self.side_contact
            out = out + np.bincount(sc[self.pair_c], weights=kv * F[sc[self.pair_k]],
                                    minlength=self.m)
        return out

    def kmatrix(self, kv, F):
        """d w / d F (geometry fixed): the kernel matrix plus the own-load diagonal
        ``S + F dS/dF``."""
        m = self.m
        K = sp.coo_matrix((kv, (self.side_contact[self.pair_c], self.side_contact[self.pair_k])),
                          shape=(m, m)).tocsr()
        S, dS = self.self_terms(F)
        diag = S if dS is None else S + F * dS
        if np.any(diag):
            K = K + sp.diags(diag)
        return K


class NonlocalSolver:
    """Quasi-static nonlocal equilibrium solver for a fixed set of spheres.

    Args:
        radii: (N,) radii [m].
        youngs_modulus, poisson_ratio: particle material, scalars or (N,).
        kernel: influence kernel object (``HalfSpaceKernel``, ``SphereKernel``, ...) or
            ``None`` for plain pairwise Hertz.
        wall_youngs_modulus, wall_poisson_ratio: wall material; ``None`` = rigid.
        contact_points: where the kernel sees the contacts. ``"lens"`` (default, the DEM
            convention): the middle of the overlap segment on the line of centres for a
            pair, the wall plane for a wall. ``"surface"``: the undeformed sphere surface
            ``-r n`` (the linear-elastic reference configuration; the convention of the
            self-consistent single-sphere targets). The two differ at O(delta/R): for one
            sphere between platens (nu = 0.5, gamma = 1) F/(E R^2) = 0.2600 ("lens") vs
            0.2282 ("surface") at delta/R = 0.2 per platen, 0.02350 vs 0.02328 at 0.05.
        options: :class:`SolverOptions`.
    """

    def __init__(self, radii, youngs_modulus=23.3e3, poisson_ratio=0.5, kernel=None, *,
                 wall_youngs_modulus=None, wall_poisson_ratio=0.5, contact_points="lens",
                 options=None):
        r = np.asarray(radii, dtype=float).reshape(-1)
        n = r.size
        bad = np.flatnonzero(~(r > 0) | ~np.isfinite(r))
        if bad.size:
            raise ValueError(f"particle {bad[0]} has invalid radius {r[bad[0]]}")
        self.radii = r
        self.E = np.broadcast_to(np.asarray(youngs_modulus, dtype=float), (n,)).copy()
        self.nu = np.broadcast_to(np.asarray(poisson_ratio, dtype=float), (n,)).copy()
        bad = np.flatnonzero(~(self.E > 0))
        if bad.size:
            raise ValueError(f"particle {bad[0]}: Young's modulus must be > 0")
        bad = np.flatnonzero(~((self.nu > -1) & (self.nu <= 0.5)))
        if bad.size:
            raise ValueError(f"particle {bad[0]}: Poisson ratio must be in (-1, 0.5]")
        self.kernel = kernel
        if contact_points not in ("lens", "surface"):
            raise ValueError(f"contact_points must be 'lens' or 'surface', got {contact_points!r}")
        self.contact_points = contact_points
        self.wall_E = None if wall_youngs_modulus is None else float(wall_youngs_modulus)
        self.wall_nu = float(wall_poisson_ratio)
        self.options = options or SolverOptions()
        self.ell = float(r.mean())
        self.fscale = float(self.E.mean() * self.ell**2)
        self.skin = self.options.skin * self.ell
        self.n = n
        self._lu_cache = None  # (SuperLU of the shifted Schur complement, shift), reused
        self._refactor = True
        # fire_first == "auto": consecutive solves that relaxed first, counting the one whose
        # Newton-alone phase stalled far from the root; the next relaxes first unless 4 | count
        self._fire_count = 0
        if self.options.fire_first not in ("auto", "always", "never"):
            raise ValueError(f"options.fire_first must be 'auto', 'always' or 'never', got "
                             f"{self.options.fire_first!r}")
        self.stats = dict(factorizations=0, gmres=0, nnz_S=0, nnz_LU=0)

    # -- residual --------------------------------------------------------------------
    def _residual(self, C: _Contacts, x0, z, full=False):
        n, m = self.n, C.m
        x = x0 + self.ell * z[: 3 * n].reshape(n, 3)
        F = self.fscale * z[3 * n:]
        delta, nrm, dist, wdist = C.geometry(self, x)
        kv = C.kernel_values(self, delta, nrm, wdist)
        deff = delta + C.w(kv, F)
        pos = np.maximum(deff, 0.0)
        RF = F - C.khertz * pos**1.5
        # force balance: F n on i, -F n on j
        f = F[:, None] * nrm
        Rx = np.zeros((n, 3))
        for a in range(3):
            Rx[:, a] = np.bincount(C.pi, weights=f[:, a], minlength=n)
            Rx[:, a] -= np.bincount(C.pj[: C.n_pair], weights=f[: C.n_pair, a], minlength=n)
        R = np.concatenate([Rx.ravel(), RF]) / self.fscale
        if full:
            return R, dict(x=x, F=F, delta=delta, n=nrm, dist=dist, wdist=wdist, kv=kv, deff=deff)
        return R

    def _jacobian0(self, C: _Contacts, g):
        """Blocks of the scaled analytic Jacobian without the geometric dependence of the
        kernel: ``(A, B, Cb, D)`` = (d R_x/d x, d R_x/d F, d R_F/d x, d R_F/d F), CSR."""
        n, m, npair = self.n, C.m, C.n_pair
        F, nrm, deff = g["F"], g["n"], g["deff"]
        fp = 1.5 * C.khertz * np.sqrt(np.maximum(deff, 0.0))
        i, j = C.pi, C.pj[:npair]
        ar = np.arange(m)
        # B = J_xF: rows 3p+a, col c: +n (i side), -n (j side)
        rows = np.concatenate([(3 * i[:, None] + np.arange(3)).ravel(),
                               (3 * j[:, None] + np.arange(3)).ravel()])
        cols = np.concatenate([np.repeat(ar, 3), np.repeat(ar[:npair], 3)])
        vals = np.concatenate([nrm.ravel(), -nrm[:npair].ravel()])
        B = sp.csr_matrix((vals, (rows, cols)), shape=(3 * n, m))
        # Cb = J_Fx: row c, cols 3p+a: f' * n_side, scaled by ell/fscale
        sc = self.ell / self.fscale
        vals_c = np.concatenate([(sc * fp[:, None] * nrm).ravel(),
                                 -(sc * fp[:npair, None] * nrm[:npair]).ravel()])
        Cb = sp.csr_matrix((vals_c, (cols, rows)), shape=(m, 3 * n))
        # A = J_xx: geometric stiffness of pair contacts P = F (I - n n^T)/d
        if npair:
            nn = nrm[:npair]
            P = (F[:npair] / g["dist"])[:, None, None] * (np.eye(3)[None] - nn[:, :, None] * nn[:, None, :])
            P = (P * sc).reshape(npair, 9)
            a_, b_ = np.divmod(np.arange(9), 3)
            ri = (3 * i[:npair, None] + a_).ravel()
            rj = (3 * j[:, None] + a_).ravel()
            ci = (3 * i[:npair, None] + b_).ravel()
            cj = (3 * j[:, None] + b_).ravel()
            pv = P.ravel()
            A = sp.csr_matrix((np.concatenate([pv, -pv, -pv, pv]),
                               (np.concatenate([ri, ri, rj, rj]), np.concatenate([ci, cj, ci, cj]))),
                              shape=(3 * n, 3 * n))
        else:
            A = sp.csr_matrix((3 * n, 3 * n))
        # D = J_FF = I - diag(f') K
        D = sp.identity(m, format="csr")
        if g["kv"].size or np.any(C.self_K) or C.self_clog is not None:
            D = (D - sp.diags(fp) @ C.kmatrix(g["kv"], F)).tocsr()
        return A, B, Cb, D

    def _schur(self, blocks):
        """``S0 = A - B diag(D)^-1 Cb`` (3N x 3N, CSC): the position-block Schur complement
        with the force unknowns eliminated through the diagonal of ``D`` (exact for plain
        Hertz, where ``D = I``)."""
        A, B, Cb, D = blocks
        return (A - B @ sp.diags(1.0 / D.diagonal()) @ Cb).tocsc()

    def _factor(self, S0, mu):
        """Sparse LU of the shifted Schur complement ``S0 - mu I`` (symmetric pattern:
        minimum degree on A^T + A, diagonal pivots preferred)."""
        S = (S0 - sp.diags(np.full(S0.shape[0], mu))).tocsc()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", sp.SparseEfficiencyWarning)
            lu = spla.splu(S, permc_spec=self.options.ordering, diag_pivot_thresh=0.01,
                           options=dict(SymmetricMode=True))
        self.stats["factorizations"] += 1
        self.stats["nnz_S"] = S.nnz
        self.stats["nnz_LU"] = lu.L.nnz + lu.U.nnz
        return lu

    def _preconditioner(self, blocks, lu):
        """Block-LU preconditioner of the shifted Jacobian [[A - mu I, B], [Cb, D]].

        ``lu`` factorises ``S = A - mu I - B diag(D)^-1 Cb`` (:meth:`_factor`), possibly
        from an earlier Newton iteration or load step (its size, 3N, does not depend on
        the contact list): GMRES corrects for a stale factor, and a factor is refreshed
        when GMRES needs more than ``options.refactor_gmres`` iterations or a step fails.
        The off-diagonal part of ``D`` (the nonlocal coupling of the contacts of one
        particle) is applied by ``options.d_sweeps`` Jacobi sweeps in the block
        back-substitution."""
        A, B, Cb, D = blocks
        n3 = A.shape[0]
        dinv = 1.0 / D.diagonal()
        Doff = (D - sp.diags(D.diagonal())).tocsr()
        Doff.eliminate_zeros()
        nsweep = self.options.d_sweeps if Doff.nnz else 0

        def dsolve(rF):
            # D^-1 rF by Jacobi sweeps on D = diag + off
            y = dinv * rF
            for _ in range(nsweep):
                y = dinv * (rF - Doff @ y)
            return y

        def solve(r):
            rx, rF = r[:n3], r[n3:]
            t = dsolve(rF)
            yx = lu.solve(rx - B @ t)
            yF = dsolve(rF - Cb @ yx)
            return np.concatenate([yx, yF])

        return solve

    # -- one equilibrium ---------------------------------------------------------------
    def _solve_fixed_list(self, C: _Contacts, x0, z):
        o = self.options
        n, m = self.n, C.m
        N = 3 * n + m
        R, g = self._residual(C, x0, z, full=True)

        def tol_of(g):
            return max(o.rtol * float(g["F"].max(initial=0.0)) / self.fscale, o.atol_force)

        mu = o.mu_initial
        it = 0
        gm_total = 0
        best = (np.abs(R).max(), z, R)
        eta = o.gmres_rtol_max
        rprev = None
        hist = []
        while True:
            rn = np.abs(R).max() if R.size else 0.0
            if not np.isfinite(rn):
                raise _StepFailed("non-finite residual", (C, best[1], best[2]))
            if rn < best[0]:
                best = (rn, z, R)
            if rn <= tol_of(g):
                return z, R, g, it, gm_total
            hist.append(rn)
            if it >= o.newton_budget and rn > 0.1 * hist[0] and rn > 0.5 * hist[-o.newton_budget]:
                raise _StepFailed(f"slow Newton iteration (residual not 10x smaller after "
                                  f"{o.newton_budget} iterations)", (C, best[1], best[2]))
            if it >= 10 and rn > 0.5 * hist[-9]:
                raise _StepFailed("stagnation of the Newton iteration", (C, best[1], best[2]))
            if it >= o.max_newton:
                raise _StepFailed(f"no convergence in {o.max_newton} Newton iterations", (C, best[1], best[2]))
            if np.max(g["deff"] / C.rmin, initial=0.0) > o.max_overlap:
                raise _StepFailed("divergence of the nonlocal fixed point (effective overlap "
                                  f"> {o.max_overlap} x the smaller radius)", (C, z, R),
                                  divergence=True)
            # Eisenstat-Walker forcing term (choice 2) for the inexact Newton step
            r2 = float(np.linalg.norm(R))
            if rprev is not None:
                eta_new = 0.9 * (r2 / rprev) ** 2
                if 0.9 * eta**2 > 0.1:
                    eta_new = max(eta_new, 0.9 * eta**2)
                eta = min(o.gmres_rtol_max, eta_new)
            eta = max(eta, o.gmres_rtol_min, 0.5 * tol_of(g) * np.sqrt(R.size) / max(r2, 1e-300))
            eta = min(eta, o.gmres_rtol_max)
            rprev = r2
            it += 1
            blocks = self._jacobian0(C, g)
            S0 = None
            phi0 = 0.5 * float(R @ R)
            accepted = False
            rungs = 0
            while mu <= o.mu_max and rungs <= o.lm_rungs:
                cache = self._lu_cache
                fresh = self._refactor or cache is None or abs(cache[1] - mu) > 1e-3 * cache[2]
                if fresh:
                    if S0 is None:
                        S0 = self._schur(blocks)
                        kscale = float(np.median(np.abs(S0.diagonal()))) if n else 1.0
                    try:
                        lu = self._factor(S0, mu)
                    except RuntimeError:  # exactly singular
                        mu = max(mu * 100, 1e-3 * kscale)
                        continue
                    self._lu_cache = cache = (lu, mu, kscale)
                    self._refactor = False
                psolve = self._preconditioner(blocks, cache[0])
                hfd = np.sqrt(np.finfo(float).eps) * (1.0 + np.linalg.norm(z))
                if self.kernel is None:
                    # plain Hertz: the analytic Jacobian is exact
                    Ab, Bb, Cbb, Db = blocks

                    def matvec(v, mu=mu, Ab=Ab, Bb=Bb, Cbb=Cbb, Db=Db):
                        vx, vF = v[: 3 * n], v[3 * n:]
                        return np.concatenate([Ab @ vx - mu * vx + Bb @ vF, Cbb @ vx + Db @ vF])
                else:
                    def matvec(v, z=z, R=R, mu=mu):
                        nv = np.linalg.norm(v)
                        if nv == 0:
                            return np.zeros_like(v)
                        h = hfd / nv
                        out = (self._residual(C, x0, z + h * v) - R) / h
                        out[: 3 * n] -= mu * v[: 3 * n]
                        return out

                A = spla.LinearOperator((N, N), matvec=matvec, dtype=float)
                M = spla.LinearOperator((N, N), matvec=psolve, dtype=float)
                count = [0]

                def cb(_):
                    count[0] += 1

                p, info = spla.gmres(A, -R, M=M, rtol=eta, atol=0.0, restart=40,
                                     maxiter=max(1, o.gmres_maxiter // 40), callback=cb,
                                     callback_type="pr_norm")
                gm_total += count[0]
                self.stats["gmres"] += count[0]
                if count[0] > o.refactor_gmres or info != 0:
                    self._refactor = True
                    if info != 0 and not fresh:
                        continue  # retry with a fresh factor at the same shift
                if not np.all(np.isfinite(p)):
                    p = -psolve(R)
                # Armijo backtracking on 0.5 |R|^2 (direction of descent up to the GMRES error)
                alpha = 1.0
                while alpha >= 1.0 / 64:
                    zt = z + alpha * p
                    try:
                        Rt, gt = self._residual(C, x0, zt, full=True)
                    except ValueError:
                        Rt = None
                    if Rt is not None and np.all(np.isfinite(Rt)):
                        phit = 0.5 * float(Rt @ Rt)
                        if phit <= (1.0 - 1e-4 * alpha) * phi0:
                            accepted = True
                            break
                    alpha *= 0.5
                if accepted:
                    mu = max(mu / 10.0, o.mu_initial) if alpha == 1.0 else mu
                    break
                if not fresh:
                    self._refactor = True  # first retry with a fresh factor
                    continue
                if S0 is None:
                    S0 = self._schur(blocks)
                    kscale = float(np.median(np.abs(S0.diagonal()))) if n else 1.0
                mu = max(mu * 100.0, o.mu_jump * kscale)
                rungs += 1
            if not accepted:
                raise _StepFailed("stagnation: no descent step even with the largest "
                                  "Levenberg-Marquardt shift (no equilibrium nearby)", (C, best[1], best[2]))
            z, R, g = zt, Rt, gt

    def solve(self, positions, box: Box, forces_guess=None, *, step=0, _x_ref=None):
        """Equilibrium for one box, starting from ``positions`` (and optional force guess
        ``forces_guess``: ``(pairs, forces)`` from a previous :class:`EquilibriumState`).

        Raises:
            EquilibriumLost: when the Newton-Krylov solve fails (no bisection here; see
                :meth:`solve_path`).
        """
        x0 = np.array(positions, dtype=float, copy=True)
        if x0.shape != (self.n, 3) or not np.all(np.isfinite(x0)):
            bad = np.flatnonzero(~np.isfinite(x0).all(axis=1)) if x0.shape == (self.n, 3) else []
            raise ValueError(f"positions must be finite with shape ({self.n}, 3); bad rows {list(bad)[:5]}")
        o = self.options
        x = x0
        prev = forces_guess
        its = gms = fire_steps = 0
        relaxed = 0
        fire_first = o.fire_first == "always" or (o.fire_first == "auto"
                                                   and self._fire_count % 4 != 0)
        newton_far = False
        if fire_first:
            # the previous solve needed the relaxation: do it first (a failed Newton phase
            # costs several factorisations; after FIRE to fire_rtol Newton converges in 2-3)
            relaxed = 1
            x, prev, fire_steps = self._fire(x, box, prev, step, o.fire_rtol)
        for _rebuild in range(o.max_list_rebuilds + 2):
            C = _Contacts(self, x, box)
            F0 = self._guess_forces(C, x, prev)
            z = np.concatenate([np.zeros(3 * self.n), F0 / self.fscale])
            try:
                z, R, g, it, gm = self._solve_fixed_list(C, x, z)
            except _StepFailed as e:
                Cb, zb, Rb = e.state
                if e.divergence or relaxed >= 2:
                    raise self._lost(step, box, Cb, Rb, e.reason) from None
                # globalisation fallback: FIRE relaxation (loose, then tight), then Newton again
                if relaxed == 0:   # Newton alone failed: far from the root, or stalled near it?
                    # best residual relative to the force scale (the convergence test's F_ref)
                    f_ref = max(float(zb[3 * self.n:].max(initial=0.0)), o.atol_force / o.rtol)
                    newton_far = float(np.abs(Rb).max(initial=0.0)) > o.fire_first_rtol * f_ref
                relaxed += 1
                x, Fr, nfire = self._fire(x, box, prev, step, o.fire_rtol if relaxed == 1 else 0.0)
                fire_steps += nfire
                prev = Fr
                continue
            its += it
            gms += gm
            x = g["x"]
            # missed contacts? candidates of the new list absent from the old one
            C2 = _Contacts(self, x, box)
            new = self._missing(C, C2)
            if new.size == 0:
                break
            F2 = self._guess_forces(C2, x, (C.pairs, g["F"]))
            _, g2 = self._residual(C2, x, np.concatenate([np.zeros(3 * self.n), F2 / self.fscale]),
                                   full=True)
            if np.all(g2["deff"][new] <= 0.0):
                break
            prev = (C.pairs, g["F"])
        else:
            raise self._lost(step, box, C, R, "contact list did not settle")
        # "auto": relax first next time when Newton alone stalled far from the root (soft
        # modes; a stall close to it, e.g. one slow contact, costs little), and keep doing so
        # while solves need FIRE; every 4th solve tries Newton alone again
        self._fire_count = self._fire_count + 1 if fire_first else int(newton_far)
        return replace(self._state(C, g, box, its, float(np.abs(R).max(initial=0.0)), gms),
                       fire_steps=fire_steps)

    def _fire(self, x, box, prev, step, fire_rtol):
        """FIRE relaxation (Bitzek et al. 2006) of the force balance, forces from the
        nonlocal law by fixed-point sweeps warm-started along the trajectory (as in an
        explicit MC-DEM).  Used when Newton stagnates far from equilibrium (e.g. an
        unjammed packing whose equilibrium is force-free).  Returns (x, (pairs, F), steps).
        Raises EquilibriumLost when the forces diverge."""
        o = self.options
        ell, fs = self.ell, self.fscale
        mass = (self.radii / ell) ** 3
        xh = x / ell
        v = np.zeros_like(xh)
        C = _Contacts(self, x, box)
        F = self._guess_forces(C, x, prev)
        x_list = x.copy()
        kv_list = None
        dt = None
        alpha, n_pos = 0.1, 0
        for k in range(o.fire_max_steps):
            xp = xh * ell
            if np.abs(xp - x_list).max() > 0.3 * self.skin:
                Cn = _Contacts(self, xp, box)
                F = self._guess_forces(Cn, xp, (C.pairs, F))
                C, x_list = Cn, xp.copy()
            delta, nrm, dist, wdist = C.geometry(self, xp)
            # the kernel depends on the geometry only through the contact directions, which
            # move little in a few relaxation steps; Newton, which follows, uses exact values
            if C is not kv_list or k % o.fire_kernel_refresh == 0:
                kv, kv_list = C.kernel_values(self, delta, nrm, wdist), C
            for _ in range(o.fire_sweeps):
                deff = delta + C.w(kv, F)
                F = C.khertz * np.maximum(deff, 0.0) ** 1.5
            bad = deff / C.rmin > o.max_overlap
            if bad.any() or not np.all(np.isfinite(F)):
                worst = np.argsort(-np.nan_to_num(deff / C.rmin, nan=np.inf))[:10]
                raise EquilibriumLost(step, box, C.pairs[worst], np.unique(C.pi[worst]),
                                      float(np.nanmax(deff / C.rmin)),
                                      "divergence of the nonlocal fixed point during relaxation")
            RF = F - C.khertz * np.maximum(delta + C.w(kv, F), 0.0) ** 1.5
            f = F[:, None] * nrm
            Rx = np.zeros((self.n, 3))
            for a in range(3):
                Rx[:, a] = np.bincount(C.pi, weights=f[:, a], minlength=self.n)
                Rx[:, a] -= np.bincount(C.pj[: C.n_pair], weights=f[: C.n_pair, a], minlength=self.n)
            Rx /= fs
            tol = max(o.rtol * F.max(initial=0.0) / fs, o.atol_force)
            if max(np.abs(Rx).max(), np.abs(RF).max() / fs) <= max(fire_rtol * F.max(initial=0.0) / fs, 100 * tol):
                break
            if dt is None:
                fp = 1.5 * C.khertz * np.sqrt(np.maximum(deff, 0.01 * C.rmin))
                kmax = float(fp.max()) * ell / fs * 8.0
                dt0 = 0.3 * np.sqrt(mass.min() / kmax)
                dt, dt_max = dt0, 10.0 * dt0
            # FIRE
            acc = Rx / mass[:, None]
            P = float(np.sum(Rx * v))
            fn = np.linalg.norm(Rx)
            vn = np.linalg.norm(v)
            if P > 0:
                v = (1 - alpha) * v + alpha * vn * Rx / max(fn, 1e-300)
                n_pos += 1
                if n_pos > 5:
                    dt = min(dt * 1.1, dt_max)
                    alpha *= 0.99
            else:
                v[:] = 0.0
                dt *= 0.5
                alpha, n_pos = 0.1, 0
            v = v + dt * acc
            xh = xh + dt * v
        return xh * ell, (C.pairs, F), k + 1

    def _missing(self, C, C2):
        def keys(Cx):
            return Cx.pi * (self.n + 7) + (Cx.pj + 7)
        k1, k2 = keys(C), keys(C2)
        return np.flatnonzero(~np.isin(k2, k1))

    def _guess_forces(self, C, x, prev):
        delta, *_ = C.geometry(self, x)
        F = C.khertz * np.maximum(delta, 0.0) ** 1.5
        if prev is not None:
            pairs, Fp = prev
            kp = pairs[:, 0] * (self.n + 7) + (pairs[:, 1] + 7)
            kc = C.pi * (self.n + 7) + (C.pj + 7)
            order = np.argsort(kp)
            pos = np.searchsorted(kp[order], kc)
            pos = np.clip(pos, 0, max(kp.size - 1, 0))
            hit = kp.size > 0
            if hit:
                match = kp[order][pos] == kc
                F = np.where(match, np.asarray(Fp)[order][pos], F)
        return F

    def _lost(self, step, box, C, R, reason):
        n = self.n
        if R is None or R.size == 0:
            return EquilibriumLost(step, box, np.zeros((0, 2), int), np.zeros(0, int), np.nan, reason)
        Rx = np.linalg.norm(R[: 3 * n].reshape(n, 3), axis=1)
        RF = np.abs(R[3 * n:])
        worst_c = np.argsort(-RF)[:10]
        worst_p = np.argsort(-Rx)[:10]
        return EquilibriumLost(step, box, C.pairs[worst_c], worst_p,
                               float(np.abs(R).max()), reason)

    def _state(self, C, g, box, its, res, gms):
        # report the contact law evaluated at the converged effective overlaps: within the
        # tolerance of the force unknowns, exactly >= 0 and exactly 0 on open contacts
        F = C.khertz * np.maximum(g["deff"], 0.0) ** 1.5
        npair = C.n_pair
        active = F > 0
        wall_forces = np.zeros(6)
        if C.n_wall:
            np.add.at(wall_forces, -1 - C.pj[npair:], F[npair:])
        cnt = np.bincount(C.pi[active], minlength=self.n)
        cnt += np.bincount(C.pj[:npair][active[:npair]], minlength=self.n)
        for arr in (g["x"], F):
            arr.setflags(write=False)
        return EquilibriumState(
            positions=g["x"], box=box, pairs=C.pairs, forces=F, overlaps=g["delta"],
            effective_overlaps=g["deff"], normals=g["n"], wall_forces=wall_forces,
            n_contacts=int(active[:npair].sum()), n_wall_contacts=int(active[npair:].sum()),
            n_rattlers=int(np.sum(cnt < 4)), iterations=its, residual=res, gmres_iterations=gms,
        )

    # -- load path ----------------------------------------------------------------------
    def solve_path(self, positions, boxes, *, progress=None, on_lost="raise", callback=None):
        """Follow a sequence of boxes (load steps) with continuation and bisection.

        Step 0 is solved from ``positions`` as given; each later step starts from the
        previous equilibrium mapped affinely onto the new box.  A failing increment is
        bisected up to ``options.max_bisections`` times.

        Args:
            on_lost: ``"raise"`` (default) re-raises :class:`EquilibriumLost`; ``"stop"``
                returns the states found so far and the exception.
            progress: optional callable ``progress(step_index)`` after each step.
            callback: optional callable ``callback(step_index, state, seconds)``.

        Returns:
            ``(states, lost)``: a list of :class:`EquilibriumState` (one per box reached)
            and the :class:`EquilibriumLost` that stopped the path (``None`` if none).
        """
        states = []
        prev_state = None
        for k, box in enumerate(boxes):
            t0 = time.perf_counter()
            try:
                if prev_state is None:
                    st = self.solve(positions, box, step=k)
                else:
                    st = self._advance(prev_state, box, k)
            except EquilibriumLost as e:
                if on_lost == "raise":
                    raise
                return states, e
            dt = time.perf_counter() - t0
            st = replace(st, seconds=dt)
            states.append(st)
            prev_state = st
            if callback is not None:
                callback(k, st, dt)
            if progress is not None:
                progress(k)
        return states, None

    def _advance(self, prev: EquilibriumState, box: Box, step: int) -> EquilibriumState:
        o = self.options
        start = prev
        t_done = 0.0
        dt = 1.0
        its = gms = 0
        level = 0
        while t_done < 1.0:
            t = min(1.0, t_done + dt)
            target = prev.box.interpolate(box, t) if t < 1.0 else box
            x = start.box.affine_map(start.positions, target)
            try:
                st = self.solve(x, target, (start.pairs, start.forces), step=step)
            except EquilibriumLost:
                level += 1
                if level > o.max_bisections:
                    raise
                dt *= 0.5
                continue
            its += st.iterations
            gms += st.gmres_iterations
            start = st
            t_done = t
        return replace(start, iterations=its, gmres_iterations=gms)
