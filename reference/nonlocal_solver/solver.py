"""The :class:`NonlocalSolver`: material, kernel and options of a packing, one equilibrium per
box (:meth:`NonlocalSolver.solve`: the globalisation policy between Newton and FIRE) and the
load path (:meth:`NonlocalSolver.solve_path`)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..geometry import ReferenceBox
from .contacts import Contacts, residual
from .fire import fire
from .newton import solve_fixed_list
from .path import solve_path
from .types import EquilibriumLost, EquilibriumState, SolverOptions, StepFailed

__all__ = ["NonlocalSolver"]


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

    def __init__(
        self,
        radii,
        youngs_modulus,
        poisson_ratio,
        kernel=None,
        *,
        wall_youngs_modulus=None,
        wall_poisson_ratio=0.5,
        contact_points="lens",
        options=None,
    ):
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
            raise ValueError(
                f"options.fire_first must be 'auto', 'always' or 'never', got "
                f"{self.options.fire_first!r}"
            )
        self.stats = dict(factorizations=0, gmres=0, nnz_S=0, nnz_LU=0)

    # -- one equilibrium ---------------------------------------------------------------
    def solve(self, positions, box: ReferenceBox, forces_guess=None, *, step=0, _x_ref=None):
        """Equilibrium for one box, starting from ``positions`` (and optional force guess
        ``forces_guess``: ``(pairs, forces)`` from a previous :class:`EquilibriumState`).

        Raises:
            EquilibriumLost: when the Newton-Krylov solve fails (no bisection here; see
                :meth:`solve_path`).
        """
        x0 = np.array(positions, dtype=float, copy=True)
        if x0.shape != (self.n, 3) or not np.all(np.isfinite(x0)):
            bad = np.flatnonzero(~np.isfinite(x0).all(axis=1)) if x0.shape == (self.n, 3) else []
            raise ValueError(
                f"positions must be finite with shape ({self.n}, 3); bad rows {list(bad)[:5]}"
            )
        o = self.options
        x = x0
        prev = forces_guess
        its = gms = fire_steps = 0
        relaxed = 0
        fire_first = o.fire_first == "always" or (
            o.fire_first == "auto" and self._fire_count % 4 != 0
        )
        newton_far = False
        if fire_first:
            # the previous solve needed the relaxation: do it first (a failed Newton phase
            # costs several factorisations; after FIRE to fire_rtol Newton converges in 2-3)
            relaxed = 1
            x, prev, fire_steps = fire(self, x, box, prev, step, o.fire_rtol)
        for _rebuild in range(o.max_list_rebuilds + 2):
            C = Contacts(self, x, box)
            F0 = self._guess_forces(C, x, prev)
            z = np.concatenate([np.zeros(3 * self.n), F0 / self.fscale])
            try:
                z, R, g, it, gm = solve_fixed_list(self, C, x, z)
            except StepFailed as e:
                Cb, zb, Rb = e.state
                if e.divergence or relaxed >= 2:
                    raise self._lost(step, box, Cb, Rb, e.reason) from None
                # globalisation fallback: FIRE relaxation (loose, then tight), then Newton again
                if relaxed == 0:  # Newton alone failed: far from the root, or stalled near it?
                    # best residual relative to the force scale (the convergence test's F_ref)
                    f_ref = max(float(zb[3 * self.n :].max(initial=0.0)), o.atol_force / o.rtol)
                    newton_far = float(np.abs(Rb).max(initial=0.0)) > o.fire_first_rtol * f_ref
                relaxed += 1
                x, Fr, nfire = fire(self, x, box, prev, step, o.fire_rtol if relaxed == 1 else 0.0)
                fire_steps += nfire
                prev = Fr
                continue
            its += it
            gms += gm
            x = g["x"]
            # missed contacts? candidates of the new list absent from the old one
            C2 = Contacts(self, x, box)
            new = self._missing(C, C2)
            if new.size == 0:
                break
            F2 = self._guess_forces(C2, x, (C.pairs, g["F"]))
            _, g2 = residual(
                self, C2, x, np.concatenate([np.zeros(3 * self.n), F2 / self.fscale]), full=True
            )
            if np.all(g2["deff"][new] <= 0.0):
                break
            prev = (C.pairs, g["F"])
        else:
            raise self._lost(step, box, C, R, "contact list did not settle")
        # "auto": relax first next time when Newton alone stalled far from the root (soft
        # modes; a stall close to it, e.g. one slow contact, costs little), and keep doing so
        # while solves need FIRE; every 4th solve tries Newton alone again
        self._fire_count = self._fire_count + 1 if fire_first else int(newton_far)
        return replace(
            self._state(C, g, box, its, float(np.abs(R).max(initial=0.0)), gms),
            fire_steps=fire_steps,
        )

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
            return EquilibriumLost(
                step, box, np.zeros((0, 2), int), np.zeros(0, int), np.nan, reason
            )
        Rx = np.linalg.norm(R[: 3 * n].reshape(n, 3), axis=1)
        RF = np.abs(R[3 * n :])
        worst_c = np.argsort(-RF)[:10]
        worst_p = np.argsort(-Rx)[:10]
        return EquilibriumLost(step, box, C.pairs[worst_c], worst_p, float(np.abs(R).max()), reason)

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
            positions=g["x"],
            box=box,
            pairs=C.pairs,
            forces=F,
            overlaps=g["delta"],
            effective_overlaps=g["deff"],
            normals=g["n"],
            wall_forces=wall_forces,
            n_contacts=int(active[:npair].sum()),
            n_wall_contacts=int(active[npair:].sum()),
            n_rattlers=int(np.sum(cnt < 4)),
            iterations=its,
            residual=res,
            gmres_iterations=gms,
        )

    def solve_path(self, positions, boxes, *, progress=None, on_lost="raise", callback=None):
        """Follow a sequence of boxes (load steps):
        :func:`mcdem.reference.nonlocal_solver.path.solve_path`."""
        return solve_path(
            self, positions, boxes, progress=progress, on_lost=on_lost, callback=callback
        )
