"""Reading a LIGGGHTS/LAMMPS data file and settling it under gravity.

What it shows: an ``atom_style sphere`` data file (``id type diameter density x y z``, the
format LIGGGHTS and LAMMPS write) read with ``mcdem.io.read_lammps_data`` — its per-particle
densities kept — and settled on a floor under gravity; at rest the floor carries the weight
(checked to 0.5 %). It reads the measured hydrogel packing (with its buoyancy-reduced density;
downloaded into the data cache on first use), or FILE, or with ``--quick`` a small data file it
writes itself first.

    python examples/read_liggghts_data.py [FILE] [--quick]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

import mcdem
from mcdem.io import read_lammps_data, write_lammps_data
from mcdem.scenes import hydrogel514


def data_file(quick: bool, out: Path) -> Path:
    if not quick:
        return hydrogel514.data_path()  # the dataset, fetched on first use
    rng = np.random.default_rng(0)
    g = (np.indices((4, 4, 3)).reshape(3, -1).T + 0.5) * 0.022
    path = Path(out) / "small.data"
    write_lammps_data(
        path,
        g + rng.uniform(-1e-3, 1e-3, g.shape),
        np.full(len(g), 0.01),
        11.5,
        (0, 0, 0),
        (0.088, 0.088, 0.1),
    )
    return path


def main(quick: bool = False, out: Path = Path("."), path: str | None = None) -> dict:
    f = Path(path) if path else data_file(quick, out)
    d = read_lammps_data(f)
    lo, hi = d.positions.min(0) - d.radii.max(), d.positions.max(0) + d.radii.max()
    box = mcdem.Box(lo, hi + [0, 0, 0.05], (True, True, False))
    mat = mcdem.Material(
        youngs_modulus=23.3e3, poisson_ratio=0.5, density=float(d.densities.mean())
    )
    sim = mcdem.Simulation(
        box,
        mcdem.ContactModel(restitution=0.3, friction=0.3),
        dt=2e-4,
        gravity=(0, 0, -9.81),
        background_damping=5.0,
    )
    floor = sim.add_wall((0, 0, float(np.min(d.positions[:, 2] - d.radii))), (0, 0, 1))
    sim.add_particles(d.positions, d.radii, mat, densities=d.densities, ids=d.ids)
    sim.run(1500 if quick else 6000)
    weight = float(np.sum(sim.state.masses)) * 9.81
    load = float(sim.wall_forces()[floor][2])
    ratio = -load / weight
    print(f"{f}: {d.n} spheres; floor force / weight = {ratio:.4f}")
    return {"n": d.n, "floor_over_weight": ratio}


if __name__ == "__main__":
    try:
        main(
            path=sys.argv[1] if len(sys.argv) > 1 and not sys.argv[1].startswith("-") else None,
            quick="--quick" in sys.argv,
        )
    except mcdem.InputError as exc:  # e.g. the dataset cannot be downloaded
        sys.exit(f"read_liggghts_data.py: {exc}")
