"""Lees–Edwards boundaries of the core (box.hpp, neighbor.cpp, simulation.cpp).

Convention (box.hpp): flow u = g (y - y_lo) e_x; images across y are shifted by
offset = g L_y t (mod L_x) and move with +- g L_y.
"""

from __future__ import annotations

import numpy as np
import pytest

import mcdem
from mcdem.analysis.stats import blocking_error
from mcdem.scenes.shear import ShearParams, build_simulation, load_packing

MAT = mcdem.Material(1.0, 0.3, 1.0)


def _box(L, g, offset=0.0):
    return mcdem.Box((0.0, 0.0, 0.0), (L, L, L), (True, True, True), shear_rate=g)


def test_free_particle_images_and_crossings_over_long_times():
    """A free particle crossing y many times (the offset wraps past L_x several times)
    sits exactly at the LE image of its unfolded straight-line trajectory."""
    L, g, dt = 5.0, 0.37, 0.01
    sim = mcdem.Simulation(_box(L, g), mcdem.ContactModel(), dt=dt, force_dt=True)
    x0 = np.array([[1.0, 2.5, 2.0]])
    v0 = np.array([[0.3, 2.3137, -0.7071]])
    sim.add_particles(x0, [0.5], MAT, velocities=v0)
    n_cross, n_wrap_offset = 0, 0
    for c in range(40):
        sim.run(250)
        t = 250 * (c + 1) * dt  # exact; sim.time accumulates dt with round-off
        xu = x0[0] + v0[0] * t  # unfolded lab-frame trajectory
        x = np.asarray(sim.state.positions)[0]
        k = np.round((xu[1] - x[1]) / L)  # images crossed upwards
        assert 0.0 <= x[1] <= L and abs(xu[1] - k * L - x[1]) < 1e-9
        offset = (g * L * t) % L
        expect = np.array([(xu[0] - k * offset) % L, xu[1] - k * L, xu[2] % L])
        dx = x - expect
        dx -= L * np.round(dx / L)
        assert np.max(np.abs(dx)) < 1e-9, (t, x, expect)
        v = np.asarray(sim.state.velocities)[0]
        assert v[0] == pytest.approx(v0[0, 0] - k * g * L, abs=1e-12)
        assert sim.shear_offset == pytest.approx(offset, abs=1e-9)
        n_cross = int(k)
        n_wrap_offset = int(g * L * t // L)
    assert n_cross >= 40 and n_wrap_offset >= 10


def _pair_sim(L, g, xi, xj, vi, vj, offset_time, friction=0.5):
    model = mcdem.ContactModel(normal=mcdem.Hertz(), restitution=0.5, friction=friction)
    sim = mcdem.Simulation(_box(L, g), model, dt=0.02, force_dt=True, skin=0.1)
    # advance the offset without particles in the way: a far-away idle particle is not
    # needed; we set the time by running an empty box is not possible, so set the offset
    sim._core.set_box(sim.box._to_core((g * L * offset_time) % L))
    sim.add_particles(np.array([xi, xj]), [0.5, 0.5], MAT, velocities=np.array([vi, vj]))
    return sim


def test_contact_across_y_boundary_equals_interior_contact():
    """The same pair (relative position and relative velocity) straddling the moving
    y boundary and in the box interior gives the same forces, torques and tangential
    history at every step of a frictional, damped collision."""
    L, g, t_off = 6.0, 0.2, 7.3
    off = (g * L * t_off) % L
    # i near the top, j near the bottom; j's image (+L_y) sits at x_j + off, v_j + g L
    xi = np.array([3.0, L - 0.3, 3.0])
    rel = np.array([0.15, -0.95, 0.1])  # x_j(image) - x_i, overlap ~0.03
    img = xi + rel
    xj = np.array([(img[0] - off) % L, img[1] - L, img[2]])
    vi = np.array([0.02, -0.03, 0.01])
    vj_img = np.array([0.05, 0.04, -0.02])
    vj = vj_img - np.array([g * L, 0, 0])
    a = _pair_sim(L, g, xi, xj, vi, vj, t_off)
    # interior: same relative geometry, same velocities, away from the boundaries
    shift = np.array([0.0, -2.0, 0.0])
    b = _pair_sim(L, g, xi + shift, img + shift, vi, vj_img, t_off)
    a.evaluate_forces()
    b.evaluate_forces()
    for step in range(60):
        fa, fb = np.asarray(a.state.forces), np.asarray(b.state.forces)
        assert np.abs(fa[0]).max() > 0 or step > 0
        np.testing.assert_allclose(fa, fb, rtol=1e-8, atol=1e-12 * np.abs(fb).max() + 1e-16)
        np.testing.assert_allclose(
            a.state.torques,
            b.state.torques,
            rtol=1e-8,
            atol=1e-12 * (np.abs(b.state.torques).max() + 1e-30),
        )
        a.run(1)
        b.run(1)
    ca, cb = a.contacts(), b.contacts()
    assert len(ca["i"]) == len(cb["i"])


@pytest.fixture(scope="module")
def dense_run():
    """A dense frictional LE run (N=300, phi=0.7, gamma_dot* = 0.02), 2 units of strain."""
    p = ShearParams(phi=0.7, shear_rate_star=0.02, n=300, friction=0.3, restitution=0.5)
    x, r, L = load_packing(p)
    sim = build_simulation(p, x, r, L)
    return p, sim


def _peculiar_momentum(sim):
    v = np.array(sim.state.velocities)
    y = np.asarray(sim.state.positions)[:, 1]
    v[:, 0] -= sim.box.shear_rate * (y - sim.box.lower[1])
    return np.asarray(sim.state.masses) @ v


def test_momentum_conservation_frictional_dissipative(dense_run):
    """Pair forces cancel across the moving boundary, so with P_y = 0 the peculiar
    momentum sum m (v - g (y - y_lo) e_x) is conserved to round-off (e < 1, mu > 0),
    although every crossing changes the lab v_x by -+ g L_y."""
    p, sim = dense_run
    m = np.asarray(sim.state.masses)
    v = np.asarray(sim.state.velocities)
    v[:, 1] -= (m @ v[:, 1]) / m.sum()
    v[:, 2] -= (m @ v[:, 2]) / m.sum()
    sim.evaluate_forces()
    p0 = _peculiar_momentum(sim)
    scale = float(m @ np.linalg.norm(v, axis=1))
    sim.run(1500)
    p1 = _peculiar_momentum(sim)
    assert np.abs(p1 - p0).max() < 1e-10 * scale, (p0, p1)


def test_neighbour_search_matches_brute_force_after_many_steps(dense_run):
    """After the offset has wrapped (strain > L_x / L_y), the engine's contacts equal a
    brute-force LE minimum-image search, with the same overlaps."""
    p, sim = dense_run
    L = sim.box.lengths[0]
    target = 1.3  # strain (offset wraps past L_x at strain 1)
    g = sim.box.shear_rate
    n = int(max(0.0, target / g - sim.time) / sim.dt) + 1
    sim.run(n)
    assert sim.time * g > 1.0
    x = np.asarray(sim.state.positions)
    r = np.asarray(sim.state.radii)
    off = sim.shear_offset
    d = x[:, None, :] - x[None, :, :]
    ky = np.round(d[..., 1] / L)
    d[..., 1] -= ky * L
    d[..., 0] -= ky * off
    d[..., 0] -= L * np.round(d[..., 0] / L)
    d[..., 2] -= L * np.round(d[..., 2] / L)
    dist = np.linalg.norm(d, axis=2)
    ov = r[:, None] + r[None, :] - dist
    ii, jj = np.nonzero(np.triu(ov > 0, 1))
    brute = dict(zip(zip(ii.tolist(), jj.tolist()), ov[ii, jj]))
    c = sim.contacts()
    eng = {(min(a, b), max(a, b)): o for a, b, o in zip(c["i"], c["j"], c["overlap"]) if b >= 0}
    assert set(eng) == set(brute)
    assert len(eng) > 0.5 * 6 * len(r) / 2
    for k, o in eng.items():
        assert o == pytest.approx(brute[k], rel=1e-9, abs=1e-12)
    # crossings happened: some contacts straddle the y boundary
    dy = np.abs(x[list(k[0] for k in eng), 1] - x[list(k[1] for k in eng), 1])
    assert np.any(dy > L / 2)


def test_velocity_profile_linear_and_frictionless_stress_symmetric():
    """Time-averaged v_x(y) of a dense run has the imposed slope within its error bar;
    frictionless contact stress is symmetric (central forces: to round-off)."""
    p = ShearParams(phi=0.7, shear_rate_star=0.02, n=300, friction=0.0, restitution=0.5)
    x, r, L = load_packing(p)
    sim = build_simulation(p, x, r, L)
    g = p.shear_rate_star
    slopes, asym, sxy = [], [], []
    n_per = int(0.02 / (g * sim.dt)) + 1
    for _ in range(100):  # 2 units of strain
        sim.run(n_per)
        y = np.asarray(sim.state.positions)[:, 1]
        vx = np.asarray(sim.state.velocities)[:, 0]
        slopes.append(np.polyfit(y, vx, 1)[0])
        s = sim.observables()["stress"]
        asym.append(s[0, 1] - s[1, 0])
        sxy.append(s[0, 1])
    sl = np.asarray(slopes[25:])
    err = blocking_error(sl, min_blocks=8)[0]
    assert abs(sl.mean() - g) < 3 * err + 1e-3 * g, (sl.mean(), err)
    assert np.max(np.abs(asym)) < 1e-10 * np.max(np.abs(sxy))
    assert np.mean(sxy) < 0  # compression-positive sigma_xy < 0 under positive shear
