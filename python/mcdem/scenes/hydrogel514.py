"""The hydrogel514 set-up: the measured 514-sphere hydrogel packing of the paper's uniaxial
compression (Brodu et al. 2015; ``shared/data/hydrogel514``, see its README for the
provenance) — the one home of its container, piston, material and published parameters,
and of its loader.

The data file is never copied into the package. :func:`find_data` looks, in this order, at
the explicit path, ``$MCDEM_SHARED/data/hydrogel514/input.data``, and
``shared/data/hydrogel514/input.data`` next to the checkout the package runs from (the
``../shared`` of a development tree) or next to the current directory.

Example:
    >>> from mcdem.scenes import hydrogel514
    >>> hydrogel514.BOX_XY[0] > 0.16
    True
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..io.lammps import read_lammps_data
from ..reference import ReferenceBox, compress_packing

__all__ = ["BOX_XY", "PISTON_START", "PISTON_END", "YOUNGS_MODULUS", "POISSON_RATIO", "DENSITY",
           "MEAN_DIAMETER", "STD_DIAMETER", "PUBLISHED", "find_data", "load", "reference_box",
           "reference_compression", "heights_for_phi"]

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
PUBLISHED = {"piston_start": PISTON_START, "piston_end": PISTON_END, "speed": 0.1004,
             "dt": 1e-5, "restitution": 0.95, "friction": 0.03, "wall_modulus": 50e6,
             "wall_poisson": 0.5, "gravity": 9.81}

_REL = Path("data") / "hydrogel514" / "input.data"


def find_data(path: str | os.PathLike | None = None) -> Path | None:
    """The packing's data file: ``path`` if given, else ``$MCDEM_SHARED``, else a
    ``shared/`` folder beside the checkout or the current directory; ``None`` if absent."""
    if path is not None:
        return Path(path)
    cands = []
    env = os.environ.get("MCDEM_SHARED")
    if env:
        cands.append(Path(env))
    here = Path(__file__).resolve()
    for p in here.parents:  # an editable install: <checkout>/python/mcdem/scenes/...
        if (p / "pyproject.toml").is_file():
            cands.append(p.parent / "shared")
            break
    cwd = Path.cwd()
    cands += [cwd.parent / "shared", cwd / "shared"]
    for c in cands:
        f = c / _REL
        if f.is_file():
            return f
    return None


def load(path: str | os.PathLike | None = None):
    """``(positions (N, 3) [m], radii (N,) [m], densities (N,) [kg/m^3])`` of the measured
    packing. Raises :class:`~mcdem.InputError` naming where it looked when it is absent."""
    f = find_data(path)
    if f is None or not f.is_file():
        where = f if f is not None else "$MCDEM_SHARED, <checkout>/../shared, ./shared, ../shared"
        raise InputError(f"hydrogel514/input.data not found ({where}); pass its path "
                         "(--packing FILE) or set MCDEM_SHARED to the folder holding data/")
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


def reference_compression(n_steps: int = 8, end_height: float = PISTON_END, *,
                          end_phi: float | None = None, path=None,
                          poisson_ratio: float = POISSON_RATIO,
                          youngs_modulus: float = YOUNGS_MODULUS, **kwargs):
    """The nonlocal quasi-static reference (:func:`mcdem.reference.compress_packing`) of the
    measured packing: ``n_steps`` heights evenly spaced from the initial piston height
    (0.1676 m) to ``end_height`` (default 0.1375 m, phi 0.587 -> 0.716) or to the height of
    ``end_phi``. Other keywords (``kernel``, ``on_lost``, ...) go to ``compress_packing``."""
    pos, radii, _ = load(path)
    box = reference_box()
    if end_phi is not None:
        end_height = float(heights_for_phi(radii, end_phi))
    heights = np.linspace(PISTON_START, end_height, n_steps)
    return compress_packing(pos, radii, box, youngs_modulus, poisson_ratio,
                            platen_heights=heights, **kwargs)
