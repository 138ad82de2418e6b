"""The calibrated set-up (``mcdem.calibrated``): the patch closure with gamma(nu) and E_fit(nu)
fitted to the lattice FEM (``mcdem/data/calibration_patch.json``), its reader, and what it
gives on the lattices it was fitted to and on the packings it was not."""

import json
import warnings

import numpy as np
import pytest

import mcdem
from mcdem.engine import calibration
from mcdem.engine.presets import preset_model
from mcdem.reference.lattice import load_lattice_table
from mcdem.workflows.calibration.closure import LATTICE_POISSON, lattice_fit
from mcdem.workflows.calibration.tasks import hash_sources
from mcdem.workflows.lattice import lattice_run

GEL = mcdem.Material(23.3e3, 0.45, 1000.0)


@pytest.fixture(scope="module")
def stored():
    return calibration.load_closure_calibration()


def test_calibrated_is_the_patch_closure_with_the_stored_table(stored):
    """``mcdem.calibrated`` gives the patch kernel (no switch) with gamma of the table and the
    material with E x e_scale, at the table's nodes and between them (linear in nu)."""
    t = sorted(stored["table"], key=lambda r: r["poisson"])
    assert [r["poisson"] for r in t] == list(LATTICE_POISSON)
    for a, b in zip(t[:-1], t[1:]):
        for w in (0.0, 0.25):
            nu = (1 - w) * a["poisson"] + w * b["poisson"]
            mat, model = mcdem.calibrated(
                mcdem.Material(GEL.youngs_modulus, nu, GEL.density), restitution=0.4, friction=0.2
            )
            mc = model.multicontact
            assert mc.kernel is mcdem.MCKernel.SPHERE_PATCH and mc.mpr is None
            assert mc.gamma == pytest.approx((1 - w) * a["gamma"] + w * b["gamma"], rel=1e-12)
            want = (1 - w) * a["e_scale"] + w * b["e_scale"]
            assert mat.youngs_modulus == pytest.approx(GEL.youngs_modulus * want, rel=1e-12)
            assert (model.restitution, model.friction) == (0.4, 0.2)


def test_the_preset_and_the_readers_agree():
    mat, model = mcdem.calibrated(GEL)
    m2, e_scale = preset_model("mc_patch_cal", restitution=0.5, poisson_ratio=0.45)
    assert m2 == model and mat.youngs_modulus == GEL.youngs_modulus * e_scale
    mc, s = mcdem.calibrated_multicontact(0.45)
    assert mc == model.multicontact and s == e_scale
    with pytest.warns(UserWarning, match="mcdem.calibrated"):
        assert mcdem.MultiContact.calibrated(0.45) == mc
    # the half-space advanced model stays one keyword away (the shear study's amc_cal)
    _, adv = mcdem.calibrated(GEL, closure="advanced")
    assert adv == preset_model("amc_cal", restitution=0.5, poisson_ratio=0.45)[0]
    assert adv.multicontact.advanced and adv.multicontact.kernel is not mc.kernel
    # one table names every calibrated closure: its preset, the preset it runs on, its kernel
    from mcdem.engine.presets import CALIBRATED_PRESETS, PRESETS
    from mcdem.scenes.shear import CALIBRATED

    assert set(CALIBRATED_PRESETS) == {p.name for p in PRESETS.values() if p.calibrated}
    for name, c in calibration.CLOSURES.items():
        got = preset_model(c.preset, restitution=0.5, poisson_ratio=0.45)[0].multicontact
        assert (
            got.kernel.value
            == c.kernel
            == mcdem.calibrated_parameters(0.45, closure=name)["kernel"]
        )
        assert PRESETS[c.base].multicontact == PRESETS[c.preset].multicontact
        assert CALIBRATED[c.preset] == (name, c.base)


def test_range_and_errors():
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the calibrated range is [0.3, 0.5]: no warning
        for nu in (0.3, 0.42, 0.4999, 0.5):
            p = mcdem.calibrated_parameters(nu)
            assert not p["extrapolated"] and p["action"] == "none" and p["mpr"] is None
        # the fit is of the closure's equilibrium: the implicit mode does not warn
        mcdem.calibrated(GEL, mode="implicit")
    with pytest.warns(UserWarning, match=r"outside the calibrated range \[0.3, 0.5\]"):
        assert mcdem.calibrated_parameters(0.2)["extrapolated"]
    with pytest.raises(mcdem.InputError, match="poisson_ratio must lie in"):
        mcdem.calibrated_parameters(0.6)
    with pytest.raises(mcdem.InputError, match="unknown closure 'halfspace'"):
        mcdem.calibrated(GEL, closure="halfspace")
    with pytest.raises(mcdem.InputError, match="unknown closure"):
        mcdem.calibrated_parameters(0.4, closure="patch")


def test_a_file_of_another_schema_is_refused(tmp_path):
    f = tmp_path / "c.json"
    f.write_text(calibration.DATA_PATH.read_text())  # the advanced model's file
    with pytest.raises(mcdem.InputError, match="unknown closure calibration schema"):
        mcdem.calibrated_parameters(0.4, path=f)
    with pytest.raises(mcdem.InputError, match="mcdem calibrate --closure sphere_patch"):
        mcdem.calibrated_parameters(0.4, path=tmp_path / "missing.json")


def test_stored_table_is_the_lattice_fit_recomputed(stored):
    """The stored gamma and E scale are the fit to today's lattice tables (recomputed here;
    the bootstrap only sets the intervals), and the tables are the ones the file names."""
    fresh = lattice_fit(n_boot=2)
    for row, new in zip(stored["lattice"]["per_nu"], fresh):
        for k in ("poisson", "gamma", "e_scale", "rms", "rms_at_1", "n_points"):
            assert row[k] == pytest.approx(new[k], rel=1e-9, abs=1e-12), k
        lo, hi = row["gamma_ci"]
        assert lo < row["gamma"] < hi and hi - lo < 0.02  # identified, unlike the packings'
        lo, hi = row["e_scale_ci"]
        assert lo < row["e_scale"] < hi and hi - lo < 0.02
        assert row["rms"] < 0.01 and row["rms"] <= row["rms_at_1"]
    tables = stored["lattice"]["tables"]
    from mcdem.reference.lattice import SMALL_STRAIN_TABLES

    assert len(tables) == len(SMALL_STRAIN_TABLES)
    for (lat, load), path in SMALL_STRAIN_TABLES.items():
        assert tables[f"{lat}_{load}"]["sha"] == hash_sources([path])
    assert stored["closure"] == "sphere_patch" and stored["action"] == "none"


def test_engine_with_the_calibrated_closure_on_the_lattices():
    """The engine with ``mcdem.calibrated`` on the periodic lattices, against the linear FEM:
    settled (no cycle, no runaway) and within 2 % at phi 0.63-0.88 (sc) and 0.72-0.93 (bcc)
    at nu 0.3 and 0.49 (the closure on all 28 fitted points per nu: -1.7 ... +1.1 %; the
    issue's bar is 10 %; the calibrated half-space model is -14 to +54 % off there)."""
    for lattice, idx in (("sc", (2, 5, 7)), ("bcc", (1, 5, 9))):
        d, fem, _ = load_lattice_table(lattice)
        for nu in (0.3, 0.49):
            for i in idx:
                r = lattice_run("mc_patch_cal", nu, float(d[i]), lattice=lattice)
                assert r.status == "settled", (lattice, nu, r.phi, r.status)
                assert r.phi <= 0.935
                assert r.force / fem[nu][i] == pytest.approx(1.0, abs=0.02), (lattice, nu, r.phi)


def test_packing_check_is_out_of_sample(stored):
    """The stored packing half: every packing of the ensemble at every checked nu, none in
    the fit, every run whole. The closure that saw no packing stays within 1.35x the
    out-of-sample error of the advanced fit that saw the other five (measured 0.83-1.30x),
    below 0.05 and at a third of Hertz's or less; with the common E scale the packings alone
    would ask for (0.95-1.00) it comes within 1.3x as well (the offset is a scale, not a
    shape: the point-kernel reference and the dynamic protocol against the lattice FEM)."""
    pk = stored["packings"]
    names = [p["name"] for p in stored["provenance"]["packings"]]
    assert len(names) == 6 and "out of sample" in pk["method"] and pk["kernel"] == "sphere"
    advanced = calibration.load_calibration()["validation"]["per_nu"]
    hertz = {r["poisson"]: r["nrmse"]["hertz"] for r in advanced}
    assert [r["poisson"] for r in pk["per_nu"]] == sorted(hertz)
    for row in pk["per_nu"]:
        assert [r["packing"] for r in row["per_packing"]] == names
        errs = np.array([r["nrmse"] for r in row["per_packing"]])
        assert np.all(np.isfinite(errs)) and all(r["points"] == 10 for r in row["per_packing"])
        assert row["nrmse"] == pytest.approx(np.sqrt(np.mean(errs**2)), rel=1e-12)
        assert all(r["failures"] == 0 for r in row["per_packing"])
        assert row["nrmse"] < 0.05 and row["nrmse"] < hertz[row["poisson"]] / 3
        assert row["nrmse"] <= 1.35 * row["advanced_out_of_sample"]
        assert 0.94 < row["e_scale_packings"] < 1.01
        assert row["nrmse_at_e_scale_packings"] <= min(
            row["nrmse"], 1.35 * row["advanced_out_of_sample"]
        )


def test_the_file_round_trips_through_json(stored, tmp_path):
    f = tmp_path / "c.json"
    f.write_text(json.dumps(stored))
    assert mcdem.calibrated_parameters(0.45, path=f) == mcdem.calibrated_parameters(0.45)


def test_shear_params_carry_the_calibration():
    """``ShearParams.calibrated(model="mc_patch_cal")`` holds gamma and e_scale of the stored
    fit (part of the run's key) and runs the patch kernel; the default stays ``amc_cal``."""
    from mcdem.scenes.shear import ShearParams, make_model, material_for

    p = ShearParams.calibrated(model="mc_patch_cal", phi=0.8, shear_rate_star=1e-3, poisson=0.5)
    want = mcdem.calibrated_parameters(0.5)
    assert (p.gamma, p.e_scale, p.mpr) == (want["gamma"], want["e_scale"], None)
    mc = make_model(p).multicontact
    assert mc.kernel is mcdem.MCKernel.SPHERE_PATCH and mc.gamma == p.gamma and mc.mpr is None
    assert material_for(p).youngs_modulus == p.e_scale
    assert ShearParams.calibrated(phi=0.8, shear_rate_star=1e-3).model == "amc_cal"
    with pytest.raises(mcdem.InputError, match="needs gamma and e_scale"):
        ShearParams(phi=0.8, shear_rate_star=1e-3, model="mc_patch_cal")
    with pytest.raises(mcdem.InputError, match="model must be one of"):
        ShearParams.calibrated(model="mc_patch", phi=0.8, shear_rate_star=1e-3)
    # resolve: a calibrated model filled in, any other as given, unknown names refused
    kw = dict(phi=0.8, shear_rate_star=1e-3, poisson=0.5)
    assert ShearParams.resolve(model="mc_patch_cal", **kw) == p
    assert ShearParams.resolve(model="mc_patch", **kw) == ShearParams(model="mc_patch", **kw)
    with pytest.raises(mcdem.InputError, match="unknown shear parameters"):
        ShearParams.resolve(model="mc_patch_cal", speed=1.0, **kw)


def test_compress_runs_the_patch_presets(tmp_path):
    """``mcdem compress --model mc_patch,mc_patch_cal`` (the docs name both; the command's
    list stopped at amc_cal before): both run, the calibrated one with its E scale."""
    from types import SimpleNamespace

    from mcdem.cli import main
    from mcdem.cli.compress import model_for

    args = ["compress", "--n", "60", "--end-phi", "0.62", "--samples", "3", "--no-progress"]
    assert main([*args, "--model", "mc_patch,mc_patch_cal", "--out", str(tmp_path)]) == 0
    ns = SimpleNamespace(
        calibrated=False, restitution=0.3, friction=0.0, mode="explicit", poisson=0.45,
        gamma=1.3, mpr=None, mpr_action="fallback", youngs_modulus=1e4, density=1000.0,
    )  # fmt: skip
    model, mat = model_for("mc_patch_cal", ns)
    want = mcdem.calibrated_parameters(0.45)
    assert model.multicontact.gamma == want["gamma"]  # the preset's gamma, not --gamma
    assert mat.youngs_modulus == pytest.approx(1e4 * want["e_scale"])
    model, mat = model_for("mc_patch", ns)
    assert model.multicontact.gamma == 1.3 and mat is None
