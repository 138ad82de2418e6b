"""The ``sphere_patch`` multi-contact kernel: its tables against the reference quadrature, the
engine's wiring against a hand computation, determinism, restarts and bad input.

The kernel (``PatchKernelTable`` in ``multicontact.hpp``; derivation in
``mcdem.reference.lattice``): delta_{k->c} = gamma F_k / (E r) G(theta, alpha_eff), own load
gamma F_c / (E r) S(alpha_c), alpha = Hertz contact radius / r.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_aggregation import dense_simulation, jittered_fcc

import mcdem
from mcdem.engine.patch_kernel import load_patch_data, patch_table
from mcdem.reference.lattice import patch_coupling, patch_self_term
from mcdem.reference.sphere_kernel import SphereKernel


def test_table_nodes_and_point_limit():
    d = load_patch_data()
    t = patch_table(0.3)
    iv = int(np.flatnonzero(d["nu"] == 0.3)[0])
    np.testing.assert_allclose(t.coupling, d["coupling"][iv], rtol=1e-12, atol=1e-14)
    point = float(SphereKernel().dimensionless(np.array([math.pi / 2]), 0.3)[0])
    assert t.coupling_at(math.pi / 2, 0.0) == pytest.approx(point, rel=1e-12)


@pytest.mark.parametrize("nu", [0.3, 0.35, 0.47])
@pytest.mark.parametrize("theta_deg, alpha", [(90, 0.3), (180, 0.45), (60, 0.2), (120, 0.1)])
def test_table_matches_the_reference_quadrature(nu, theta_deg, alpha):
    """Table (6 x 16 nodes per patch, 1 deg x 0.025 grid, cubic in nu) against the reference
    quadrature (8 x 24 nodes) at off-grid nu: within 2e-3 of the kernel's scale."""
    t = patch_table(nu)
    th = math.radians(theta_deg)
    want = patch_coupling(th, alpha, nu)
    scale = abs(patch_coupling(math.pi, alpha, nu))
    assert abs(t.coupling_at(th, alpha) - want) <= 2e-3 * max(abs(want), scale)
    s_table = np.interp(alpha, load_patch_data()["alpha"], t.self_reg) + t.c_log * math.log(alpha)
    assert s_table == pytest.approx(patch_self_term(alpha, nu), abs=2e-3)


def _squeezed(kernel="sphere_patch", nu=0.4, d=0.08, gamma=1.0, mode="explicit"):
    """One sphere (r = 1) between two rigid walls z = +-(1 - d), at rest."""
    mc = mcdem.MultiContact(gamma=gamma, kernel=kernel, mode=mode)
    model = mcdem.ContactModel(restitution=0.5, multicontact=mc)
    box = mcdem.Box((-3, -3, -3), (3, 3, 3))
    sim = mcdem.Simulation(box, model, dt=1e-3, force_dt=True)
    sim.add_particles([[0.0, 0.0, 0.0]], [1.0], mcdem.Material(1.0, nu, 1.0))
    sim.add_wall((0, 0, -(1 - d)), (0, 0, 1))
    sim.add_wall((0, 0, 1 - d), (0, 0, -1))
    return sim


def test_engine_wiring_against_a_hand_computation():
    """At the explicit fixed point each wall contact's correction is gamma F / (E r) (G(pi,
    alpha) + S(alpha)) with alpha = (3 F r / (4 E*))^(1/3) / r and the Hertz force of the
    corrected overlap."""
    nu, d, gamma = 0.4, 0.08, 1.2
    sim = _squeezed(nu=nu, d=d, gamma=gamma)
    sim.run(200)
    c = sim.contacts()
    F = float(np.abs(c["force"][:, 2]).mean())
    w = float(c["correction"].mean())
    estar = 1.0 / (1.0 - nu * nu)
    t = patch_table(nu)
    alpha = (0.75 * F / estar) ** (1 / 3)
    S = np.interp(alpha, load_patch_data()["alpha"], t.self_reg) + t.c_log * math.log(alpha)
    assert w == pytest.approx(gamma * F * (t.coupling_at(math.pi, alpha) + S), rel=1e-9)
    assert F == pytest.approx(4 / 3 * estar * (d + w) ** 1.5, rel=1e-9)


def test_implicit_shares_the_explicit_fixed_point():
    a, b = _squeezed(), _squeezed(mode="implicit")
    a.run(200)
    b.run(3)
    fa, fb = (np.abs(s.contacts()["force"][:, 2]) for s in (a, b))
    np.testing.assert_allclose(fa, fb, rtol=1e-8)


def test_halfspace_is_the_default_and_differs():
    assert mcdem.MultiContact().kernel is mcdem.MCKernel.HALFSPACE
    a, b = _squeezed(), _squeezed(kernel="halfspace")
    a.run(50)
    b.run(50)
    assert not np.allclose(a.contacts()["correction"], b.contacts()["correction"])


def _dense_run(threads, steps=20, path=None, start=None):
    pk = jittered_fcc(8, 0.74)  # 2,048 particles: the engine's loops go parallel
    mc = mcdem.MultiContact(kernel="sphere_patch", mpr=0.1, action="cap")
    sim = dense_simulation(pk, mc, 0.45) if start is None else mcdem.Simulation.load(start)
    with mcdem.parallel.num_threads(threads):
        sim.run(steps)
        if path is not None:
            sim.save(path)
            sim.run(steps)
    return sim.state.positions.copy(), sim.contacts()["correction"].copy()


def test_bit_identical_threads_and_restart(tmp_path):
    x1, c1 = _dense_run(1, path=tmp_path / "a.h5")  # 20 steps, save, 20 steps
    x3, c3 = _dense_run(2, steps=20, start=tmp_path / "a.h5")
    xa, ca = _dense_run(1, steps=40)
    assert np.array_equal(xa, x1) and np.array_equal(ca, c1)  # save does not perturb
    assert np.array_equal(x3, x1) and np.array_equal(c3, c1)  # restart, other thread count
    xb, cb = _dense_run(2, steps=40)
    assert np.array_equal(xb, x1) and np.array_equal(cb, c1)  # 1 vs 2 threads
    assert np.any(c1 != 0.0)


def test_bad_input():
    with pytest.raises(mcdem.InputError, match="kernel_refresh"):
        mcdem.MultiContact(kernel="sphere_patch", kernel_refresh=5)
    with pytest.raises(mcdem.InputError, match="kernel"):
        mcdem.MultiContact(kernel="sphere")
    sim = _squeezed()
    t = patch_table(0.4)
    with pytest.raises(mcdem.InputError, match="malformed"):
        sim._core.set_patch_kernel(0, t.coupling[:, :1], t.self_reg, t.c_log, t.dtheta, t.dalpha)
    with pytest.raises(mcdem.InputError, match="no material 3"):
        sim._core.set_patch_kernel(3, t.coupling, t.self_reg, t.c_log, t.dtheta, t.dalpha)
    bad = t.coupling.copy()
    bad[5, 5] = np.nan
    with pytest.raises(mcdem.InputError, match="non-finite"):
        sim._core.set_patch_kernel(0, bad, t.self_reg, t.c_log, t.dtheta, t.dalpha)


def test_model_round_trip_and_switch_model():
    m = mcdem.ContactModel(multicontact=mcdem.MultiContact(kernel="sphere_patch", mpr=0.1))
    assert mcdem.ContactModel.from_dict(m.to_dict()) == m
    sim = _squeezed(kernel="halfspace")
    sim.run(5)
    sim.set_model(m)  # the tables are handed over on the switch
    sim.run(5)
    assert np.all(np.isfinite(sim.contacts()["correction"]))
