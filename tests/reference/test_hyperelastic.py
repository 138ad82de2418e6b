"""The finite-strain (neo-Hookean, mixed u-p) reference (mcdem.reference.hyperelastic and
``lattice_fem(..., strain="finite")``): the tangent is the derivative of the residual, the
residual that of the energy, the small-strain limit is the linear solid, the stress is frame
invariant, and on the lattice the contact force is the derivative of the elastic energy."""

import numpy as np
import pytest
import scipy.sparse as sp
from skfem import MeshTet

from mcdem.reference.forms import mixed_bases, mixed_matrix
from mcdem.reference.hyperelastic import NeoHookean, cofactor, neo_hookean_stress
from mcdem.reference.lattice import load_lattice_table
from mcdem.reference.lattice_fem import lattice_fem


@pytest.fixture(scope="module")
def cube():
    m = MeshTet.init_tensor(*(np.linspace(0.0, 1.0, 4),) * 3)
    return mixed_bases(m, False)


@pytest.mark.parametrize("nu", [0.3, 0.4999, 0.5])
def test_tangent_and_residual_are_exact_derivatives(cube, nu):
    """K dx = (R(x + h dx) - R(x - h dx)) / 2h and R.dx = the same of Pi, to O(h^2): a sign,
    index or factor slip in the complex-step tangent, the pressure coupling cof F or the
    energy breaks it by O(1)."""
    ub, pb = cube
    solid = NeoHookean(ub, pb, nu)
    rng = np.random.default_rng(7)
    n = ub.N + pb.N
    x = 0.01 * rng.standard_normal(n)
    dx = rng.standard_normal(n)
    K, R = solid.assemble(x)
    assert abs(K - K.T).max() < 1e-12 * abs(K).max()
    h = 1e-6
    Rp, Rm = solid.assemble(x + h * dx)[1], solid.assemble(x - h * dx)[1]
    kd = K @ dx
    assert np.abs((Rp - Rm) / (2 * h) - kd).max() < 1e-7 * np.abs(kd).max()
    de = (solid.energy(x + h * dx) - solid.energy(x - h * dx)) / (2 * h)
    assert de == pytest.approx(R @ dx, rel=1e-7)


@pytest.mark.parametrize("nu", [0.3, 0.5])
def test_small_strain_limit_is_the_linear_solid(cube, nu):
    """At zero displacement the tangent is the linear mixed matrix of mcdem.reference.forms
    (whose pressure has the opposite sign: p -> -p) and the residual vanishes."""
    ub, pb = cube
    K0, R0 = NeoHookean(ub, pb, nu).assemble(np.zeros(ub.N + pb.N))
    flip = np.ones(ub.N + pb.N)
    flip[ub.N :] = -1.0
    lin = sp.diags(flip) @ mixed_matrix(ub, pb, nu, False) @ sp.diags(flip)
    assert abs(K0 - lin).max() < 1e-14 * abs(lin).max()
    assert np.abs(R0).max() == 0.0


def test_stress_is_frame_invariant():
    """P(Q F) = Q P(F) for a rotation Q (objectivity); J and the energy's invariants unchanged."""
    rng = np.random.default_rng(3)
    F = np.eye(3)[:, :, None] + 0.2 * rng.standard_normal((3, 3, 5))
    p = rng.standard_normal(5)
    a = rng.standard_normal(3)
    a /= np.linalg.norm(a)
    t = 0.7
    W = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    Q = np.eye(3) + np.sin(t) * W + (1 - np.cos(t)) * W @ W
    QF = np.einsum("ij,jk...->ik...", Q, F)
    np.testing.assert_allclose(
        neo_hookean_stress(QF, p, 0.4),
        np.einsum("ij,jk...->ik...", Q, neo_hookean_stress(F, p, 0.4)),
        atol=1e-13,
    )
    np.testing.assert_allclose(cofactor(QF)[1], cofactor(F)[1], rtol=1e-13)
    np.testing.assert_allclose(cofactor(F)[1], np.linalg.det(np.moveaxis(F, -1, 0)), rtol=1e-13)


def test_lattice_force_is_the_derivative_of_the_finite_strain_energy(monkeypatch):
    """Simple-cubic lattice, nu 0.45, d 0.005: dU/dd = 6 F (six contacts, each plane moving by
    d) at finite strain too (measured to 1.7e-5, the central difference's own error), and the
    force is within 1 % of the small-strain one on the same mesh but not equal to it: the
    neo-Hookean sphere is softer by 0.56 % there, 0.33 % at d 0.002 and 0.23 % at 0.001
    (~ a / R, the contact's strain), while a solve that fell back to the linear one would
    give the small-strain force. The Newton step's augmentation (a spring onto the plane at the
    candidates in contact, shifted to do nothing there) changes nothing at convergence: the
    plain condensation, which exists at this load, gives the same force (same mesh: it
    depends on the first load only)."""
    import mcdem.reference.lattice_fem as lf

    h = 1e-4
    ds = np.array([0.005 - h, 0.005, 0.005 + h])
    fin = lattice_fem("sc", 0.45, ds, strain="finite")
    small = lattice_fem("sc", 0.45, ds)
    du = (fin.energy[2] - fin.energy[0]) / (2 * h)
    assert du == pytest.approx(6.0 * fin.force["100"][1], rel=5e-5)
    ratio = fin.force["100"][1] / small.force["100"][1]
    assert 1e-3 < 1.0 - ratio < 0.01
    assert fin.strain == "finite" and np.all(fin.iterations >= 2)
    with pytest.raises(ValueError, match="strain"):
        lattice_fem("sc", 0.45, ds, strain="large")
    monkeypatch.setattr(lf, "_AUGMENT", 0.0)
    plain = lattice_fem("sc", 0.45, ds[:1], strain="finite").force["100"]
    np.testing.assert_allclose(plain, fin.force["100"][:1], rtol=1e-8)


def _ratios(lattice):
    from mcdem.reference.lattice_fem import equivalent_force

    d, finite, doc = load_lattice_table(lattice, strain="finite")
    small = {nu: equivalent_force(lattice, doc["force_small"][f"level0/nu{nu:g}"]) for nu in finite}
    return d, {nu: finite[nu] / small[nu] for nu in finite}, doc


@pytest.mark.parametrize("lattice", ["sc", "bcc"])
def test_stored_finite_strain_tables(lattice):
    """The stored neo-Hookean tables against the small-strain solves on the same mesh: within
    1.5 % at the smallest load at every nu (the linear limit), softer at nu 0.3 everywhere
    (geometric softening, 1-3.4 %), stiffer at the end of the range for nu >= 0.45 and more so
    the nearer nu is to 1/2 (an incompressible solid cannot fill more than its cell).
    ``finite_strain_ratio`` interpolates the same ratio onto a DEM grid, NaN beyond it."""
    from mcdem.workflows.lattice import finite_strain_ratio

    d, ratio, doc = _ratios(lattice)
    assert doc["strain"] == "finite" and set(ratio) >= {0.3, 0.45, 0.49}
    for nu, r in ratio.items():
        assert abs(r[0] - 1.0) < 0.015, (nu, r[0])
    assert np.all(ratio[0.3] < 1.0) and np.all(ratio[0.3] > 0.95)
    last = {nu: r[np.isfinite(r)][-1] for nu, r in ratio.items()}
    if lattice == "sc":
        assert last[0.45] > 1.1 and last[0.49] > last[0.45]
    grid = np.concatenate([d[:2], [d[-1] + 0.01]])
    interp = finite_strain_ratio(lattice, grid)
    np.testing.assert_allclose(interp[0.3][:2], ratio[0.3][:2], rtol=1e-12)
    assert np.isnan(interp[0.3][2])
    assert finite_strain_ratio(lattice, grid, loading="uniaxial") == {}


@pytest.mark.validate
def test_finite_strain_table_recomputes(validation):
    """The stored simple-cubic neo-Hookean curve at nu 0.49 (the whole load path, where the
    finite-strain stiffening is largest) recomputes."""
    d, finite, _ = load_lattice_table("sc", strain="finite")
    r = lattice_fem("sc", 0.49, d, strain="finite")
    dev = float(np.abs(r.force["100"] / finite[0.49] - 1).max())
    validation.value("max |F recomputed / stored - 1|", dev, "<=", 1e-7)
    assert dev <= 1e-7
