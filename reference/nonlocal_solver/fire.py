"""FIRE relaxation of the force balance (Bitzek et al., PRL 97 (2006) 170201), the solver's
globalisation when Newton stalls far from equilibrium."""

from __future__ import annotations

import numpy as np

from .contacts import Contacts
from .types import EquilibriumLost

__all__ = ["fire"]


def fire(s, x, box, prev, step, fire_rtol):
    """FIRE relaxation (Bitzek et al. 2006) of the force balance, forces from the
    nonlocal law by fixed-point sweeps warm-started along the trajectory (as in an
    explicit MC-DEM).  Used when Newton stagnates far from equilibrium (e.g. an
    unjammed packing whose equilibrium is force-free).  Returns (x, (pairs, F), steps).
    Raises EquilibriumLost when the forces diverge."""
    o = s.options
    ell, fs = s.ell, s.fscale
    mass = (s.radii / ell) ** 3
    xh = x / ell
    v = np.zeros_like(xh)
    C = Contacts(s, x, box)
    F = s._guess_forces(C, x, prev)
    x_list = x.copy()
    kv_list = None
    dt = None
    alpha, n_pos = 0.1, 0
    for k in range(o.fire_max_steps):
        xp = xh * ell
        if np.abs(xp - x_list).max() > 0.3 * s.skin:
            Cn = Contacts(s, xp, box)
            F = s._guess_forces(Cn, xp, (C.pairs, F))
            C, x_list = Cn, xp.copy()
        delta, nrm, dist, wdist = C.geometry(s, xp)
        # the kernel depends on the geometry only through the contact directions, which
        # move little in a few relaxation steps; Newton, which follows, uses exact values
        if C is not kv_list or k % o.fire_kernel_refresh == 0:
            kv, kv_list = C.kernel_values(s, delta, nrm, wdist, F), C
        for _ in range(o.fire_sweeps):
            deff = delta + C.w(kv, F)
            F = C.khertz * np.maximum(deff, 0.0) ** 1.5
        bad = deff / C.rmin > o.max_overlap
        if bad.any() or not np.all(np.isfinite(F)):
            worst = np.argsort(-np.nan_to_num(deff / C.rmin, nan=np.inf))[:10]
            raise EquilibriumLost(
                step,
                box,
                C.pairs[worst],
                np.unique(C.pi[worst]),
                float(np.nanmax(deff / C.rmin)),
                "divergence of the nonlocal fixed point during relaxation",
            )
        RF = F - C.khertz * np.maximum(delta + C.w(kv, F), 0.0) ** 1.5
        f = F[:, None] * nrm
        Rx = np.zeros((s.n, 3))
        for a in range(3):
            Rx[:, a] = np.bincount(C.pi, weights=f[:, a], minlength=s.n)
            Rx[:, a] -= np.bincount(C.pj[: C.n_pair], weights=f[: C.n_pair, a], minlength=s.n)
        Rx /= fs
        tol = max(o.rtol * F.max(initial=0.0) / fs, o.atol_force)
        if max(np.abs(Rx).max(), np.abs(RF).max() / fs) <= max(
            fire_rtol * F.max(initial=0.0) / fs, 100 * tol
        ):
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
