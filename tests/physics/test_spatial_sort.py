"""The engine's internal spatial order (``Simulation(spatial_sort=True)``, the default).

The engine re-sorts a working copy of the particles at neighbour rebuilds; the user's order
must hold at the API and the physics must not change:

* after many re-sorts, ``state`` arrays, ids, ``contacts()`` (i < j, user indices),
  ``wall_forces()``, diagnostics, errors and dumps all refer to the particles as added;
* sorted and unsorted runs of the same input agree: the same initial forces and contacts up
  to the summation order of the per-particle gather, and the same mean pressure of a sheared
  run within its statistical error (the runs decorrelate chaotically, so bitwise equality
  is neither expected nor found);
* with sorting on, a run is independent of how ``run`` is chunked and continues
  bit-identically from a checkpoint written between re-sorts; a version-1 checkpoint (no
  order) loads and continues like an engine that never sorts.
"""

from __future__ import annotations

import h5py
import numpy as np
import pytest

import mcdem
from mcdem.analysis.stats import block_mean
from mcdem.engine.checkpoint import _digest
from mcdem.io.lammps import read_lammps_dump
from mcdem.io.trajectory import TrajectoryWriter

MAT = mcdem.Material(youngs_modulus=1.0e6, poisson_ratio=0.3, density=1000.0)
A = 0.019  # lattice spacing [m]; radii ~A/2 (1-3 % overlaps)


def shuffled_lattice(m: int, seed: int = 3):
    """Jittered m^3 lattice in a random index order (a generated packing's order)."""
    rng = np.random.default_rng(seed)
    n = m**3
    x = (np.indices((m, m, m)).reshape(3, -1).T + 0.5) * A + rng.uniform(-0.02, 0.02, (n, 3)) * A
    perm = rng.permutation(n)
    r = 0.5 * A * (1.02 + 0.02 * rng.uniform(-1, 1, n))
    v = rng.uniform(-0.2, 0.2, (n, 3))
    w = rng.uniform(-20, 20, (n, 3))
    return x[perm], r[perm], v[perm], w[perm]


def box_with_walls(m: int = 12, sort: bool = True, seed: int = 3) -> mcdem.Simulation:
    """Periodic in x, y; a bottom wall and a platen moving down in z; gravity, friction; the
    layers slide along x (v_x ~ sin(2 pi z / L)), so particles change cells and the engine
    re-sorts."""
    x, r, v, w = shuffled_lattice(m, seed)
    L = m * A
    v[:, 0] += 1.5 * np.sin(2 * np.pi * x[:, 2] / L)
    box = mcdem.Box((0, 0, 0), (L, L, 1.05 * L), (True, True, False))
    sim = mcdem.Simulation(
        box,
        mcdem.ContactModel(restitution=0.5, friction=0.5),
        dt=1e-4,
        skin=3e-4,
        gravity=(0, 0, -9.81),
        spatial_sort=sort,
    )
    sim.add_wall((0, 0, 0), (0, 0, 1))
    sim.add_wall((0, 0, 1.01 * L), (0, 0, -1), velocity=(0, 0, -0.3))
    sim.add_particles(
        x, r, MAT, velocities=v, angular_velocities=w, ids=np.arange(x.shape[0]) + 100
    )
    return sim


def periodic_box(
    m: int = 12, sort: bool = True, shear_rate: float = 0.0, mc=None, seed: int = 3
) -> mcdem.Simulation:
    x, r, v, w = shuffled_lattice(m, seed)
    L = m * A
    box = mcdem.Box((0, 0, 0), (L, L, L), (True, True, True), shear_rate=shear_rate)
    model = mcdem.ContactModel(restitution=0.5, friction=0.5, multicontact=mc)
    sim = mcdem.Simulation(box, model, dt=1e-4, skin=3e-4, spatial_sort=sort)
    v[:, 0] += shear_rate * x[:, 1]
    sim.add_particles(x, r, MAT, velocities=v, angular_velocities=w)
    return sim


def canonical(c: dict) -> dict:
    return {k: np.asarray(v) for k, v in c.items()}


def full_state(sim) -> dict:
    d = {k: np.array(v) for k, v in sim.state.snapshot().items()}
    rs = sim._core.restart_state()
    for k in ("order", "pair_history", "wall_history", "pair_force", "wall_force", "nl_j"):
        d[k] = np.asarray(rs[k])
    d["wall_forces"] = sim.wall_forces()
    d["wall_points"] = np.array([sim.wall_point(k) for k in range(sim.n_walls)])
    for k, v in canonical(sim.contacts()).items():
        d["contacts_" + k] = v
    return d


def assert_identical(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for k in a:
        assert a[k].shape == b[k].shape and a[k].tobytes() == b[k].tobytes(), k


# ---- the user's order at the API ----------------------------------------------------------


def test_user_order_holds_at_the_api_through_re_sorts(tmp_path):
    sim = box_with_walls()
    n = sim.state.n
    ids0, r0 = np.array(sim.state.ids), np.array(sim.state.radii)
    dump = tmp_path / "t.lammpstrj"
    writer = TrajectoryWriter(dump)
    sim.run(400, every=100, callback=writer)
    d = sim.diagnostics()
    assert d["n_sorts"] >= 3 and d["n_builds"] >= 4, d  # re-sorted many times
    assert np.array_equal(sim.state.ids, ids0) and np.array_equal(sim.state.radii, r0)
    order = np.asarray(sim._core.restart_state()["order"])
    assert sorted(order) == list(range(n)) and not np.array_equal(order, np.arange(n))

    # positions[k] is user particle k: it moved continuously from where it was added
    x, v = np.array(sim.state.positions), np.array(sim.state.velocities)
    before = np.array(x)
    sim.run(1)
    step = sim.state.positions - before
    L = np.asarray(sim.box.lengths)
    step[:, :2] -= L[:2] * np.round(step[:, :2] / L[:2])
    assert np.abs(step - sim.dt * v).max() < 0.05 * np.abs(sim.dt * v).max()

    # contacts(): user indices i < j, geometry of the user's particles, sorted rows
    c = canonical(sim.contacts())
    x, r = np.array(sim.state.positions), np.array(sim.state.radii)
    pp = c["j"] >= 0
    i, j = c["i"][pp], c["j"][pp]
    assert np.all(i < j) and np.all(np.diff(i * n + j) > 0)
    br = x[i] - x[j]
    br[:, :2] -= L[:2] * np.round(br[:, :2] / L[:2])
    assert np.allclose(br, c["branch"][pp], rtol=0, atol=1e-12)
    assert np.allclose(
        r[i] + r[j] - np.linalg.norm(br, axis=1), c["overlap"][pp], rtol=0, atol=1e-12
    )
    # Newton's third law through the contact table: particle sums of the table's pair and
    # wall forces (plus gravity) are the engine's total forces
    f = np.zeros((n, 3))
    np.add.at(f, i, c["force"][pp])
    np.add.at(f, j, -c["force"][pp])
    np.add.at(f, c["i"][~pp], c["force"][~pp])
    f += np.asarray(sim.state.masses)[:, None] * sim.gravity
    assert np.allclose(f, sim.state.forces, rtol=0, atol=1e-9 * np.abs(sim.state.forces).max())
    # wall contacts: particle i touches wall w; the wall force is minus their sum
    wi, ww = c["i"][~pp], -c["j"][~pp] - 1
    for wall in range(sim.n_walls):
        sel = ww == wall
        assert sel.any()
        h = (x[wi[sel]] - sim.wall_point(wall)) @ np.asarray(sim._core.wall_normal(wall))
        assert np.allclose(r[wi[sel]] - h, c["overlap"][~pp][sel], rtol=0, atol=1e-12)
        assert np.allclose(
            -c["force"][~pp][sel].sum(axis=0), sim.wall_forces()[wall], rtol=1e-12, atol=0
        )

    # diagnostics name user particles: the largest overlap is that pair's overlap
    d = sim.diagnostics()
    a, b = d["overlap_pair"]
    other = r[b] if b >= 0 else np.inf
    ov = (
        c["overlap"][(c["i"] == min(a, b)) & (c["j"] == max(a, b))]
        if b >= 0
        else c["overlap"][(c["i"] == a) & (c["j"] == b)]
    )
    assert ov.size == 1 and ov[0] / min(r[a], other) == pytest.approx(
        d["max_overlap_ratio"], rel=1e-12
    )

    # dumps: the frames are the user's particles (ids and positions)
    frames = read_lammps_dump(dump)
    assert len(frames) == 5 and frames[0].step == 0  # the initial state, then every K steps
    last = frames[-1]
    assert np.array_equal(last.columns["id"].astype(np.int64), ids0 + 1)  # LAMMPS ids: id + 1


def test_errors_name_user_particles():
    sim = periodic_box(m=12)
    sim.run(40)
    assert sim.diagnostics()["n_sorts"] >= 1
    k = 777
    sim.state.velocities[k] = (np.nan, 0, 0)
    with pytest.raises(mcdem.SimulationError) as err:
        sim.run(5)
    assert err.value.kind == "nan" and err.value.particles[0] == k
    assert f"particle {k} " in str(err.value)


# ---- the same physics ------------------------------------------------------------------------


def test_sorted_and_unsorted_initial_forces_agree():
    a, b = box_with_walls(sort=True), box_with_walls(sort=False)
    a.evaluate_forces()
    b.evaluate_forces()
    assert a.diagnostics()["n_sorts"] == 1 and b.diagnostics()["n_sorts"] == 0
    fa, fb = np.asarray(a.state.forces), np.asarray(b.state.forces)
    scale = np.abs(fb).max()
    assert np.abs(fa - fb).max() <= 1e-13 * scale  # summation order only
    assert (
        np.abs(np.asarray(a.state.torques) - b.state.torques).max()
        <= 1e-13 * np.abs(b.state.torques).max()
    )
    ca, cb = canonical(a.contacts()), canonical(b.contacts())
    assert np.array_equal(ca["i"], cb["i"]) and np.array_equal(ca["j"], cb["j"])
    for k in ("force", "branch", "normal", "overlap"):  # per-contact: the same arithmetic
        assert np.array_equal(ca[k], cb[k]), k
    assert np.allclose(a.wall_forces(), b.wall_forces(), rtol=1e-12, atol=0)
    oa, ob = a.observables(), b.observables()
    assert oa["n_contacts"] == ob["n_contacts"]
    assert oa["pressure"] == pytest.approx(ob["pressure"], rel=1e-12)


def test_every_sorted_step_is_the_unsorted_step_from_the_same_state():
    """Elastic, frictionless (the state is x, v, omega only): each step of a sorted run,
    re-sorts included, equals one step of a fresh unsorted simulation started from the same
    state, to rounding (summation order). Long-run statistics of a chaotic run (the energy
    error of test_energy) then differ between the two only as two realisations do."""
    rng = np.random.default_rng(5)
    a = 0.02
    mat = mcdem.Material(youngs_modulus=1.0e7, poisson_ratio=0.3, density=1000.0)
    x = (np.indices((4, 4, 4)).reshape(3, -1).T + 0.5) * a + rng.uniform(-0.05, 0.05, (64, 3)) * a
    r = 0.49 * a * rng.uniform(0.97, 1.0, 64)
    v = rng.normal(0.0, 1.0, (64, 3))
    box = mcdem.Box((0, 0, 0), (4 * a,) * 3, (True, True, True))
    model = mcdem.ContactModel(restitution=1.0, friction=0.0)
    dt = 0.01 * mcdem.hertz_collision_time(0.49 * a, mat, 3.0)
    sim = mcdem.Simulation(box, model, dt=dt, spatial_sort=True)
    sim.add_particles(x, r, mat, velocities=v)
    sorts_seen = 0
    for _ in range(1500):
        ref = mcdem.Simulation(box, model, dt=dt, spatial_sort=False)
        ref.add_particles(
            np.array(sim.state.positions), r, mat, velocities=np.array(sim.state.velocities)
        )
        s0 = sim.diagnostics()["n_sorts"]
        sim.run(1)
        ref.run(1)
        sorts_seen += sim.diagnostics()["n_sorts"] > s0
        assert np.abs(np.asarray(sim.state.positions) - ref.state.positions).max() <= 1e-14 * a
        assert (
            np.abs(np.asarray(sim.state.velocities) - ref.state.velocities).max()
            <= 1e-14 * np.abs(v).max()
        )
    assert sorts_seen >= 10


def test_sorted_and_unsorted_sheared_pressure_agree_statistically():
    rate = 20.0
    series = {}
    for sort in (True, False):
        sim = periodic_box(m=12, sort=sort, shear_rate=rate)
        sim.run(300)  # leave the start-up transient
        p = []
        for _ in range(60):
            sim.run(10)
            p.append(sim.observables()["pressure"])
        series[sort] = np.array(p)
        if sort:
            assert sim.diagnostics()["n_sorts"] >= 3
    assert not np.array_equal(series[True], series[False])  # a different summation order
    (ma, ea), (mb, eb) = block_mean(series[True]), block_mean(series[False])
    assert abs(ma - mb) <= 3.0 * np.hypot(ea, eb) + 1e-3 * abs(mb), (ma, ea, mb, eb)


# ---- determinism with sorting on -------------------------------------------------------------


def test_run_chunking_does_not_change_a_sorted_run():
    a, b = box_with_walls(), box_with_walls()
    a.run(300)
    for k in (1, 7, 50, 42, 100, 100):
        b.run(k)
    assert a.diagnostics()["n_sorts"] >= 2
    assert_identical(full_state(a), full_state(b))


def test_restart_across_a_re_sort_is_bit_identical(tmp_path):
    a = box_with_walls()
    a.run(150)
    path = tmp_path / "a.h5"
    a.save(path)
    sorts = a.diagnostics()["n_sorts"]
    a.run(250)
    assert a.diagnostics()["n_sorts"] > sorts  # re-sorted after the checkpoint
    b = mcdem.Simulation.load(path)
    assert b.spatial_sort and b.step == 150
    b.run(250)
    assert_identical(full_state(a), full_state(b))


def test_version_1_checkpoint_loads_and_continues_unsorted(tmp_path):
    """A file written before the engine sorted (version 1: no order, no spatial_sort, and no
    checksum frame before the HDF5 data) holds a list in the user's numbering: it loads with
    the identity order, sorting off, and continues exactly like a run that never sorted."""
    a = box_with_walls(sort=False)
    a.run(150)
    new, path = tmp_path / "v2.h5", tmp_path / "v1.h5"
    a.save(new)
    with h5py.File(new, "r") as src, h5py.File(path, "w") as f:  # no user block: unframed
        for name in src:
            src.copy(src[name], f, name=name)
        for k, v in src.attrs.items():
            f.attrs[k] = v
        del f["restart/order"]
        del f.attrs["spatial_sort"]
        f.attrs["version"] = 1
        f.attrs["digest"] = _digest(f)
    assert path.read_bytes()[:4] == b"\x89HDF"
    a.run(200)
    b = mcdem.Simulation.load(path)
    assert not b.spatial_sort
    b.run(200)
    assert b.diagnostics()["n_sorts"] == 0
    assert_identical(full_state(a), full_state(b))


def test_switching_sort_off_returns_to_the_user_order():
    sim = periodic_box(m=12)
    sim.run(50)
    assert np.asarray(sim._core.restart_state()["order"]).size == sim.state.n
    sim.spatial_sort = False
    sim.run(1)  # the next rebuild restores the identity
    assert np.asarray(sim._core.restart_state()["order"]).size == 0
    c = canonical(sim.contacts())
    pp = c["j"] >= 0
    assert np.all(c["i"][pp] < c["j"][pp])


def test_adding_particles_to_a_sorted_simulation():
    sim = periodic_box(m=12)
    sim.run(50)
    n0 = sim.state.n
    x0 = np.array(sim.state.positions)
    # two small spheres in the gaps between eight lattice sites
    sim.add_particles([[A, A, A], [2 * A, 2 * A, 2 * A]], [0.1 * A, 0.1 * A], MAT)
    assert sim.state.n == n0 + 2
    assert np.array_equal(sim.state.positions[:n0], x0)
    sim.run(10)
    assert np.array_equal(sim.state.ids[n0:], [n0, n0 + 1])
    assert np.all(np.isfinite(sim.state.positions))
