"""The virial stress of ``Simulation.observables()`` — the footing of every compression
pressure and every shear p*, tau*, mu_eff — against independent values:

* the contact part equals sum_c l_c (x) f_c built here from ``contacts()`` (pairs: l = x_i -
  x_j; walls: l = centre - contact point), divided by the volume;
* the branch vectors, recomputed in numpy from the positions and the box (nearest
  Lees–Edwards image by brute force over the images, offset = shear_rate L_y t mod L_x;
  walls: centre minus its foot on the plane), equal ``contacts()["branch"]`` (the same set
  of contacts) and give the virial's contact part with the engine's forces: the check that
  does not share the engine's pair geometry (a flipped LE offset in it fails only here);
* in static equilibrium without gravity the contact virial equals the boundary term
  sum_walls x_c (x) F_wall (the force of the particles on each wall at its contact points):
  in a frictionless box sigma_zz = F_piston / A (a factor-2 error in the virial fails here),
  with wall friction sigma_zz V = h F_piston + sum_side z_c F_z (the side walls carry part of
  the load: the Janssen effect), not F_piston / A;
* the kinetic part equals (1/V) sum m v' (x) v' of the peculiar velocities v' = v - u(y)
  (a dilute gas with a known velocity field, with and without Lees-Edwards shear).
"""

from __future__ import annotations

import numpy as np
import pytest

import mcdem
from mcdem.scenes.compression import compression_scene, uniaxial_compression
from mcdem.scenes.packing import box_packing, periodic_packing

MAT = mcdem.Material(youngs_modulus=1.0e7, poisson_ratio=0.3, density=1000.0)


def _contact_virial(c):
    return np.einsum("ci,cj->ij", np.asarray(c["branch"]), np.asarray(c["force"]))


def test_contact_part_is_the_sum_over_contacts():
    pk = periodic_packing(300, 0.68, diameter=0.02, std_diameter=0.002, seed=4)
    model = mcdem.ContactModel(restitution=0.5, friction=0.4)
    sim = mcdem.Simulation(
        mcdem.Box(pk.lower, pk.upper, pk.periodic, shear_rate=2.0), model, dt=2e-5, force_dt=True
    )
    sim.add_particles(pk.positions, pk.radii, MAT)
    sim.state.velocities[:, 0] += 2.0 * (np.asarray(sim.state.positions)[:, 1] - pk.lower[1])
    sim.run(300)
    obs, c = sim.observables(), sim.contacts()
    assert len(c["i"]) > 300
    want = _contact_virial(c) / sim.box.volume
    np.testing.assert_allclose(
        obs["stress_contact"], want, rtol=1e-10, atol=1e-12 * np.abs(want).max()
    )
    assert obs["pressure"] == pytest.approx(np.trace(obs["stress"]) / 3.0, rel=1e-14)
    assert not np.allclose(
        want, want.T, rtol=1e-3
    )  # friction: an asymmetric virial, compared as is


def _relaxed_box(wall_friction: float):
    """A walled packing compressed by the piston and relaxed to rest (no gravity)."""
    lxy = (0.1, 0.1)
    pk = box_packing(150, 0.60, lxy, 0.02, 0.002, seed=2)
    wall = None if wall_friction == 0 else mcdem.Material(1.0e8, 0.3, 1000.0)
    model = mcdem.ContactModel(restitution=0.3, friction=wall_friction)
    sc = compression_scene(
        pk.positions,
        pk.radii,
        lxy,
        pk.upper[2],
        MAT,
        model,
        2e-5,
        wall_material=wall,
        force_dt=True,
    )
    sc.sim.background_damping = 30.0
    uniaxial_compression(sc, end_phi=0.66, speed=0.05, samples=2)
    sc.sim.run(20000)
    sc.sim.background_damping = 0.0
    sc.sim.run(5)
    return sc


@pytest.mark.parametrize("friction", [0.0, 0.5])
def test_static_contact_virial_equals_the_boundary_term(friction):
    sc = _relaxed_box(friction)
    sim = sc.sim
    vol = sc.area * sc.height
    obs = sim.observables(volume=vol)
    assert obs["kinetic_energy"] < 1e-12 * obs["elastic_energy"] + 1e-30
    c = sim.contacts()
    j = np.asarray(c["j"])
    wall = j < 0
    x = np.asarray(sim.state.positions)
    f_wall = -np.asarray(c["force"])[wall]  # particles on the walls
    x_c = x[np.asarray(c["i"])[wall]] - np.asarray(c["branch"])[wall]  # contact points
    boundary = np.einsum("ci,cj->ij", x_c, f_wall)
    W = obs["stress_contact"] * vol
    scale = np.abs(boundary).max()
    np.testing.assert_allclose(W, boundary, atol=1e-6 * scale)
    F_piston = sim.wall_forces()[sc.piston][2]
    z0 = sim.wall_point(sc.bottom)[2]
    if friction == 0.0:
        assert obs["stress_contact"][2, 2] == pytest.approx(F_piston / sc.area, rel=1e-6)
    else:
        side = ~np.isin(-j[wall] - 1, [sc.bottom, sc.piston])
        janssen = float(np.sum((x_c[side, 2] - z0) * f_wall[side, 2]))
        assert W[2, 2] == pytest.approx(sc.height * F_piston + janssen, rel=1e-6)
        assert abs(janssen) > 1e-3 * abs(sc.height * F_piston)  # friction matters here


@pytest.mark.parametrize("shear_rate", [0.0, 3.0])
def test_kinetic_part_of_a_gas_with_a_known_velocity_field(shear_rate):
    rng = np.random.default_rng(8)
    L = 1.0
    n = 400
    x = rng.uniform(0, L, (n, 3))
    r = np.full(n, 1e-4)  # dilute: no contacts
    sim = mcdem.Simulation(
        mcdem.Box((0, 0, 0), (L, L, L), (True, True, True), shear_rate=shear_rate),
        mcdem.ContactModel(restitution=0.9),
        dt=1e-6,
        force_dt=True,
    )
    sim.add_particles(x, r, MAT)
    u = np.zeros((n, 3))
    u[:, 0] = shear_rate * x[:, 1]  # the imposed flow
    thermal = rng.normal(0, 0.1, (n, 3)) * np.array([1.0, 0.5, 2.0])
    sim.state.velocities[...] = u + thermal
    obs = sim.observables()
    m = np.asarray(sim.state.masses)
    want = np.einsum("k,ki,kj->ij", m, thermal, thermal) / L**3
    np.testing.assert_allclose(obs["stress_kinetic"], want, rtol=1e-12)
    assert obs["n_contacts"] == 0 and np.all(obs["stress_contact"] == 0)
    assert obs["kinetic_pressure"] == pytest.approx(np.trace(want) / 3.0, rel=1e-12)


def _nearest_image_branches(x, box, offset, ii, jj):
    """l = x_i - (nearest image of x_j) for the pairs (ii, jj), by brute force over the
    images x_j + k_y * offset e_x + k_x L_x e_x + k_y L_y e_y + k_z L_z e_z (the Lees–Edwards
    convention of cpp/include/mcdem/box.hpp: crossing y = y_hi shifts x by +offset), with
    offset = shear_rate * L_y * t mod L_x; independent of the engine's pair geometry."""
    L = np.asarray(box.lengths)
    per = np.asarray(box.periodic)
    ks = [np.arange(-2, 3) if per[a] else np.zeros(1) for a in range(3)]
    d0 = x[ii] - x[jj]
    best = np.full(len(ii), np.inf)
    out = np.zeros_like(d0)
    for kx in ks[0]:
        for ky in ks[1]:
            for kz in ks[2]:
                shift = np.array([ky * offset + kx * L[0], ky * L[1], kz * L[2]])
                d = d0 - shift
                d2 = np.einsum("ci,ci->c", d, d)
                take = d2 < best
                best[take] = d2[take]
                out[take] = d[take]
    return out


def test_branch_vectors_recomputed_from_positions_and_the_box():
    """Branch vectors rebuilt in numpy from the positions and the Lees–Edwards box (not from
    ``contacts()``, which shares the virial's pair geometry): they must equal
    ``contacts()["branch"]`` pair by pair and wall by wall, and sum l (x) f / V must equal
    ``observables()["stress_contact"]``. A wrong sign or size of the LE image shift, a wrong
    branch sign or a wrong wall lever arm in the engine's geometry fails here even when the
    virial and the contact table agree with each other."""
    pk = periodic_packing(300, 0.68, diameter=0.02, std_diameter=0.002, seed=4)
    rate, dt, steps = 4.0, 2e-5, 4000  # strain 0.32: offset / L_x = 0.32, not 0 or 1/2
    lo, hi = np.asarray(pk.lower), np.asarray(pk.upper)
    box = mcdem.Box(pk.lower, pk.upper, (True, True, False), shear_rate=rate)
    sim = mcdem.Simulation(
        box, mcdem.ContactModel(restitution=0.5, friction=0.4), dt=dt, force_dt=True
    )
    sim.add_particles(pk.positions, pk.radii, MAT)
    # z is open: two walls whose deepest initial overlap is 5 % of a diameter
    x0, r = pk.positions, pk.radii
    z_b = float(np.min(x0[:, 2] - r)) + 0.001
    z_t = float(np.max(x0[:, 2] + r)) - 0.001
    bottom = sim.add_wall((0.0, 0.0, z_b), (0.0, 0.0, 1.0))
    top = sim.add_wall((0.0, 0.0, z_t), (0.0, 0.0, -1.0))
    sim.state.velocities[:, 0] += rate * (np.asarray(sim.state.positions)[:, 1] - lo[1])
    sim.run(steps)

    L = hi - lo
    t = steps * dt
    assert sim.time == pytest.approx(t, rel=1e-12)
    offset = np.fmod(rate * L[1] * t, L[0])
    assert 0.2 < offset / L[0] < 0.45  # a sign error moves the image by 2 offset, not L_x
    assert sim.shear_offset == pytest.approx(offset, rel=1e-9)

    x = np.asarray(sim.state.positions)
    n = len(x)
    c = sim.contacts()
    ci, cj = np.asarray(c["i"]), np.asarray(c["j"])
    cbranch, cforce = np.asarray(c["branch"]), np.asarray(c["force"])
    pair = cj >= 0

    # pairs: every pair in contact by the recomputed geometry, and only those
    ii, jj = np.triu_indices(n, k=1)
    l_all = _nearest_image_branches(x, box, offset, ii, jj)
    touching = np.linalg.norm(l_all, axis=1) < r[ii] + r[jj]
    ii, jj, l_pair = ii[touching], jj[touching], l_all[touching]
    np.testing.assert_array_equal(ci[pair], ii)  # contacts() rows: i < j, sorted
    np.testing.assert_array_equal(cj[pair], jj)
    across_y = np.abs(x[ii, 1] - x[jj, 1]) > 0.5 * L[1]  # through the LE boundary
    assert across_y.sum() >= 40
    np.testing.assert_allclose(cbranch[pair], l_pair, rtol=0, atol=1e-12 * L.max())
    dist = np.linalg.norm(l_pair, axis=1)
    np.testing.assert_allclose(
        np.asarray(c["normal"])[pair], l_pair / dist[:, None], rtol=0, atol=1e-10
    )
    np.testing.assert_allclose(
        np.asarray(c["overlap"])[pair], r[ii] + r[jj] - dist, rtol=0, atol=1e-12 * L.max()
    )
    f_pair = cforce[pair]

    # walls: l = centre - its foot on the wall plane, for every particle that overlaps one
    rows = []
    for w, (z0, nz) in ((bottom, (z_b, 1.0)), (top, (z_t, -1.0))):
        h = (x[:, 2] - z0) * nz
        k = np.flatnonzero(r - h > 0)
        lw = np.zeros((len(k), 3))
        lw[:, 2] = h[k] * nz
        rows += [(int(kk), -(w + 1), lw[m]) for m, kk in enumerate(k)]
    rows.sort(key=lambda row: (row[0], -row[1]))  # contacts(): by particle, then wall
    assert sum(row[1] == -(bottom + 1) for row in rows) >= 5
    assert sum(row[1] == -(top + 1) for row in rows) >= 5
    np.testing.assert_array_equal(ci[~pair], [row[0] for row in rows])
    np.testing.assert_array_equal(cj[~pair], [row[1] for row in rows])
    l_wall = np.array([row[2] for row in rows])
    np.testing.assert_allclose(cbranch[~pair], l_wall, rtol=0, atol=1e-12 * L.max())

    # the virial with the recomputed branches and the engine's contact forces
    want = (
        np.einsum("ci,cj->ij", l_pair, f_pair) + np.einsum("ci,cj->ij", l_wall, cforce[~pair])
    ) / box.volume
    got = sim.observables()["stress_contact"]
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12 * np.abs(want).max())
    # the cross-boundary pairs carry a visible part of the shear stress
    part = np.einsum("ci,cj->ij", l_pair[across_y], f_pair[across_y]) / box.volume
    assert abs(part[0, 1]) > 0.05 * abs(want[0, 1])
