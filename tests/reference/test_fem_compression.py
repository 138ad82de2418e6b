"""Physics checks of the single-sphere FEM (reference/compression.py).

Hertz: each platen contact of the two-platen sphere is a Hertz contact with R* = R,
E* = E/(1 - nu^2) and overlap d, F_H = (4/3) E* sqrt(R) d^(3/2).  The finite sphere is
stiffer than Hertz by a relative amount ~ c sqrt(d/R) (the opposite contact and the
finite size, cf. the multi-contact kernel), so Hertz is a limit d -> 0, not a value at
d = 0.01.
"""

import dataclasses

import numpy as np
import pytest

from mcdem.reference.compression import Mode, compression_mesh, sphere_compression
from mcdem.reference.mesh import element_diameters, min_dihedral_angles, sphere_facets


def hertz(d, nu):
    return 4.0 / 3.0 / (1.0 - nu**2) * np.asarray(d) ** 1.5


@pytest.mark.parametrize(
    "bad, match",
    [
        (dict(mode="triaxial"), "triaxial"),
        (dict(poisson_ratio=0.51), "0.51"),
        (dict(poisson_ratio=-0.1), "-0.1"),
        (dict(poisson_ratio=float("nan")), "nan"),
        (dict(displacements=[0.01, -0.02]), "-0.02"),
        (dict(displacements=[0.02, 0.01]), "0.01"),
        (dict(displacements=[0.01, float("inf")]), "inf"),
        (dict(displacements=[]), "non-empty"),
        (dict(refinement=-1), "-1"),
        (dict(refinement=1.5), "1.5"),
    ],
)
def test_bad_input_names_the_value(bad, match):
    args = dict(mode="simple", poisson_ratio=0.3, displacements=[0.01], refinement=0)
    args.update(bad)
    with pytest.raises(ValueError, match=match):
        sphere_compression(**args)


def test_result_is_frozen_and_enum_mode_accepted():
    r = sphere_compression(Mode.SIMPLE, 0.3, [0.02], refinement=0)
    assert r.mode == "simple" and r.refinement == 0 and r.n_dofs > 0
    with pytest.raises(dataclasses.FrozenInstanceError):
        r.force = None


def test_hertz_limit_with_sqrt_d_finite_size_correction():
    d = np.array([1e-4, 1e-3, 1e-2])
    r = sphere_compression("simple", 0.5, d, refinement=2)
    dev = r.force / hertz(d, 0.5) - 1.0
    assert np.all(dev > 0)  # finite sphere is stiffer
    assert dev[0] < 0.006  # Hertz recovered as d -> 0
    c = dev / np.sqrt(d)  # deviation ~ c sqrt(d): c nearly constant
    assert np.ptp(c) < 0.15 * c.mean()
    # regression data (level 2, measured 2026-12-15: c = 0.394, 0.342, 0.385 at d = 1e-4, 1e-3,
    # 1e-2, mean 0.374), not a literature value
    assert 0.3 < c.mean() < 0.45
    # Hertz contact radius a = sqrt(R d)
    np.testing.assert_allclose(r.contact_radius / np.sqrt(d), 1.0, atol=0.12)


@pytest.mark.parametrize("mode", ["simple", "die"])
def test_force_monotone_and_no_locking(mode):
    d = [0.01, 0.03, 0.1]
    f = {nu: sphere_compression(mode, nu, d, refinement=1).force for nu in (0.3, 0.45, 0.49, 0.5)}
    for nu, fn in f.items():
        assert np.all(np.isfinite(fn)) and np.all(np.diff(fn) > 0), nu
        # locking would make nu -> 0.5 grossly too stiff; F/F_H stays near 1 at small d
        assert 1.0 < fn[0] / hertz(0.01, nu) < 1.08, nu
    # continuous in nu up to 0.5: F(0.49) -> F(0.5) like (1 - nu^2)^-1
    np.testing.assert_allclose(f[0.49] / f[0.5], (1 - 0.5**2) / (1 - 0.49**2), rtol=0.01)


@pytest.mark.parametrize("mode", ["simple", "die"])
def test_mesh_convergence(mode):
    """Refining the graded mesh converges the force (levels 0, 1 against 2; the full study
    against level 5 is the validate test below). The 3D hydrostatic cell: the reduced case
    below and the full study under validate."""
    d = [0.01, 0.05, 0.1]
    f = [sphere_compression(mode, 0.5, d, refinement=L).force for L in (0, 1, 2)]
    e0 = np.abs(f[0] / f[2] - 1).max()
    e1 = np.abs(f[1] / f[2] - 1).max()
    assert e1 < 0.02 and e1 < e0


def test_hydrostatic_mesh_convergence_reduced():
    """The default level 0 of the 3D hydrostatic wedge against level 1 (6.5x the dofs) at one
    displacement, d = 0.1: the force moves by less than the 0.16 % the mesh study documents
    for nu = 0.3 (benchmarks/README_reference.md; measured 0.05 % here). Level 1 costs
    ~100 s on 2 cores: the one expensive FEM case of the default suite (the full study with
    more displacements and nu = 0.5 runs under validate)."""
    f0 = sphere_compression("hydrostatic", 0.3, [0.1], refinement=0)
    f1 = sphere_compression("hydrostatic", 0.3, [0.1], refinement=1)
    assert f1.n_dofs > 5 * f0.n_dofs
    assert abs(f0.force[0] / f1.force[0] - 1) < 0.0016
    # and the converged force is well above Hertz (the other platens stiffen the contact)
    assert f1.force[0] > 1.05 * hertz(0.1, 0.3)


def test_die_stiffer_than_simple_and_wall_loaded():
    d = [0.02, 0.05, 0.1]
    s = sphere_compression("simple", 0.4, d, refinement=1)
    w = sphere_compression("die", 0.4, d, refinement=1)
    assert np.all(w.force > s.force)
    assert np.all(np.diff(w.lateral_force) > 0) and np.all(w.lateral_force > 0)
    assert np.all(s.lateral_force == 0)
    # nu = 0: no lateral expansion to first order, die ~ simple
    s0 = sphere_compression("simple", 0.0, [0.02], refinement=1)
    w0 = sphere_compression("die", 0.0, [0.02], refinement=1)
    assert abs(w0.force[0] / s0.force[0] - 1) < 0.01


def test_wedge_mesh_is_the_cubic_symmetry_cell():
    mesh, normals = compression_mesh("hydrostatic", 0)
    x, y, z = mesh.p
    assert np.all(x >= y - 1e-12) and np.all(y >= z - 1e-12) and np.all(z >= -1e-12)
    nodes = np.unique(mesh.facets[:, sphere_facets(mesh, normals)])
    np.testing.assert_allclose(np.linalg.norm(mesh.p[:, nodes], axis=0), 1.0, atol=1e-12)
    angle, vol = min_dihedral_angles(mesh)
    assert angle.min() > 25.0  # no slivers after grading + projection
    # 48 wedges fill the ball up to the polyhedral approximation of the sphere
    assert 0.98 < 48.0 * np.abs(vol).sum() / (4.0 / 3.0 * np.pi) < 1.0
    # graded towards the pole e_x: smallest elements there
    d = element_diameters(mesh)
    centroid = mesh.p[:, mesh.t].mean(axis=1)
    near = np.linalg.norm(centroid - np.array([[1.0], [0.0], [0.0]]), axis=0) < 0.1
    assert d[near].max() < 0.2 * d.max()


def test_hydrostatic_stiffer_than_simple_monotone_no_locking():
    d = [0.01, 0.03, 0.1]
    f = {
        nu: sphere_compression("hydrostatic", nu, d, refinement=0).force
        for nu in (0.3, 0.45, 0.49, 0.5)
    }
    for nu, fn in f.items():
        assert np.all(np.isfinite(fn)) and np.all(np.diff(fn) > 0), nu
        # the other five platens stiffen each contact. Regression data (level 0, measured
        # 2026-12-15: F/F_H = 1.145 at nu = 0.3, d = 0.01), not a literature value
        assert 1.05 < fn[0] / hertz(0.01, nu) < 1.25, nu
    np.testing.assert_allclose(f[0.49] / f[0.5], (1 - 0.5**2) / (1 - 0.49**2), rtol=0.01)
    for nu in (0.3, 0.5):
        s = sphere_compression("simple", nu, d, refinement=1).force
        assert np.all(f[nu] > s), nu
        assert np.all(np.diff(f[nu] / s) > 0), nu  # the stiffening grows with d


def test_hydrostatic_hertz_limit():
    """Each contact is Hertzian as d -> 0; the other five platens stiffen it by
    ~ c sqrt(d) with c ~ 2.5 x that of the two-platen sphere (measured at level 0:
    c = 1.22, 1.30, 1.45 at d = 1e-3, 3e-3, 1e-2; simple: 0.48, 0.56 at 1e-3, 1e-2)."""
    d = np.array([1e-3, 3e-3, 1e-2])
    r = sphere_compression("hydrostatic", 0.3, d, refinement=0)
    c = (r.force / hertz(d, 0.3) - 1.0) / np.sqrt(d)
    assert np.all(c > 0) and np.all(np.diff(c) > 0)
    # regression data (level 0, the docstring's measurement), not a literature value
    assert 1.0 < c[0] < 1.4 and np.ptp(c) < 0.25 * c.mean()
    np.testing.assert_allclose(r.contact_radius / np.sqrt(d), 1.0, atol=0.12)


@pytest.mark.validate
def test_hydrostatic_wedge_equals_octant(validation):
    """The 1/48 wedge and the octant are both exact symmetry cells: equal up to the mesh
    error (different meshes of equal grading)."""
    from mcdem.reference.compression import Mode, _Model, _solve

    d = np.array([0.01, 0.02, 0.05, 0.1])
    f = {
        cell: _solve(
            _Model(Mode.HYDROSTATIC, 0.3, 0, d[0], d[-1], cell=cell), Mode.HYDROSTATIC, 0.3, d, 0
        ).force
        for cell in ("wedge", "octant")
    }
    dev = float(np.abs(f["wedge"] / f["octant"] - 1).max())
    validation.value("max |F_wedge / F_octant - 1|", dev, "<=", 0.006)
    np.testing.assert_allclose(f["wedge"], f["octant"], rtol=0.006)


@pytest.mark.validate
@pytest.mark.parametrize("mode, reference_level", [("simple", 5), ("die", 5), ("hydrostatic", 1)])
def test_default_refinement_within_one_percent(mode, reference_level, validation):
    d = [0.01, 0.05, 0.1, 0.2]
    for nu in (0.3, 0.5):
        f = sphere_compression(mode, nu, d).force
        ref = sphere_compression(mode, nu, d, refinement=reference_level).force
        err = float(np.abs(f / ref - 1).max())
        validation.value(f"nu={nu}: max |F / F_level{reference_level} - 1|", err, "<=", 0.01)
        assert err < 0.01
