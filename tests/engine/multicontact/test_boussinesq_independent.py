"""The multi-contact kernel against Boussinesq's displacement field written independently, in
its textbook cylindrical form (Johnson, Contact Mechanics, 1985, eqs. 3.20-3.21; Timoshenko
& Goodier §138): a normal point load P on the surface of a half-space z >= 0 displaces the
point (rho, z), R = sqrt(rho^2 + z^2), by

    u_rho = P / (4 pi G) [ rho z / R^3 - (1 - 2 nu) rho / (R (R + z)) ]
    u_z   = P / (4 pi G) [ z^2 / R^3 + 2 (1 - nu) / R ],        G = E / (2 (1 + nu)).

For contacts k (load F_k along the inward normal n_k, the half-space z = n_k . (x - x_k) >= 0)
and c of one particle, the correction of contact c is minus the projection of that field on
n_c: delta_{k->c} = -gamma u(x_c) . n_c. The engine (``_core.boussinesq_influence``) and the
reference (``HalfSpaceKernel``) use a vector closed form; this file shares no code with either.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mcdem import _core
from mcdem.reference.kernels import HalfSpaceKernel


def boussinesq_cylindrical(n_k, x_k, x_c, n_c, P, E, nu):
    """u(x_c) . n_c for a point load P at x_k pressing along n_k, from the cylindrical form."""
    G = E / (2.0 * (1.0 + nu))
    r = np.asarray(x_c, float) - np.asarray(x_k, float)
    z = float(r @ n_k)  # depth below the loaded surface
    rho_vec = r - z * np.asarray(n_k, float)  # radial direction in the surface plane
    rho = float(np.linalg.norm(rho_vec))
    e_rho = rho_vec / rho if rho > 0 else np.zeros(3)
    R = math.hypot(rho, z)
    c = P / (4.0 * math.pi * G)
    u_rho = c * (rho * z / R**3 - (1.0 - 2.0 * nu) * rho / (R * (R + z)))
    u_z = c * (z * z / R**3 + 2.0 * (1.0 - nu) / R)
    u = u_rho * e_rho + u_z * np.asarray(n_k, float)
    return float(u @ n_c)


def random_geometry(rng, radius):
    """Two contact points on a sphere of ``radius`` at a random angle (10-180 deg), inward
    normals, random orientation and position."""
    rot = Rotation.random(random_state=rng.integers(1 << 31))
    theta = math.radians(rng.uniform(10.0, 180.0))
    phi = rng.uniform(0, 2 * math.pi)
    centre = rng.normal(size=3)
    out_k = rot.apply([0.0, 0.0, 1.0])
    out_c = rot.apply(
        [math.sin(theta) * math.cos(phi), math.sin(theta) * math.sin(phi), math.cos(theta)]
    )
    return -out_k, -out_c, centre + radius * out_k, centre + radius * out_c


@pytest.mark.parametrize("seed", range(6))
def test_engine_and_reference_equal_the_cylindrical_field(seed):
    rng = np.random.default_rng(seed)
    ref_kernel = HalfSpaceKernel(1.0)
    for _ in range(50):
        nu = rng.uniform(0.0, 0.5)
        E = 10.0 ** rng.uniform(3, 9)
        radius = 10.0 ** rng.uniform(-3, 0)
        gamma = rng.uniform(0.5, 1.5)
        n_k, n_c, x_k, x_c = random_geometry(rng, radius)
        want = -gamma * boussinesq_cylindrical(n_k, x_k, x_c, n_c, 1.0, E, nu)  # [m/N]
        got_engine = _core.boussinesq_influence(
            list(n_k), list(n_c), list(x_k), list(x_c), 1e-9 * radius, E, nu, gamma
        )
        got_ref = gamma * ref_kernel(n_k[None], n_c[None], x_k[None], x_c[None], radius, E, nu)[0]
        scale = abs(want) + 1e-3 / (E * radius)  # near the sign change the value crosses 0
        assert abs(got_engine - want) <= 1e-10 * scale
        assert abs(got_ref - want) <= 1e-10 * scale


def test_interior_points_off_the_sphere():
    """The kernel is the full interior field, not only its trace on the sphere: points at any
    depth of the half-space (the lens-middle contact points of a deformed contact) too."""
    rng = np.random.default_rng(11)
    for _ in range(100):
        nu = rng.uniform(0.0, 0.5)
        n_k = Rotation.random(random_state=rng.integers(1 << 31)).apply([0, 0, 1.0])
        x_k = rng.normal(size=3)
        d = rng.normal(size=3)
        d += abs(d @ n_k) * n_k + 0.05 * n_k  # a point inside the half-space
        x_c = x_k + d
        n_c = rng.normal(size=3)
        n_c /= np.linalg.norm(n_c)
        want = -boussinesq_cylindrical(n_k, x_k, x_c, n_c, 1.0, 1e6, nu)
        got = _core.boussinesq_influence(
            list(n_k), list(n_c), list(x_k), list(x_c), 0.0, 1e6, nu, 1.0
        )
        assert got == pytest.approx(want, rel=1e-10, abs=1e-16)
