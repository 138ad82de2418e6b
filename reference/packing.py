"""Boxes and packings for the nonlocal quasi-static reference solver.

* :class:`Box`: an axis-aligned box whose sides are either periodic or rigid, frictionless
  walls (planes at ``lower[a]`` and ``upper[a]``).
* :func:`hydrogel514_box` / :func:`load_hydrogel514`: the compression box and the measured
  514-sphere packing of Brodu et al. (read from ``shared/data/hydrogel514``; never copied).
* :func:`jittered_fcc_packing`: a quick, reproducible, polydisperse, randomly perturbed fcc
  packing of any size (used for scaling measurements and lattice tests).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = [
    "Box",
    "HYDROGEL514_X",
    "HYDROGEL514_Y",
    "HYDROGEL514_Z0",
    "HYDROGEL514_Z1",
    "find_hydrogel514",
    "hydrogel514_box",
    "load_hydrogel514",
    "jittered_fcc_packing",
    "volume_fraction",
]

# Container of the hydrogel compression experiment (shared/data/hydrogel514/README.md).
HYDROGEL514_X = 0.165190844117647
HYDROGEL514_Y = 0.165833589215686
HYDROGEL514_Z0 = 0.1676430125  # initial piston height [m]
HYDROGEL514_Z1 = 0.1375165625  # final piston height [m]


@dataclass(frozen=True)
class Box:
    """Axis-aligned box. Non-periodic axes are bounded by two rigid frictionless walls.

    Attributes:
        lower, upper: (3,) corner coordinates [m] (wall planes on non-periodic axes).
        periodic: three booleans.
    """

    lower: np.ndarray
    upper: np.ndarray
    periodic: tuple = field(default=(False, False, False))

    def __post_init__(self):
        lo = np.asarray(self.lower, dtype=float).reshape(3).copy()
        hi = np.asarray(self.upper, dtype=float).reshape(3).copy()
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            raise ValueError(f"Box: non-finite bounds {lo} {hi}")
        bad = np.flatnonzero(~(hi > lo))
        if bad.size:
            a = "xyz"[bad[0]]
            raise ValueError(f"Box: upper {a} = {hi[bad[0]]} must exceed lower {a} = {lo[bad[0]]}")
        lo.setflags(write=False)
        hi.setflags(write=False)
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)
        object.__setattr__(self, "periodic", tuple(bool(p) for p in self.periodic))
        if len(self.periodic) != 3:
            raise ValueError("Box: periodic must have three entries")

    @property
    def lengths(self) -> np.ndarray:
        return self.upper - self.lower

    @property
    def volume(self) -> float:
        return float(np.prod(self.lengths))

    def with_bounds(self, lower=None, upper=None) -> "Box":
        return Box(self.lower if lower is None else lower,
                   self.upper if upper is None else upper, self.periodic)

    def with_top(self, z: float) -> "Box":
        """The same box with the upper z wall (the piston) at height ``z``."""
        hi = self.upper.copy()
        hi[2] = z
        return self.with_bounds(upper=hi)

    def interpolate(self, other: "Box", t: float) -> "Box":
        if other.periodic != self.periodic:
            raise ValueError("Box.interpolate: boxes differ in periodicity")
        return Box(self.lower + t * (other.lower - self.lower),
                   self.upper + t * (other.upper - self.upper), self.periodic)

    def affine_map(self, positions: np.ndarray, other: "Box") -> np.ndarray:
        """Map positions affinely from this box onto ``other`` (load-step predictor)."""
        s = other.lengths / self.lengths
        return other.lower + (np.asarray(positions) - self.lower) * s


def volume_fraction(radii: np.ndarray, box: Box) -> float:
    """Total particle volume over box volume (for the compression box: L_x L_y h)."""
    return float((4.0 / 3.0) * np.pi * np.sum(np.asarray(radii) ** 3) / box.volume)


def hydrogel514_box(height: float = HYDROGEL514_Z0) -> Box:
    """The walled compression container with the piston at ``height`` [m]."""
    return Box([0.0, 0.0, 0.0], [HYDROGEL514_X, HYDROGEL514_Y, height])


def find_hydrogel514(path: str | os.PathLike | None = None) -> Path | None:
    """Locate ``hydrogel514/input.data``: ``path`` if given, else ``$MCDEM_SHARED``,
    ``/work/shared``, then ``../shared`` next to the repository. ``None`` if absent."""
    if path is not None:
        return Path(path)
    cands = []
    env = os.environ.get("MCDEM_SHARED")
    if env:
        cands.append(Path(env))
    repo = Path(__file__).resolve().parents[1]
    cands += [repo.parent / "shared", Path("/work/shared")]
    for c in cands:
        f = c / "data" / "hydrogel514" / "input.data"
        if f.is_file():
            return f
    return None


def load_hydrogel514(path: str | os.PathLike | None = None):
    """Read the 514-sphere packing. Returns ``(positions, radii, box)`` (piston at its
    initial height). Raises ``FileNotFoundError`` when the shared data are not present."""
    from ..io import read_lammps_data

    f = find_hydrogel514(path)
    if f is None or not Path(f).is_file():
        raise FileNotFoundError(
            "hydrogel514/input.data not found (looked in $MCDEM_SHARED, ../shared, "
            "/work/shared); pass the path explicitly"
        )
    d = read_lammps_data(f)
    return d.positions.copy(), d.radii.copy(), hydrogel514_box()


def jittered_fcc_packing(cells=(4, 4, 4), radius: float = 0.01, *, polydispersity: float = 0.03,
                         jitter: float = 0.02, overlap: float = 0.01, seed: int = 0,
                         periodic: bool = False):
    """A reproducible fcc packing with random radii and random displacements.

    Spheres of mean radius ``radius`` on an fcc lattice with nearest-neighbour distance
    ``2 radius (1 - overlap)``; radii uniform within ``+- polydispersity`` (relative),
    positions displaced uniformly within ``+- jitter radius``. With walls
    (``periodic=False``) the box is tight (walls touch the outer spheres with the same
    nominal overlap), with ``periodic=True`` it is the lattice period.

    Returns:
        ``(positions (N,3), radii (N,), Box)`` with ``N = 4 * prod(cells)``.
    """
    rng = np.random.default_rng(seed)
    cells = np.asarray(cells, dtype=int)
    a = 2.0 * np.sqrt(2.0) * radius * (1.0 - overlap)  # cubic lattice constant
    basis = np.array([[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]]) * a
    grid = np.stack(np.meshgrid(*[np.arange(c) for c in cells], indexing="ij"), -1).reshape(-1, 3)
    pos = (grid[:, None, :] * a + basis[None]).reshape(-1, 3)
    n = pos.shape[0]
    radii = radius * (1.0 + polydispersity * rng.uniform(-1.0, 1.0, n))
    pos = pos + jitter * radius * rng.uniform(-1.0, 1.0, (n, 3))
    if periodic:
        box = Box([0.0, 0.0, 0.0], cells * a, (True, True, True))
    else:
        off = radius * (1.0 - overlap)
        pos = pos + off
        upper = (cells - 1) * a + 0.5 * a + 2.0 * off
        box = Box([0.0, 0.0, 0.0], upper)
    return pos, radii, box
