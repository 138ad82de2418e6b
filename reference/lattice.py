"""A sphere in a simple-cubic lattice under isotropic compression: the FEM ground truth and
the multi-contact closures written on the same lattice.

Dimensionless: E = R = 1, forces in E R^2. The lattice spacing is 2 R (1 - d): every sphere
touches its 6 neighbours, each contact a rigid frictionless plane by symmetry, so one sphere
between six platens at x, y, z = +-(1 - d) is the exact problem
(:func:`~.compression.sphere_compression` in ``"hydrostatic"`` mode, small-strain linear
elasticity, exact unilateral contact on the true sphere surface). The solid fraction is
phi = (pi / 6) / (1 - d)^3 (0.95 at d = 0.18); the pair overlap of the DEM is 2 d R.

Closures on the lattice (a scalar fixed point: every contact carries the same force F and
sits at the same per-sphere indentation x = d + w):

    F = k_H x^(3/2),   k_H = (4/3) / (1 - nu^2)            (Hertz, sphere on a rigid plane)
    w = gamma F [ g(pi) + 4 g(pi/2) + S ]                  (the 5 other contacts, own load)

* ``"hertz"``: w = 0.
* ``"halfspace"``: g = g_B, Boussinesq's point load on a half-space written on the sphere
  (contact points on the undeformed surface), S = 0: the standard multi-contact model.
* ``"sphere"``: g = the finite-sphere point-load kernel (:class:`~.sphere_kernel.SphereKernel`)
  with its own-load term S = smooth(0) + c_log ln(a / 2R): the exact linear-elastic
  superposition of POINT loads.
* ``"sphere_patch"``: the same kernel averaged over the contact patches. The work-conjugate
  displacement of a contact carrying the Hertz pressure p ~ sqrt(1 - rho^2 / a^2) is the
  pressure-weighted mean over its patch, so the coupling of contacts k and c is the double
  mean <g(theta_xy)> over x in patch c and y in patch k, both Hertz-weighted, and the own-load
  term the same double mean of the finite-size remainder over one patch
  (:func:`patch_coupling`, :func:`patch_self_term`). a = sqrt(R x) is the Hertz contact radius.

Measured (``lattice_table``; benchmark and figure: ``docs/dense.rst``): against the FEM the
point-load closures lose their fixed point (half-space at nu >= 0.45 by phi 0.88-0.95, finite
sphere with its own-load term already at nu = 0.3, phi 0.95) and overshoot before it
(+17 % / +12 % / +10 % at phi 0.72 for nu 0.3 / 0.45 / 0.49 with the point finite-sphere
kernel), while the patch-averaged kernel stays within a few per cent of the FEM to phi = 0.95:
the overshoot and the runaway are the point-load idealisation, whose error grows with
(a / R)^2 (a = 0.3-0.45 R at phi 0.72-0.88), not a missing finite-size term.

Quadrature: each patch on Gauss-Jacobi nodes in u = (rho / a)^2 (weight sqrt(1 - u), exact for
the Hertz weight) times a trapezoidal rule in the azimuth (spectral for the periodic
integrand); the second copy of a patch in the own-load mean is rotated by half an azimuthal
step and uses one more radial node, so no two nodes coincide (the remainder's ln s singularity
is integrable).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.optimize import brentq
from scipy.special import roots_jacobi

from .compression import sphere_compression
from .influence import boussinesq_sphere
from .lattice_fem import equivalent_force, lattice_phi
from .sphere_kernel import SphereKernel

__all__ = [
    "CLOSURES",
    "LatticeClosure",
    "sc_phi",
    "sc_d_for_phi",
    "patch_coupling",
    "patch_self_term",
    "sc_closure_force",
    "sc_fem_force",
    "load_sc_table",
    "load_lattice_table",
    "fit_closure",
    "SC_TABLE",
    "BCC_TABLE",
    "SC_UNIAXIAL_TABLE",
    "FINITE_TABLES",
    "SMALL_STRAIN_TABLES",
]

#: the stored FEM table (``reference/data/make_lattice.py`` recomputes it)
SC_TABLE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "data", "lattice_sc.json")

#: the stored body-centred-cubic and uniaxial simple-cubic FEM tables
#: (``reference/data/make_lattice_fem.py``)
BCC_TABLE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "data", "lattice_bcc.json")
SC_UNIAXIAL_TABLE = os.path.join(
    os.path.dirname(os.path.abspath(__file__)), "data", "lattice_sc_uniaxial.json"
)

#: the stored small-strain FEM tables: (lattice, loading) -> file
SMALL_STRAIN_TABLES = {
    ("sc", "isotropic"): SC_TABLE,
    ("bcc", "isotropic"): BCC_TABLE,
    ("sc", "uniaxial"): SC_UNIAXIAL_TABLE,
}

#: the stored finite-strain (neo-Hookean) FEM tables of the isotropic lattices, with the
#: small-strain forces on the same mesh (``reference/data/make_lattice_fem.py``)
FINITE_TABLES = {
    lat: os.path.join(
        os.path.dirname(os.path.abspath(__file__)), "data", f"lattice_{lat}_finite.json"
    )
    for lat in ("sc", "bcc")
}

CLOSURES = ("hertz", "halfspace", "sphere", "sphere_patch")

#: the five other contacts of a simple-cubic sphere seen from one: angle and count
SC_NEIGHBOURS = ((math.pi, 1), (0.5 * math.pi, 4))

#: the seven other <111> contacts of a body-centred-cubic sphere seen from one (its <100>
#: neighbours are at 2/sqrt 3 of the distance: a DEM sphere never overlaps them below phi 1.05)
BCC_NEIGHBOURS = ((math.pi, 1), (math.acos(1.0 / 3.0), 3), (math.acos(-1.0 / 3.0), 3))

#: the other loaded contacts seen from one, per lattice and loading (uniaxial sc: only the
#: opposite axial contact; the lateral neighbours just touch and carry no DEM force)
NEIGHBOURS = {
    ("sc", "isotropic"): SC_NEIGHBOURS,
    ("bcc", "isotropic"): BCC_NEIGHBOURS,
    ("sc", "uniaxial"): ((math.pi, 1),),
}


def sc_phi(d):
    """Solid fraction of the simple-cubic lattice at platen displacement d (= overlap / 2R)."""
    return (math.pi / 6.0) / (1.0 - np.asarray(d, dtype=float)) ** 3


def sc_d_for_phi(phi):
    """Inverse of :func:`sc_phi`."""
    return 1.0 - ((math.pi / 6.0) / np.asarray(phi, dtype=float)) ** (1.0 / 3.0)


def _patch_nodes(alpha, n_r, n_phi, phase=0.0):
    """(n, 3) nodes of a patch of chord radius ``alpha`` around +z on the unit sphere and their
    Hertz-pressure weights (summing to 1)."""
    x, wx = roots_jacobi(n_r, 0.5, 0.0)  # weight (1 - x)^(1/2) on [-1, 1]
    u = 0.5 * (x + 1.0)  # (rho / a)^2 in (0, 1), weight sqrt(1 - u)
    rho = alpha * np.sqrt(u)
    phi = 2.0 * math.pi * (np.arange(n_phi) + phase) / n_phi
    r, p = np.meshgrid(rho, phi, indexing="ij")
    pts = np.stack([r * np.cos(p), r * np.sin(p), np.sqrt(1.0 - r**2)], axis=-1).reshape(-1, 3)
    w = np.repeat(wx / wx.sum(), n_phi) / n_phi
    return pts, w


def _rotate_to(pts, theta):
    """Rotate nodes around +z to the patch whose axis makes the angle theta with +z (in x-z)."""
    c, s = math.cos(theta), math.sin(theta)
    out = pts.copy()
    out[:, 0] = c * pts[:, 0] + s * pts[:, 2]
    out[:, 2] = -s * pts[:, 0] + c * pts[:, 2]
    return out


def _angles(p, q):
    return np.arccos(np.clip(p @ q.T, -1.0, 1.0))


def patch_coupling(theta, alpha, poisson_ratio, kernel=None, n_r=8, n_phi=24):
    """<g> over two Hertz-weighted patches of chord radius ``alpha`` (R = 1) whose axes make
    the angle ``theta``: the dimensionless coupling K E R / gamma of two contacts of one sphere
    (positive = increases the effective overlap). ``alpha = 0`` gives the point kernel."""
    k = SphereKernel() if kernel is None else kernel
    if alpha <= 0.0:
        return float(k.dimensionless(np.array([theta]), poisson_ratio)[0])
    pc, wc = _patch_nodes(alpha, n_r, n_phi)
    pk, wk = _patch_nodes(alpha, n_r, n_phi)
    th = _angles(pc, _rotate_to(pk, theta))
    g = k.dimensionless(th.ravel(), poisson_ratio).reshape(th.shape)
    return float(wc @ g @ wk)


def patch_self_term(alpha, poisson_ratio, kernel=None, n_r=8, n_phi=24):
    """The own-load finite-size term of a Hertz patch of chord radius ``alpha``: the double
    Hertz-weighted mean of the remainder c_log ln s + smooth over the patch (R = 1; the
    half-space part of the own load is the Hertz law itself)."""
    k = SphereKernel() if kernel is None else kernel
    if alpha <= 0.0:
        raise ValueError("patch_self_term needs alpha > 0 (the log term diverges)")
    p1, w1 = _patch_nodes(alpha, n_r, n_phi)
    p2, w2 = _patch_nodes(alpha, n_r + 1, n_phi, phase=0.5)
    th = _angles(p1, p2)
    rem = k.remainder(th.ravel(), poisson_ratio).reshape(th.shape)
    return float(w1 @ rem @ w2)


@dataclass(frozen=True)
class LatticeClosure:
    """One closure on a cubic lattice (``"sc"``, or ``"bcc"`` with its 8 nearest contacts) at
    one nu (see the module docstring): the coupling sum G(alpha) = sum_neighbours count * g + S
    as a smooth function of the Hertz patch radius alpha = a / R, tabulated once."""

    closure: str
    poisson_ratio: float
    gamma: float = 1.0
    lattice: str = "sc"
    loading: str = "isotropic"

    def __post_init__(self):
        if self.closure not in CLOSURES:
            raise ValueError(f"closure must be one of {CLOSURES}, got {self.closure!r}")
        if not (0.0 <= self.poisson_ratio <= 0.5):
            raise ValueError(f"poisson_ratio must be in [0, 0.5], got {self.poisson_ratio!r}")
        if (self.lattice, self.loading) not in NEIGHBOURS:
            raise ValueError(
                f"(lattice, loading) must be one of {sorted(NEIGHBOURS)}, got "
                f"{(self.lattice, self.loading)!r}"
            )
        nu = self.poisson_ratio
        k = SphereKernel()
        nb = NEIGHBOURS[(self.lattice, self.loading)]
        if self.closure == "halfspace":
            g = sum(n * float(boussinesq_sphere(t, nu)) for t, n in nb)
            object.__setattr__(self, "_const", g)
        elif self.closure == "sphere":
            g = sum(n * float(k.dimensionless(np.array([t]), nu)[0]) for t, n in nb)
            object.__setattr__(self, "_const", g)
            object.__setattr__(self, "_self", (float(k._at_nu(nu)[2]), float(k._clog_nu(nu))))
        elif self.closure == "sphere_patch":
            grid = np.linspace(0.02, 0.70, 35)
            vals = [
                sum(n * patch_coupling(t, a, nu, k) for t, n in nb) + patch_self_term(a, nu, k)
                for a in grid
            ]
            object.__setattr__(self, "_spline", CubicSpline(grid, vals))
            object.__setattr__(self, "_grid", grid)

    def coupling(self, alpha):
        """G(alpha): w / (gamma F) per sphere [1 / (E R)]."""
        if self.closure == "hertz":
            return 0.0
        if self.closure == "halfspace":
            return self._const
        if self.closure == "sphere":
            s0, clog = self._self
            return self._const + s0 + clog * math.log(max(alpha, 1e-4) / 2.0)
        a = min(max(alpha, self._grid[0]), self._grid[-1])
        return float(self._spline(a))

    def force(self, d):
        """Contact force F / (E R^2) at platen displacement d, or NaN where the closure has no
        fixed point (the smallest root x of x = d + gamma G(sqrt x) k_H x^(3/2))."""
        nu = self.poisson_ratio
        kh = (4.0 / 3.0) / (1.0 - nu * nu)

        def resid(x):
            f = kh * x**1.5
            return x - d - self.gamma * self.coupling(math.sqrt(x)) * f

        xs = np.linspace(d * (1.0 - 1e-12), 0.49, 400)
        r = np.array([resid(x) for x in xs])
        hit = np.nonzero(np.sign(r[:-1]) != np.sign(r[1:]))[0]
        if r[0] == 0.0:
            return kh * d**1.5
        if hit.size == 0:
            return math.nan
        x = brentq(resid, xs[hit[0]], xs[hit[0] + 1], xtol=1e-14, rtol=1e-13)
        return kh * x**1.5

    def forces(self, d, gamma=None):
        """Vectorised :meth:`force` at displacements ``d`` (the same smallest root, NaN beyond
        the fold), with ``gamma`` in place of the closure's own if given: the branch
        x -> d(x) = x - gamma G(sqrt x) k_H x^(3/2) is explicit, so it is tabulated on a fine x
        grid up to its first maximum (the fold) and inverted by interpolation (within 1e-6
        of :meth:`force`)."""
        g = self.gamma if gamma is None else float(gamma)
        d = np.atleast_1d(np.asarray(d, dtype=float))
        nu = self.poisson_ratio
        kh = (4.0 / 3.0) / (1.0 - nu * nu)
        x = np.geomspace(max(1e-4, 0.5 * d.min()), 0.49, 4000)
        coup = np.array([self.coupling(a) for a in np.sqrt(x)]) if self._scalar else None
        if coup is None:
            a = np.clip(np.sqrt(x), self._grid[0], self._grid[-1])
            coup = self._spline(a)
        dx = x - g * coup * kh * x**1.5
        rising = np.nonzero(np.diff(dx) <= 0.0)[0]
        end = rising[0] + 1 if rising.size else x.size
        out = np.interp(d, dx[:end], kh * x[:end] ** 1.5, left=np.nan, right=np.nan)
        return out

    @property
    def _scalar(self):
        return self.closure != "sphere_patch"


def fit_closure(
    closure,
    poisson_ratio,
    cases=(("sc", "isotropic"), ("bcc", "isotropic"), ("sc", "uniaxial")),
    phi_max=0.935,
    gammas=None,
    n_boot=1000,
    seed=0,
):
    """gamma and the Young's-modulus factor s of ``closure`` fitted to the stored lattice FEM
    tables ``cases`` at one nu (the relative force error F_model s / F_FEM - 1 in the least
    squares sense; for a given gamma s is in closed form, since the closure's force scales with
    E at fixed gamma), gamma on ``gammas`` (default 0.5 ... 1.5 step 0.005) refined by a
    parabola. Points up to ``phi_max`` (beyond it the bcc FEM's <100> contacts, which
    no DEM sphere overlaps, carry load). A gamma where any point has no fixed point is
    excluded. The interval: the 2.5-97.5 % range of the refits over ``n_boot`` bootstrap
    resamples of the points (a measure of how consistently the points ask for one gamma; the
    FEM is deterministic). Returns ``{"gamma", "e_scale", "rms", "gamma_ci", "e_scale_ci",
    "rms_at_1", "n_points"}``, ``rms_at_1`` the RMS at gamma = 1, s = 1."""
    nu = float(poisson_ratio)
    gammas = np.linspace(0.5, 1.5, 201) if gammas is None else np.asarray(gammas, dtype=float)
    rows = []
    for lattice, loading in cases:
        d, fem, _ = load_lattice_table(lattice, loading=loading)
        if nu not in fem:
            raise KeyError(f"no stored FEM at nu = {nu} for {lattice} {loading}")
        keep = lattice_phi(lattice, d, loading) <= phi_max
        c = LatticeClosure(closure, nu, 1.0, lattice, loading)
        # model / FEM at every gamma of the grid: (n_gamma, n_points)
        rows.append(np.array([c.forces(d[keep], g) for g in gammas]) / fem[nu][keep])
    r = np.concatenate(rows, axis=1)

    def fit(cols):
        rr = r[:, cols]
        ok = np.all(np.isfinite(rr), axis=1)
        s = np.where(ok, np.sum(rr, axis=1) / np.sum(rr**2, axis=1), np.nan)
        err = np.sqrt(np.mean((s[:, None] * rr - 1.0) ** 2, axis=1))
        err = np.where(ok, err, np.inf)
        k = int(np.argmin(err))
        if 0 < k < len(gammas) - 1 and np.all(np.isfinite(err[k - 1 : k + 2])):
            # parabola through the three grid points around the minimum
            y0, y1, y2 = err[k - 1 : k + 2]
            den = y0 - 2.0 * y1 + y2
            shift = 0.5 * (y0 - y2) / den if den > 0 else 0.0
        else:
            shift = 0.0
        step = gammas[1] - gammas[0]
        return gammas[k] + shift * step, s[k], err[k]

    n = r.shape[1]
    g, s, e = fit(np.arange(n))
    rng = np.random.default_rng(seed)
    boot = np.array([fit(rng.integers(0, n, n))[:2] for _ in range(n_boot)])
    i1 = int(np.argmin(np.abs(gammas - 1.0)))
    return {
        "gamma": float(g),
        "e_scale": float(s),
        "rms": float(e),
        "gamma_ci": [float(v) for v in np.percentile(boot[:, 0], [2.5, 97.5])],
        "e_scale_ci": [float(v) for v in np.percentile(boot[:, 1], [2.5, 97.5])],
        "rms_at_1": float(np.sqrt(np.mean((r[i1] - 1.0) ** 2))),
        "n_points": int(n),
    }


def sc_closure_force(closure, poisson_ratio, d, gamma=1.0, lattice="sc", loading="isotropic"):
    """Forces F / (E R^2) of ``closure`` on the simple-cubic (or ``lattice``) lattice under
    ``loading`` at nearest-contact displacements ``d``."""
    c = LatticeClosure(closure, poisson_ratio, gamma, lattice, loading)
    return np.array([c.force(float(x)) for x in np.atleast_1d(d)])


def sc_fem_force(poisson_ratio, d, refinement=None):
    """The FEM contact force F / (E R^2) of a sphere in the simple-cubic lattice (the
    hydrostatic six-platen problem, :func:`~.compression.sphere_compression`)."""
    res = sphere_compression("hydrostatic", poisson_ratio, np.atleast_1d(d), refinement)
    return np.asarray(res.force, dtype=float)


def load_sc_table(path=SC_TABLE, level=None):
    """The stored FEM forces of the simple-cubic lattice: ``(d, {nu: forces})`` at mesh
    ``level`` (default: the table's reference level, its finest mesh), and the document itself
    as a third item (provenance, the other levels)."""
    with open(path) as fh:
        doc = json.load(fh)
    level = doc["reference_level"] if level is None else level
    pre = f"level{level}/nu"
    forces = {
        float(k[len(pre) :]): np.asarray(v) for k, v in doc["force"].items() if k.startswith(pre)
    }
    if not forces:
        raise KeyError(f"{path}: no forces at mesh level {level}")
    return np.asarray(doc["d"]), forces, doc


def load_lattice_table(lattice="sc", level=None, loading="isotropic", strain="small"):
    """The stored FEM of a sphere in ``lattice`` (``"sc"`` or ``"bcc"``) under ``loading``
    (``"isotropic"``; ``"uniaxial"`` for sc): ``(d, {nu: F_eq}, doc)`` with d the load
    parameter and F_eq / (E R^2) the force the DEM's nearest contacts are compared with.
    Isotropic: the nearest-contact force that gives the FEM's mean stress with the nearest
    contacts alone, F_eq = F_near + (count_2 h_2 / (count_1 h_1)) F_2 (equal to F_near while
    the second kind is open; a DEM sphere overlaps only its nearest neighbours in these
    lattices). Uniaxial: the axial contact force (the lateral ones are in ``doc``). ``level``:
    mesh level (default: the table's reference level); ``strain``: ``"small"`` (linear
    elasticity) or ``"finite"`` (the neo-Hookean sphere, isotropic loading; ``doc`` then also
    holds ``force_small``, the small-strain forces on the same mesh); ``doc``: the document."""
    if strain == "finite":
        if loading != "isotropic" or lattice not in FINITE_TABLES:
            raise ValueError(f"no stored finite-strain table for {lattice!r}, {loading!r}")
        path = FINITE_TABLES[lattice]
    elif strain != "small":
        raise ValueError(f"strain must be 'small' or 'finite', got {strain!r}")
    elif lattice == "sc" and loading == "isotropic":
        return load_sc_table(level=level)
    elif (lattice, loading) not in SMALL_STRAIN_TABLES:
        raise ValueError(f"no stored FEM table for lattice {lattice!r}, loading {loading!r}")
    else:
        path = SMALL_STRAIN_TABLES[(lattice, loading)]
    with open(path) as fh:
        doc = json.load(fh)
    level = doc["reference_level"] if level is None else level
    pre = f"level{level}/nu"
    forces = {
        float(k[len(pre) :]): equivalent_force(lattice, v, loading)
        for k, v in doc["force"].items()
        if k.startswith(pre)
    }
    if not forces:
        raise KeyError(f"{path}: no forces at mesh level {level}")
    return np.asarray(doc["d"]), forces, doc
