"""The virial stress of ``Simulation.observables()`` — the footing of every compression
pressure and every shear p*, tau*, mu_eff — against independent values:

* the contact part equals sum_c l_c (x) f_c built here from ``contacts()`` (pairs: l = x_i -
  x_j; walls: l = centre - contact point), divided by the volume;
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
