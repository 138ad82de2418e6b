"""Determinism of restarts (bit-identical state): run A for n steps, save, run m more; load
the checkpoint, run m: every state array, the contact history and the energy ledger are
identical (friction, walls and a moving platen).

Thread-count determinism is tested in test_determinism_parallel.py, at and above the
parallel threshold kParallelMin with the team size asserted: below it the engine runs
serially whatever the thread setting, so a smaller system cannot test it."""

from __future__ import annotations

import numpy as np
import pytest

import mcdem

MAT = mcdem.Material(youngs_modulus=1.0e6, poisson_ratio=0.3, density=1000.0)


def platen_box(multicontact: mcdem.MultiContact | None = None) -> mcdem.Simulation:
    rng = np.random.default_rng(5)
    r0 = 0.005
    box = mcdem.Box(lower=(0, 0, 0), upper=(0.04, 0.04, 0.06), periodic=(True, True, False))
    model = mcdem.ContactModel(restitution=0.6, friction=0.4, multicontact=multicontact)
    sim = mcdem.Simulation(box, model, dt=2e-5, gravity=(0, 0, -9.81))
    sim.add_wall(point=(0, 0, 0), normal=(0, 0, 1))
    sim.add_wall(point=(0, 0, 0.0403), normal=(0, 0, -1), velocity=(0, 0, -0.15))  # moving platen
    g = (np.indices((4, 4, 4)).reshape(3, -1).T + 0.5) * 0.01
    sim.add_particles(
        g + rng.uniform(-5e-4, 5e-4, g.shape),
        r0 * rng.uniform(0.9, 1.0, len(g)),
        MAT,
        velocities=rng.uniform(-0.1, 0.1, g.shape),
    )
    return sim


def _full(sim):
    d = sim.state.snapshot()
    rs = sim._core.restart_state()
    for k in ("pair_history", "wall_history", "pair_force", "wall_force", "nl_j"):
        d[k] = rs[k]
    d["wall_points"] = np.array([sim.wall_point(k) for k in range(sim.n_walls)])
    d["time"] = np.array(sim.time)
    led = sim._core.energy_ledger()
    if led is not None:  # the energy ledger continues through the checkpoint
        led.update(led.pop("start"))
        d["ledger"] = np.array([led[k] for k in sorted(led)])
    return d


def test_restart_bit_identical(tmp_path):
    n, m = 300, 300
    a = platen_box()
    a.energy_tracking = True
    a.run(n)
    path = tmp_path / "a.h5"
    a.save(path)
    a.run(m)
    b = mcdem.Simulation.load(path)
    assert b.step == n
    b.run(m)
    fa, fb = _full(a), _full(b)
    assert a.observables()["n_wall_contacts"] > 0 and np.abs(fa["wall_history"]).max() > 0
    assert np.abs(fa["pair_history"]).max() > 0
    assert np.linalg.norm(a.wall_forces()[1]) > 0  # the platen is pressing
    assert "ledger" in fb and a.energy_balance()["wall_work"] != 0.0
    for k in fa:
        assert np.array_equal(fa[k], fb[k]), k
    assert a.step == b.step == n + m


def test_restart_right_after_an_edit_rebuilds_like_the_original(tmp_path):
    """A checkpoint written after positions were edited (the neighbour list is stale) must
    restore the stale flag: the continued run rebuilds at once, as the original does."""
    a = platen_box()
    a.run(100)
    with a.state.edit() as s:
        s.positions[:, 2] += 2e-4
    path = tmp_path / "edited.h5"
    a.save(path)
    a.run(200)
    b = mcdem.Simulation.load(path)
    b.run(200)
    fa, fb = _full(a), _full(b)
    for k in fa:
        assert np.array_equal(fa[k], fb[k]), k


@pytest.mark.parametrize("mode", ["explicit", "implicit"])
def test_restart_bit_identical_with_the_conservative_closure(tmp_path, mode):
    """The conservative patch closure between walls and particles: its three-body forces and
    energy come from the sources the checkpoint holds, so a restart continues bit-identically
    (energy ledger included, whose stored energy carries the closure's)."""
    mc = mcdem.MultiContact(kernel="sphere_patch", conservative=True, mode=mode)
    a = platen_box(mc)
    a.run(200)  # the platen reaches the bed
    a.energy_tracking = True
    a.run(100)
    path = tmp_path / "a.h5"
    a.save(path)
    a.run(100)
    b = mcdem.Simulation.load(path)
    assert b.model == a.model
    b.run(100)
    fa, fb = _full(a), _full(b)
    assert a.observables()["n_wall_contacts"] > 0
    for k in fa:
        assert np.array_equal(fa[k], fb[k]), k
