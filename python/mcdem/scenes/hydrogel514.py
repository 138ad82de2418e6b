"""The hydrogel514 set-up: the measured 514-sphere hydrogel packing of the paper's uniaxial
compression (Brodu, Dijksman & Behringer, Phys. Rev. E 91, 032201, 2015) — the one home of its
container, piston, material and published parameters, and of its loader.

The data file is not shipped with the package: it is the dataset ``hydrogel514`` of
:mod:`mcdem.io.datasets`, downloaded by URL and checked by SHA-256 on first use (or beforehand
with ``mcdem data fetch hydrogel514``) into the user's cache (``$MCDEM_DATA_DIR``).
:func:`find_data` only looks for a local copy; :func:`load` fetches it when there is none.

Example:
    >>> from mcdem.scenes import hydrogel514
    >>> hydrogel514.BOX_XY[0] > 0.16
    True
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..engine import Material
from ..errors import InputError
from ..io import datasets
from ..io.lammps import read_lammps_data
from ..reference import ReferenceBox, compress_packing
from .compression import CompressionSetup

__all__ = [
    "BOX_XY",
    "PISTON_START",
    "PISTON_END",
    "YOUNGS_MODULUS",
    "POISSON_RATIO",
    "DENSITY",
    "MEAN_DIAMETER",
    "STD_DIAMETER",
    "PUBLISHED",
    "published_setup",
    "find_data",
    "data_path",
    "load",
    "reference_box",
    "reference_compression",
    "heights_for_phi",
]

#: container cross-section L_x, L_y [m]
BOX_XY = (0.165190844117647, 0.165833589215686)
#: initial and final piston heights of the experiment [m] (phi 0.587 -> 0.716)
PISTON_START = 0.1676430125
PISTON_END = 0.1375165625
#: hydrogel particles: E [Pa], nu, density [kg/m^3]
YOUNGS_MODULUS = 23.3e3
POISSON_RATIO = 0.5
DENSITY = 1000.0
#: size distribution of the generated stand-ins (``mcdem compress`` without ``--packing``):
#: diameters ~ N(21.5 mm, 1.2 mm)
MEAN_DIAMETER = 0.0215
STD_DIAMETER = 0.0012
#: the experiment's published DEM parameters (``mcdem compress --published-setup``)
PUBLISHED = {
    "piston_start": PISTON_START,
    "piston_end": PISTON_END,
    "speed": 0.1004,
    "dt": 1e-5,
    "restitution": 0.95,
    "friction": 0.03,
    "wall_modulus": 50e6,
    "wall_poisson": 0.5,
    "gravity": 9.81,
}


def published_setup() -> CompressionSetup:
    """The hydrogel experiment's published compression set-up (:data:`PUBLISHED`): dt, the
    piston speed and end height, gravity, the walls' material (E = 50 MPa), restitution and
    friction. The particles keep their own (buoyancy-reduced) densities from the data file."""
    return CompressionSetup(
        dt=PUBLISHED["dt"],
        speed=PUBLISHED["speed"],
        gravity=(0.0, 0.0, -PUBLISHED["gravity"]),
        wall_material=Material(PUBLISHED["wall_modulus"], PUBLISHED["wall_poisson"], 1000.0),
        end_height=PUBLISHED["piston_end"],
        restitution=PUBLISHED["restitution"],
        friction=PUBLISHED["friction"],
    )


def find_data(path: str | os.PathLike | None = None) -> Path | None:
    """The packing's data file: ``path`` if given, else a verified local copy (the data cache
    or a ``shared/`` folder beside the checkout, :func:`mcdem.io.datasets.locate`); ``None``
    when there is none. Never downloads."""
    if path is not None:
        return Path(path)
    return datasets.locate("hydrogel514")


def data_path(path: str | os.PathLike | None = None, *, progress: bool = True) -> Path:
    """The packing's data file: ``path`` if given, else the dataset ``hydrogel514``, downloaded
    into the cache on first use (:func:`mcdem.io.datasets.fetch`; raises
    :class:`~mcdem.io.datasets.DataUnavailableError` saying how to get it when offline)."""
    if path is not None:
        return Path(path)
    return datasets.fetch("hydrogel514", progress=progress)


def load(path: str | os.PathLike | None = None):
    """``(positions (N, 3) [m], radii (N,) [m], densities (N,) [kg/m^3])`` of the measured
    packing (:func:`data_path`: ``path``, else the dataset, fetched on first use). Raises
    :class:`~mcdem.InputError` when ``path`` is not a readable data file."""
    f = data_path(path)
    try:
        d = read_lammps_data(f)
    except (ValueError, OSError) as exc:
        raise InputError(f"{f}: {exc}") from None
    return d.positions.copy(), d.radii.copy(), d.densities.copy()


def reference_box(height: float = PISTON_START):
    """The walled container with the piston at ``height`` [m], as a
    :class:`mcdem.reference.ReferenceBox`."""
    return ReferenceBox([0.0, 0.0, 0.0], [BOX_XY[0], BOX_XY[1], height])


def heights_for_phi(radii, phi) -> np.ndarray:
    """Piston heights above the bottom wall giving the solid fractions ``phi``."""
    vol = (4.0 / 3.0) * np.pi * np.sum(np.asarray(radii) ** 3)
    return vol / (BOX_XY[0] * BOX_XY[1] * np.asarray(phi, dtype=float))


def reference_compression(
    n_steps: int = 8,
    end_height: float = PISTON_END,
    *,
    end_phi: float | None = None,
    path=None,
    poisson_ratio: float = POISSON_RATIO,
    youngs_modulus: float = YOUNGS_MODULUS,
    **kwargs,
):
    """The nonlocal quasi-static reference (:func:`mcdem.reference.compress_packing`) of the
    measured packing: ``n_steps`` heights evenly spaced from the initial piston height
    (0.1676 m) to ``end_height`` (default 0.1375 m, phi 0.587 -> 0.716) or to the height of
    ``end_phi``. Other keywords (``kernel``, ``on_lost``, ...) go to ``compress_packing``."""
    pos, radii, _ = load(path)
    box = reference_box()
    if end_phi is not None:
        end_height = float(heights_for_phi(radii, end_phi))
    heights = np.linspace(PISTON_START, end_height, n_steps)
    return compress_packing(
        pos, radii, box, youngs_modulus, poisson_ratio, platen_heights=heights, **kwargs
    )
