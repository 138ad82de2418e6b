"""Boxes and test packings of the nonlocal quasi-static reference solver.

* :class:`ReferenceBox`: an axis-aligned box whose sides are either periodic or rigid,
  frictionless walls (planes at ``lower[a]`` and ``upper[a]``).
* :func:`volume_fraction`: total particle volume over the box volume.
* :func:`jittered_fcc_packing`: a quick, reproducible, polydisperse, randomly perturbed fcc
  packing of any size (used for scaling measurements and lattice tests).

(Named set-ups such as the measured hydrogel514 packing are scenes: :mod:`mcdem.scenes`.)
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["ReferenceBox", "volume_fraction", "jittered_fcc_packing"]


@dataclass(frozen=True)
class ReferenceBox:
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
            raise ValueError(f"ReferenceBox: non-finite bounds {lo} {hi}")
        bad = np.flatnonzero(~(hi > lo))
        if bad.size:
            a = "xyz"[bad[0]]
            raise ValueError(
                f"ReferenceBox: upper {a} = {hi[bad[0]]} must exceed lower {a} = {lo[bad[0]]}"
            )
        lo.setflags(write=False)
        hi.setflags(write=False)
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)
        object.__setattr__(self, "periodic", tuple(bool(p) for p in self.periodic))
        if len(self.periodic) != 3:
            raise ValueError("ReferenceBox: periodic must have three entries")

    @property
    def lengths(self) -> np.ndarray:
        return self.upper - self.lower

    @property
    def volume(self) -> float:
        return float(np.prod(self.lengths))

    def with_bounds(self, lower=None, upper=None) -> ReferenceBox:
        return ReferenceBox(
            self.lower if lower is None else lower,
            self.upper if upper is None else upper,
            self.periodic,
        )

    def with_top(self, z: float) -> ReferenceBox:
        """The same box with the upper z wall (the piston) at height ``z``."""
        hi = self.upper.copy()
        hi[2] = z
        return self.with_bounds(upper=hi)

    def interpolate(self, other: ReferenceBox, t: float) -> ReferenceBox:
        if other.periodic != self.periodic:
            raise ValueError("ReferenceBox.interpolate: boxes differ in periodicity")
        return ReferenceBox(
            self.lower + t * (other.lower - self.lower),
            self.upper + t * (other.upper - self.upper),
            self.periodic,
        )

    def affine_map(self, positions: np.ndarray, other: ReferenceBox) -> np.ndarray:
        """Map positions affinely from this box onto ``other`` (load-step predictor)."""
        s = other.lengths / self.lengths
        return other.lower + (np.asarray(positions) - self.lower) * s


def volume_fraction(radii: np.ndarray, box: ReferenceBox) -> float:
    """Total particle volume over box volume (for the compression box: L_x L_y h)."""
    return float((4.0 / 3.0) * np.pi * np.sum(np.asarray(radii) ** 3) / box.volume)


def jittered_fcc_packing(
    cells=(4, 4, 4),
    radius: float = 0.01,
    *,
    polydispersity: float = 0.03,
    jitter: float = 0.02,
    overlap: float = 0.01,
    seed: int = 0,
    periodic: bool = False,
):
    """A reproducible fcc packing with random radii and random displacements.

    Spheres of mean radius ``radius`` on an fcc lattice with nearest-neighbour distance
    ``2 radius (1 - overlap)``; radii uniform within ``+- polydispersity`` (relative),
    positions displaced uniformly within ``+- jitter radius``. With walls
    (``periodic=False``) the box is tight (walls touch the outer spheres with the same
    nominal overlap), with ``periodic=True`` it is the lattice period.

    Returns:
        ``(positions (N,3), radii (N,), ReferenceBox)`` with ``N = 4 * prod(cells)``.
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
        box = ReferenceBox([0.0, 0.0, 0.0], cells * a, (True, True, True))
    else:
        off = radius * (1.0 - overlap)
        pos = pos + off
        upper = (cells - 1) * a + 0.5 * a + 2.0 * off
        box = ReferenceBox([0.0, 0.0, 0.0], upper)
    return pos, radii, box
