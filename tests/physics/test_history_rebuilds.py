"""Tangential history survives neighbour-list rebuilds.

Two spheres roll and slide over a row of spheres resting on a wall under gravity
(x-periodic), so contacts stick, slide, open and close for thousands of steps. The same run
with a tiny skin (1e-6 r: the list is rebuilt nearly every step, history carried over by
(i, j) key each time) and with a large skin (0.5 r: few rebuilds) must give the same forces,
torques and contact history. The pair kernel does not depend on which non-touching pairs
are listed and the per-particle gather runs in (i, j) order, so equality is expected to be
bitwise; 1e-12 relative is the accepted bound.

With the engine's spatial sort (the default) the working copy is re-sorted at a rebuild
whenever the particles' Morton order has changed; the two runs rebuild at different steps, so
they re-sort at different steps (3 and 1 times here), hold the particles in different
internal orders in between, and the gather adds a particle's pair terms in a different
order: the runs then differ by rounding, amplified over the 3000 steps (measured: 6e-12
relative in the torques). The sorted case checks the same (history carried through the
re-sorts and the renumbering of the list, reversed pairs negated) to 1e-10 relative.
"""

from __future__ import annotations

import numpy as np
import pytest

import mcdem

R = 0.01
MAT = mcdem.Material(youngs_modulus=1.0e6, poisson_ratio=0.3, density=1000.0)


def rolling_run(skin: float, steps: int = 3000, sort: bool = False):
    n_row = 6
    box = mcdem.Box(lower=(0, -1, -1), upper=(2 * R * n_row, 1, 1), periodic=(True, False, False))
    model = mcdem.ContactModel(restitution=0.5, friction=0.5)
    sim = mcdem.Simulation(box, model, dt=2e-5, gravity=(0, 0, -9.81), skin=skin, spatial_sort=sort)
    sim.add_wall(point=(0, 0, 0), normal=(0, 0, 1))
    row = np.array([[(k + 0.5) * 2 * R, 0, R * 0.999] for k in range(n_row)])
    top = np.array(
        [[2 * R, 0, R * (1 + np.sqrt(3)) * 0.999], [8 * R, 0, R * (1 + np.sqrt(3)) * 0.999]]
    )
    v = np.zeros((n_row + 2, 3))
    v[n_row:, 0] = [0.3, -0.2]
    w = np.zeros((n_row + 2, 3))
    w[n_row:, 1] = [10.0, -40.0]
    sim.add_particles(
        np.vstack([row, top]), np.full(n_row + 2, R), MAT, velocities=v, angular_velocities=w
    )
    hist_norm = []
    for _ in range(steps // 100):
        sim.run(100)
        hist_norm.append(np.abs(sim._core.restart_state()["pair_history"]).max(initial=0.0))
    c = sim.contacts()
    order = np.lexsort((c["j"], c["i"]))
    return sim, {k: c[k][order] for k in ("i", "j", "force")}, max(hist_norm)


@pytest.mark.parametrize("sort, rtol", [(False, 1e-12), (True, 1e-10)])
def test_history_survives_rebuilds(sort, rtol):
    small, c_small, h_small = rolling_run(1e-6 * R, sort=sort)
    large, c_large, h_large = rolling_run(0.5 * R, sort=sort)
    steps = small.step
    n_small = small.diagnostics()["n_builds"]
    n_large = large.diagnostics()["n_builds"]
    assert n_small >= 0.9 * steps  # rebuilt (nearly) every step
    assert n_large <= 0.05 * steps
    if sort:
        assert small.diagnostics()["n_sorts"] > large.diagnostics()["n_sorts"] >= 1
        assert h_small > 0 and abs(h_small - h_large) <= rtol * h_large
    else:
        assert h_small > 0 and h_small == h_large  # history was active and identical
    assert np.array_equal(c_small["i"], c_large["i"]) and np.array_equal(c_small["j"], c_large["j"])
    assert len(c_small["i"]) >= 8
    for a, b in (
        (small.state.forces, large.state.forces),
        (small.state.torques, large.state.torques),
        (c_small["force"], c_large["force"]),
        (small.state.positions, large.state.positions),
    ):
        scale = np.max(np.abs(b))
        assert np.max(np.abs(a - b)) <= rtol * scale
    print(
        f"rebuilds: skin 1e-6 r -> {n_small}, skin 0.5 r -> {n_large} in {steps} steps; "
        f"bitwise equal forces: {np.array_equal(small.state.forces, large.state.forces)}"
    )
