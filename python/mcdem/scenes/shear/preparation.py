"""The start of a shear run: the periodic packing (generated once per (n, phi, std, seed,
preparation) and cached) and the Lees–Edwards simulation on the linear velocity profile.

Preparation protocols (``ShearParams.preparation``):

* ``"grow"`` (the study's protocol): :func:`mcdem.scenes.packing.periodic_packing` — random
  insertion at phi = 0.25, frictionless radius growth to phi in a dissipative run, relaxation;
* ``"compress"`` (the second protocol, for the preparation spread at dense phi):
  :func:`mcdem.scenes.packing.compressed_packing` — insertion of the final spheres at
  phi = 0.25, affine compression of the box with the run's friction, relaxation.

Above phi ~ 0.8 the sheared steady state remembers the preparation for several strain units
(docs/results_shear.rst, Preparation), so a study fixes one and measures the spread of the other.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ...engine import Box, Simulation
from ..packing import cached_arrays, compressed_packing, periodic_packing
from .params import ShearParams, make_model, material_for, shear_timestep

__all__ = ["packing_path", "load_packing", "build_simulation"]


def packing_path(directory: Path, params: ShearParams) -> Path:
    tag = "" if params.preparation == "grow" else f"_compress_mu{params.friction:g}"
    return Path(directory) / (
        f"packing_n{params.n}_phi{params.phi:.4f}_sd{params.std_diameter:g}"
        f"_seed{params.seed}{tag}.npz"
    )


def load_packing(params: ShearParams, directory: Path | None = None, progress: bool = False):
    """(positions, radii, L) of the packing of ``params`` (d = 1; its preparation protocol,
    module docstring), cached as .npz in ``directory``."""

    def make():
        kw = dict(
            diameter=1.0,
            std_diameter=float(params.std_diameter),
            seed=int(params.seed),
            progress=progress,
        )
        if params.preparation == "grow":
            pk = periodic_packing(int(params.n), float(params.phi), **kw)
        else:
            pk = compressed_packing(
                int(params.n), float(params.phi), friction=params.friction, **kw
            )
        return {
            "positions": np.asarray(pk.positions),
            "radii": np.asarray(pk.radii),
            "length": np.asarray(float(pk.upper[0] - pk.lower[0])),
        }

    z = cached_arrays(packing_path(directory, params) if directory is not None else None, make)
    return z["positions"], z["radii"], float(z["length"])


def build_simulation(params: ShearParams, positions, radii, length: float):
    """A Lees–Edwards :class:`mcdem.Simulation` on the linear velocity profile."""
    g = params.shear_rate_star  # reduced units: gamma_dot = gamma_dot*
    box = Box(lower=(0.0, 0.0, 0.0), upper=(length,) * 3, periodic=(True, True, True), shear_rate=g)
    sim = Simulation(
        box,
        make_model(params),
        dt=shear_timestep(params),
        # a contact that starts where the deformed surfaces meet must be in the list before:
        # the skin covers the corrections of both sides (w_i + w_j up to ~0.15 d at phi 0.9)
        skin=0.1 if params.mc_onset == "geometric" else 0.25,
        max_overlap_ratio=0.9,
        force_dt=True,
    )
    sim.add_particles(positions, radii, material_for(params))
    sim.state.velocities[:, 0] += g * (np.asarray(sim.state.positions)[:, 1] - box.lower[1])
    return sim
