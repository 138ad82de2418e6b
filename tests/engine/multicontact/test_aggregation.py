"""The aggregation stage: the engine's correction on a particle equals the direct sum of kernel
terms computed in Python from the contact geometry; API, determinism, zero-cost switch-off."""

from __future__ import annotations

import math

import numpy as np
import pytest

import mcdem
import mcdem.scenes.packing
from mcdem import _core

E, NU, R = 23.3e3, 0.4, 0.01
MAT = mcdem.Material(E, NU, 1000.0)


def fibonacci(m):
    k = np.arange(m) + 0.5
    z = 1 - 2 * k / m
    phi = math.pi * (1 + 5**0.5) * k
    s = np.sqrt(1 - z * z)
    return np.column_stack([s * np.cos(phi), s * np.sin(phi), z])


def star(m, walls=0, model_kw=None, contact_points="lens", r_sat=0.3 * R, rng=1):
    """Particle 0 (radius R) touched by m small satellites (which touch nothing else) and by
    `walls` platens (-z, +z, -x, ...)."""
    g = np.random.default_rng(rng)
    dirs = fibonacci(m) if m > 2 else np.array([[0, 0, 1.0], [0.6, 0, -0.8]])[:m]
    if m > 2 and walls == 0:
        dirs = dirs @ np.linalg.qr(g.normal(size=(3, 3)))[0]
    elif m > 2:  # keep the satellites clear of the platens (-z, +z, -x)
        d = fibonacci(48)
        dirs = d[(np.abs(d[:, 2]) < 0.4) & (d[:, 0] > 0.0)][:m]
    ov = g.uniform(0.02, 0.08, m) * r_sat
    xs = dirs * (R + r_sat - ov)[:, None]
    x = np.vstack([[0.0, 0.0, 0.0], xs])
    r = np.concatenate([[R], np.full(m, r_sat)])
    mc = mcdem.MultiContact(gamma=1.0, contact_points=contact_points)
    model = mcdem.ContactModel(multicontact=mc, **(model_kw or {}))
    sim = mcdem.Simulation(mcdem.Box((-3 * R,) * 3, (3 * R,) * 3), model, dt=1e-5, force_dt=True)
    sim.add_particles(x, r, MAT)
    planes = [((0, 0, -1), (0, 0, 1)), ((0, 0, 1), (0, 0, -1)), ((-1, 0, 0), (1, 0, 0))]
    for w in range(walls):
        p, nrm = planes[w]
        sim.add_wall(np.array(p) * R * (1 - g.uniform(0.01, 0.05)), nrm)
    return sim


def python_correction(sim, forces, contact_points="lens"):
    """Direct sum over particle 0's contacts of F_k K(k -> c), from contacts() geometry."""
    c = sim.contacts()
    r = sim.state.radii
    rows = np.flatnonzero((c["i"] == 0) | (c["j"] == 0))
    geo = []
    for q in rows:
        if c["j"][q] < 0:  # wall: normal points into the particle, branch = h n
            n_in = c["normal"][q]
            delta = c["overlap"][q]
            depth = r[0] - (delta if contact_points == "lens" else 0.0)
            geo.append((n_in, -depth * n_in, math.sqrt(r[0] * delta)))
        else:
            other = c["j"][q] if c["i"][q] == 0 else c["i"][q]
            n_in = c["normal"][q] if c["i"][q] == 0 else -c["normal"][q]
            delta = c["overlap"][q]
            depth = r[0] - (0.5 * delta if contact_points == "lens" else 0.0)
            reff = r[0] * r[other] / (r[0] + r[other])
            geo.append((n_in, -depth * n_in, math.sqrt(reff * delta)))
    out = np.zeros(len(rows))
    for ci in range(len(rows)):
        for k in range(len(rows)):
            if k == ci:
                continue
            nk, xk, ak = geo[k]
            nc, xc, _ = geo[ci]
            out[ci] += forces[rows[k]] * _core.boussinesq_influence(
                list(nk), list(nc), list(xk), list(xc), ak, E, NU, 1.0
            )
    return rows, out


@pytest.mark.parametrize("m, walls", [(1, 0), (0, 2), (2, 0), (12, 0), (30, 0), (8, 3)])
@pytest.mark.parametrize("contact_points", ["lens", "surface"])
def test_engine_sum_equals_direct_sum(m, walls, contact_points):
    sim = star(m, walls, contact_points=contact_points)
    sim.evaluate_forces()
    c0 = sim.contacts()
    # first evaluation: no previous forces -> no correction (zero-force sources)
    assert np.all(c0["correction"] == 0.0)
    f1 = np.einsum("ij,ij->i", c0["force"], c0["normal"])  # static: elastic normal forces
    sim.evaluate_forces()
    c = sim.contacts()
    rows, want = python_correction(sim, f1, contact_points)
    got = c["correction"][rows]  # satellites have one contact: their side is 0
    assert len(rows) == m + walls
    # the satellites touch only particle 0 (so the engine's value is particle 0's side alone)
    assert np.all(np.bincount(np.concatenate([c["i"], c["j"][c["j"] >= 0]]))[1:] == 1)
    if m + walls < 2:
        assert np.all(got == 0.0)
        return
    scale = np.abs(want).max()
    assert scale > 0
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12 * scale)


def test_hooke_and_hertz_use_the_same_corrections_for_equal_sources():
    # the correction depends only on geometry and the source forces, not on the normal law
    a = star(12, model_kw={"normal": mcdem.Hooke(stiffness=50.0)})
    a.evaluate_forces()
    fa = np.einsum("ij,ij->i", a.contacts()["force"], a.contacts()["normal"])
    a.evaluate_forces()
    rows, want = python_correction(a, fa)
    np.testing.assert_allclose(
        a.contacts()["correction"][rows], want, rtol=1e-12, atol=1e-12 * np.abs(want).max()
    )


def test_zero_force_contact_contributes_nothing():
    sim = star(3)
    # separate satellite 3 so it only sits in the skin: no force, no correction, no influence
    x = sim.state.positions.copy()
    x[3] *= 1.05
    sim.state.set_positions(x)
    sim.evaluate_forces()
    f1 = np.einsum("ij,ij->i", sim.contacts()["force"], sim.contacts()["normal"])
    sim.evaluate_forces()
    c = sim.contacts()
    assert set(c["j"][c["i"] == 0]) == {1, 2}
    rows, want = python_correction(sim, f1)
    np.testing.assert_allclose(c["correction"][rows], want, rtol=1e-12)


def test_api_modes_and_errors():
    assert mcdem.MultiContact(mode="implicit").mode is mcdem.MCMode.IMPLICIT
    assert mcdem.MultiContact(mode=mcdem.MCMode.EXPLICIT).mode is mcdem.MCMode.EXPLICIT
    assert mcdem.MultiContact(mpr=0.1, action="cap").advanced
    for bad in (
        {"mode": "semi"},
        {"gamma": -1.0},
        {"mpr": 0.0},
        {"mpr": float("nan")},
        {"scope": "x"},
        {"side": "x"},
        {"sign": "x"},
        {"action": "x"},
        {"contact_points": "x"},
        {"tolerance": 0.0},
        {"max_iterations": 0},
        {"relaxation": 1.5},
    ):
        with pytest.raises(mcdem.InputError):
            mcdem.MultiContact(**bad)
    m = mcdem.ContactModel(
        normal=mcdem.Hertz(), multicontact=mcdem.MultiContact(gamma=1.0, mode="explicit")
    )
    assert mcdem.ContactModel.from_dict(m.to_dict()) == m


def test_no_multicontact_pays_nothing():
    sim = star(12)
    sim.set_model(mcdem.ContactModel())
    sim.evaluate_forces()
    sim.evaluate_forces()
    d = sim.diagnostics()
    assert d["max_mc_ratio"] == 0.0 and d["n_switched"] == 0
    assert np.all(sim.contacts()["correction"] == 0.0)


def jittered_fcc(nc, phi, jitter=0.03, seed=0):
    """Periodic fcc block of 4 nc^3 polydisperse spheres (diameter ~1) at solid fraction phi."""
    g = np.random.default_rng(seed)
    base = np.array([[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]])
    cells = np.array([[i, j, k] for i in range(nc) for j in range(nc) for k in range(nc)])
    frac = (cells[:, None, :] + base[None]).reshape(-1, 3) / nc
    r = 0.5 * g.uniform(0.95, 1.05, len(frac))
    L = (np.sum(4 / 3 * np.pi * r**3) / phi) ** (1 / 3)
    x = (frac + g.normal(scale=jitter / L, size=frac.shape)) % 1.0 * L
    return mcdem.scenes.packing.Packing(x, r, (0.0, 0.0, 0.0), (L, L, L), (True, True, True))


@pytest.fixture(scope="module")
def dense():
    return jittered_fcc(2, 0.74)


def dense_simulation(pk, mc, poisson_ratio=0.5):
    """The periodic block ``pk`` with friction 0.3, restitution 0.5 and the multi-contact model
    ``mc``, small random velocities (seed 0)."""
    sim = mcdem.Simulation(
        mcdem.Box(pk.lower, pk.upper, pk.periodic),
        mcdem.ContactModel(restitution=0.5, friction=0.3, multicontact=mc),
        dt=0.02,
        force_dt=True,
    )
    sim.add_particles(
        pk.positions,
        pk.radii,
        mcdem.Material(1.0, poisson_ratio, 1.0),
        velocities=np.random.default_rng(0).normal(scale=1e-3, size=(pk.n, 3)),
    )
    return sim


def _run_dense(pk, mc, threads):
    sim = dense_simulation(pk, mc)
    with mcdem.parallel.num_threads(threads):
        sim.run(30)
    return sim.state.positions.copy(), sim.contacts()["correction"].copy(), sim.diagnostics()


@pytest.mark.parametrize(
    "mc",
    [
        mcdem.MultiContact(),
        mcdem.MultiContact(mpr=0.05, action="cap"),
        mcdem.MultiContact(mode="implicit", mpr=0.1, tolerance=1e-9),
        mcdem.MultiContact(mpr=0.05, side="combined", scope="term"),
    ],
    ids=["std-explicit", "adv-cap", "adv-implicit", "adv-combined-term"],
)
def test_bit_identical_1_vs_2_threads(dense, mc):
    x1, c1, d1 = _run_dense(dense, mc, 1)
    x2, c2, d2 = _run_dense(dense, mc, 2)
    assert np.array_equal(x1, x2) and np.array_equal(c1, c2)
    assert d1["max_mc_ratio"] == d2["max_mc_ratio"] and d1["mc_particle"] == d2["mc_particle"]
    assert np.any(c1 != 0.0)
