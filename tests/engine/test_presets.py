"""The model presets (mcdem.engine.presets): one table, one spelling, the defaults in one
place, and the calibrated set-up as one call (the contract mcdem.calibrated)."""

from __future__ import annotations

import json
import warnings

import pytest

import mcdem
from mcdem.engine import calibration
from mcdem.engine.presets import (
    DEFAULT_MPR,
    PRESETS,
    preset_model,
    preset_multicontact,
    preset_name,
)

GEL = mcdem.Material(23.3e3, 0.5, 1000.0)


def test_every_preset_builds_its_model():
    kinds = {}
    for name, p in PRESETS.items():
        model, e_scale = preset_model(name, restitution=0.5, poisson_ratio=0.45)
        mc = model.multicontact
        kinds[name] = (
            type(model.normal).__name__,
            None if mc is None else ("advanced" if mc.advanced else "standard"),
            None if mc is None else mc.kernel.value,
        )
        assert (e_scale != 1.0) == p.calibrated or e_scale == pytest.approx(1.0)
    assert kinds == {
        "hertz": ("Hertz", None, None),
        "hooke": ("Hooke", None, None),
        "mc": ("Hertz", "standard", "halfspace"),
        "amc": ("Hertz", "advanced", "halfspace"),
        "amc_cal": ("Hertz", "advanced", "halfspace"),
        "mc_patch": ("Hertz", "standard", "sphere_patch"),
        "mc_patch_cal": ("Hertz", "standard", "sphere_patch"),
    }
    assert preset_multicontact("amc")[0].mpr == DEFAULT_MPR == 0.1
    assert preset_multicontact("amc", mpr=0.2, action="cap")[0].action.value == "cap"
    assert preset_multicontact("mc", mpr=0.2)[0].mpr is None  # no switch on the standard model


def test_the_calibrated_preset_is_the_stored_fit():
    nu = 0.45
    mc, e_scale = preset_multicontact("amc_cal", poisson_ratio=nu)
    want, want_scale = mcdem.calibrated_multicontact(nu, closure="advanced")
    assert mc == want and e_scale == want_scale
    with pytest.raises(mcdem.InputError, match="Poisson ratio"):
        preset_multicontact("amc_cal")


def test_calibrated_returns_the_scaled_material_and_the_model():
    mat, model = mcdem.calibrated(GEL, restitution=0.4, friction=0.2)
    mc, e_scale = mcdem.calibrated_multicontact(0.5)
    assert mc.kernel is mcdem.MCKernel.SPHERE_PATCH
    assert model.multicontact == mc and model.restitution == 0.4 and model.friction == 0.2
    assert mat.youngs_modulus == GEL.youngs_modulus * e_scale and e_scale != 1.0
    assert (mat.poisson_ratio, mat.density) == (GEL.poisson_ratio, GEL.density)


def test_multicontact_calibrated_warns_that_e_is_scaled():
    with pytest.warns(UserWarning, match="mcdem.calibrated"):
        mc = mcdem.MultiContact.calibrated(0.5)
    assert mc == mcdem.calibrated(GEL)[1].multicontact


def test_names_old_spelling_and_unknown():
    assert preset_name("amc_calibrated") == "amc_cal"
    with pytest.raises(
        mcdem.InputError, match="known: hertz, hooke, mc, amc, amc_cal, mc_patch, mc_patch_cal"
    ):
        preset_name("amc2")


def test_a_calibration_file_with_the_old_spelling_reads_as_the_new(tmp_path):
    d = json.loads(calibration.DATA_PATH.read_text())
    text = json.dumps(d).replace('"amc_cal', '"amc_calibrated')
    assert "amc_calibrated" in text
    old = tmp_path / "old.json"
    old.write_text(text)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert calibration.load_calibration(old) == calibration.load_calibration()
