"""The nonlocal solver with the patch-averaged finite-sphere kernel (mcdem.reference.
patch_kernel): the same law as the engine's ``MultiContact(kernel="sphere_patch")``, checked
on the simple-cubic lattice against the engine, the lattice closure and the FEM."""

import math

import numpy as np
import pytest

from mcdem.reference import NonlocalSolver, PatchSphereKernel, ReferenceBox, SphereKernel
from mcdem.reference.lattice import load_sc_table, sc_closure_force
from mcdem.workflows.lattice import RADIUS, YOUNGS, lattice_run


def lattice_force(kernel, nu, d, n=3):
    """Mean contact force F / (E R^2) of the nonlocal equilibrium of a periodic n^3
    simple-cubic lattice (R = E = 1)."""
    a = 2.0 * (1.0 - d)
    g = (np.arange(n) + 0.5) * a
    pos = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    box = ReferenceBox([0, 0, 0], [n * a] * 3, periodic=(True, True, True))
    st = NonlocalSolver(np.ones(len(pos)), 1.0, nu, kernel).solve(pos, box)
    return float(st.forces[st.forces > 0].mean())


@pytest.mark.parametrize("nu, d", [(0.3, 0.10), (0.49, 0.16)])
def test_nonlocal_patch_equals_the_engine_and_the_fem(nu, d):
    ref = lattice_force(PatchSphereKernel(1.0), nu, d)
    dem = lattice_run("mc_patch", nu, d).force
    assert dem == pytest.approx(ref, rel=1e-7)  # same law, same tables: solver tolerance
    # the closure (8 x 24-node quadrature): the table's resolution
    assert ref == pytest.approx(sc_closure_force("sphere_patch", nu, [d])[0], rel=2e-3)
    dd, fem, _ = load_sc_table()
    assert ref == pytest.approx(fem[nu][int(np.argmin(np.abs(dd - d)))], rel=0.05)
    assert RADIUS > 0 and YOUNGS > 0


def test_point_kernel_loses_the_lattice_where_the_patch_kernel_holds():
    """At nu 0.49, phi 0.95 the point finite-sphere kernel has no equilibrium."""
    with pytest.raises(Exception, match="(?i)equilibrium|diverg|converge"):
        lattice_force(SphereKernel(1.0), 0.49, 0.18)
    assert math.isfinite(lattice_force(PatchSphereKernel(1.0), 0.49, 0.18))


def test_self_term_derivative():
    k = PatchSphereKernel(1.3)
    a = np.array([0.0613, 0.2121, 0.4377])  # off the 0.025 grid (bilinear: kinks at nodes)
    s, ds = k.self_term(2.0, 3.0, 0.4, a, derivative=True)
    h = 1e-6
    fd = (k.self_term(2.0, 3.0, 0.4, a + h) - k.self_term(2.0, 3.0, 0.4, a - h)) / (2 * h)
    np.testing.assert_allclose(ds, fd, rtol=1e-5)
    assert np.all(s == k.self_term(2.0, 3.0, 0.4, a))


def test_needs_the_patch_radii():
    k = PatchSphereKernel()
    n = np.array([[0.0, 0.0, 1.0]])
    with pytest.raises(ValueError, match="patch radii"):
        k(n, -n, n, -n, 1.0, 1.0, 0.3)
    with pytest.raises(ValueError, match="contact radius"):
        k.self_term(1.0, 1.0, 0.3)
    with pytest.raises(ValueError, match="gamma"):
        PatchSphereKernel(-1.0)
