"""Packing generation: random sequential insertion at low solid fraction, then radius growth
with a dissipative frictionless DEM run until the target solid fraction is reached, relaxed.

The protocol is deterministic for a seed (and, like every engine run, independent of the
thread count). It works in reduced units internally (mean diameter 1, E = 1, rho = 1) and
returns positions scaled to the requested size.

Generated packings are cached on disk by the scenes that use them (:func:`cached_arrays`:
one ``.npz`` per generator and parameters, written atomically).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from ..engine import Box, ContactModel, Hertz, Material, Simulation
from ..errors import InputError
from ..io.files import atomic_path

__all__ = [
    "Packing",
    "random_insertion",
    "grow_packing",
    "periodic_packing",
    "box_packing",
    "compressed_packing",
    "sample_radii",
    "solid_fraction",
    "cached_arrays",
]


@dataclass(frozen=True)
class Packing:
    """Sphere centres and radii in a box.

    Attributes:
        positions: (N, 3) [m]. radii: (N,) [m].
        lower, upper: box corners [m]. periodic: per axis.
    """

    positions: np.ndarray
    radii: np.ndarray
    lower: tuple
    upper: tuple
    periodic: tuple

    @property
    def n(self) -> int:
        return int(self.radii.shape[0])

    @property
    def phi(self) -> float:
        return solid_fraction(self.radii, np.subtract(self.upper, self.lower))

    def max_overlap_ratio(self) -> float:
        """Largest overlap / smaller radius over all pairs."""
        return _max_overlap(self.positions, self.radii, self.lower, self.upper, self.periodic)


def solid_fraction(radii, lengths) -> float:
    """phi = sum (4/3) pi r^3 / (L_x L_y L_z)."""
    return float(np.sum(4.0 / 3.0 * np.pi * np.asarray(radii) ** 3) / np.prod(lengths))


def sample_radii(
    n: int, mean_diameter: float, std_diameter: float = 0.0, seed: int = 0, clip_sigma: float = 3.0
) -> np.ndarray:
    """(n,) radii with diameters ~ Normal(mean, std) truncated at +-clip_sigma std
    (resampled, never clipped onto the bound)."""
    if not (mean_diameter > 0 and std_diameter >= 0 and n >= 1):
        raise InputError("sample_radii: need n >= 1, mean_diameter > 0, std_diameter >= 0")
    rng = np.random.default_rng(seed)
    if std_diameter == 0:
        return np.full(n, 0.5 * mean_diameter)
    out = np.empty(0)
    while out.size < n:
        d = rng.normal(mean_diameter, std_diameter, size=2 * n)
        d = d[(np.abs(d - mean_diameter) <= clip_sigma * std_diameter) & (d > 0)]
        out = np.concatenate([out, d])
    return 0.5 * out[:n]


def random_insertion(
    radii, lower, upper, periodic, seed: int = 0, max_rounds: int = 2000
) -> np.ndarray:
    """Random sequential insertion of non-overlapping spheres, in vectorised rounds: each
    round proposes a position for every sphere not yet placed, rejects those that overlap a
    placed sphere or an earlier proposal of the same round, and places the rest.
    Deterministic for a seed. Feasible up to phi ~ 0.3; raises InputError when spheres are
    still unplaced after ``max_rounds`` rounds."""
    r = np.asarray(radii, dtype=float)
    lo, hi = np.asarray(lower, float), np.asarray(upper, float)
    per = np.asarray(periodic, bool)
    L = hi - lo
    if np.any(~per & (hi - lo <= 2 * r.max())):
        raise InputError("random_insertion: a sphere does not fit between the walls")
    rng = np.random.default_rng(seed)
    pos = np.full((r.size, 3), np.nan)
    todo = np.argsort(-r, kind="stable")
    rmax = r.max()
    # periodic axes wrap in the tree; a boxsize of 0 leaves an axis open
    boxsize = np.where(per, L, 0.0) if per.any() else None

    def tree_of(x):
        return cKDTree(_wrap(x, lo, L, per), boxsize=boxsize) if boxsize is not None else cKDTree(x)

    placed = np.zeros(r.size, dtype=bool)
    for _ in range(max_rounds):
        if todo.size == 0:
            break
        rr = r[todo]
        span_lo = np.where(per, lo, lo + rr[:, None])
        span_hi = np.where(per, hi, hi - rr[:, None])
        cand = span_lo + rng.random((todo.size, 3)) * (span_hi - span_lo)
        ok = np.ones(todo.size, dtype=bool)
        if placed.any():
            idx_p = np.flatnonzero(placed)
            tree = tree_of(pos[idx_p])
            dist, nn = tree.query(
                _wrap(cand, lo, L, per) if boxsize is not None else cand,
                k=min(8, idx_p.size),
                distance_upper_bound=2 * rmax,
            )
            dist = np.atleast_2d(dist.T).T if dist.ndim == 1 else dist
            nn = np.atleast_2d(nn.T).T if nn.ndim == 1 else nn
            valid = nn < idx_p.size
            rj = np.where(valid, r[idx_p[np.minimum(nn, idx_p.size - 1)]], 0.0)
            ok &= ~np.any(valid & (dist < rr[:, None] + rj), axis=1)
        # conflicts among this round's proposals: the later one (in largest-first order) loses
        sel = np.flatnonzero(ok)
        if sel.size > 1:
            pairs = tree_of(cand[sel]).query_pairs(2 * rmax, output_type="ndarray")
            if pairs.size:
                a, b = sel[pairs[:, 0]], sel[pairs[:, 1]]
                d = _dist_rows(cand[a], cand[b], L, per)
                clash = d < rr[a] + rr[b]
                ok[np.maximum(a, b)[clash]] = False
        pos[todo[ok]] = cand[ok]
        placed[todo[ok]] = True
        todo = todo[~ok]
    if todo.size:
        raise InputError(f"random_insertion: could not place {todo.size} spheres; phi too high")
    return pos


def _dist_rows(a, b, L, per):
    d = b - a
    d[:, per] -= L[per] * np.round(d[:, per] / L[per])
    return np.linalg.norm(d, axis=1)


def _wrap(x, lo, L, per):
    y = x.copy()
    y[:, per] = lo[per] + np.mod(y[:, per] - lo[per], L[per])
    # cKDTree boxsize needs [0, L)
    return np.where(per, y - lo, y)


def _max_overlap(x, r, lower, upper, periodic) -> float:
    lo, hi = np.asarray(lower, float), np.asarray(upper, float)
    per = np.asarray(periodic, bool)
    L = hi - lo
    if per.all():
        tree = cKDTree(_wrap(x, lo, L, per), boxsize=L)
    else:
        tree = cKDTree(x)
    pairs = tree.query_pairs(2 * r.max(), output_type="ndarray")
    if pairs.size == 0:
        return 0.0
    d = x[pairs[:, 0]] - x[pairs[:, 1]]
    d[:, per] -= L[per] * np.round(d[:, per] / L[per])
    dist = np.linalg.norm(d, axis=1)
    ov = (r[pairs[:, 0]] + r[pairs[:, 1]] - dist) / np.minimum(r[pairs[:, 0]], r[pairs[:, 1]])
    return float(max(ov.max(), 0.0))


def grow_packing(
    positions,
    radii,
    lower,
    upper,
    periodic,
    target_radii,
    walls: bool,
    stages: int = 40,
    steps_per_stage: int = 400,
    relax_steps: int = 4000,
    seed: int = 0,
    progress: bool = False,
):
    """Grow radii from ``radii`` to ``target_radii`` (same shape) in a dissipative,
    frictionless Hertz DEM run in reduced units (diameter ~1, E = 1, rho = 1, e = 0.3, drag),
    then relax. Walls (if ``walls``) confine the open axes. Returns the final positions."""
    r0 = np.asarray(radii, float)
    r1 = np.asarray(target_radii, float)
    lo, hi = np.asarray(lower, float), np.asarray(upper, float)
    scale = 2.0 * float(np.mean(r1))  # reduced length unit = mean diameter
    mat = Material(1.0, 0.3, 1.0)
    model = ContactModel(normal=Hertz(), restitution=0.3)
    box = Box(lower=tuple(lo / scale), upper=tuple(hi / scale), periodic=tuple(periodic))
    # dt: ~30 steps per period of the stiffest expected contact (overlap 0.2 r)
    dt = 0.05
    sim = Simulation(
        box, model, dt=dt, max_overlap_ratio=0.9, background_damping=0.05, skin=0.1, force_dt=True
    )
    sim.add_particles(np.asarray(positions) / scale, r0 / scale, mat)
    if walls:
        for a in range(3):
            if not periodic[a]:
                nrm = np.zeros(3)
                nrm[a] = 1.0
                sim.add_wall(lo / scale, nrm)
                sim.add_wall(hi / scale, -nrm)
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(
            total=stages * steps_per_stage + relax_steps, unit="step", desc="packing", leave=False
        )
    for s in range(1, stages + 1):
        f = s / stages
        rr = (r0 + (r1 - r0) * f) / scale
        sim.state.set_radii(rr)
        sim.run(steps_per_stage)
        if bar:
            bar.update(steps_per_stage)
    sim.background_damping = 0.2
    done = 0
    while done < relax_steps:
        sim.run(500)
        done += 500
        if bar:
            bar.update(500)
        if sim.kinetic_energy() < 1e-10 * sim.state.n:
            break
    if bar:
        bar.close()
    return np.array(sim.state.positions) * scale


def periodic_packing(
    n: int,
    phi: float,
    diameter: float = 1.0,
    std_diameter: float = 0.0,
    seed: int = 0,
    progress: bool = False,
) -> Packing:
    """A relaxed random packing of n spheres in a cubic periodic box at solid fraction phi
    (0.05 <= phi <= 0.95; above ~0.64 the soft spheres overlap, as in a compressed
    packing). L = (sum (4/3) pi r^3 / phi)^(1/3)."""
    if not (0.05 <= phi <= 0.95):
        raise InputError(f"periodic_packing: phi must be in [0.05, 0.95], got {phi}")
    r = sample_radii(n, diameter, std_diameter, seed)
    L = (np.sum(4.0 / 3.0 * np.pi * r**3) / phi) ** (1.0 / 3.0)
    lower, upper, per = (0.0, 0.0, 0.0), (L, L, L), (True, True, True)
    phi0 = min(phi, 0.25)
    s = (phi0 / phi) ** (1.0 / 3.0)
    x = random_insertion(r * s, lower, upper, per, seed=seed)
    if phi0 < phi:
        stages = max(10, int(60 * (phi - phi0) / 0.4))
        x = grow_packing(
            x, r * s, lower, upper, per, r, walls=False, stages=stages, seed=seed, progress=progress
        )
    return Packing(x, r, lower, upper, per)


def compressed_packing(
    n: int,
    phi: float,
    diameter: float = 1.0,
    std_diameter: float = 0.0,
    seed: int = 0,
    friction: float = 0.0,
    stages: int = 60,
    steps_per_stage: int = 400,
    relax_steps: int = 6000,
    progress: bool = False,
) -> Packing:
    """A packing of n spheres in a cubic periodic box at phi made the way LAMMPS users often
    do it: the spheres (final radii) are inserted at phi = 0.25 and the box is compressed
    affinely to phi in ``stages`` steps with a dissipative Hertz–Mindlin run (friction
    ``friction``, e = 0.3, background drag; reduced units as :func:`grow_packing`), then
    relaxed. With friction it jams looser and differently from :func:`periodic_packing`'s
    frictionless radius growth: the second preparation protocol of the shear study."""
    if not (0.05 <= phi <= 0.95):
        raise InputError(f"compressed_packing: phi must be in [0.05, 0.95], got {phi}")
    r = sample_radii(n, diameter, std_diameter, seed)
    vol = float(np.sum(4.0 / 3.0 * np.pi * r**3))
    L1 = (vol / phi) ** (1.0 / 3.0)
    # random sequential insertion of 2,000 equal spheres fails at phi = 0.3 (the last one or
    # two find no room in 2,000 rounds); 0.25 is periodic_packing's insertion fraction
    phi0 = min(phi, 0.25)
    L0 = (vol / phi0) ** (1.0 / 3.0)
    x = random_insertion(r, (0.0, 0.0, 0.0), (L0, L0, L0), (True, True, True), seed=seed)
    scale = 2.0 * float(np.mean(r))
    mat = Material(1.0, 0.3, 1.0)
    model = ContactModel(normal=Hertz(), restitution=0.3, friction=friction)
    sim = Simulation(
        Box((0.0, 0.0, 0.0), (L0 / scale,) * 3, (True, True, True)),
        model,
        dt=0.05,
        max_overlap_ratio=0.9,
        background_damping=0.05,
        skin=0.1,
        force_dt=True,
    )
    sim.add_particles(x / scale, r / scale, mat)
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(
            total=stages * steps_per_stage + relax_steps, unit="step", desc="packing", leave=False
        )
    for k in range(1, stages + 1):
        L = L0 * (L1 / L0) ** (k / stages) / scale
        sim.set_box(Box((0.0, 0.0, 0.0), (L,) * 3, (True, True, True)), scale_positions=True)
        sim.run(steps_per_stage)
        if bar:
            bar.update(steps_per_stage)
    sim.background_damping = 0.2
    done = 0
    while done < relax_steps:
        sim.run(500)
        done += 500
        if bar:
            bar.update(500)
        if sim.kinetic_energy() < 1e-10 * sim.state.n:
            break
    if bar:
        bar.close()
    lo = (0.0, 0.0, 0.0)
    return Packing(np.array(sim.state.positions) * scale, r, lo, (L1, L1, L1), (True, True, True))


def box_packing(
    n: int,
    phi: float,
    lengths_xy: tuple[float, float],
    mean_diameter: float,
    std_diameter: float = 0.0,
    seed: int = 0,
    progress: bool = False,
    periodic: tuple[bool, bool, bool] = (False, False, False),
) -> Packing:
    """A relaxed random packing of n spheres in the box [0, Lx] x [0, Ly] x [0, H] with H
    chosen so that phi = V_particles / (Lx Ly H). ``periodic`` axes wrap; the others are rigid
    walls (default: walls on all six sides; periodic in x and y: a bed between a floor and a
    ceiling at H).

    The spheres are inserted at a solid fraction of 0.25 and grown. In a small box the walls
    exclude a layer of centres that is a large part of its volume, so the insertion is
    retried with 10 % smaller spheres while it fails (a deterministic sequence: the packing
    is a function of the arguments)."""
    r = sample_radii(n, mean_diameter, std_diameter, seed)
    vol = float(np.sum(4.0 / 3.0 * np.pi * r**3))
    h = vol / (phi * lengths_xy[0] * lengths_xy[1])
    lower, upper = (0.0, 0.0, 0.0), (lengths_xy[0], lengths_xy[1], h)
    per = tuple(bool(p) for p in periodic)
    phi0 = min(phi, 0.25)
    s = (phi0 / phi) ** (1.0 / 3.0)
    for attempt in range(20):
        try:
            x = random_insertion(r * s, lower, upper, per, seed=seed)
            break
        except InputError:
            if attempt == 19:
                raise InputError(
                    f"box_packing: {n} spheres of mean diameter {mean_diameter:g} m do "
                    f"not fit a {lengths_xy[0]:g} x {lengths_xy[1]:g} m box at phi = "
                    f"{phi:g}; use a wider box, smaller spheres or a lower phi"
                ) from None
            s *= 0.9
    x = grow_packing(x, r * s, lower, upper, per, r, walls=True, seed=seed, progress=progress)
    if any(per):  # the engine wraps periodic axes into [lower, upper)
        lo, hi = np.asarray(lower), np.asarray(upper)
        p = np.asarray(per)
        x[:, p] = lo[p] + np.mod(x[:, p] - lo[p], (hi - lo)[p])
    return Packing(x, r, lower, upper, per)


def cached_arrays(path: str | Path | None, make) -> dict[str, np.ndarray]:
    """The arrays of the ``.npz`` at ``path`` if it exists; otherwise ``make()`` (a dict of
    arrays), written there atomically (``path=None``: never cached)."""
    if path is not None and Path(path).exists():
        with np.load(path) as z:
            return {k: z[k] for k in z.files}
    out = make()
    if path is not None:
        with atomic_path(path, suffix=".npz") as tmp:
            np.savez(tmp, **out)
    return out
