"""A sheared dense bed with a trajectory for OVITO (or ParaView).

What it shows: a Lees–Edwards box of frictional soft spheres sheared at a constant rate from
the linear velocity profile, a LAMMPS dump written every 200 steps through the run hook
(``Simulation.run(every=..., callback=TrajectoryWriter(...))``) and a ParaView collection with
the contact network. Open ``sheared_bed.lammpstrj`` in OVITO (it reads the id, type, radius,
position, velocity, spin and force columns as they are, and the Lees–Edwards cell as the
triclinic cell it is: ``xy`` = the current image offset, so neighbours across the y faces
are paired as in the engine) or ``sheared_bed.pvd`` in ParaView. The first frame is the
initial state.

    python examples/sheared_bed_for_ovito.py
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

import mcdem
from mcdem.io import TrajectoryWriter
from mcdem.scenes.packing import periodic_packing


def main(quick: bool = False, out: Path = Path(".")) -> dict:
    n, phi, rate = (300, 0.64, 0.02) if quick else (2000, 0.68, 1e-2)
    pk = periodic_packing(n, phi, diameter=1.0, seed=2)  # reduced units: d = 1
    box = mcdem.Box(pk.lower, pk.upper, (True, True, True), shear_rate=rate)
    model = mcdem.ContactModel(restitution=0.7, friction=0.3)
    mat = mcdem.Material(youngs_modulus=1.0, poisson_ratio=0.3, density=1.0)
    sim = mcdem.Simulation(box, model, dt=0.05, force_dt=True, skin=0.1)
    sim.add_particles(pk.positions, pk.radii, mat)
    sim.state.velocities[:, 0] += rate * np.asarray(sim.state.positions)[:, 1]
    steps = 1000 if quick else 10000
    out = Path(out)
    with (
        TrajectoryWriter(out / "sheared_bed.lammpstrj") as dump,
        TrajectoryWriter(out / "sheared_bed.pvd", contacts=True) as pvd,
    ):
        sim.run(steps, every=200, callback=[dump, pvd], progress=not quick)
    o = sim.observables()
    strain = rate * sim.time
    print(
        f"strain {strain:.2f}: p* = {o['pressure']:.3g}, tau* = {-o['stress'][0, 1]:.3g}, "
        f"Z = {o['coordination']:.2f}; {dump.frames} frames in {dump.path}"
    )
    return {"frames": dump.frames, "pressure": o["pressure"], "strain": strain}


if __name__ == "__main__":
    main(quick="--quick" in sys.argv)
