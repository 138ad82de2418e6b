"""Particles that leave the box through a face of an open (non-periodic) axis: the run stops
with ``SimulationError(kind="lost")`` naming them at the step they left (the default, like
LAMMPS' "Lost atoms"), or, with ``Simulation(lost="remove")``, they are removed at that step
and the others go on with their state and contact history. A particle is outside when its
centre lies farther than its radius past a face; periodic axes never lose one."""

from __future__ import annotations

import math

import numpy as np
import pytest

import mcdem

MAT = mcdem.Material(youngs_modulus=1.0e6, poisson_ratio=0.3, density=1000.0)
R, DT, V = 0.005, 1e-5, 5.0


def two_spheres(lost="error", periodic=(False, False, False)):
    """The issue's case: two spheres in a 0.1 m box with no walls; particle 0 at rest, 1 moving
    away from it along +x at 5 m/s (they never touch)."""
    box = mcdem.Box((0, 0, 0), (0.1, 0.1, 0.1), periodic)
    sim = mcdem.Simulation(box, mcdem.ContactModel(restitution=0.5), DT, lost=lost)
    sim.add_particles(
        [[0.02, 0.05, 0.05], [0.08, 0.05, 0.05]],
        [R, R],
        MAT,
        velocities=[[0, 0, 0], [V, 0, 0]],
        ids=[10, 11],
    )
    return sim


def lost_step():
    """The first step at which particle 1's centre is past x = 0.1 + R (free flight)."""
    return math.floor((0.1 + R - 0.08) / (V * DT)) + 1


def test_a_particle_leaving_an_open_box_stops_the_run_naming_it(tmp_path):
    sim = two_spheres()
    ck = tmp_path / "ck.h5"
    with pytest.raises(mcdem.SimulationError) as err:
        sim.run(100_000, checkpoint=ck, checkpoint_every=100)
    e = err.value
    assert e.kind == "lost" and e.particles[0] == 1
    assert e.step == sim.step == lost_step()
    msg = str(e)
    assert "particle 1 (id 11)" in msg and "upper x face" in msg and f"step {e.step}" in msg
    # the state shown is the one at the failure; the last good checkpoint survives
    assert sim.state.positions[1, 0] > 0.1 + R
    good = mcdem.Simulation.load(ck)
    assert good.step == 100 * (lost_step() // 100)
    assert good.state.positions[1, 0] < 0.1 + R


def test_periodic_axes_never_lose_a_particle():
    sim = two_spheres(periodic=(True, False, False))
    sim.run(2 * lost_step())
    assert sim.state.n == 2 and 0.0 <= sim.state.positions[1, 0] < 0.1


def test_remove_drops_it_at_that_step_and_logs_its_id():
    sim = two_spheres(lost="remove")
    x0 = np.array(sim.state.positions[0])
    sim.run(2 * lost_step())
    assert sim.state.n == 1
    assert list(sim.state.ids) == [10]
    np.testing.assert_array_equal(sim.state.positions[0], x0)
    log = sim.lost_particles()
    assert list(log["ids"]) == [11] and list(log["steps"]) == [lost_step()]
    assert sim.observables()["kinetic_energy"] == 0.0  # it counts nowhere any more


def settled_bed(n_side=4, lost="remove", extra=True):
    """A frictional bed on a floor, x-y periodic, with one particle launched upward through the
    open top (if ``extra``): the bed keeps its contact history while the launched one is
    removed."""
    a = 2.0 * R
    box = mcdem.Box((0, 0, 0), (n_side * a, n_side * a, 0.05), (True, True, False))
    sim = mcdem.Simulation(
        box,
        mcdem.ContactModel(restitution=0.3, friction=0.5),
        DT,
        gravity=(0, 0, -9.81),
        lost=lost,
        spatial_sort=False,
    )
    sim.add_wall((0, 0, 0), (0, 0, 1))
    g = np.indices((n_side, n_side, 2)).reshape(3, -1).T
    x = (g + 0.5) * a * np.array([1, 1, 0.98])
    x[:, 0] += 0.1 * R * (g[:, 2] % 2)  # staggered layers: tangential springs load
    rng = np.random.default_rng(3)
    v = rng.uniform(-0.05, 0.05, x.shape)
    sim.add_particles(x, np.full(len(x), 0.99 * R), MAT, velocities=v, ids=np.arange(len(x)) + 1)
    if extra:
        sim.add_particles([[0.5 * a, 0.5 * a, 0.04]], [R], MAT, velocities=[[0, 0, 3.0]], ids=[99])
    return sim


def test_removal_keeps_the_others_state_and_contact_history():
    """The bed with the launched particle removed at its step runs bit for bit like the bed that
    never had it (the bed's particles come first, so their indices do not change; the
    launched one never touches the bed, and it is removed before the forces of the step it
    left at are evaluated): the tangential springs are carried through the removal."""
    with_extra, without = settled_bed(extra=True), settled_bed(extra=False)
    with_extra.run(300)
    without.run(300)
    hist0 = np.abs(without._core.restart_state()["pair_history"]).max()
    assert hist0 > 0  # the bed's contacts carry history across the removal
    with_extra.run(1200)
    without.run(1200)
    assert with_extra.lost_particles()["ids"].tolist() == [99]
    assert 300 < with_extra.lost_particles()["steps"][0] < 1500
    a, b = with_extra.state.snapshot(), without.state.snapshot()
    assert a["positions"].shape == b["positions"].shape
    for k in ("positions", "velocities", "angular_velocities", "forces", "torques"):
        assert a[k].tobytes() == b[k].tobytes(), k


def test_remove_particles_by_index():
    sim = settled_bed(extra=False)
    n = sim.state.n
    sim.run(50)
    ids = sim.state.ids.copy()
    sim.remove_particles([0, 5])
    assert sim.state.n == n - 2
    assert list(sim.state.ids) == [i for k, i in enumerate(ids) if k not in (0, 5)]
    sim.run(50)  # the list rebuilt over the survivors
    assert sim.lost_particles()["ids"].tolist() == [ids[0], ids[5]]
    with pytest.raises(mcdem.InputError, match="out of range"):
        sim.remove_particles([n])
    with pytest.raises(mcdem.InputError, match="integers"):
        sim.remove_particles([0.5])


def test_a_particle_added_outside_an_open_axis_is_an_input_error():
    box = mcdem.Box((0, 0, 0), (0.1, 0.1, 0.1), (True, True, False))
    sim = mcdem.Simulation(box, mcdem.ContactModel(), DT)
    sim.add_particles([[0.05, 0.05, 0.1 + 0.9 * R]], [R], MAT)  # overlaps the face: inside
    with pytest.raises(mcdem.InputError, match=r"particle 2 lies outside the box: its z = -0.01 m"):
        sim.add_particles([[0.05, 0.05, 0.05], [0.05, 0.05, -2 * R]], [R, R], MAT)
    sim.add_particles([[0.3, -0.2, 0.05]], [R], MAT)  # periodic x, y: wrapped, not lost


def test_lost_policy_is_checked_and_survives_a_checkpoint(tmp_path):
    with pytest.raises(mcdem.InputError, match='lost must be "error" or "remove"'):
        two_spheres(lost="delete")
    sim = two_spheres(lost="remove")
    sim.save(tmp_path / "a.h5")
    assert mcdem.Simulation.load(tmp_path / "a.h5").lost == "remove"


def test_lost_detection_is_bit_identical_on_one_and_two_threads():
    """4,096 spheres of a gas in a box open along z: some leave through both z faces during
    the run and are removed; 1 and 2 threads remove the same ids at the same steps and end in
    the same bits."""

    def run(threads):
        with mcdem.parallel.num_threads(threads):
            rng = np.random.default_rng(5)
            n, side = 4096, 16
            a = 0.02
            g = np.indices((side, side, side)).reshape(3, -1).T
            x = (g + 0.5) * a
            v = rng.normal(0, 1.0, (n, 3))
            box = mcdem.Box((0, 0, 0), (side * a,) * 3, (True, True, False))
            sim = mcdem.Simulation(
                box, mcdem.ContactModel(restitution=0.8, friction=0.3), 2e-5, lost="remove"
            )
            sim.add_particles(x, np.full(n, 0.006), MAT, velocities=v)
            sim.run(1500)
            return sim.state.snapshot(), sim.lost_particles(), sim.diagnostics()["threads"]

    (a, la, ta), (b, lb, tb) = run(1), run(2)
    assert ta == 1 and tb == 2
    assert 0 < la["ids"].size < 4096 - 2048  # some left; the run stayed above the threshold
    assert la["ids"].tobytes() == lb["ids"].tobytes()
    assert la["steps"].tobytes() == lb["steps"].tobytes()
    for k in ("positions", "velocities", "angular_velocities", "forces"):
        assert a[k].tobytes() == b[k].tobytes(), k
