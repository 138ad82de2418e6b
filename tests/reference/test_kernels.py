"""Half-space (Boussinesq) influence kernel: closed form on a sphere, invariance, degenerate
geometry."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from mcdem.reference.kernels import HalfSpaceKernel, KernelGeometryError, sphere_closed_form


def sphere_pair(theta, R, rot=None):
    """Two contacts on a sphere of radius R at angle theta; normals point into the sphere."""
    theta = np.atleast_1d(np.asarray(theta, dtype=float))
    m = theta.size
    mk = np.tile([0.0, 0.0, 1.0], (m, 1))
    mc = np.stack([np.sin(theta), np.zeros(m), np.cos(theta)], axis=1)
    if rot is not None:
        mk, mc = rot.apply(mk), rot.apply(mc)
    return -mk, -mc, R * mk, R * mc


@pytest.mark.parametrize(
    "theta_deg, nu, expected",
    [(180.0, 0.3, 0.2483), (180.0, 0.5, 0.2387), (30.0, 0.3, -0.5192), (30.0, 0.5, -0.3685)],
)
def test_table_values(theta_deg, nu, expected):
    E, R, F = 23.3e3, 0.011, 1.0
    k = HalfSpaceKernel(gamma=1.0)
    args = sphere_pair(np.radians(theta_deg), R)
    val = k(*args, R, E, nu)[0] * F * E * R / F
    assert val == pytest.approx(expected, abs=5e-5)
    assert val == pytest.approx(
        sphere_closed_form(np.radians(theta_deg), R, E, nu) * E * R, rel=1e-12
    )


@pytest.mark.parametrize("nu, theta0_deg", [(0.5, 70.53), (0.0, 88.2)])
def test_sign_change(nu, theta0_deg):
    k = HalfSpaceKernel()
    th = np.radians(np.linspace(1.0, 179.0, 1781))
    v = k(*sphere_pair(th, 1.0), 1.0, 1.0, nu)
    cross = th[np.flatnonzero(np.diff(np.sign(v)) != 0)]
    assert cross.size == 1
    assert np.degrees(cross[0]) == pytest.approx(theta0_deg, abs=0.1)


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    nu=st.floats(-0.9, 0.5),
    gamma=st.floats(0.1, 2.0),
)
def test_closed_form_under_random_rotation(seed, nu, gamma):
    rng = np.random.default_rng(seed)
    theta = rng.uniform(0.01, np.pi, size=64)
    R = rng.uniform(1e-3, 1.0, size=64)
    E = rng.uniform(1e3, 1e9, size=64)
    rot = Rotation.random(64, random_state=rng)
    # Rotation.apply with one rotation per row
    n_k, n_c, x_k, x_c = sphere_pair(theta, 1.0)
    n_k, n_c = rot.apply(n_k), rot.apply(n_c)
    x_k, x_c = rot.apply(x_k) * R[:, None], rot.apply(x_c) * R[:, None]
    got = HalfSpaceKernel(gamma)(n_k, n_c, x_k, x_c, R, E, nu)
    want = sphere_closed_form(theta, R, E, nu, gamma)
    # relative to the size of B's terms, not of B: near the angle where B(theta) = 0 the
    # kernel is a difference of O(1) terms and a relative test of it measures cancellation
    # (hypothesis found -2.4526325474e-15 vs -2.4526325473981e-15, 3e-12 relative, there)
    s = np.sin(0.5 * theta)
    terms = np.abs(2 - 2 * nu) + np.abs(2 * (1 - 2 * nu) * s) + np.abs((7 - 8 * nu) * s**2)
    scale = gamma * abs(1 + nu) * terms / (4 * np.pi * E * R * s)
    assert np.all(np.abs(got - want) <= 1e-12 * np.abs(want) + 1e-13 * scale), (got, want)


def test_linear_in_gamma_and_compliance():
    args = sphere_pair(np.radians([45.0, 120.0]), 0.01)
    a = HalfSpaceKernel(1.0)(*args, 0.01, 1e4, 0.3)
    b = HalfSpaceKernel(2.5)(*args, 0.01, 4e4, 0.3)
    np.testing.assert_allclose(b, a * 2.5 / 4.0, rtol=1e-14)


def test_coincident_points_raise():
    n_k, n_c, x_k, x_c = sphere_pair(np.radians([60.0, 90.0]), 1.0)
    x_c[1] = x_k[1]
    with pytest.raises(KernelGeometryError, match="coincident") as exc:
        HalfSpaceKernel()(n_k, n_c, x_k, x_c, 1.0, 1.0, 0.3)
    assert exc.value.rows.tolist() == [1]


def test_singular_denominator_raises_except_incompressible():
    # c straight "above" k, outside the body: u = -n_k, so 1 + n_k.u = 0.
    n_k = np.array([[0.0, 0.0, -1.0]])
    n_c = np.array([[0.0, 0.0, -1.0]])
    x_k = np.array([[0.0, 0.0, 1.0]])
    x_c = np.array([[0.0, 0.0, 1.5]])
    with pytest.raises(KernelGeometryError, match="singular"):
        HalfSpaceKernel()(n_k, n_c, x_k, x_c, 1.0, 1.0, 0.3)
    # nu = 0.5: the (1 - 2 nu) term is skipped, the value is finite and exact
    v = HalfSpaceKernel()(n_k, n_c, x_k, x_c, 1.0, 1.0, 0.5)
    # bracket = (n_k.u)(n_c.u) + 1 * n_k.n_c = (-1)(-1) + 1 = 2; d = 0.5
    assert v[0] == pytest.approx(-1.5 / (2 * np.pi * 0.5) * 2.0, rel=1e-14)


def test_incompressible_last_term_vanishes():
    # nu = 0.5 equals the formula without the last term
    n_k, n_c, x_k, x_c = sphere_pair(np.radians([20.0, 100.0, 170.0]), 2.0)
    v = HalfSpaceKernel()(n_k, n_c, x_k, x_c, 2.0, 3.0, 0.5)
    r = x_c - x_k
    d = np.linalg.norm(r, axis=1)
    u = r / d[:, None]
    br = np.sum(n_k * u, 1) * np.sum(n_c * u, 1) + np.sum(n_k * n_c, 1)
    np.testing.assert_allclose(v, -1.5 / (2 * np.pi * 3.0 * d) * br, rtol=1e-14)


def test_self_term_zero_and_bad_input():
    k = HalfSpaceKernel()
    assert np.all(k.self_term(np.ones(4), 1.0, 0.3) == 0.0)
    assert k.self_term(np.ones(4), 1.0, 0.3).shape == (4,)
    args = sphere_pair(np.radians([60.0]), 1.0)
    with pytest.raises(ValueError, match="poisson_ratio"):
        k(*args, 1.0, 1.0, 0.6)
    with pytest.raises(ValueError, match="youngs_modulus"):
        k(*args, 1.0, -1.0, 0.3)
    with pytest.raises(ValueError, match="gamma"):
        HalfSpaceKernel(gamma=float("nan"))
    assert k(
        np.zeros((0, 3)),
        np.zeros((0, 3)),
        np.zeros((0, 3)),
        np.zeros((0, 3)),
        np.zeros(0),
        1.0,
        0.3,
    ).shape == (0,)
    assert k.name == "halfspace"
