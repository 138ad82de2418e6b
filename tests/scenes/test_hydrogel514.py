"""The measured 514-particle hydrogel packing (the dataset hydrogel514) under the
published set-up: gravity with the buoyancy-reduced density, walls E = 50 MPa, e = 0.95,
mu = 0.03, dt = 1e-5 s, piston moving down at 0.1004 m/s."""

from __future__ import annotations

import numpy as np
import pytest

import mcdem
from mcdem.io import read_lammps_data
from mcdem.scenes.compression import compression_scene
from mcdem.scenes.hydrogel514 import BOX_XY, PUBLISHED


@pytest.fixture(scope="module")
def scene(request):
    from tests.conftest import require_dataset

    d = read_lammps_data(require_dataset("hydrogel514"))
    mat = mcdem.Material(23.3e3, 0.5, 1000.0)
    wall = mcdem.Material(PUBLISHED["wall_modulus"], PUBLISHED["wall_poisson"], 1000.0)
    model = mcdem.ContactModel(
        normal=mcdem.Hertz(), restitution=PUBLISHED["restitution"], friction=PUBLISHED["friction"]
    )
    sc = compression_scene(
        d.positions,
        d.radii,
        BOX_XY,
        PUBLISHED["piston_start"],
        mat,
        model,
        PUBLISHED["dt"],
        densities=d.densities,
        gravity=(0, 0, -PUBLISHED["gravity"]),
        wall_material=wall,
    )
    return sc, d


def test_reads_the_published_packing(scene):
    sc, d = scene
    assert d.n == 514
    assert 2 * d.radii.mean() == pytest.approx(21.49e-3, abs=0.01e-3)
    assert sc.phi == pytest.approx(0.587, abs=0.002)


def test_weight_balance_at_rest_and_piston_force_grows(scene):
    sc, d = scene
    sim = sc.sim
    weight = float(np.sum(d.masses)) * PUBLISHED["gravity"]
    # settle with the piston at rest: the time-averaged total vertical wall force equals the
    # particles' weight, once the momentum change over the window is accounted for
    # (momentum balance of the whole packing: sum F_wall->particles - W = dP_z/dt)
    sim.run(2000)
    masses = np.array(sim.state.masses)
    p0 = float(masses @ sim.state.velocities[:, 2])
    t0 = sim.time
    fz = []
    for _ in range(2000):
        sim.run(1)
        fz.append(float(np.sum(sim.wall_forces()[:, 2])))  # particles push down on walls: -W
    dpdt = (float(masses @ sim.state.velocities[:, 2]) - p0) / (sim.time - t0)
    assert np.isfinite(fz).all()
    assert -np.mean(fz) - dpdt == pytest.approx(weight, rel=2e-3)
    # stroke: the piston force is finite and grows
    sim.set_wall_velocity(sc.piston, (0, 0, -PUBLISHED["speed"]))
    forces = []
    for _ in range(6):
        sim.run(1000)
        forces.append(float(sim.wall_forces()[sc.piston][2]))
    forces = np.array(forces)
    assert np.isfinite(forces).all()
    assert forces[-1] > forces[0] > 0
    assert np.all(np.diff(forces) > -0.05 * forces.max())  # grows with the stroke (up to noise)
    # at the end the bottom carries weight + piston load (minus wall friction)
    sim.set_wall_velocity(sc.piston, (0, 0, 0))
    assert sc.phi > 0.6
