"""Nonlocal quasi-static packing solver: analytic single-sphere and lattice answers, force
balance, Newton's third law, lost-equilibrium detection, a short 514-sphere compression."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq

from mcdem.reference.compress_packing import compress_packing
from mcdem.reference.geometry import ReferenceBox as Box
from mcdem.reference.geometry import jittered_fcc_packing
from mcdem.reference.kernels import HalfSpaceKernel, sphere_closed_form
from mcdem.reference.nonlocal_solver import EquilibriumLost, NonlocalSolver
from mcdem.scenes.hydrogel514 import reference_compression as compress_hydrogel514

E = 23.3e3
R = 0.01


def one_sphere(x, kernel, nu=0.5, contact_points="surface"):
    """One sphere between two platens, overlap x R per platen: F/(E R^2) on the piston."""
    h = 2 * R * (1 - x)
    box = Box([-5 * R, -5 * R, 0.0], [5 * R, 5 * R, h])
    s = NonlocalSolver([R], E, nu, kernel, contact_points=contact_points)
    st = s.solve(np.array([[0.2 * R, -0.1 * R, 0.5 * h + 0.003 * R]]), box)
    return st


@pytest.mark.parametrize("x", [0.01, 0.05, 0.1, 0.2])
def test_one_sphere_plain_hertz(x):
    st = one_sphere(x, None)
    want = (4 / 3) * (E / (1 - 0.25)) * np.sqrt(R) * (x * R) ** 1.5
    assert st.wall_forces[5] == pytest.approx(want, rel=1e-9)
    assert st.wall_forces[4] == pytest.approx(want, rel=1e-9)
    np.testing.assert_allclose(st.positions[0, 2], R * (1 - x), rtol=1e-10)


@pytest.mark.parametrize(
    "x, target", [(0.01, 0.00190), (0.05, 0.02328), (0.10, 0.07113), (0.20, 0.22823)]
)
def test_one_sphere_halfspace_self_consistent_targets(x, target):
    st = one_sphere(x, HalfSpaceKernel(1.0))
    assert st.wall_forces[5] / (E * R * R) == pytest.approx(target, rel=5e-3)


@pytest.mark.parametrize("x", [0.05, 0.2])
def test_one_sphere_lens_contact_points(x):
    # "lens": contact points on the wall planes, d = 2 R (1 - x): scalar fixed point
    st = one_sphere(x, HalfSpaceKernel(1.0), contact_points="lens")
    b = sphere_closed_form(np.pi, 1.0, 1.0, 0.5) / (1 - x)
    a = (4 / 3) / 0.75
    F = brentq(lambda F: F - a * (x + b * F) ** 1.5, 0.0, 1.0)
    assert st.wall_forces[5] / (E * R * R) == pytest.approx(F, rel=1e-8)


def fcc_fixed_point(x, nu=0.5, gamma=1.0):
    """Isotropic fcc, overlap x R on all 12 contacts: F/(E R^2) (lower branch) or None."""
    th = np.radians([60.0] * 4 + [90.0] * 2 + [120.0] * 4 + [180.0])
    S = 2.0 * np.sum(sphere_closed_form(th, 1.0, 1.0, nu, gamma))  # both sides
    a = (4 / 3) * (1.0 / (2 * (1 - nu**2))) * np.sqrt(0.5)
    g = lambda F: F - a * (x + S * F) ** 1.5  # noqa: E731
    # lower root lies below the tangency point of the map
    y_t = (1.0 / (1.5 * a * S)) ** 2
    F_t = (y_t - x) / S
    if F_t <= 0 or g(F_t) < 0:
        return None
    return brentq(g, 0.0, F_t)


def fcc_periodic(kernel, xs, nu=0.5, contact_points="surface"):
    pos, rad, box = jittered_fcc_packing(
        (2, 2, 2), R, polydispersity=0.0, jitter=0.0, overlap=0.0, periodic=True
    )
    boxes = [Box(box.lower, box.upper * (1 - x / 2), box.periodic) for x in xs]
    s = NonlocalSolver(rad, E, nu, kernel, contact_points=contact_points)
    return s.solve_path(pos, boxes)


def test_fcc_isotropic_compression_matches_symmetry_answer():
    xs = [0.02, 0.06, 0.1]
    states, lost = fcc_periodic(HalfSpaceKernel(1.0), xs)
    assert lost is None
    for x, st in zip(xs, states):
        assert st.n_contacts == 32 * 6
        F = st.forces[st.forces > 0]
        np.testing.assert_allclose(F / (E * R * R), fcc_fixed_point(x), rtol=1e-7)


def test_fcc_plain_hertz_uniaxial():
    # pre-compressed periodic fcc (nearest-neighbour distance 2R(1 - 0.01)), then 2 %
    # uniaxial strain along z: by symmetry the affine state is the equilibrium, with two
    # families of contacts (4 in-plane, 8 with a z component per particle)
    pos, rad, box = jittered_fcc_packing(
        (2, 2, 2), R, polydispersity=0.0, jitter=0.0, overlap=0.01, periodic=True
    )
    boxes = [box, Box(box.lower, box.upper * np.array([1.0, 1.0, 0.98]), box.periodic)]
    nu = 0.3
    st = NonlocalSolver(rad, E, nu, None).solve_path(pos, boxes)[0][1]
    d0 = 2 * R * 0.99
    d_in, d_z = d0, d0 * np.sqrt((1 + 0.98**2) / 2)
    k = (4 / 3) * E / (2 * (1 - nu**2)) * np.sqrt(R / 2)
    F = np.sort(st.forces)
    assert st.n_contacts == 32 * 6
    np.testing.assert_allclose(F[:64], k * (2 * R - d_in) ** 1.5, rtol=1e-8)
    np.testing.assert_allclose(F[64:], k * (2 * R - d_z) ** 1.5, rtol=1e-8)
    assert st.residual < 1e-8


def test_fcc_lost_equilibrium_is_detected():
    x_c = brentq(lambda x: 1.0 if fcc_fixed_point(x) is None else -1.0, 0.1, 0.2, xtol=1e-5)
    assert 0.12 < x_c < 0.135  # the fcc fixed point is lost near overlap/R = 0.13
    with pytest.raises(EquilibriumLost) as exc:
        fcc_periodic(HalfSpaceKernel(1.0), [0.1, x_c + 0.01])
    e = exc.value
    assert e.step == 1
    assert e.contacts.shape[1] == 2 and e.particles.size > 0
    assert np.isfinite(e.residual)
    assert "load step 1" in str(e)


def small_packing(kernel, nu=0.5):
    pos, rad, box = jittered_fcc_packing(
        (2, 2, 2), R, polydispersity=0.04, jitter=0.03, overlap=0.02, seed=3
    )
    res = compress_packing(
        pos, rad, box, E, nu, kernel, [box.upper[2], box.upper[2] * 0.99], on_lost="raise"
    )
    return res


@pytest.mark.parametrize("kernel", [None, HalfSpaceKernel(1.0)])
def test_force_balance_and_third_law(kernel):
    res = small_packing(kernel)
    assert res.converged.all()
    st = res.final_state
    n = st.positions.shape[0]
    # force on every particle from the stored contacts
    f = st.forces[:, None] * st.normals
    net = np.zeros((n, 3))
    pair = st.pairs[:, 1] >= 0
    np.add.at(net, st.pairs[:, 0], f)
    np.add.at(net, st.pairs[pair, 1], -f[pair])
    fmax = st.forces.max()
    assert np.abs(net).max() <= 1e-7 * fmax
    # Newton's third law for the whole system: the walls take the total load
    wall = ~pair
    assert np.allclose(f[wall].sum(axis=0), 0.0, atol=1e-7 * fmax)
    np.testing.assert_allclose(res.platen_force, res.bottom_force, rtol=1e-6)
    assert np.all(st.forces >= 0)
    # unilateral: open candidates carry nothing, force-bearing ones have positive eff. overlap
    assert np.all(st.forces[st.effective_overlaps <= 0] == 0)
    assert np.all(st.effective_overlaps[st.forces > 0] > 0)


def test_nonlocal_stiffer_than_hertz_in_compression():
    a = small_packing(None)
    b = small_packing(HalfSpaceKernel(1.0))
    assert b.stress[-1] > a.stress[-1] > 0


def test_bad_input():
    with pytest.raises(ValueError, match="radius"):
        NonlocalSolver([0.01, -1.0], 23.3e3, 0.5)
    with pytest.raises(ValueError, match="Poisson"):
        NonlocalSolver([0.01], 23.3e3, poisson_ratio=0.7)
    with pytest.raises(ValueError, match="Young"):
        NonlocalSolver([0.01], 0.0, 0.5)
    with pytest.raises(ValueError, match="finite"):
        NonlocalSolver([0.01], 23.3e3, 0.5).solve(
            np.array([[np.nan, 0, 0]]), Box([-1, -1, -1], [1, 1, 1])
        )
    with pytest.raises(ValueError, match="upper z"):
        Box([0, 0, 1.0], [1, 1, 0.5])


#: tests on the measured packing: skipped without it (conftest ``hydrogel_path``)
hydro = pytest.mark.usefixtures("hydrogel_path")


@hydro
def test_hydrogel514_short_compression_plain_hertz():
    r = compress_hydrogel514(n_steps=2, end_height=0.1652, kernel=None, on_lost="raise")
    assert r.converged.all()
    assert np.all(np.diff(r.stress) > 0) and r.stress[0] >= 0
    np.testing.assert_allclose(r.phi[0], 0.5870, atol=5e-4)
    np.testing.assert_allclose(r.platen_force, r.bottom_force, rtol=1e-6, atol=1e-9)
    assert r.n_contacts.min() > 1000


@pytest.mark.validate
@hydro
def test_hydrogel514_compression_halfspace(validation):
    r = compress_hydrogel514(n_steps=4, end_height=0.1600, on_lost="raise")
    validation.value("load steps converged", float(r.converged.sum()), ">=", len(r.converged))
    validation.value("min stress increment [Pa]", float(np.diff(r.stress).min()), ">=", 0.0)
    assert r.converged.all()
    assert np.all(np.diff(r.stress) > 0)


@hydro
def test_fire_first_policy_reaches_the_same_equilibrium_with_fewer_factorisations():
    """The measured packing near jamming: Newton alone stalls on soft modes and hands over to
    FIRE. ``fire_first="auto"`` (relax first while steps need it, Newton budget) starts FIRE
    from the same predictor, so it reaches the same equilibrium, with fewer LU factorisations
    than a long Newton phase (``never`` with the old, generous budget)."""
    from mcdem.reference.nonlocal_solver import SolverOptions
    from mcdem.scenes import hydrogel514

    pos, rad, _ = hydrogel514.load()
    box = hydrogel514.reference_box()
    boxes = [box, box.with_top(box.upper[2] - 4e-4), box.with_top(box.upper[2] - 8e-4)]
    runs = {}
    for name, opt in (
        ("auto", SolverOptions()),
        ("never", SolverOptions(fire_first="never", newton_budget=60, lm_rungs=99)),
    ):
        s = NonlocalSolver(rad, 23.3e3, 0.5, None, options=opt)
        states, lost = s.solve_path(pos, boxes)
        assert lost is None and all(st.residual <= 1e-7 for st in states)
        runs[name] = (
            np.array([st.wall_forces[5] for st in states]),
            s.stats["factorizations"],
            [st.fire_steps for st in states],
        )
    (fa, na, fira), (fn, nn, firn) = runs["auto"], runs["never"]
    assert min(fira) > 0 and min(firn) > 0  # this packing needs the relaxation
    np.testing.assert_allclose(fa, fn, rtol=1e-6)  # same equilibrium (same FIRE start)
    assert na < nn
