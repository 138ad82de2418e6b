"""Multi-contact physics in runs: single-sphere self-consistent targets, explicit lag error,
runaway detection (standard MC) and bounded forces (advanced MC), stability under large dt
and deep compression. Units: E = 1, R = 0.5, rho = 1 (period of a contact ~ 7 time units)."""

from __future__ import annotations

import warnings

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
    # 6 platens, nu = 0.5: the explicit fixed point has no solution past x = 0.1114
    # (platens_loss_of_fixed_point; bracketed in test_standard_runaway_threshold_bracketed)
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


def fcc_law(ov, nu=0.5):
    """(a, c) of the standard-MC contact law F = a (delta + c F)^(3/2) of a uniformly
    compressed fcc lattice at overlap/R = ``ov``: a = (4/3) E* sqrt(R*), c = 2 S with S the
    summed kernel of the other 11 contacts of one sphere (both sides equal; kernel at the
    lens-middle contact points, independently checked against Boussinesq's field in
    test_boussinesq_independent.py)."""
    import itertools

    from mcdem import _core

    dirs = np.array(
        [v for v in itertools.product([-1, 0, 1], repeat=3) if sum(abs(c) for c in v) == 2], float
    )
    dirs /= np.linalg.norm(dirs, axis=1)[:, None]
    d, c0 = ov * R, dirs[0]
    S = sum(
        _core.boussinesq_influence(
            list(-e), list(-c0), list((R - d / 2) * e), list((R - d / 2) * c0), 0.0, E, nu, 1.0
        )
        for e in dirs[1:]
    )
    return 4 / 3 * E / (2 * (1 - nu**2)) * np.sqrt(R / 2), 2 * abs(S)


def platens_law(x, nu=0.5):
    """(a, c) of F = a (delta + c F)^(3/2) for one sphere pressed by 6 rigid platens, each
    at overlap x R: a = (4/3) E/(1 - nu^2) sqrt(R) (sphere on a rigid plane), c the summed
    kernel of the other 5 contacts (4 at 90 degrees, 1 at 180) on the sphere's side only (the
    platens are rigid), at the wall-plane contact points R (1 - x) e."""
    from mcdem import _core

    e0, h = np.array([0.0, 0.0, 1.0]), R * (1 - x)
    others = [np.eye(3)[0], -np.eye(3)[0], np.eye(3)[1], -np.eye(3)[1], -e0]
    S = sum(
        _core.boussinesq_influence(list(-e), list(-e0), list(h * e), list(h * e0), 0.0, E, nu, 1.0)
        for e in others
    )
    return 4 / 3 * E / (1 - nu**2) * np.sqrt(R), abs(S)


def loss_of_fixed_point(law) -> float:
    """overlap/R at which the standard-MC fixed point F = a (delta + c F)^(3/2) of ``law``
    (overlap/R -> (a, c)) disappears: the line and the curve stop intersecting where they
    touch, f' = 1, i.e. delta = 4 / (27 a^2 c^2); the explicit lagged iteration loses
    stability at the same point (its map's slope reaches 1). There the correction c F is
    2 delta."""
    from scipy.optimize import brentq

    def gap(x):
        a, c = law(x)
        return x * R - 4 / (27 * a**2 * c**2)

    return brentq(gap, 0.02, 0.3)


def fcc_loss_of_fixed_point(nu=0.5) -> float:
    return loss_of_fixed_point(lambda ov: fcc_law(ov, nu))


def platens_loss_of_fixed_point(nu=0.5) -> float:
    return loss_of_fixed_point(lambda x: platens_law(x, nu))


def lower_fixed_point(a, c, delta):
    """The smaller root of F = a (delta + c F)^(3/2) below the fold: the one the lagged
    iteration climbs to from F = 0 (the map is increasing)."""
    from scipy.optimize import brentq

    return brentq(
        lambda F: F - a * (delta + c * F) ** 1.5, 0.0, (4 / (9 * a**2 * c**2) - delta) / c
    )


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


def _run_standard(geometry, x, steps):
    """Standard explicit MC at overlap/R = x for ``steps`` steps: the largest contact force
    / (E R^2) and the largest correction / R it ends with."""
    mc = mcdem.MultiContact()
    if geometry == "fcc":
        ((_, fmax),) = compress_fcc(mc, [x], steps=steps)
        return fmax, None
    sim = platens(x, mc, axes=(0, 1, 2))
    sim.run(steps)
    return piston_force(sim), sim.diagnostics()["max_mc_ratio"]


@pytest.mark.parametrize("geometry", ["fcc", "platens"])
def test_standard_runaway_threshold_bracketed(geometry):
    """The standard model stops exactly at its closed-form loss of the fixed point
    (fcc_loss_of_fixed_point: 0.1133; platens_loss_of_fixed_point: 0.1114): 0.1 % below it
    1000 steps run and settle on the closed-form lower root of F = a (delta + c F)^(3/2)
    (measured to ~1e-12); 0.1 % above it the lagged iteration runs away (step ~300) and the
    guard stops the run with kind "multicontact" before anything is non-finite. Near the
    fold the correction reaches ~2 delta per side on the platens' sphere (0.21 R here), below
    the guard runaway_ratio = 0.25: the fold, not the guard value, sets the threshold."""
    law = fcc_law if geometry == "fcc" else platens_law
    crit = loss_of_fixed_point(law)
    assert crit == pytest.approx(0.1133 if geometry == "fcc" else 0.1114, abs=5e-4)
    below, above = crit * (1 - 1e-3), crit * (1 + 1e-3)
    fmax, ratio = _run_standard(geometry, below, 1000)
    a, c = law(below)
    want = lower_fixed_point(a, c, below * R)
    assert fmax == pytest.approx(want / (E * R * R), rel=1e-9)
    if ratio is not None:  # the sphere's one side carries the whole correction c F
        assert ratio == pytest.approx(c * want / R, rel=1e-9) and ratio < 0.25
    with pytest.raises(mcdem.SimulationError) as e:
        _run_standard(geometry, above, 1000)
    assert e.value.kind == "multicontact" and 0 < e.value.step < 1000
    assert "runaway" in str(e.value)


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
    """dt sweep on a dense jittered fcc (phi = 0.8), 200 steps, capped explicit and implicit
    advanced MC; each dt has one expected outcome (full sweep: benchmarks/mc_tradeoff.py):

    * 0.05: the stiffest contact gets dt sqrt(S/m*) = 0.042: runs, no warning;
    * 0.5: dt sqrt(S/m*) = 0.42, above the accuracy guard 0.3 (a TimestepWarning naming the
      pair) but below velocity Verlet's stability limit 2: runs, stays finite and the
      overlaps stay those of the small-dt run (max 0.127 R at the end, against a 0.5 guard);
    * 5.0: dt sqrt(S/m*) ~ 4 > 2: the first step overshoots; the capped explicit model
      stops on the overlap guard, the implicit one on its fixed point (no equilibrium at
      that overshoot), both at step 1 and never with NaN."""
    pk = jittered_fcc(2, 0.8, seed=1)
    for name, mc in (
        ("explicit", mcdem.MultiContact(mpr=0.1, action="cap")),
        ("implicit", mcdem.MultiContact(mode="implicit", mpr=0.1)),
    ):
        sim = mcdem.Simulation(
            mcdem.Box(pk.lower, pk.upper, pk.periodic),
            mcdem.ContactModel(restitution=0.5, multicontact=mc),
            dt=dt,
            force_dt=True,
        )
        sim.add_particles(pk.positions, pk.radii, MAT)
        if dt == 5.0:
            with pytest.raises(mcdem.SimulationError) as e:
                sim.run(200)
            want = "overlap" if name == "explicit" else "multicontact"
            assert e.value.kind == want and e.value.step == 1, (name, str(e.value))
            assert np.all(np.isfinite(sim.state.positions))
            continue
        with warnings.catch_warnings(record=True) as seen:
            warnings.simplefilter("always", mcdem.TimestepWarning)
            sim.run(200)
        dt_warnings = [w for w in seen if issubclass(w.category, mcdem.TimestepWarning)]
        omega_dt = sim.diagnostics()["max_omega_dt"]
        if dt == 0.05:
            assert not dt_warnings and omega_dt < 0.3
        else:
            assert len(dt_warnings) == 1 and "steps per period" in str(dt_warnings[0].message)
            assert 0.3 < omega_dt < 2.0
        assert np.all(np.isfinite(sim.state.positions))
        assert sim.observables()["max_overlap_ratio"] < 0.14


class _nullcontext:
    def __enter__(self):
        return self

    def __exit__(self, *a):
        return False
