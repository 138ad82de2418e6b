"""The engine's Boussinesq influence kernel (``mcdem._core.boussinesq_influence``) against the
sphere closed form, the pure-Python reference kernel, and degenerate geometry.

Measured (this file's geometry): max relative error against the closed form over
theta = 30..180 deg, nu = 0.3..0.5 and random rotations: ~2e-15; engine vs reference on
random geometries: ~1e-15.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq
from scipy.spatial.transform import Rotation

from mcdem import _core

E, R = 23.3e3, 0.01


def closed_form(theta, nu, gamma=1.0, E=E, R=R):
    """delta_{k->c} / F_k [m/N] for contacts at angle theta on a sphere."""
    s = math.sin(0.5 * theta)
    B = 2 - 2 * nu + 2 * (1 - 2 * nu) * s - (7 - 8 * nu) * s * s
    return -gamma * (1 + nu) * B / (4 * math.pi * E * R * s)


def sphere_pair(theta, rot, centre):
    """Contact points at angle theta on a sphere (rotated, translated), inward normals."""
    e_k = rot.apply([0.0, 0.0, -1.0])
    e_c = rot.apply([math.sin(theta), 0.0, -math.cos(theta)])
    return -e_k, -e_c, centre + R * e_k, centre + R * e_c


def engine(n_k, n_c, x_k, x_c, a_k=0.0, nu=0.5, gamma=1.0, E=E):
    return _core.boussinesq_influence(list(n_k), list(n_c), list(x_k), list(x_c), a_k, E, nu, gamma)


ROTS = Rotation.random(6, random_state=7)


@pytest.mark.parametrize("theta_deg", [30, 45, 60, 70.5, 90, 120, 150, 179, 180])
@pytest.mark.parametrize("nu", [0.3, 0.4, 0.5])
def test_closed_form_any_rotation(theta_deg, nu):
    theta = math.radians(theta_deg)
    want = closed_form(theta, nu)
    rng = np.random.default_rng(int(theta_deg * 10))
    for rot in ROTS:
        n_k, n_c, x_k, x_c = sphere_pair(theta, rot, rng.normal(size=3))
        got = engine(n_k, n_c, x_k, x_c, 1e-3 * R, nu)
        # near the sign change the value is ~0: compare against the kernel's scale
        scale = abs(closed_form(math.pi, nu))
        assert abs(got - want) <= 1e-12 * max(abs(want), scale)


@pytest.mark.parametrize(
    "theta_deg, nu, value",
    [(180, 0.3, 0.2483), (180, 0.5, 0.2387), (30, 0.3, -0.5192), (30, 0.5, -0.3685)],
)
def test_quoted_values(theta_deg, nu, value):
    n_k, n_c, x_k, x_c = sphere_pair(math.radians(theta_deg), ROTS[0], np.zeros(3))
    assert engine(n_k, n_c, x_k, x_c, 0.0, nu) * E * R == pytest.approx(value, abs=6e-5)


@pytest.mark.parametrize("nu, theta0", [(0.5, 70.5), (0.0, 88.2)])
def test_sign_change(nu, theta0):
    f = lambda t: engine(*sphere_pair(math.radians(t), ROTS[1], np.zeros(3)), 0.0, nu)  # noqa: E731
    assert f(theta0 - 1) < 0 < f(theta0 + 1)
    assert brentq(f, 40, 120) == pytest.approx(theta0, abs=0.05)


def test_against_reference_kernel():
    kernels = pytest.importorskip("mcdem.reference.kernels")
    ref = kernels.HalfSpaceKernel(1.125)
    rng = np.random.default_rng(3)
    m = 400
    # random contact pairs on spheres of random radii, plus random lens depths
    r = rng.uniform(0.5, 2.0, m) * R
    e_k = rng.normal(size=(m, 3))
    e_k /= np.linalg.norm(e_k, axis=1)[:, None]
    e_c = rng.normal(size=(m, 3))
    e_c /= np.linalg.norm(e_c, axis=1)[:, None]
    x_k = e_k * (r * rng.uniform(0.9, 1.0, m))[:, None]
    x_c = e_c * (r * rng.uniform(0.9, 1.0, m))[:, None]
    nu = rng.uniform(0.0, 0.5, m)
    nu[:40] = 0.5
    Em = rng.uniform(1e3, 1e6, m)
    want = ref(-e_k, -e_c, x_k, x_c, r, Em, nu)
    got = np.array(
        [
            _core.boussinesq_influence(
                list(-e_k[q]), list(-e_c[q]), list(x_k[q]), list(x_c[q]), 0.0, Em[q], nu[q], 1.125
            )
            for q in range(m)
        ]
    )
    scale = np.abs(want).max()
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-13 * scale)


@pytest.mark.parametrize("nu", [0.0, 0.4999, 0.5])
def test_poisson_limits_finite_and_continuous(nu):
    for th in (30, 90, 180):
        n_k, n_c, x_k, x_c = sphere_pair(math.radians(th), ROTS[2], np.zeros(3))
        got = engine(n_k, n_c, x_k, x_c, 0.0, nu)
        assert math.isfinite(got)
        assert got == pytest.approx(closed_form(math.radians(th), nu), rel=1e-12)
    # nu = 0.4999 -> 0.5: the vanishing last term is continuous
    n_k, n_c, x_k, x_c = sphere_pair(math.radians(60), ROTS[2], np.zeros(3))
    a, b = engine(n_k, n_c, x_k, x_c, 0.0, 0.4999), engine(n_k, n_c, x_k, x_c, 0.0, 0.5)
    assert abs(a - b) < 1e-3 * abs(b)


def test_coincident_points_regularised_by_patch():
    n_k, n_c, x_k, _ = sphere_pair(math.radians(30), ROTS[3], np.zeros(3))
    a = 0.05 * R
    vals = []
    for d in (1e-1 * R, 1e-2 * R, 1e-4 * R, 1e-8 * R, 0.0):
        x_c = x_k + d * np.cross(n_k, [0.3, 0.5, 0.8]) / np.linalg.norm(
            np.cross(n_k, [0.3, 0.5, 0.8])
        )
        v = engine(n_k, n_c, x_k, x_c, a, 0.3)
        assert math.isfinite(v)
        vals.append(v)
    # bounded by the value at d = a: |K| <= C / a
    bound = (1.3 / (2 * math.pi * E * a)) * 6
    assert max(abs(v) for v in vals) < bound
    # d below the patch radius is clamped: all values for d < a agree to leading order
    assert vals[2] == pytest.approx(vals[3], rel=1e-3)
    # a zero patch and coincident points: the contact carries no load, nothing
    assert engine(n_k, n_c, x_k, x_k, 0.0, 0.3) == 0.0


def test_denominator_singularity_is_floored():
    # c straight "above" k, outside the body: 1 + n_k.u -> 0 (impossible on a convex body)
    n_k = np.array([0.0, 0.0, 1.0])
    x_k = np.zeros(3)
    for eps in (1e-3, 1e-9, 0.0):
        x_c = np.array([eps, 0.0, -1.0]) * R
        for nu in (0.0, 0.3):
            v = engine(n_k, [0.0, 0.0, 1.0], x_k, x_c, 0.0, nu)
            assert math.isfinite(v)
        # nu = 0.5: the term vanishes exactly, no floor involved
        v = engine(n_k, [0.0, 0.0, 1.0], x_k, x_c, 0.0, 0.5)
        assert v == pytest.approx(-1.5 / (2 * math.pi * E * R) * (1 + 1), rel=1e-6)


def test_gamma_scales_linearly():
    n_k, n_c, x_k, x_c = sphere_pair(math.radians(120), ROTS[4], np.zeros(3))
    assert engine(n_k, n_c, x_k, x_c, 0.0, 0.3, 1.125) == pytest.approx(
        1.125 * engine(n_k, n_c, x_k, x_c, 0.0, 0.3, 1.0), rel=1e-14
    )
