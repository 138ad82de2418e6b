"""Particle-particle friction against closed forms (the pair's spin term is separate code from
the wall's, so it gets its own tests):

* pure rolling: two spheres spinning like meshing gears (their contact points move
  together) have no tangential force and keep their spins; the same motion with one spin
  reversed (slip 2 omega r) has one;
* gross sliding in an oblique impact of two equal spheres (tan theta > (7/2) mu (1 + e)):
  the tangential impulse is mu times the normal one (Coulomb throughout), so each centre's
  tangential velocity changes by mu (1 + e) v_n / 2 and each sphere spins up to
  omega r = (5/4) mu (1 + e) v_n (Maw, Barber & Fawcett, Wear 38 (1976) 101; for two equal
  spheres the reduced mass m/2 halves the wall values);
* sticking: small tangential oscillations of a row of spheres pressed together (both
  contacts of every sphere, torques cancel) have omega^2 = 4 (k_t - F_n / d) / m with the Mindlin
  stiffness k_t = 8 G* a, a = sqrt(R* delta), G* = G / (2 (2 - nu)) for equal spheres
  (Mindlin 1949; Johnson 1985 §7.2), less the geometric stiffness F_n / d of the pre-stressed
  contact — a k_t off by 2x is off by sqrt(2) in the frequency.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import mcdem

R = 0.01
E, NU, RHO = 1.0e7, 0.3, 1000.0
MAT = mcdem.Material(youngs_modulus=E, poisson_ratio=NU, density=RHO)
MASS = RHO * 4.0 / 3.0 * math.pi * R**3
INERTIA = 0.4 * MASS * R**2
E_STAR = E / (2.0 * (1.0 - NU**2))
G_STAR = E / (2.0 * (1.0 + NU)) / (2.0 * (2.0 - NU))


def _two_spheres(mu, e, dt, x, v, w):
    sim = mcdem.Simulation(
        mcdem.Box((-1, -1, -1), (1, 1, 1)),
        mcdem.ContactModel(restitution=e, friction=mu),
        dt=dt,
        force_dt=True,
    )
    sim.add_particles(
        np.asarray(x, float),
        np.full(2, R),
        MAT,
        velocities=np.asarray(v, float),
        angular_velocities=np.asarray(w, float),
    )
    return sim


@pytest.mark.parametrize("spin_sign, slips", [(-1.0, False), (+1.0, True)])
def test_pure_rolling_has_no_tangential_force(spin_sign, slips):
    """Two equal spheres pressed together head-on along x (the line of centres does not
    tilt), both drifting along y at V, spinning about z: with omega_1 = -omega_0 their
    contact points move together (two meshing gears: pure rolling); with omega_1 = +omega_0
    they slip at 2 omega r."""
    w, V = 5.0, 0.03  # surface speed 0.05 m/s
    delta0 = 2e-4
    x = [[-(R - 0.5 * delta0), 0, 0], [R - 0.5 * delta0, 0, 0]]
    sim = _two_spheres(
        0.5, 0.9, 1e-6, x, [[0.01, V, 0], [-0.01, V, 0]], [[0, 0, w], [0, 0, spin_sign * w]]
    )
    ft_max = fn_max = 0.0
    for _ in range(400):
        sim.run(10)
        c = sim.contacts()
        if len(c["i"]) == 0:
            break
        f, n = np.asarray(c["force"][0]), np.asarray(c["normal"][0])
        ft_max = max(ft_max, float(np.linalg.norm(f - (f @ n) * n)))
        fn_max = max(fn_max, float(abs(f @ n)))
    assert fn_max > 0
    if slips:
        assert ft_max > 0.1 * 0.5 * fn_max
    else:
        assert ft_max <= 1e-12 * fn_max
        np.testing.assert_allclose(
            sim.state.angular_velocities, [[0, 0, w], [0, 0, -w]], rtol=1e-12
        )


def test_oblique_pair_impact_gross_sliding():
    """Stiff spheres (E = 100 GPa), so that the line of centres turns by only ~2e-3 rad
    while they slide past each other during the contact; velocities are read in the frame of
    the final line of centres."""
    mu, e = 0.1, 0.8
    v_n, v_t = 0.2, 0.5  # tan(theta) = 2.5 > (7/2) mu (1 + e) = 0.63
    stiff = mcdem.Material(youngs_modulus=1.0e11, poisson_ratio=NU, density=RHO)
    e_star = stiff.youngs_modulus / (2.0 * (1.0 - NU**2))
    t_c = 2.868 * ((0.5 * MASS) ** 2 / (0.5 * R * e_star**2 * v_n)) ** 0.2
    sim = mcdem.Simulation(
        mcdem.Box((-1, -1, -1), (1, 1, 1)),
        mcdem.ContactModel(restitution=e, friction=mu),
        dt=t_c / 200,
        force_dt=True,
    )
    sim.add_particles(
        np.array([[-R, 0, 0], [R, 0, 0]]),
        np.full(2, R),
        stiff,
        velocities=[[0.5 * v_n, 0.5 * v_t, 0], [-0.5 * v_n, -0.5 * v_t, 0]],
    )
    touched = False
    for _ in range(3 * 200):  # step to the end of the contact
        sim.run(1)
        in_contact = len(sim.contacts()["i"]) > 0
        touched |= in_contact
        if touched and not in_contact:
            break
    assert touched and not in_contact
    x, vel = np.asarray(sim.state.positions), np.asarray(sim.state.velocities)
    w = np.asarray(sim.state.angular_velocities)
    n = (x[1] - x[0]) / np.linalg.norm(x[1] - x[0])  # from 0 to 1 at separation
    t = np.cross([0, 0, 1.0], n)  # y at the start
    e_meas = (vel[1] - vel[0]) @ n / v_n
    assert e_meas == pytest.approx(e, rel=2e-3)
    dv_t = 0.5 * v_t - vel[0] @ t  # tangential velocity lost by sphere 0
    assert dv_t == pytest.approx(mu * (1 + e) * v_n / 2, rel=5e-3)
    assert vel[1] @ t == pytest.approx(-(vel[0] @ t), rel=1e-9)
    # spin: friction on sphere 0 acts along -t at its contact point (+R n): torque along -z
    assert w[0, 2] * R == pytest.approx(-1.25 * mu * (1 + e) * v_n, rel=5e-3)
    assert w[1, 2] == pytest.approx(w[0, 2], rel=1e-9)


def test_small_tangential_oscillation_frequency_is_mindlins():
    """A periodic row of 4 spheres along x, each pressed onto both neighbours by delta;
    alternate spheres given +-v along y (below the Coulomb limit)."""
    delta = 4e-4
    pitch = 2 * R - delta
    L = 4 * pitch
    x = np.array([[(k + 0.5) * pitch, 0.05, 0.05] for k in range(4)])
    v_y = 2e-4
    v = np.array([[0, v_y * (-1) ** k, 0] for k in range(4)], float)
    a = math.sqrt(0.5 * R * delta)
    k_t = 8.0 * G_STAR * a
    f_n = 4.0 / 3.0 * E_STAR * math.sqrt(0.5 * R) * delta**1.5
    # the pre-stressed contact also has a geometric stiffness -F_n / d (the normal force
    # turns with the line of centres; here 1.6 % of k_t)
    omega = math.sqrt(4.0 * (k_t - f_n / pitch) / MASS)
    period = 2 * math.pi / omega
    box = mcdem.Box((0, 0, 0), (L, 0.1, 0.1), (True, False, False))
    sim = mcdem.Simulation(
        box,
        mcdem.ContactModel(restitution=1.0, friction=1.0),
        dt=period / 400,
        force_dt=True,
        skin=1e-3,
    )
    sim.add_particles(x, np.full(4, R), MAT, velocities=v)
    # sticking: spring force stays far below mu F_n (F_n = (4/3) E* sqrt(R*) delta^1.5)
    assert k_t * 2 * v_y / omega < 0.1 * f_n
    t, vy = [], []
    for _ in range(1600):  # four periods
        sim.run(1)
        t.append(sim.time)
        vy.append(sim.state.velocities[0, 1])
    t, vy = np.asarray(t), np.asarray(vy)
    s = np.flatnonzero(np.diff(np.sign(vy)) != 0)
    zeros = t[s] - vy[s] * (t[s + 1] - t[s]) / (vy[s + 1] - vy[s])  # linear interpolation
    measured = 2.0 * float(np.mean(np.diff(zeros)))
    assert measured == pytest.approx(period, rel=2e-3)
    assert np.abs(sim.state.angular_velocities).max() < 1e-9 * omega  # torques cancel
