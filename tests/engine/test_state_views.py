"""Zero-copy state access: views of engine memory, read-only where invariants live."""

from __future__ import annotations

import numpy as np
import pytest

import mcdem

MAT = mcdem.Material(youngs_modulus=1.0e6, poisson_ratio=0.3, density=1000.0)


@pytest.fixture
def sim():
    s = mcdem.Simulation(mcdem.Box(lower=(0, 0, 0), upper=(1, 1, 1)), mcdem.ContactModel(), dt=1e-5)
    s.add_particles([[0.3, 0.5, 0.5], [0.6, 0.5, 0.5]], [0.01, 0.02], MAT)
    return s


@pytest.mark.parametrize(
    "name",
    [
        "positions",
        "velocities",
        "angular_velocities",
        "forces",
        "torques",
        "radii",
        "masses",
        "ids",
    ],
)
def test_views_share_engine_memory(sim, name):
    a, b = getattr(sim.state, name), getattr(sim.state, name)
    assert np.shares_memory(a, b)
    assert not a.flags.owndata
    assert a.flags.c_contiguous
    assert a.shape[0] == 2


@pytest.mark.parametrize("name", ["positions", "forces", "torques", "radii", "masses", "ids"])
def test_invariant_arrays_are_read_only(sim, name):
    a = getattr(sim.state, name)
    assert not a.flags.writeable
    with pytest.raises(ValueError):
        a[0] = 0
    with pytest.raises(ValueError):
        a.flags.writeable = True  # the view cannot be made writeable behind the engine's back


def test_positions_dtype_and_values(sim):
    x = sim.state.positions
    assert x.dtype == np.float64 and x.shape == (2, 3)
    assert np.array_equal(x, [[0.3, 0.5, 0.5], [0.6, 0.5, 0.5]])


def test_velocity_writes_reach_the_engine(sim):
    v = sim.state.velocities
    assert v.flags.writeable
    v[0] = (1.0, 0.0, 0.0)
    assert sim.state.velocities[0, 0] == 1.0
    x0 = sim.state.positions[0, 0]
    sim.run(10)
    assert sim.state.positions[0, 0] == pytest.approx(x0 + 10 * sim.dt * 1.0, rel=1e-12)
    w = sim.state.angular_velocities
    w[1, 2] = 3.0
    assert sim.state.angular_velocities[1, 2] == 3.0


def test_view_tracks_the_run(sim):
    x = sim.state.positions
    sim.state.velocities[1] = (0.0, 2.0, 0.0)
    sim.run(5)
    assert x[1, 1] == pytest.approx(0.5 + 5 * sim.dt * 2.0)  # the old view sees new values


def test_snapshot_copies(sim):
    snap = sim.state.snapshot()
    for k, a in snap.items():
        assert (
            a.flags.owndata or a.base is None or not np.shares_memory(a, getattr(sim.state, k))
        ), k
        assert not np.shares_memory(a, getattr(sim.state, k)), k
    snap["positions"][0, 0] = 123.0
    assert sim.state.positions[0, 0] == 0.3
    sim.state.velocities[0, 0] = 1.0
    sim.run(1)
    assert snap["velocities"][0, 0] == 0.0


def test_set_positions_and_edit(sim):
    sim.state.set_positions([[0.2, 0.5, 0.5], [0.7, 0.5, 0.5]])
    assert sim.state.positions[0, 0] == 0.2
    with sim.state.edit() as s:
        s.positions[1, 0] = 0.75
    assert sim.state.positions[1, 0] == 0.75
    with pytest.raises(mcdem.InputError, match="particle 0"):
        with sim.state.edit() as s:
            s.positions[0, 1] = np.nan


def test_observables_before_first_step_count_initial_contacts():
    # regression: observables()/contacts() before any step used to see no contacts (no force
    # evaluation yet), reporting zero elastic energy for an overlapping initial state
    s = mcdem.Simulation(
        mcdem.Box(lower=(-1, -1, -1), upper=(1, 1, 1)), mcdem.ContactModel(), dt=1e-6
    )
    s.add_particles([[0, 0, 0], [0.019, 0, 0]], [0.01, 0.01], MAT)
    o = s.observables()
    assert o["n_contacts"] == 1 and o["elastic_energy"] > 0
    assert len(s.contacts()["i"]) == 1
    e0 = o["total_energy"]
    s.run(200)  # elastic (e = 1): the energy is conserved from the true initial value
    assert s.observables()["total_energy"] == pytest.approx(e0, rel=1e-3)
    # after editing positions the contact set is re-evaluated, not stale
    s.state.set_positions([[0, 0, 0], [0.5, 0, 0]])
    assert s.observables()["n_contacts"] == 0


def test_contacts_name_each_row_pair_or_wall_with_the_wall_index():
    """contacts(): ``kind`` says pair or wall, ``wall`` is the wall's own index (-1 for a
    pair); ``j`` keeps its older -(w+1) encoding for walls."""
    s = mcdem.Simulation(mcdem.Box(lower=(0, 0, 0), upper=(1, 1, 1)), mcdem.ContactModel(), dt=1e-6)
    s.add_wall(point=(0, 0, 0), normal=(0, 0, 1))  # wall 0: floor
    s.add_wall(point=(0, 0, 1), normal=(0, 0, -1))  # wall 1: lid
    s.add_wall(point=(0.0, 0, 0), normal=(1, 0, 0))  # wall 2: the x = 0 face
    s.add_particles([[0.5, 0.5, 0.995], [0.5, 0.5, 0.977], [0.005, 0.5, 0.5]], [0.01] * 3, MAT)
    c = s.contacts()
    rows = sorted(zip(c["kind"].tolist(), c["i"].tolist(), c["j"].tolist(), c["wall"].tolist()))
    assert rows == [("pair", 0, 1, -1), ("wall", 0, -2, 1), ("wall", 2, -3, 2)]
