"""The engine converges to the nonlocal quasi-static reference as the piston speed -> 0,
with identical physics (Hertz; and Hertz + the half-space multi-contact kernel, same gamma,
same contact points): NRMSE of the stress–phi curves falls with the speed.

Fast version: a jittered fcc block of 32 spheres. The 514-particle version is
``@pytest.mark.validate`` (run: ``bash scripts/test.sh -m validate``)."""

from __future__ import annotations

import numpy as np
import pytest

import mcdem
from mcdem.workflows.verification import compare_with_reference

reference = pytest.importorskip("mcdem.reference")

MAT = mcdem.Material(23.3e3, 0.5, 1000.0)


@pytest.fixture(scope="module")
def block():
    x, r, box = reference.jittered_fcc_packing((2, 2, 2), 0.01, seed=1)
    h0 = float(box.upper[2])
    return x, r, tuple(box.lengths[:2]), np.linspace(h0, 0.93 * h0, 5)


@pytest.mark.parametrize("name", ["hertz", "mc_implicit"])
def test_dem_converges_to_reference_as_speed_goes_to_zero(block, name):
    x, r, lxy, heights = block
    if name == "hertz":
        mc, kernel = None, None
    else:
        mc, kernel = mcdem.MultiContact(gamma=1.0, mode="implicit"), reference.HalfSpaceKernel(1.0)
    model = mcdem.ContactModel(restitution=0.3, multicontact=mc)
    with mcdem.parallel.num_threads(1):
        res = compare_with_reference(
            x, r, lxy, heights, MAT, model, [0.004, 0.001], kernel, settle_steps=3000
        )
    assert np.all(np.isfinite(res.reference)) and np.all(np.diff(res.reference) > 0)
    fast, slow = res.nrmse
    # measured: hertz 0.39% -> 0.097%, mc implicit 0.37% -> 0.091% (first order in speed)
    assert slow < 0.005
    assert slow < 0.4 * fast


@pytest.mark.validate
def test_hydrogel514_mc_implicit_converges_to_reference(hydrogel_path, validation):
    from mcdem.io import read_lammps_data
    from mcdem.scenes.hydrogel514 import BOX_XY

    d = read_lammps_data(hydrogel_path)
    heights = np.linspace(0.1676430125, 0.150, 6)
    model = mcdem.ContactModel(
        restitution=0.3, multicontact=mcdem.MultiContact(gamma=1.0, mode="implicit")
    )
    res = compare_with_reference(
        d.positions,
        d.radii,
        BOX_XY,
        heights,
        MAT,
        model,
        [0.02, 0.005, 0.00125],
        reference.HalfSpaceKernel(1.0),
        settle_steps=5000,
    )
    print(
        "phi",
        res.phi,
        "\nref",
        res.reference,
        "\nNRMSE per speed",
        dict(zip(res.speeds, res.nrmse)),
    )
    validation.value("NRMSE at the slowest piston", res.nrmse[-1], "<=", 0.05)
    validation.value("NRMSE slowest / fastest", res.nrmse[-1] / res.nrmse[0], "<=", 1.0)
    assert res.nrmse[-1] < res.nrmse[0]
    assert res.nrmse[-1] < 0.05
