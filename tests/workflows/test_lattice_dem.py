"""The engine on the periodic simple-cubic and body-centred-cubic lattices
(mcdem.workflows.lattice): exact Hertz, the standard MC's fixed point, the classification of the
MPR switch's behaviour, and the patch closure against the bcc FEM."""

import math

import numpy as np
import pytest

from mcdem.cli import main
from mcdem.reference.lattice import load_lattice_table
from mcdem.workflows.lattice import LATTICE_MODELS, lattice_model, lattice_positions, lattice_run


def test_hertz_on_the_lattice_is_exact():
    nu, d = 0.3, 0.08
    r = lattice_run("hertz", nu, d, steps=20, window=10)
    assert r.status == "settled"
    assert r.force == pytest.approx((4 / 3) / (1 - nu**2) * d**1.5, rel=1e-12)


def test_bcc_positions_and_hertz():
    """Every bcc sphere has 8 nearest neighbours at 2 R (1 - d) (overlap 2 d R) across the
    periodic box, and the 6 second ones at 4 R (1 - d) / sqrt 3 (apart); Hertz is exact."""
    d, n = 0.05, 3
    pos, side = lattice_positions("bcc", d, n, radius=1.0)
    side = side[0]
    assert pos.shape == (2 * n**3, 3)
    diff = pos[:, None] - pos[None]
    diff -= side * np.round(diff / side)
    dist = np.sort(np.linalg.norm(diff, axis=-1), axis=1)[:, 1:]
    np.testing.assert_allclose(dist[:, :8], 2 * (1 - d), rtol=1e-12)
    np.testing.assert_allclose(dist[:, 8:14], 4 * (1 - d) / math.sqrt(3), rtol=1e-12)
    nu = 0.45
    r = lattice_run("hertz", nu, d, lattice="bcc", steps=20, window=10)
    assert r.status == "settled" and r.lattice == "bcc"
    assert r.force == pytest.approx((4 / 3) / (1 - nu**2) * d**1.5, rel=1e-12)
    assert r.phi == pytest.approx(math.pi * math.sqrt(3) / 8 / (1 - d) ** 3)


def test_patch_closure_follows_the_bcc_fem():
    """On the bcc lattice the engine's mc_patch is within 5 % of the FEM's stress and settles
    up to phi 0.93 (nu 0.49: 8 contacts at 70.5 / 109.5 / 180 degrees, not the sc geometry it
    was first checked on); the standard MC overshoots there and the calibrated advanced MC
    does not settle at phi 0.93."""
    d, fem, _ = load_lattice_table("bcc")
    nu = 0.49
    for i in (1, 5, 9):  # phi 0.72, 0.82, 0.93
        r = lattice_run("mc_patch", nu, float(d[i]), lattice="bcc")
        assert r.status == "settled"
        assert r.force / fem[nu][i] == pytest.approx(1.0, abs=0.05)
    mc = lattice_run("mc", nu, float(d[9]), lattice="bcc")
    assert mc.status == "runaway" or mc.force / fem[nu][9] > 1.2
    assert lattice_run("amc_cal", nu, float(d[9]), lattice="bcc").status != "settled"


def test_explicit_and_implicit_mc_share_the_fixed_point():
    a = lattice_run("mc", 0.45, 0.04, steps=200)
    b = lattice_run("mc_implicit", 0.45, 0.04, steps=20, window=10)
    assert a.status == b.status == "settled"
    assert a.force == pytest.approx(b.force, rel=1e-8)
    assert a.force > lattice_run("hertz", 0.45, 0.04, steps=20, window=10).force


def test_the_switch_cycles_and_the_runaway_stops():
    """Known misbehaviour on the static lattice (docs/dense.rst): the standard MC has no fixed
    point at nu 0.49, d 0.16 (the run stops, naming the particle), the fallback switch cycles
    between Hertz and the corrected force, the cap settles."""
    mc = lattice_run("mc", 0.49, 0.16)
    assert mc.status == "runaway" and "particle" in mc.message
    fb = lattice_run("amc_fallback", 0.49, 0.16)
    hertz = lattice_run("hertz", 0.49, 0.16, steps=20, window=10).force
    assert fb.status == "cycling" and fb.period >= 2
    assert fb.force_min == pytest.approx(hertz, rel=1e-9)
    assert fb.force_max > 1.5 * hertz
    cap = lattice_run("amc_cap", 0.49, 0.16)
    assert cap.status == "settled" and cap.switched > 0


def test_models_and_input_checks():
    assert set(LATTICE_MODELS) >= {"hertz", "mc", "amc_fallback", "amc_cap", "amc_cal"}
    mat, model = lattice_model("amc_cal", 0.45)
    assert mat.youngs_modulus != 1.0e6 and model.multicontact.mpr is not None
    with pytest.raises(ValueError, match="unknown lattice model"):
        lattice_model("nope", 0.3)
    with pytest.raises(ValueError, match="d must be"):
        lattice_run("hertz", 0.3, 0.5)
    with pytest.raises(ValueError, match="lattice must be"):
        lattice_run("hertz", 0.3, 0.05, lattice="fcc")


def test_cli_writes_table_and_figure(tmp_path, capsys):
    rc = main(
        [
            "reference",
            "lattice",
            "--poisson",
            "0.49",
            "--models",
            "hertz",
            "amc_fallback",
            "--out",
            str(tmp_path),
            "--no-progress",
        ]
    )
    assert rc == 0
    for name in ("lattice.csv", "lattice.json", "lattice.png"):
        assert (tmp_path / name).stat().st_size > 0
    rows = np.genfromtxt(
        tmp_path / "lattice.csv",
        delimiter=",",
        names=True,
        dtype=None,
        encoding="utf-8",
        comments="#",
    )
    assert {"hertz", "amc_fallback", "closure:sphere_patch"} <= set(rows["model"])


def test_cli_bcc_and_uniaxial(tmp_path):
    """--lattice bcc and --loading uniaxial write their own files; a pair without a stored
    table is refused naming it (exit 2)."""
    common = ["--poisson", "0.49", "--models", "mc_patch", "--no-progress"]
    assert main(["reference", "lattice", "--lattice", "bcc", "--out", str(tmp_path)] + common) == 0
    assert (
        main(["reference", "lattice", "--loading", "uniaxial", "--out", str(tmp_path)] + common)
        == 0
    )
    for stem in ("lattice_bcc", "lattice_uniaxial"):
        rows = np.genfromtxt(
            tmp_path / f"{stem}.csv", delimiter=",", names=True, dtype=None, encoding="utf-8"
        )
        patch = rows[rows["model"] == "mc_patch"]
        assert np.all(patch["status"] == "settled")
        keep = patch["phi"] < 0.935
        np.testing.assert_array_less(np.abs(patch["force_over_fem"][keep] - 1.0), 0.05)
    bad = ["reference", "lattice", "--lattice", "bcc", "--loading", "uniaxial"]
    assert main(bad + ["--out", str(tmp_path)] + common) == 2


def test_the_engine_fit_reproduces_the_stored_calibration_and_fits_the_conservative_closure():
    """fit_gamma_on_lattices by engine runs: on the plain patch closure it lands on the stored
    calibration (fitted on the lattice closed forms, which the engine equals to 1e-4) at
    nu 0.45; the conservative closure, refitted the same way, is within 3.5 % of the FEM at
    every lattice point to phi 0.935 at nu 0.49 (measured 3.1 %, gamma 1.011, E x 0.981)."""
    from mcdem import calibrated_parameters
    from mcdem.workflows.lattice import fit_gamma_on_lattices

    want = calibrated_parameters(0.45)
    plain = fit_gamma_on_lattices(
        dict(kernel="sphere_patch"), 0.45, gammas=np.arange(0.97, 1.005, 0.01)
    )
    assert plain["n_points"] == 28
    assert abs(plain["gamma"] - want["gamma"]) < 3e-3
    assert abs(plain["e_scale"] - want["e_scale"]) < 2e-3
    cons = fit_gamma_on_lattices(
        dict(kernel="sphere_patch", conservative=True), 0.49, gammas=np.arange(0.99, 1.035, 0.01)
    )
    assert 1.0 < cons["gamma"] < 1.03 and cons["max_error"] < 0.035 and cons["rms"] < 0.015
