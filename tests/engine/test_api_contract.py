"""The API contract script (examples that must keep working), run as a test writing into
tmp_path; each result it prints is checked for shape and sense."""

from __future__ import annotations

import numpy as np

import mcdem


def test_api_contract(tmp_path):
    mat = mcdem.Material(youngs_modulus=1.0e6, poisson_ratio=0.3, density=1000.0)
    model = mcdem.ContactModel(normal=mcdem.Hertz(), restitution=0.8, friction=0.3)
    box = mcdem.Box(lower=(0.0, 0.0, 0.0), upper=(0.1, 0.1, 0.1), periodic=(False, False, False))
    sim = mcdem.Simulation(box=box, model=model, dt=1.0e-6)
    sim.add_particles(
        positions=np.array([[0.035, 0.05, 0.05], [0.065, 0.05, 0.05]]),
        radii=np.array([0.01, 0.01]),
        material=mat,
        velocities=np.array([[0.5, 0.0, 0.0], [-0.5, 0.0, 0.0]]),
    )
    sim.add_wall(point=(0.0, 0.0, 0.0), normal=(0.0, 0.0, 1.0))  # fixed plane
    sim.add_wall(
        point=(0.0, 0.0, 0.1), normal=(0.0, 0.0, -1.0), velocity=(0.0, 0.0, -0.01)
    )  # platen moving down
    sim.run(20000)
    x = sim.state.positions  # (N, 3) numpy view, no copy
    v = sim.state.velocities  # (N, 3)
    obs = sim.observables()  # dict: "stress" (3x3, Pa), "coordination", "kinetic_energy", ...
    fw = (
        sim.wall_forces()
    )  # (n_walls, 3) [N], force of the particles on each wall, in order of creation
    sim.save(tmp_path / "state.h5")
    sim2 = mcdem.Simulation.load(tmp_path / "state.h5")
    print(x, v, obs["stress"], obs["coordination"], fw, sim2.state.positions)

    assert x.shape == (2, 3) and v.shape == (2, 3) and not x.flags.owndata
    assert np.asarray(obs["stress"]).shape == (3, 3)
    assert obs["coordination"] >= 0 and obs["kinetic_energy"] >= 0
    assert fw.shape == (2, 3)
    assert np.array_equal(sim2.state.positions, x)
    # 20000 steps of 1 us: the spheres (gap 0.01 m, closing at 1 m/s) collided and rebounded
    assert v[0, 0] < 0 < v[1, 0]
    # the platen moved down at 0.01 m/s for 20000 us
    assert abs(sim.wall_point(1)[2] - (0.1 - 0.01 * sim.time)) < 1e-12
    assert sim.time == np.float64(20000 * 1e-6) or abs(sim.time - 0.02) < 1e-12
