"""Head-on and oblique Hertz collisions against closed forms.

* The restitution measured in a head-on collision equals the input (within 1% at
  dt = t_c/50), for sphere–sphere and sphere–wall, independent of the impact speed: the
  damping coefficient is solved from the exact e(zeta) map of the damped Hertz oscillator
  (``cpp/include/mcdem/contact/damping.hpp``).
* The elastic contact duration equals t_c = 2.868 (m*^2 / (R* E*^2 v))^(1/5)
  (Johnson, Contact Mechanics, 1985, §11.4).
* Oblique impact of a sphere on a wall with Coulomb friction: never an energy gain; in the
  gross-sliding regime tan(theta) > (7/2) mu (1 + e) (Maw, Barber & Fawcett, Wear 38 (1976)
  101; Thornton, Cummins & Cleary, Powder Technol. 233 (2013) 30) the rebound is
  v_t' = v_t - mu (1+e) v_n and omega r = (5/2) mu (1+e) v_n; below it the tangential
  impulse is less than the Coulomb bound.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import mcdem

R = 0.01
MAT = mcdem.Material(youngs_modulus=1.0e7, poisson_ratio=0.3, density=1000.0)
MASS = MAT.density * 4.0 / 3.0 * math.pi * R**3


def t_hertz(m_eff: float, r_eff: float, e_eff: float, v: float) -> float:
    return 2.868 * (m_eff**2 / (r_eff * e_eff**2 * v)) ** 0.2


def t_pair(v: float) -> float:
    return t_hertz(0.5 * MASS, 0.5 * R, mcdem.effective_modulus(MAT, MAT), v)


def t_wall(v: float) -> float:
    return t_hertz(MASS, R, mcdem.effective_modulus(MAT), v)


def _open_box():
    return mcdem.Box(lower=(-1, -1, -1), upper=(1, 1, 1))


def pair_collision(e: float, v: float, steps_per_tc: float = 50.0):
    """Two equal spheres approaching at relative speed v, touching at t = 0. Returns
    (measured e, contact duration by linear interpolation of the overlap's zero)."""
    dt = t_pair(v) / steps_per_tc
    sim = mcdem.Simulation(_open_box(), mcdem.ContactModel(restitution=e), dt=dt)
    x = np.array([[-R, 0, 0], [R, 0, 0]])
    sim.add_particles(x, np.full(2, R), MAT, velocities=[[0.5 * v, 0, 0], [-0.5 * v, 0, 0]])
    gap = lambda: float(np.linalg.norm(np.diff(sim.state.positions, axis=0))) - 2 * R  # noqa: E731
    return _measure(
        sim, gap, lambda: sim.state.velocities[0, 0] - sim.state.velocities[1, 0], v, dt
    )


def wall_collision(e: float, v: float, steps_per_tc: float = 50.0):
    dt = t_wall(v) / steps_per_tc
    sim = mcdem.Simulation(_open_box(), mcdem.ContactModel(restitution=e), dt=dt)
    sim.add_wall(point=(0, 0, 0), normal=(0, 0, 1))
    sim.add_particles([[0, 0, R]], [R], MAT, velocities=[[0, 0, -v]])
    gap = lambda: float(sim.state.positions[0, 2]) - R  # noqa: E731
    return _measure(sim, gap, lambda: -sim.state.velocities[0, 2], v, dt)


def _measure(sim, gap, approach_speed, v0, dt):
    g_prev, t_prev = gap(), 0.0
    for _ in range(100000):
        sim.run(1)
        g = gap()
        if g > 0.0 and g_prev <= 0.0 and sim.step > 2:
            # zero of the (locally linear) gap between the two last steps
            t_end = t_prev + dt * (-g_prev) / (g - g_prev)
            sim.run(2)
            return -approach_speed() / v0, t_end
        g_prev, t_prev = g, sim.time
    raise AssertionError("collision did not end")


@pytest.mark.parametrize("e", [0.3, 0.6, 0.9])
def test_head_on_restitution_pair(e):
    e_meas, _ = pair_collision(e, 1.0)
    assert e_meas == pytest.approx(e, rel=0.01)


@pytest.mark.parametrize("e", [0.3, 0.6, 0.9])
def test_restitution_converges_to_the_input_as_dt_shrinks(e):
    """The damping coefficient is solved from the exact e(zeta) map, so the only error left
    is the time discretisation. The damping force ~ delta^(1/4) at first touch makes it first
    order in dt (measured at t_c/50: -2.0e-3, +2.7e-3, +5.5e-4 for e = 0.3, 0.6, 0.9); the
    first-order extrapolation of t_c/3200 and t_c/6400 recovers e to 1e-5."""
    coarse = pair_collision(e, 1.0, steps_per_tc=3200)[0]
    fine = pair_collision(e, 1.0, steps_per_tc=6400)[0]
    assert abs(fine - e) < 3e-5
    assert abs(2 * fine - coarse - e) < 1e-5


@pytest.mark.parametrize("e", [0.3, 0.6, 0.9])
def test_head_on_restitution_wall(e):
    e_meas, _ = wall_collision(e, 1.0)
    assert e_meas == pytest.approx(e, rel=0.01)


def test_restitution_independent_of_velocity():
    for e in (0.3, 0.9):
        meas = [pair_collision(e, v)[0] for v in (0.05, 0.5, 5.0)]
        assert max(meas) - min(meas) <= 0.01 * e, meas
        meas_w = [wall_collision(e, v)[0] for v in (0.05, 5.0)]
        assert max(meas_w) - min(meas_w) <= 0.01 * e, meas_w


@pytest.mark.parametrize("v", [0.1, 1.0, 4.0])
def test_elastic_contact_duration_hertz(v):
    e_meas, t_c = pair_collision(1.0, v)
    assert e_meas == pytest.approx(1.0, abs=1e-3)
    assert t_c == pytest.approx(t_pair(v), rel=0.01)
    _, t_w = wall_collision(1.0, v)
    assert t_w == pytest.approx(t_wall(v), rel=0.01)
    # the package helper agrees with the formula
    assert mcdem.hertz_collision_time(R, MAT, v) == pytest.approx(t_pair(v), rel=1e-3)


# ---------------------------------------------------------------- oblique impacts ---------

MU, E_OBL, VN = 0.2, 0.8, 0.5
THRESHOLD = 3.5 * MU * (1 + E_OBL)  # tan(theta) above which the sphere slides throughout


def oblique_impact(tan_theta: float):
    """Sphere hitting a rigid wall (normal +z) with v_n = VN, v_t = tan_theta VN along x.
    Returns pre/post (v_x, v_z, omega_y) and pre/post kinetic + rotational energy."""
    v_t = tan_theta * VN
    dt = t_wall(VN) / 100
    model = mcdem.ContactModel(restitution=E_OBL, friction=MU)
    sim = mcdem.Simulation(_open_box(), model, dt=dt)
    sim.add_wall(point=(0, 0, 0), normal=(0, 0, 1))
    sim.add_particles([[0, 0, R * 1.000001]], [R], MAT, velocities=[[v_t, 0, -VN]])
    o = sim.observables()
    e0 = o["kinetic_energy"] + o["rotational_energy"]
    steps = int(3 * t_wall(VN) / dt)
    sim.run(steps)
    assert sim.state.positions[0, 2] > R  # rebounded, contact over
    o = sim.observables()
    e1 = o["kinetic_energy"] + o["rotational_energy"]
    v = sim.state.velocities[0]
    w = sim.state.angular_velocities[0]
    return v_t, v, w, e0, e1


@pytest.mark.parametrize("tan_theta", [0.1, 0.5, 1.0, 1.5, 3.0, 6.0])
def test_oblique_impact_no_energy_gain(tan_theta):
    _, v, _, e0, e1 = oblique_impact(tan_theta)
    assert e1 <= e0
    assert v[2] == pytest.approx(E_OBL * VN, rel=0.01)  # normal rebound unaffected by friction


@pytest.mark.parametrize("tan_theta", [1.6, 3.0, 6.0])
def test_oblique_impact_gross_sliding(tan_theta):
    assert tan_theta > THRESHOLD
    v_t, v, w, _, _ = oblique_impact(tan_theta)
    jt = MU * (1 + E_OBL) * VN  # Coulomb: tangential impulse / m = mu * normal impulse / m
    assert v[0] == pytest.approx(v_t - jt, rel=0.01)
    assert w[1] * R == pytest.approx(2.5 * jt, rel=0.02)
    assert v[0] - w[1] * R > 0  # still slipping at separation


@pytest.mark.parametrize("tan_theta", [0.3, 0.8])
def test_oblique_impact_below_sliding_threshold(tan_theta):
    assert tan_theta < THRESHOLD
    v_t, v, w, _, _ = oblique_impact(tan_theta)
    jt_coulomb = MU * (1 + E_OBL) * VN
    jt = v_t - v[0]
    assert 0 < jt < 0.97 * jt_coulomb  # sticking phases: less than the full Coulomb impulse
    # angular impulse: I w = integral (r - delta) F_t dt, the lever arm is the centre–contact
    # distance (r - delta), so w r / (2.5 jt) sits slightly below 1 (delta_max / r ~ 3% here)
    assert w[1] * R == pytest.approx(2.5 * jt, rel=0.03)
    assert w[1] * R < 2.5 * jt
    # rebound contact-point slip is much smaller than the incoming one (near rolling)
    assert abs(v[0] - w[1] * R) < 0.5 * v_t
