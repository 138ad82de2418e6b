"""The simple-cubic lattice: stored FEM table, patch quadrature, and the closures against
the FEM (mcdem.reference.lattice; the finding is in docs/dense.rst)."""

import math

import numpy as np
import pytest

from mcdem.reference.lattice import (
    LatticeClosure,
    load_sc_table,
    patch_coupling,
    patch_self_term,
    sc_closure_force,
    sc_d_for_phi,
    sc_fem_force,
    sc_phi,
)
from mcdem.reference.sphere_kernel import SphereKernel


def test_phi_and_its_inverse():
    assert sc_phi(0.0) == pytest.approx(math.pi / 6)
    d = np.array([0.02, 0.1, 0.18])
    np.testing.assert_allclose(sc_d_for_phi(sc_phi(d)), d, rtol=1e-12)


def test_stored_table_is_mesh_converged():
    """The reference (finest) mesh against the default one, one refinement coarser: within
    0.7 % at d = 0.02 (the smallest patch), within 0.5 % from d = 0.04 on, at every nu."""
    d, f1, doc = load_sc_table()
    assert doc["reference_level"] == doc["default_level"] + 1
    _, f0, _ = load_sc_table(level=doc["default_level"])
    assert set(f0) == set(f1) and len(f0) >= 5
    for nu in f0:
        dev = np.abs(f0[nu] / f1[nu] - 1.0)
        assert dev[0] < 7e-3
        np.testing.assert_array_less(dev[1:], 5e-3)


def test_stored_table_recomputes():
    d, _, doc = load_sc_table()
    _, f0, _ = load_sc_table(level=doc["default_level"])
    np.testing.assert_allclose(sc_fem_force(0.3, d[[2]]), f0[0.3][[2]], rtol=1e-8)


def test_patch_average_tends_to_the_point_kernel():
    k = SphereKernel()
    for theta in (0.5 * math.pi, math.pi):
        point = float(k.dimensionless(np.array([theta]), 0.3)[0])
        assert patch_coupling(theta, 1e-3, 0.3, k) == pytest.approx(point, rel=1e-4)
        assert patch_coupling(theta, 0.0, 0.3, k) == point


def test_patch_quadrature_converged():
    a = patch_coupling(0.5 * math.pi, 0.45, 0.45, n_r=8, n_phi=24)
    b = patch_coupling(0.5 * math.pi, 0.45, 0.45, n_r=12, n_phi=36)
    assert a == pytest.approx(b, rel=1e-5)
    s = patch_self_term(0.45, 0.3, n_r=8, n_phi=24)
    assert s == pytest.approx(patch_self_term(0.45, 0.3, n_r=12, n_phi=36), rel=1e-3)
    with pytest.raises(ValueError, match="alpha > 0"):
        patch_self_term(0.0, 0.3)


def test_self_term_matches_the_kernels_log_limit():
    """For a small patch the own-load mean is smooth(0) + c_log (ln(a/2) + const) + O(a): the
    log slope of the quadrature tends to c_log (measured: 0.9067, 0.9764, 0.9953 of it at
    a = 0.02, 0.005, 0.001)."""
    k = SphereKernel()
    nu = 0.2
    s1, s2 = patch_self_term(1e-3, nu, k), patch_self_term(2e-3, nu, k)
    assert (s2 - s1) / math.log(2.0) == pytest.approx(float(k._clog_nu(nu)), rel=1e-2)


def test_hertz_closure_is_hertz():
    nu, d = 0.4, np.array([0.05, 0.1])
    np.testing.assert_allclose(
        sc_closure_force("hertz", nu, d), (4 / 3) / (1 - nu**2) * d**1.5, rtol=1e-10
    )


def test_point_load_closures_fail_and_the_patch_closure_holds():
    """The measured finding: point-load superposition loses its fixed point in the dense
    regime (half-space at nu 0.49 by d = 0.16, phi 0.88; the finite sphere already at nu 0.3,
    d = 0.18) and overshoots before; the patch-averaged finite-sphere kernel stays within 5 %
    of the FEM everywhere in the table (phi 0.56 - 0.95)."""
    d, fem, _ = load_sc_table()
    assert math.isnan(sc_closure_force("halfspace", 0.49, [0.16])[0])
    assert math.isnan(sc_closure_force("sphere", 0.3, [0.18])[0])
    i10 = int(np.argmin(np.abs(d - 0.10)))
    assert sc_closure_force("sphere", 0.3, [0.10])[0] / fem[0.3][i10] > 1.10
    for nu in fem:
        ratio = sc_closure_force("sphere_patch", nu, d) / fem[nu]
        np.testing.assert_array_less(np.abs(ratio - 1.0), 0.05)


def test_closure_rejects_bad_input():
    with pytest.raises(ValueError, match="closure must be one of"):
        LatticeClosure("boussinesq", 0.3)
    with pytest.raises(ValueError, match="poisson_ratio"):
        LatticeClosure("sphere", 0.6)
