"""Multi-contact physics in runs: single-sphere self-consistent targets, explicit lag error,
runaway detection (standard MC) and bounded forces (advanced MC), stability under large dt
and deep compression. Units: E = 1, R = 0.5, rho = 1 (period of a contact ~ 7 time units)."""

from __future__ import annotations

import numpy as np
import pytest
from test_aggregation import jittered_fcc

import mcdem

E, R = 1.0, 0.5
MAT = mcdem.Material(E, 0.5, 1.0)
TARGETS_MC = {0.01: 0.00190, 0.05: 0.02328, 0.10: 0.07113, 0.20: 0.22823}
TARGETS_HERTZ = {0.01: 0.00178, 0.05: 0.01988, 0.10: 0.05622, 0.20: 0.15901}


def platens(x, mc, axes=(2,), dt=0.05, speed=0.0, eta=0.0):
    model = mcdem.ContactModel(restitution=0.5, multicontact=mc)
    sim = mcdem.Simulation(
        mcdem.Box((-2,) * 3, (2,) * 3), model, dt=dt, force_dt=True, background_damping=eta
    )
    sim.add_particles([[0.0, 0.0, 0.0]], [R], MAT)
    for a in axes:
        for s in (-1.0, 1.0):
            p = np.zeros(3)
            p[a] = s * R * (1 - x)
            sim.add_wall(p, -s * np.eye(3)[a], velocity=-s * speed * np.eye(3)[a])
    return sim


def piston_force(sim):
    return float(np.linalg.norm(sim.wall_forces()[-1])) / (E * R * R)


@pytest.mark.parametrize("x", sorted(TARGETS_MC))
def test_single_sphere_implicit_reaches_targets(x):
    mc = mcdem.MultiContact(gamma=1.0, mode="implicit", contact_points="surface")
    sim = platens(x, mc, eta=0.5)
    sim.run(400)
    assert piston_force(sim) == pytest.approx(TARGETS_MC[x], rel=5e-3)
    assert sim.diagnostics()["implicit_residual"] <= 1e-10
    hz = platens(x, None)
    hz.run(5)
    assert piston_force(hz) == pytest.approx(TARGETS_HERTZ[x], rel=5e-3)


@pytest.mark.parametrize("x", [0.05, 0.2])
def test_single_sphere_lens_points_match_their_fixed_point(x):
    from scipy.optimize import brentq

    b = 1.5 * 2 / (2 * np.pi * 2 * (1 - x))  # K(180 deg) E R at d = 2 R (1 - x), nu = 0.5
    want = brentq(lambda F: F - (16 / 9) * (x + b * F) ** 1.5, 0.0, 1.0)
    sim = platens(x, mcdem.MultiContact(mode="implicit"))
    sim.run(5)
    assert piston_force(sim) == pytest.approx(want, rel=1e-9)


@pytest.mark.parametrize("mode, tol", [("implicit", 5e-3), ("explicit", 5e-3)])
def test_moving_platens_quasi_static(mode, tol):
    """Platens approach at 2e-4 per unit time each (x from 0 to 0.1 in 250 t ~ 35 contact
    periods), dt = 0.05. Measured deviation from the quasi-static target at x = 0.1: implicit
    ~0.1%, explicit ~0.1% (the one-step lag costs ~dF/dt dt ~ 1e-5 relative)."""
    speed, dt = 2e-4, 0.05
    sim = platens(0.0, mcdem.MultiContact(mode=mode, contact_points="surface"), dt=dt, speed=speed)
    n = int(round(0.1 * R / speed / dt))
    sim.run(n)
    x = 1 - sim.wall_point(1)[2] / R
    assert x == pytest.approx(0.1, rel=1e-6)
    assert piston_force(sim) == pytest.approx(TARGETS_MC[0.10], rel=tol)


def test_hydrostatic_runaway_standard_raises():
    # 6 platens, nu = 0.5: the explicit fixed point has no solution past x ~ 0.14
    sim = platens(0.16, mcdem.MultiContact(), axes=(0, 1, 2))
    with pytest.raises(mcdem.SimulationError) as e:
        sim.run(200)
    assert e.value.kind == "multicontact"
    assert e.value.step == 4 and e.value.particles[0] == 0
    assert "particle 0" in str(e.value) and "step 4" in str(e.value)
    assert np.all(np.isfinite(sim.state.positions))


@pytest.mark.parametrize("action", ["fallback", "cap"])
def test_hydrostatic_advanced_bounded(action):
    sim = platens(0.16, mcdem.MultiContact(mpr=0.1, action=action), axes=(0, 1, 2))
    f = []
    for _ in range(100):
        sim.run(1)
        f.append(piston_force(sim))
    f = np.array(f)
    bound = (16 / 9) * (0.16 + 0.1) ** 1.5  # Hertz at delta + delta_max
    assert np.all(np.isfinite(f)) and f.max() <= bound * (1 + 1e-12)
    if action == "cap":  # continuous: settles on one value
        assert np.ptp(f[-50:]) < 1e-12
    else:  # the discontinuous switch chatters between the pairwise and the MC force
        assert np.ptp(f[-50:]) > 0.3 * f.max()


def compress_fcc(mc, overlaps, nc=2, steps=40):
    """Periodic fcc (no jitter, monodisperse R = 0.5) compressed affinely; yields overlap/R
    and the max contact force / (E R^2) after each stage."""
    pk = jittered_fcc(nc, 0.5, jitter=0.0)
    r = np.full(pk.n, R)
    a0 = pk.upper[0] / nc
    model = mcdem.ContactModel(restitution=0.5, multicontact=mc)
    sim = mcdem.Simulation(
        mcdem.Box(pk.lower, pk.upper, pk.periodic), model, dt=0.05, force_dt=True
    )
    sim.add_particles(pk.positions / pk.upper[0] * a0 * nc, r, MAT)
    for ov in overlaps:
        a = R * (2 - ov) * np.sqrt(2)  # nearest neighbour distance a/sqrt(2) = 2R - ov R
        sim.set_box(mcdem.Box((0, 0, 0), (a * nc,) * 3, (True,) * 3), scale_positions=True)
        sim.run(steps)
        c = sim.contacts()
        yield ov, np.abs(np.einsum("ij,ij->i", c["force"], c["normal"])).max() / (E * R * R)


def fcc_loss_of_fixed_point(nu=0.5) -> float:
    """overlap/R at which the standard-MC fixed point of a uniformly compressed fcc lattice
    disappears. Each contact has force F = a (delta + c F)^(3/2), a = (4/3) E* sqrt(R*), with
    c = 2 S the summed kernel of the other 11 contacts of both spheres (both sides equal;
    kernel at the lens-middle contact points, independently checked against Boussinesq's
    field in test_boussinesq_independent.py). The line and the curve stop intersecting
    where they touch: f' = 1, i.e. delta = 4 / (27 a^2 c^2); the explicit lagged iteration
    loses stability at the same point (its map's slope reaches 1)."""
    import itertools

    from scipy.optimize import brentq

    from mcdem import _core

    dirs = np.array(
        [v for v in itertools.product([-1, 0, 1], repeat=3) if sum(abs(c) for c in v) == 2], float
    )
    dirs /= np.linalg.norm(dirs, axis=1)[:, None]
    a = 4 / 3 * E / (2 * (1 - nu**2)) * np.sqrt(R / 2)

    def gap(ov):
        d, c0 = ov * R, dirs[0]
        S = sum(
            _core.boussinesq_influence(
                list(-e), list(-c0), list((R - d / 2) * e), list((R - d / 2) * c0), 0.0, E, nu, 1.0
            )
            for e in dirs[1:]
        )
        return d - 4 / (27 * a**2 * (2 * S) ** 2)

    return brentq(gap, 0.02, 0.3)


def test_fcc_standard_runaway_at_the_loss_of_the_fixed_point():
    seen = []
    with pytest.raises(mcdem.SimulationError) as e:
        for ov, _ in compress_fcc(mcdem.MultiContact(), np.arange(0.02, 0.2, 0.01)):
            seen.append(ov)
    assert e.value.kind == "multicontact"
    assert e.value.particles[0] >= 0 and e.value.step > 0
    last = max(seen, default=0)
    crit = fcc_loss_of_fixed_point()  # 0.1133 for nu = 0.5, gamma = 1
    print("fcc standard MC: last good overlap/R", last, "closed form", crit, "step", e.value.step)
    # the run stops in the compression stage that crosses the closed-form value (stages 0.01)
    assert last <= crit + 1e-9 < last + 0.01 + 1e-9
    assert abs(crit - 0.1133) < 5e-4


@pytest.mark.parametrize("action", ["fallback", "cap"])
def test_fcc_advanced_carries_on(action):
    out = list(
        compress_fcc(mcdem.MultiContact(mpr=0.1, action=action), np.arange(0.02, 0.21, 0.02))
    )
    assert out[-1][0] == pytest.approx(0.2)
    for ov, fmax in out:
        # bounded: below a Hertz contact at delta + 2 delta_max (both sides capped)
        assert (
            np.isfinite(fmax)
            and fmax <= (4 / 3) * (1 / 1.5) * np.sqrt(0.5) * (ov + 0.2) ** 1.5 + 1e-12
        )


def _implicit_capped(tol):
    pk = jittered_fcc(2, 0.74)
    mc = mcdem.MultiContact(mode="implicit", tolerance=tol, mpr=0.1, action="cap")
    sim = mcdem.Simulation(
        mcdem.Box(pk.lower, pk.upper, pk.periodic),
        mcdem.ContactModel(restitution=0.5, multicontact=mc),
        dt=0.02,
        force_dt=True,
    )
    sim.add_particles(
        pk.positions,
        pk.radii,
        MAT,
        velocities=np.random.default_rng(0).normal(scale=1e-3, size=(pk.n, 3)),
    )
    return sim


def test_implicit_iteration_that_improves_keeps_its_relaxation():
    sim = _implicit_capped(1e-10)
    sim.run(5)
    d = sim.diagnostics()
    assert d["implicit_residual"] <= 1e-10 and d["implicit_relaxation"] == 1.0


def test_implicit_stalled_iteration_halves_relaxation_then_stops_with_it_in_the_message():
    """A tolerance below round-off can never be met: the residual stalls at ~1e-16, the
    relaxation is halved every 10 stalled iterations down to 1/64 (a capped law's cycling
    iterate is what this is for: see MultiContactStage::run), then the run stops with a
    diagnosis that says so."""
    sim = _implicit_capped(1e-17)
    with pytest.raises(mcdem.SimulationError) as e:
        sim.run(3)
    assert e.value.kind == "multicontact"
    assert "did not converge" in str(e.value) and "relaxation reduced to 0.015625" in str(e.value)


@pytest.mark.parametrize("dt", [0.05, 0.5, 5.0])
def test_large_dt_is_caught(dt):
    """dt sweep on a dense jittered fcc (phi = 0.8): small dt runs, large dt must end in a
    SimulationError (never NaN). Full sweep: benchmarks/mc_tradeoff.py."""
    pk = jittered_fcc(2, 0.8, seed=1)
    for mc in (
        mcdem.MultiContact(mpr=0.1, action="cap"),
        mcdem.MultiContact(mode="implicit", mpr=0.1),
    ):
        sim = mcdem.Simulation(
            mcdem.Box(pk.lower, pk.upper, pk.periodic),
            mcdem.ContactModel(restitution=0.5, multicontact=mc),
            dt=dt,
            force_dt=True,
        )
        sim.add_particles(pk.positions, pk.radii, MAT)
        try:
            sim.run(200)
        except mcdem.SimulationError as e:
            assert dt > 0.1, f"dt = {dt} should be stable: {e}"
            assert e.kind in ("multicontact", "overlap", "nan")
        else:
            assert dt <= 0.5
            assert np.all(np.isfinite(sim.state.positions))


class _nullcontext:
    def __enter__(self):
        return self

    def __exit__(self, *a):
        return False
