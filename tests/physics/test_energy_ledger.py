"""The energy ledger (``Simulation.energy_tracking``, ``energy_balance``; derivation in
``cpp/include/mcdem/energy.hpp``) against identities whose answer is known:

* an elastic Hertz collision: the normal elastic work is minus the stored energy at every
  instant (to O(dt^2)), nothing is dissipated, the works add up to the kinetic change;
* a damped collision: what is dissipated is the kinetic energy lost, (1 - e^2) of the
  relative motion's;
* an oblique frictional collision (sliding, spinning): slip dissipates, the ledger closes;
* a sphere falling on a moving wall: gravity's work is minus the potential's change, the wall's
  work is the wall force times the wall velocity;
* steady Lees–Edwards shear (Hertz–Mindlin): the shear work is the integral of
  -shear_rate V P_xy read from the stress observable, and input = dissipation + energy change
  within 1e-3 (measured 1e-5); a multi-contact model in the same flow does work of its own
  (``mc_work``), which the ledger isolates while its own residual stays at round-off.

Thread and restart determinism of the ledger ride on the engine's determinism tests
(``test_determinism_parallel.py``, ``test_determinism.py``)."""

from __future__ import annotations

import numpy as np
import pytest

import mcdem

MAT = mcdem.Material(youngs_modulus=1.0e6, poisson_ratio=0.3, density=1000.0)
R = 0.01


def pair(e: float, mu: float, v=(1.0, 0.0, 0.0), w=(0.0, 0.0, 0.0), offset=0.0):
    box = mcdem.Box((-1, -1, -1), (1, 1, 1), (False, False, False))
    tc = mcdem.hertz_collision_time(R, MAT, float(np.linalg.norm(v)))
    sim = mcdem.Simulation(box, mcdem.ContactModel(restitution=e, friction=mu), dt=tc / 200)
    x = np.array([[-R * 1.01, offset, 0.0], [R * 1.01, -offset, 0.0]])
    vel = np.array([v, -np.asarray(v)]) * 0.5
    sim.add_particles(x, [R, R], MAT, velocities=vel, angular_velocities=[w, w])
    return sim, tc


def closes(b: dict, scale: float, tol: float = 1e-9) -> None:
    assert abs(b["residual"]) <= tol * scale, b


def test_elastic_collision_stores_and_returns_the_normal_work():
    sim, tc = pair(1.0, 0.0)
    sim.energy_tracking = True
    k0 = sim.observables()["kinetic_energy"]
    stored = 0.0
    for _ in range(400):
        sim.run(1)
        b = sim.energy_balance()
        stored = max(stored, b["delta_normal_energy"])
        # during contact: elastic work = -U_n to O(dt^2)
        assert abs(b["normal_elastic_work"] + b["delta_normal_energy"]) <= 2e-4 * k0, b
    assert stored > 0.9 * k0  # the collision stored nearly all of it at its peak
    b = sim.energy_balance()
    assert sim.observables()["n_contacts"] == 0  # separated
    assert abs(b["normal_elastic_work"]) <= 2e-4 * k0
    assert b["normal_damping_work"] == 0.0 and b["tangential_work"] == 0.0
    assert abs(b["dissipation"]) <= 2e-4 * k0
    closes(b, k0, 1e-6)


@pytest.mark.parametrize("e", [0.3, 0.7])
def test_damped_collision_dissipates_the_lost_kinetic_energy(e):
    sim, tc = pair(e, 0.0)
    sim.energy_tracking = True
    k0 = sim.observables()["kinetic_energy"]
    sim.run(int(3 * tc / sim.dt))
    b = sim.energy_balance()
    assert b["normal_damping_work"] < 0
    # the contact's restitution is e to ~1e-3 (test_collisions): (1 - e^2) of K0 is lost
    assert b["dissipation"] == pytest.approx((1 - e**2) * k0, rel=5e-3)
    assert b["dissipation"] == pytest.approx(-b["delta_kinetic"], rel=1e-4)
    closes(b, k0, 1e-6)


def test_oblique_frictional_collision_dissipates_by_slip():
    sim, tc = pair(0.8, 0.3, v=(1.0, 0.6, 0.0), w=(0, 0, 30.0), offset=0.3 * R)
    sim.energy_tracking = True
    k0 = sim.observables()["kinetic_energy"] + sim.observables()["rotational_energy"]
    sim.run(int(3 * tc / sim.dt))
    b = sim.energy_balance()
    assert b["delta_rotational"] != 0.0
    assert b["tangential_work"] < 0 and -b["tangential_work"] > 0.01 * k0  # slip happened
    lost = -(b["delta_kinetic"] + b["delta_rotational"])
    assert b["dissipation"] == pytest.approx(lost, rel=1e-4)
    closes(b, k0, 1e-6)


def test_gravity_and_a_moving_wall():
    box = mcdem.Box((-1, -1, 0), (1, 1, 1), (False, False, False))
    g = 9.81
    sim = mcdem.Simulation(
        box,
        mcdem.ContactModel(restitution=0.5, friction=0.2),
        dt=2e-6,
        gravity=(0, 0, -g),
    )
    sim.add_wall((0, 0, 0), (0, 0, 1), velocity=(0.3, 0.0, 0.02))  # sliding and rising floor
    sim.add_particles([[0.0, 0.0, 1.02 * R]], [R], MAT, velocities=[[0.0, 0.0, -0.5]])
    sim.energy_tracking = True
    z0 = sim.state.positions[0, 2]
    sim.run(20000)
    b = sim.energy_balance()
    m = sim.state.masses[0]
    dz = sim.state.positions[0, 2] - z0
    assert b["gravity_work"] == pytest.approx(-m * g * dz, rel=1e-6, abs=1e-12)
    assert b["wall_work"] > 0  # the rising, sliding floor drives the sphere
    closes(b, abs(b["wall_work"]) + abs(b["gravity_work"]), 1e-6)
    with pytest.raises(mcdem.InputError, match="energy tracking is off"):
        sim.energy_tracking = False
        sim.energy_balance()


def sheared_box(model: mcdem.ContactModel, n_side: int = 6, rate: float = 5.0):
    rng = np.random.default_rng(3)
    a = 2 * R * 0.97
    L = n_side * a
    box = mcdem.Box((0, 0, 0), (L, L, L), (True, True, True), shear_rate=rate)
    x = (np.indices((n_side,) * 3).reshape(3, -1).T + 0.5) * a
    x += rng.uniform(-0.03, 0.03, x.shape) * a
    v = rng.normal(0, 0.01, x.shape)
    v[:, 0] += rate * x[:, 1]
    dt = 0.02 * mcdem.hertz_collision_time(R, MAT, 0.05)
    sim = mcdem.Simulation(box, model, dt=dt)
    sim.add_particles(x, R * rng.uniform(0.98, 1.02, len(x)), MAT, velocities=v)
    sim.run(int(0.3 / (rate * dt)))  # to a sheared state
    return sim


def stress_work(sim, steps: int) -> float:
    """Turn the ledger on and run ``steps`` steps; returns the integral (trapezoid) of the
    stress power -gamma_dot V sigma_yx from the observables over them."""
    rate = sim.box.shear_rate
    sim.energy_tracking = True
    power = []
    for _ in range(steps):
        o = sim.observables(volume=sim.box.volume)
        power.append(-rate * o["volume"] * o["stress"][1, 0])
        sim.run(1)
    o = sim.observables(volume=sim.box.volume)
    power.append(-rate * o["volume"] * o["stress"][1, 0])
    return sim.dt * (sum(power) - 0.5 * (power[0] + power[-1]))


def test_shear_work_is_the_stress_power_and_hertz_balances():
    sim = sheared_box(mcdem.ContactModel(restitution=0.7, friction=0.3))
    from_stress = stress_work(sim, 400)
    b = sim.energy_balance()
    assert b["shear_work"] > 0
    assert b["shear_work"] == pytest.approx(from_stress, rel=1e-9)
    assert abs(b["imbalance"]) <= 1e-3, b  # Hertz–Mindlin: conservative normal law
    assert abs(b["mc_work"]) <= 1e-3 * b["input"]
    # peculiar frame: the discrete identity holds to O(dt^2) per unit time (not only at the
    # ends, as in the lab frame); measured 1.6e-6 of the input here
    closes(b, b["input"], 1e-4)


def ledger_at(model: mcdem.ContactModel, dt_factor: float) -> dict:
    sim = sheared_box(model)
    sim.dt = sim.dt * dt_factor
    sim.energy_tracking = True
    sim.run(int(600 / dt_factor))
    return sim.energy_balance()


def test_multicontact_work_is_the_closure_not_the_time_step():
    """Halving dt: the residual and Hertz's mc_work (integration error) drop ~4x (measured
    1.6e-5 -> 3.2e-6 and -7.6e-4 -> -1.9e-4 of the input), the standard MC closure's
    mc_work stays (-9.54 % -> -9.56 %): its normal force is not the gradient of a potential,
    so a strain cycle does net work (here it absorbs energy)."""
    hertz = mcdem.ContactModel(restitution=0.7, friction=0.3)
    mc = mcdem.ContactModel(
        restitution=0.7, friction=0.3, multicontact=mcdem.MultiContact(gamma=1.0)
    )
    h1, h2 = ledger_at(hertz, 1.0), ledger_at(hertz, 0.5)
    m1, m2 = ledger_at(mc, 1.0), ledger_at(mc, 0.5)
    for a, b in ((h1, h2), (m1, m2)):
        ratio = (a["residual"] / a["input"]) / (b["residual"] / b["input"])
        assert 2.5 <= ratio <= 6.5, ratio  # O(dt^2)
        closes(a, a["input"], 1e-4)
    assert 2.5 <= h1["mc_work"] / h2["mc_work"] <= 6.5
    assert abs(h1["mc_work"]) <= 2e-3 * h1["input"]
    assert abs(m1["mc_work"]) >= 0.02 * m1["input"]
    assert m2["mc_work"] / m2["input"] == pytest.approx(m1["mc_work"] / m1["input"], rel=0.03)
    assert m1["imbalance"] == pytest.approx(
        (m1["mc_work"] + m1["residual"]) / m1["input"], rel=1e-9
    )
