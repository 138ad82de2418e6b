"""Finite-sphere kernel: half-space limit, continuity, smooth nu, consistency with the
compression FEM."""

import numpy as np
import pytest

from mcdem.reference.compression import sphere_compression
from mcdem.reference.influence import boussinesq_sphere
from mcdem.reference.sphere_kernel import SphereKernel


@pytest.fixture(scope="module")
def kern():
    return SphereKernel()


def test_closed_form_half_space_values():
    # hand-computed values of the Boussinesq part g_B = -(1 + nu) B / (4 pi s)
    np.testing.assert_allclose(boussinesq_sphere(np.pi, 0.3), 0.2483, atol=1e-4)
    np.testing.assert_allclose(boussinesq_sphere(np.pi, 0.5), 0.2387, atol=1e-4)
    np.testing.assert_allclose(boussinesq_sphere(np.radians(30), 0.3), -0.5192, atol=1e-4)


@pytest.mark.parametrize("nu", [0.0, 0.3, 0.45, 0.5])
def test_small_angle_half_space_limit(kern, nu):
    th = np.array([1e-3, 1e-2])
    ratio = kern.dimensionless(th, nu) / boussinesq_sphere(th, nu)
    assert np.all(np.abs(ratio - 1) < 20 * th)  # remainder O(1 + ln s) vs 1/theta


def test_continuous_and_smooth_in_theta(kern):
    th = np.linspace(np.radians(2), np.pi, 2000)
    for nu in (0.0, 0.3, 0.5):
        r = kern.remainder(th, nu) - kern._clog_nu(nu) * np.log(np.sin(th / 2))
        assert np.all(np.isfinite(r))
        assert np.abs(np.diff(r)).max() < 5e-3  # no jumps
        assert np.abs(np.diff(r, 2)).max() < 1e-4  # no kinks


def test_smooth_in_nu(kern):
    nu = np.linspace(0, 0.5, 101)
    th = np.full(nu.size, np.radians(60))
    g = kern.dimensionless(th, nu)
    assert np.abs(np.diff(g, 2)).max() < 1e-4
    # log coefficient follows (1 + nu)(1 - 2 nu)^2 / (2 pi)
    c = kern._clog_nu(np.array([0.0, 0.3, 0.5]))
    np.testing.assert_allclose(c, [1 / (2 * np.pi), 1.3 * 0.16 / (2 * np.pi), 0.0], atol=2e-3)


def test_call_interface_units_and_sign(kern):
    n = np.array([[0.0, 0.0, -1.0], [0.0, -1.0, 0.0]])  # into the particle
    nc = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]])
    R, E = np.array([2.0, 2.0]), 3.0
    k = kern(n, nc, -n * 2, -nc * 2, R, E, 0.5)
    np.testing.assert_allclose(k * E * R, kern.dimensionless(np.array([np.pi, np.pi / 2]), 0.5))
    assert kern.name == "sphere"
    assert SphereKernel(gamma=2.0)(n, nc, -n, -nc, R, E, 0.5)[0] == pytest.approx(2 * k[0])
    assert kern.self_term(R, E, 0.5).shape == (2,)
    with pytest.raises(ValueError, match="0.7"):
        kern(n, nc, -n, -nc, R, E, 0.7)


def test_kernel_reproduces_fem_simple_compression(kern):
    """Small-d expansion of F = f_H(d + (K(pi) + S) F): F/F_H - 1 ~ 1.5 (K + S) F_H / d,
    compared with the same sqrt(d) coefficient measured by the compression FEM."""
    nu = 0.5
    d = np.array([1e-3, 1e-2])
    r = sphere_compression("simple", nu, d, refinement=3)
    fh = 4 / 3 / (1 - nu**2) * d**1.5
    c_fem = (r.force / fh - 1) / np.sqrt(d)
    ks = kern.dimensionless(np.array([np.pi]), nu)[0] + kern.self_term(1.0, 1.0, nu)[0]
    c_kernel = 1.5 * ks * 4 / 3 / (1 - nu**2)
    np.testing.assert_allclose(c_fem, c_kernel, rtol=0.05)
    c_half = 1.5 * boussinesq_sphere(np.pi, nu) * 4 / 3 / (1 - nu**2)
    assert c_half > 1.5 * c_kernel  # the half-space kernel overestimates it


@pytest.mark.parametrize("nu", [0.3, 0.5])
def test_one_sphere_between_platens_matches_fem(kern, nu):
    """Nonlocal solver, one sphere, finite-sphere kernel (own-load term with its log part at
    the Hertz contact radius, nu < 1/2) vs the FEM, simple and hydrostatic compression.
    Measured (%, d = 0.01 / 0.05): simple 0.6 / 2.6 (nu 0.3), 0.2 / 0.8 (nu 0.5); hydrostatic
    0.7 / 5.0, 0.4 / 2.9. Without the log part (constant self term) nu = 0.3 was 3.0 / 7.3
    and 3.4 / 11.7 % too stiff."""
    from mcdem.reference.geometry import ReferenceBox as Box
    from mcdem.reference.nonlocal_solver import NonlocalSolver

    d = np.array([0.01, 0.05])
    for mode, tol in (("simple", (0.015, 0.04)), ("hydrostatic", (0.015, 0.07))):
        fem = sphere_compression(mode, nu, d).force
        s = NonlocalSolver([1.0], 1.0, nu, kern, contact_points="surface")
        F = []
        for di in d:
            lo = [-5.0, -5.0, -(1 - di)] if mode == "simple" else [-(1 - di)] * 3
            F.append(s.solve(np.zeros((1, 3)), Box(lo, [-v for v in lo])).wall_forces[5])
        err = np.asarray(F) / fem - 1
        assert np.all(err > -0.005) and np.all(err < tol), (mode, err)
