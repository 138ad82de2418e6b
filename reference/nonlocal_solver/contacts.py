"""The candidate contact list of one solve, its geometry and kernel values, and the residual
R(x, F) with the blocks of its analytic Jacobian (module docstring of
:mod:`mcdem.reference.nonlocal_solver`)."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

from ..geometry import ReferenceBox
from .types import wall_code

__all__ = ["Contacts", "residual", "jacobian0"]


class Contacts:
    """Candidate contact list with its side/pair index arrays (fixed during one solve).

    ``solver`` / ``s`` in the methods below is the owning :class:`NonlocalSolver` (radii,
    materials, kernel, skin)."""

    def __init__(self, solver, x: np.ndarray, box: ReferenceBox):
        s = solver
        n = x.shape[0]
        L = box.lengths
        per = np.array(box.periodic)
        r = s.radii
        cut = 2.0 * r.max() + s.skin
        if np.any(per & (cut >= 0.5 * L)):
            raise ValueError(
                "periodic box is too small for the contact cutoff "
                f"({cut:.3e} m vs lengths {L.tolist()})"
            )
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

        def cat(v, dt):
            return np.concatenate(v).astype(dt) if v else np.zeros(0, dt)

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
        self.patch = bool(getattr(s.kernel, "force_dependent", False))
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
            self.self_clog = None
            if self.patch:  # the own-load term follows the current radius (self_terms)
                self.kernel = s.kernel
                self.r_side, self.E_side, self.nu_side = r[sp_], E[sp_], nu[sp_]
            else:
                st = np.asarray(s.kernel.self_term(r[sp_], E[sp_], nu[sp_]), dtype=float)
                np.add.at(self.self_K, self.side_contact, st)
                # log-singular part of the own-load term (finite-sphere kernel, nu < 1/2):
                # self(a) = self_K + sum_sides clog_side ln(a / 2 r_side), a the contact
                # radius
                try:
                    st_e = s.kernel.self_term(
                        r[sp_], E[sp_], nu[sp_], contact_radius=2.0 * np.e * r[sp_]
                    )
                    clog = np.asarray(st_e, dtype=float) - st
                except TypeError:  # kernels without a contact-radius dependence (half-space)
                    clog = np.zeros(sp_.size)
                self.self_clog = clog if np.any(clog) else None
                self.self_lnr = np.log(2.0 * r[sp_])
        else:
            self.pair_k = self.pair_c = np.zeros(0, dtype=np.int64)
            self.self_K = np.zeros(m)
            self.self_clog = None
        self.pairs = np.stack([self.pi, self.pj], axis=1)

    def geometry(self, s, x: np.ndarray):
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

    def contact_radius(self, F):
        """Hertz contact radius ``a = sqrt(R*) (F / k_H)^(1/3)`` of each contact's force,
        floored at 1e-4 of the smaller radius (where a term times F vanishes anyway), and
        whether it is above the floor."""
        a_min = 1e-4 * self.rmin
        a = np.sqrt(self.rstar) * np.cbrt(np.maximum(F, 0.0) / self.khertz)
        live = a > a_min
        return np.where(live, a, a_min), live

    def kernel_values(self, s, delta, n, wdist, F=None):
        """K(k -> c) of every kernel pair at this geometry (and, for a force-dependent kernel,
        the patch radii of the forces ``F``)."""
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
        args = (nside[pk], nside[pc], pts[pk], pts[pc], s.radii[pp], s.E[pp], s.nu[pp])
        if not self.patch:
            return s.kernel(*args)
        if F is None:
            raise ValueError(f"{s.kernel!r} depends on the forces: kernel_values needs F")
        alpha = self.contact_radius(F)[0][sc] / r  # per side: a / r of its particle
        return s.kernel(*args, alpha_k=alpha[pk], alpha_c=alpha[pc])

    def self_terms(self, F):
        """``(S, dS/dF)`` of the own-load term ``S(F) F`` per contact: constant, plus (when the
        kernel has one) the log term ``clog ln(a / 2r)`` with the Hertz contact radius
        ``a = sqrt(R*) (F / k_H)^(1/3)`` of the current force (floored at 1e-4 of the smaller
        radius, where the term times F vanishes anyway); a patch kernel's own-load term is a
        function of a / r on each side (``kernel.self_term``)."""
        if self.patch:
            return self._patch_self_terms(F)
        if self.self_clog is None:
            return self.self_K, None
        a, live = self.contact_radius(F)
        sc = self.side_contact
        S = self.self_K + np.bincount(
            sc, weights=self.self_clog * (np.log(a[sc]) - self.self_lnr), minlength=self.m
        )
        csum = np.bincount(sc, weights=self.self_clog, minlength=self.m)
        dS = np.where(live, csum / (3.0 * np.maximum(F, 1e-300)), 0.0)  # d ln a / dF = 1/(3F)
        return S, dS

    def _patch_self_terms(self, F):
        a, live = self.contact_radius(F)
        sc = self.side_contact
        st, dst = self.kernel.self_term(
            self.r_side, self.E_side, self.nu_side, a[sc], derivative=True
        )
        S = np.bincount(sc, weights=st, minlength=self.m)
        dSda = np.bincount(sc, weights=dst, minlength=self.m)
        dS = np.where(live, dSda * a / (3.0 * np.maximum(F, 1e-300)), 0.0)  # da/dF = a/(3F)
        return S, dS

    def w(self, kv, F):
        """Nonlocal overlap increments sum_k K(k->c) F_k (+ self term)."""
        out = self.self_terms(F)[0] * F
        if kv.size:
            sc = self.side_contact
            out = out + np.bincount(
                sc[self.pair_c], weights=kv * F[sc[self.pair_k]], minlength=self.m
            )
        return out

    def kmatrix(self, kv, F):
        """d w / d F (geometry fixed): the kernel matrix plus the own-load diagonal
        ``S + F dS/dF``."""
        m = self.m
        K = sp.coo_matrix(
            (kv, (self.side_contact[self.pair_c], self.side_contact[self.pair_k])), shape=(m, m)
        ).tocsr()
        S, dS = self.self_terms(F)
        diag = S if dS is None else S + F * dS
        if np.any(diag):
            K = K + sp.diags(diag)
        return K


# -- residual --------------------------------------------------------------------
def residual(s, C: Contacts, x0, z, full=False):
    """The scaled residual ``[R_x, R_F] / fscale`` at the scaled unknowns ``z`` (positions
    ``x0 + ell z_x``, forces ``fscale z_F``); ``full`` also returns the geometry."""
    n = s.n
    x = x0 + s.ell * z[: 3 * n].reshape(n, 3)
    F = s.fscale * z[3 * n :]
    delta, nrm, dist, wdist = C.geometry(s, x)
    kv = C.kernel_values(s, delta, nrm, wdist, F)
    deff = delta + C.w(kv, F)
    pos = np.maximum(deff, 0.0)
    RF = F - C.khertz * pos**1.5
    # force balance: F n on i, -F n on j
    f = F[:, None] * nrm
    Rx = np.zeros((n, 3))
    for a in range(3):
        Rx[:, a] = np.bincount(C.pi, weights=f[:, a], minlength=n)
        Rx[:, a] -= np.bincount(C.pj[: C.n_pair], weights=f[: C.n_pair, a], minlength=n)
    R = np.concatenate([Rx.ravel(), RF]) / s.fscale
    if full:
        return R, dict(x=x, F=F, delta=delta, n=nrm, dist=dist, wdist=wdist, kv=kv, deff=deff)
    return R


def jacobian0(s, C: Contacts, g):
    """Blocks of the scaled analytic Jacobian without the geometric dependence of the
    kernel: ``(A, B, Cb, D)`` = (d R_x/d x, d R_x/d F, d R_F/d x, d R_F/d F), CSR."""
    n, m, npair = s.n, C.m, C.n_pair
    F, nrm, deff = g["F"], g["n"], g["deff"]
    fp = 1.5 * C.khertz * np.sqrt(np.maximum(deff, 0.0))
    i, j = C.pi, C.pj[:npair]
    ar = np.arange(m)
    # B = J_xF: rows 3p+a, col c: +n (i side), -n (j side)
    rows = np.concatenate(
        [(3 * i[:, None] + np.arange(3)).ravel(), (3 * j[:, None] + np.arange(3)).ravel()]
    )
    cols = np.concatenate([np.repeat(ar, 3), np.repeat(ar[:npair], 3)])
    vals = np.concatenate([nrm.ravel(), -nrm[:npair].ravel()])
    B = sp.csr_matrix((vals, (rows, cols)), shape=(3 * n, m))
    # Cb = J_Fx: row c, cols 3p+a: f' * n_side, scaled by ell/fscale
    sc = s.ell / s.fscale
    vals_c = np.concatenate(
        [(sc * fp[:, None] * nrm).ravel(), -(sc * fp[:npair, None] * nrm[:npair]).ravel()]
    )
    Cb = sp.csr_matrix((vals_c, (cols, rows)), shape=(m, 3 * n))
    # A = J_xx: geometric stiffness of pair contacts P = F (I - n n^T)/d
    if npair:
        nn = nrm[:npair]
        P = (F[:npair] / g["dist"])[:, None, None] * (
            np.eye(3)[None] - nn[:, :, None] * nn[:, None, :]
        )
        P = (P * sc).reshape(npair, 9)
        a_, b_ = np.divmod(np.arange(9), 3)
        ri = (3 * i[:npair, None] + a_).ravel()
        rj = (3 * j[:, None] + a_).ravel()
        ci = (3 * i[:npair, None] + b_).ravel()
        cj = (3 * j[:, None] + b_).ravel()
        pv = P.ravel()
        A = sp.csr_matrix(
            (
                np.concatenate([pv, -pv, -pv, pv]),
                (np.concatenate([ri, ri, rj, rj]), np.concatenate([ci, cj, ci, cj])),
            ),
            shape=(3 * n, 3 * n),
        )
    else:
        A = sp.csr_matrix((3 * n, 3 * n))
    # D = J_FF = I - diag(f') K
    D = sp.identity(m, format="csr")
    if g["kv"].size or np.any(C.self_K) or C.self_clog is not None or C.patch:
        D = (D - sp.diags(fp) @ C.kmatrix(g["kv"], F)).tocsr()
    return A, B, Cb, D
