"""Newton–Krylov on one candidate list: the Schur-complement LU preconditioner of the analytic
Jacobian, GMRES, the Levenberg–Marquardt shift and the Armijo line search (module docstring
of :mod:`mcdem.reference.nonlocal_solver`)."""

from __future__ import annotations

import warnings

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .contacts import Contacts, jacobian0, residual
from .types import StepFailed

__all__ = ["schur", "factor", "preconditioner", "solve_fixed_list"]


def schur(blocks):
    """``S0 = A - B diag(D)^-1 Cb`` (3N x 3N, CSC): the position-block Schur complement
    with the force unknowns eliminated through the diagonal of ``D`` (exact for plain
    Hertz, where ``D = I``)."""
    A, B, Cb, D = blocks
    return (A - B @ sp.diags(1.0 / D.diagonal()) @ Cb).tocsc()


def factor(s, S0, mu):
    """Sparse LU of the shifted Schur complement ``S0 - mu I`` (symmetric pattern:
    minimum degree on A^T + A, diagonal pivots preferred)."""
    S = (S0 - sp.diags(np.full(S0.shape[0], mu))).tocsc()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", sp.SparseEfficiencyWarning)
        lu = spla.splu(
            S,
            permc_spec=s.options.ordering,
            diag_pivot_thresh=0.01,
            options=dict(SymmetricMode=True),
        )
    s.stats["factorizations"] += 1
    s.stats["nnz_S"] = S.nnz
    s.stats["nnz_LU"] = lu.L.nnz + lu.U.nnz
    return lu


def preconditioner(s, blocks, lu):
    """Block-LU preconditioner of the shifted Jacobian [[A - mu I, B], [Cb, D]].

    ``lu`` factorises ``S = A - mu I - B diag(D)^-1 Cb`` (:func:`factor`), possibly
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
    nsweep = s.options.d_sweeps if Doff.nnz else 0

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
def solve_fixed_list(s, C: Contacts, x0, z):
    """Newton-Krylov with a Levenberg-Marquardt shift and an Armijo line search on one fixed
    candidate list, from the scaled unknowns ``z``. Returns ``(z, R, geometry, iterations,
    gmres_iterations)``; raises :class:`StepFailed` (slow, stagnating, divergent) with the
    best iterate."""
    o = s.options
    n, m = s.n, C.m
    N = 3 * n + m
    R, g = residual(s, C, x0, z, full=True)

    def tol_of(g):
        return max(o.rtol * float(g["F"].max(initial=0.0)) / s.fscale, o.atol_force)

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
            raise StepFailed("non-finite residual", (C, best[1], best[2]))
        if rn < best[0]:
            best = (rn, z, R)
        if rn <= tol_of(g):
            return z, R, g, it, gm_total
        hist.append(rn)
        if it >= o.newton_budget and rn > 0.1 * hist[0] and rn > 0.5 * hist[-o.newton_budget]:
            raise StepFailed(
                f"slow Newton iteration (residual not 10x smaller after "
                f"{o.newton_budget} iterations)",
                (C, best[1], best[2]),
            )
        if it >= 10 and rn > 0.5 * hist[-9]:
            raise StepFailed("stagnation of the Newton iteration", (C, best[1], best[2]))
        if it >= o.max_newton:
            raise StepFailed(
                f"no convergence in {o.max_newton} Newton iterations", (C, best[1], best[2])
            )
        if np.max(g["deff"] / C.rmin, initial=0.0) > o.max_overlap:
            raise StepFailed(
                "divergence of the nonlocal fixed point (effective overlap "
                f"> {o.max_overlap} x the smaller radius)",
                (C, z, R),
                divergence=True,
            )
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
        blocks = jacobian0(s, C, g)
        S0 = None
        phi0 = 0.5 * float(R @ R)
        accepted = False
        rungs = 0
        while mu <= o.mu_max and rungs <= o.lm_rungs:
            cache = s._lu_cache
            fresh = s._refactor or cache is None or abs(cache[1] - mu) > 1e-3 * cache[2]
            if fresh:
                if S0 is None:
                    S0 = schur(blocks)
                    kscale = float(np.median(np.abs(S0.diagonal()))) if n else 1.0
                try:
                    lu = factor(s, S0, mu)
                except RuntimeError:  # exactly singular
                    mu = max(mu * 100, 1e-3 * kscale)
                    continue
                s._lu_cache = cache = (lu, mu, kscale)
                s._refactor = False
            psolve = preconditioner(s, blocks, cache[0])
            hfd = np.sqrt(np.finfo(float).eps) * (1.0 + np.linalg.norm(z))
            if s.kernel is None:
                # plain Hertz: the analytic Jacobian is exact
                Ab, Bb, Cbb, Db = blocks

                def matvec(v, mu=mu, Ab=Ab, Bb=Bb, Cbb=Cbb, Db=Db):
                    vx, vF = v[: 3 * n], v[3 * n :]
                    return np.concatenate([Ab @ vx - mu * vx + Bb @ vF, Cbb @ vx + Db @ vF])
            else:

                def matvec(v, z=z, R=R, mu=mu, hfd=hfd):
                    nv = np.linalg.norm(v)
                    if nv == 0:
                        return np.zeros_like(v)
                    h = hfd / nv
                    out = (residual(s, C, x0, z + h * v) - R) / h
                    out[: 3 * n] -= mu * v[: 3 * n]
                    return out

            A = spla.LinearOperator((N, N), matvec=matvec, dtype=float)
            M = spla.LinearOperator((N, N), matvec=psolve, dtype=float)
            count = [0]

            def cb(_, count=count):
                count[0] += 1

            p, info = spla.gmres(
                A,
                -R,
                M=M,
                rtol=eta,
                atol=0.0,
                restart=40,
                maxiter=max(1, o.gmres_maxiter // 40),
                callback=cb,
                callback_type="pr_norm",
            )
            gm_total += count[0]
            s.stats["gmres"] += count[0]
            if count[0] > o.refactor_gmres or info != 0:
                s._refactor = True
                if info != 0 and not fresh:
                    continue  # retry with a fresh factor at the same shift
            if not np.all(np.isfinite(p)):
                p = -psolve(R)
            # Armijo backtracking on 0.5 |R|^2 (direction of descent up to the GMRES error)
            alpha = 1.0
            while alpha >= 1.0 / 64:
                zt = z + alpha * p
                try:
                    Rt, gt = residual(s, C, x0, zt, full=True)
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
                s._refactor = True  # first retry with a fresh factor
                continue
            if S0 is None:
                S0 = schur(blocks)
                kscale = float(np.median(np.abs(S0.diagonal()))) if n else 1.0
            mu = max(mu * 100.0, o.mu_jump * kscale)
            rungs += 1
        if not accepted:
            raise StepFailed(
                "stagnation: no descent step even with the largest "
                "Levenberg-Marquardt shift (no equilibrium nearby)",
                (C, best[1], best[2]),
            )
        z, R, g = zt, Rt, gt
