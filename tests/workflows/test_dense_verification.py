"""The dense regime on the measured packing (validation tier): the nonlocal reference with the
patch-averaged finite-sphere kernel reaches phi 0.85 on hydrogel514, and the engine with the
same law (``mc_patch``) follows it (docs/dense.rst). Run: ``bash scripts/validate.sh
tests/workflows/test_dense_verification.py`` (~15 min on 2 cores)."""

from __future__ import annotations

import numpy as np
import pytest

import mcdem
from mcdem.workflows.verification import compare_with_reference

reference = pytest.importorskip("mcdem.reference")


@pytest.mark.validate
def test_hydrogel514_mc_patch_follows_the_patch_reference_to_phi_085(hydrogel_path, validation):
    from mcdem.io import read_lammps_data
    from mcdem.scenes.hydrogel514 import BOX_XY, YOUNGS_MODULUS

    d = read_lammps_data(hydrogel_path)
    h0 = 0.1676430125
    vol = 4.0 / 3.0 * np.pi * np.sum(d.radii**3)
    phis = np.linspace(vol / (BOX_XY[0] * BOX_XY[1] * h0), 0.85, 27)
    heights = vol / (BOX_XY[0] * BOX_XY[1] * phis)
    heights[0] = h0
    mat = mcdem.Material(YOUNGS_MODULUS, 0.45, 1000.0)
    model, _ = mcdem.engine.preset_model("mc_patch", restitution=0.5)
    res = compare_with_reference(
        d.positions,
        d.radii,
        BOX_XY,
        heights,
        mat,
        model,
        [0.004],
        reference.PatchSphereKernel(1.0),
        settle_steps=3000,
    )
    print("phi", res.phi, "\nref", res.reference, "\ndem", res.dem[0], "\nNRMSE", res.nrmse)
    # measured 2026-12-21: the reference converges at all 27 steps; NRMSE 0.026, sigma ratio
    # at phi 0.85 1.000 (one run; the run-to-run scatter of a compression is ~1-4 %)
    reached = float(np.nanmax(res.phi[np.isfinite(res.reference)]))
    validation.value("reference phi reached", reached, ">=", 0.8499)
    validation.value("NRMSE mc_patch vs patch reference, phi 0.587-0.85", res.nrmse[0], "<=", 0.06)
    ratio = float(res.dem[0][-1] / res.reference[-1])
    validation.value("stress ratio at phi 0.85 (upper bound)", ratio, "<=", 1.08)
    validation.value("stress ratio at phi 0.85 (lower bound)", ratio, ">=", 0.92)
    assert np.all(np.isfinite(res.reference))
    assert res.nrmse[0] <= 0.06 and 0.92 <= ratio <= 1.08
