"""The FEM of a sphere in a cubic lattice with several contact kinds (mcdem.reference.lattice_fem):
the simple-cubic case equals the hydrostatic six-platen model, the work identity, the stored
body-centred-cubic table (mesh convergence, recomputation, the <100> contacts that bulging
closes) and the closures on it."""

import math

import numpy as np
import pytest

from mcdem.reference.compression import sphere_compression
from mcdem.reference.lattice import fit_closure, load_lattice_table, sc_closure_force
from mcdem.reference.lattice_fem import (
    lattice_d_for_phi,
    lattice_fem,
    lattice_phi,
    lattice_platens,
)


def test_phi_of_the_lattices():
    assert lattice_phi("sc", 0.0) == pytest.approx(math.pi / 6)
    assert lattice_phi("bcc", 0.0) == pytest.approx(math.pi * math.sqrt(3) / 8)
    d = np.array([0.01, 0.05, 0.12])
    np.testing.assert_allclose(lattice_d_for_phi("bcc", lattice_phi("bcc", d)), d, rtol=1e-12)
    # the <100> planes of bcc are 2/sqrt 3 further out than the <111> ones
    near, second = lattice_platens("bcc")
    assert (near.count, near.share, second.count, second.share) == (8, 6, 6, 8)
    assert second.height(0.0) == pytest.approx(2 / math.sqrt(3))


@pytest.mark.parametrize("lattice,nu,d", [("sc", 0.3, 0.04), ("bcc", 0.49, 0.11)])
def test_force_is_the_derivative_of_the_elastic_energy(lattice, nu, d):
    """dU/dd = sum over kinds of count x F x dh/d(-d): a wrong share (wedges per platen), count
    or plane height breaks it. The simple-cubic case equals the six-platen model of
    mcdem.reference.compression. At bcc nu 0.49, d 0.11 both kinds carry load; there the solve
    spans the stored grid (the mesh depends on its ends), so the stored table recomputes too."""
    h = 1e-4
    if lattice == "bcc":
        grid, _, doc = load_lattice_table("bcc")
        ds = np.sort(np.concatenate([grid, [d - h, d + h]]))
    else:
        ds = np.array([d - h, d, d + h])
    r = lattice_fem(lattice, nu, ds)
    if lattice == "sc":  # the same wedge, mesh and LCP as the six-platen model: to round-off
        ref = sphere_compression("hydrostatic", nu, ds, 0).force
        np.testing.assert_allclose(r.force["100"], ref, rtol=1e-10)
    i = int(np.argmin(np.abs(ds - d)))
    du = (r.energy[i + 1] - r.energy[i - 1]) / (2 * h)
    work = sum(p.count * p.ratio * r.force[p.name][i] for p in lattice_platens(lattice))
    assert du == pytest.approx(work, rel=1e-8)
    if lattice == "bcc":
        assert r.force["100"][i] > 0.05 * r.force["111"][i]
        on_grid = np.isin(ds, grid)
        for kind in ("111", "100"):
            stored = np.asarray(doc["force"][f"level0/nu{nu:g}"][kind])
            np.testing.assert_allclose(r.force[kind][on_grid], stored, rtol=1e-8, atol=1e-14)


def test_bcc_table_is_mesh_converged():
    """The reference mesh (level 1) against level 0: the equivalent force within 0.5 % at
    nu <= 0.45 and within 1 % at nu 0.49 and 0.4999 (0.70 and 0.89 % at worst; the deviation
    changes sign from point to point, the contact's resolution on the mesh)."""
    d, f1, doc = load_lattice_table("bcc")
    assert doc["reference_level"] == 1
    _, f0, _ = load_lattice_table("bcc", level=0)
    assert set(f0) == set(f1) == {0.3, 0.4, 0.45, 0.49, 0.4999}
    for nu in f0:
        tol = 5e-3 if nu <= 0.45 else 1e-2
        np.testing.assert_array_less(np.abs(f0[nu] / f1[nu] - 1.0), tol)


def test_bcc_second_contacts_close_by_bulging_only_near_incompressibility():
    """A rigid sphere reaches the <100> planes only at d = 0.134 (phi 1.05); the elastic one
    touches them from phi 0.93 at nu >= 0.49 and 0.965 at nu 0.4-0.45 (by bulging into the
    holes between its 8 contacts), and not measurably at nu 0.3 (< 1e-3 of the <111> force
    at phi 0.998)."""
    d, _, doc = load_lattice_table("bcc")
    phi = lattice_phi("bcc", d)
    ratio = lambda nu: np.divide(  # noqa: E731
        doc["force"][f"level1/nu{nu:g}"]["100"], doc["force"][f"level1/nu{nu:g}"]["111"]
    )
    assert ratio(0.3).max() < 1e-3
    for nu, onset in ((0.4, 0.965), (0.45, 0.965), (0.49, 0.933), (0.4999, 0.933)):
        closed = phi[ratio(nu) > 1e-3]
        assert closed.min() == pytest.approx(onset, abs=2e-3), nu
    assert np.all(ratio(0.4999) >= ratio(0.49))


def test_patch_closure_holds_on_bcc():
    """The patch-averaged finite-sphere closure on the 8 nearest contacts is within 5 % of the
    FEM's stress up to phi 0.93 at every nu (beyond, the <100> contacts it does not see carry
    load); the half-space point closure is 15 % low at nu 0.3, the point finite-sphere one
    20 % high at phi 0.90."""
    d, fem, _ = load_lattice_table("bcc")
    keep = lattice_phi("bcc", d) < 0.935
    for nu in (0.3, 0.45, 0.49, 0.4999):
        ratio = sc_closure_force("sphere_patch", nu, d[keep], lattice="bcc") / fem[nu][keep]
        np.testing.assert_array_less(np.abs(ratio - 1.0), 0.05)
    hs = sc_closure_force("halfspace", 0.3, d[keep], lattice="bcc") / fem[0.3][keep]
    assert hs.min() < 0.87
    i = int(np.argmin(np.abs(lattice_phi("bcc", d) - 0.903)))
    assert sc_closure_force("sphere", 0.45, d[[i]], lattice="bcc")[0] / fem[0.45][i] > 1.15


def test_bad_inputs_are_named():
    with pytest.raises(ValueError, match="lattice"):
        lattice_fem("fcc", 0.3, [0.01])
    with pytest.raises(ValueError, match="poisson_ratio"):
        lattice_fem("bcc", 0.6, [0.01])
    with pytest.raises(ValueError, match="increasing"):
        lattice_fem("bcc", 0.3, [0.02, 0.01])


@pytest.mark.validate
def test_octant_cell_against_the_wedge(validation):
    """The uniaxial problem lives on the octant (its symmetry is only a square prism's), where
    level 1 exceeds the solver's memory. The same octant mesh on the isotropic simple-cubic
    problem, against the wedge's level-1 reference: within 0.7 %, the wedge's own level-0
    error; so the uniaxial table's level 0 carries that error too."""
    d, f1, _ = load_lattice_table("sc")
    idx = [1, 4]  # d = 0.04, 0.10
    r = lattice_fem("sc", 0.45, d[idx], cell="octant")
    dev = max(float(np.abs(r.force[n] / f1[0.45][idx] - 1).max()) for n in "xyz")
    validation.value("max |F_octant0 / F_wedge1 - 1|", dev, "<=", 0.007)
    assert dev <= 0.007


@pytest.mark.validate
def test_uniaxial_table(validation):
    """Uniaxial simple cubic (lateral planes held): the axial force is stiffer than Hertz by
    the finite size, the lateral planes carry the Poisson bulge (more at nu 0.49 than 0.3), the
    two lateral kinds are equal by symmetry, and the stored table recomputes."""
    d, fax, doc = load_lattice_table("sc", loading="uniaxial")
    lat = {nu: np.asarray(doc["force"][f"level0/nu{nu:g}"]["y"]) for nu in fax}
    for nu in fax:
        np.testing.assert_allclose(doc["force"][f"level0/nu{nu:g}"]["z"], lat[nu], rtol=1e-8)
        assert np.all(fax[nu] > (4 / 3) / (1 - nu**2) * d**1.5)
    assert np.all(lat[0.49] / fax[0.49] > lat[0.3] / fax[0.3])
    assert lat[0.49][-1] / fax[0.49][-1] > 0.05
    r = lattice_fem("sc", 0.3, d[[0]], loading="uniaxial")
    dev = abs(r.force["x"][0] / fax[0.3][0] - 1)
    validation.value("|F_x recomputed / stored - 1|", dev, "<=", 1e-8)
    assert dev <= 1e-8
    with pytest.raises(ValueError, match="loading"):
        lattice_fem("bcc", 0.3, [0.01], loading="uniaxial")


def test_patch_closure_needs_no_fit_on_the_lattices():
    """gamma and E of the patch closure fitted to the three lattice references together (sc,
    bcc to phi 0.935, uniaxial sc) at nu 0.45: both within 2 % of 1, identified to +-1 %
    (bootstrap over the points), RMS error < 1 %; the half-space point closure, fitted the
    same way, keeps an RMS error > 3 %."""
    g = np.linspace(0.8, 1.2, 81)
    patch = fit_closure("sphere_patch", 0.45, gammas=g, n_boot=200)
    assert patch["n_points"] == 28  # sc 8, bcc 10, uniaxial 10 up to phi 0.935
    assert abs(patch["gamma"] - 1) < 0.02 and abs(patch["e_scale"] - 1) < 0.02
    assert np.ptp(patch["gamma_ci"]) < 0.02 and patch["rms"] < 0.01
    assert fit_closure("halfspace", 0.45, gammas=g, n_boot=20)["rms"] > 0.03
