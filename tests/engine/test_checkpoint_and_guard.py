"""HDF5 save/load round trip of model, materials and walls; the overlap guard; a failing run
with checkpointing leaves its last good checkpoint loadable."""

from __future__ import annotations

import numpy as np
import pytest

import mcdem

MAT = mcdem.Material(youngs_modulus=1.0e6, poisson_ratio=0.3, density=1000.0)
MAT2 = mcdem.Material(youngs_modulus=4.0e6, poisson_ratio=0.45, density=1500.0)


def test_save_load_round_trip(tmp_path):
    model = mcdem.ContactModel(
        normal=mcdem.Hooke(2.0e3, 0.3),
        restitution=0.7,
        friction=0.25,
        multicontact=mcdem.MultiContact(gamma=1.125, mode="implicit", mpr=0.1, side="combined"),
        tangential_damping=0.5,
    )
    box = mcdem.Box(lower=(0, 0, 0), upper=(0.1, 0.1, 0.2), periodic=(True, True, False))
    sim = mcdem.Simulation(
        box, model, dt=1e-5, gravity=(0, 0, -9.81), skin=1e-3, max_overlap_ratio=0.3
    )
    sim.add_wall(point=(0, 0, 0), normal=(0, 0, 1))
    sim.add_wall(point=(0, 0, 0.1), normal=(0, 0, -2), velocity=(0, 0, -0.01), material=MAT2)
    sim.add_particles([[0.05, 0.05, 0.02], [0.03, 0.05, 0.05]], [0.01, 0.012], MAT)
    sim.add_particles([[0.07, 0.05, 0.05]], [0.008], MAT2, velocities=[[0.1, 0, 0]])
    sim.run(10)
    path = tmp_path / "rt.h5"
    sim.save(path)
    back = mcdem.Simulation.load(path)
    assert back.model == model and back.box == box
    assert (
        back._materials == sim._materials == [MAT2, MAT]
    )  # creation order (the wall's came first)
    assert back.n_walls == 2
    for k in range(2):
        assert np.array_equal(back.wall_point(k), sim.wall_point(k))
        assert np.array_equal(back._core.wall_normal(k), sim._core.wall_normal(k))
        assert np.array_equal(back._core.wall_velocity(k), sim._core.wall_velocity(k))
        assert back._core.wall_material(k) == sim._core.wall_material(k)
    assert np.allclose(back._core.wall_normal(1), (0, 0, -1))
    assert back.dt == sim.dt and back.step == 10 and back.time == sim.time and back.skin == sim.skin
    assert np.array_equal(back.gravity, sim.gravity)
    assert back._core.max_overlap_ratio == 0.3
    for k, a in sim.state.snapshot().items():
        assert np.array_equal(a, getattr(back.state, k)), k
    assert np.array_equal(back._core.material_index, [1, 1, 0])


def test_load_rejects_foreign_file(tmp_path):
    import h5py

    p = tmp_path / "x.h5"
    with h5py.File(p, "w") as f:
        f.attrs["format"] = "something-else"
    with pytest.raises(mcdem.InputError, match="not a mcdem checkpoint"):
        mcdem.Simulation.load(p)


def crash_scene(guard=0.05):
    """Two spheres colliding head-on fast enough to overlap past the guard at some step."""
    sim = mcdem.Simulation(
        mcdem.Box(lower=(-1, -1, -1), upper=(1, 1, 1)),
        mcdem.ContactModel(restitution=0.9),
        dt=2e-6,
        max_overlap_ratio=guard,
    )
    sim.add_particles(
        [[-0.0105, 0, 0], [0.0105, 0, 0]], [0.01, 0.01], MAT, velocities=[[3.0, 0, 0], [-3.0, 0, 0]]
    )
    return sim


def test_overlap_guard_raises_simulation_error():
    sim = crash_scene()
    with pytest.raises(mcdem.SimulationError) as info:
        sim.run(5000)
    err = info.value
    assert isinstance(err, RuntimeError)
    assert err.kind == "overlap"
    assert tuple(err.particles) == (0, 1)
    assert err.step == sim.step and 0 < err.step < 5000
    assert "particle 0" in str(err) and "particle 1" in str(err) and f"step {err.step}" in str(err)
    # the reported overlap really is past the guard at that step
    d = np.linalg.norm(np.diff(sim.state.positions, axis=0))
    assert (0.02 - d) / 0.01 > 0.05


@pytest.mark.parametrize("n_walls", [1, 2])
def test_overlap_guard_names_the_wall_by_its_own_index(n_walls):
    """A particle driven into a wall: the error names the particle alone and the wall in
    ``wall`` (wall 0 included: it is not confused with "no second particle")."""
    sim = mcdem.Simulation(
        mcdem.Box(lower=(-1, -1, -1), upper=(1, 1, 1)),
        mcdem.ContactModel(restitution=0.9),
        dt=2e-6,
        max_overlap_ratio=0.05,
    )
    if n_walls == 2:  # wall 0 far away, the struck wall is wall 1
        sim.add_wall(point=(0, 0, 0.9), normal=(0, 0, -1))
    sim.add_wall(point=(0, 0, -0.5), normal=(0, 0, 1))
    sim.add_particles(
        [[0.3, 0, 0], [0, 0, -0.4895]], [0.01, 0.01], MAT, velocities=[[0, 0, 0], [0, 0, -6.0]]
    )
    with pytest.raises(mcdem.SimulationError) as info:
        sim.run(5000)
    err = info.value
    assert err.kind == "overlap"
    assert err.particles == (1,)
    assert err.wall == n_walls - 1
    assert f"wall {n_walls - 1}" in str(err)


def test_pair_failure_has_no_wall():
    with pytest.raises(mcdem.SimulationError) as info:
        crash_scene().run(5000)
    assert info.value.wall is None


def test_failed_run_leaves_last_good_checkpoint(tmp_path):
    path = tmp_path / "ck.h5"
    sim = crash_scene()
    with pytest.raises(mcdem.SimulationError) as info:
        sim.run(5000, checkpoint=path, checkpoint_every=50)
    fail_step = info.value.step
    assert path.exists()
    assert not list(tmp_path.glob("*.tmp"))  # no half-written temporaries left behind
    back = mcdem.Simulation.load(path)
    assert back.step == 50 * ((fail_step - 1) // 50) and back.step > 0
    # the checkpoint is a good state: the guard holds there ...
    d = np.linalg.norm(np.diff(back.state.positions, axis=0))
    assert (0.02 - d) / 0.01 <= 0.05
    # ... and continuing from it reproduces the failure at the same step
    with pytest.raises(mcdem.SimulationError) as again:
        back.run(5000)
    assert again.value.step == fail_step
