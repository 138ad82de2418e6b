"""The engine on the periodic simple-cubic lattice (mcdem.workflows.lattice): exact Hertz,
the standard MC's fixed point, and the classification of the MPR switch's behaviour."""

import numpy as np
import pytest

from mcdem.cli import main
from mcdem.workflows.lattice import LATTICE_MODELS, lattice_model, sc_lattice_run


def test_hertz_on_the_lattice_is_exact():
    nu, d = 0.3, 0.08
    r = sc_lattice_run("hertz", nu, d, steps=20, window=10)
    assert r.status == "settled"
    assert r.force == pytest.approx((4 / 3) / (1 - nu**2) * d**1.5, rel=1e-12)


def test_explicit_and_implicit_mc_share_the_fixed_point():
    a = sc_lattice_run("mc", 0.45, 0.04, steps=200)
    b = sc_lattice_run("mc_implicit", 0.45, 0.04, steps=20, window=10)
    assert a.status == b.status == "settled"
    assert a.force == pytest.approx(b.force, rel=1e-8)
    assert a.force > sc_lattice_run("hertz", 0.45, 0.04, steps=20, window=10).force


def test_the_switch_cycles_and_the_runaway_stops():
    """Known misbehaviour on the static lattice (docs/dense.rst): the standard MC has no fixed
    point at nu 0.49, d 0.16 (the run stops, naming the particle), the fallback switch cycles
    between Hertz and the corrected force, the cap settles."""
    mc = sc_lattice_run("mc", 0.49, 0.16)
    assert mc.status == "runaway" and "particle" in mc.message
    fb = sc_lattice_run("amc_fallback", 0.49, 0.16)
    hertz = sc_lattice_run("hertz", 0.49, 0.16, steps=20, window=10).force
    assert fb.status == "cycling" and fb.period >= 2
    assert fb.force_min == pytest.approx(hertz, rel=1e-9)
    assert fb.force_max > 1.5 * hertz
    cap = sc_lattice_run("amc_cap", 0.49, 0.16)
    assert cap.status == "settled" and cap.switched > 0


def test_models_and_input_checks():
    assert set(LATTICE_MODELS) >= {"hertz", "mc", "amc_fallback", "amc_cap", "amc_cal"}
    mat, model = lattice_model("amc_cal", 0.45)
    assert mat.youngs_modulus != 1.0e6 and model.multicontact.mpr is not None
    with pytest.raises(ValueError, match="unknown lattice model"):
        lattice_model("nope", 0.3)
    with pytest.raises(ValueError, match="d must be"):
        sc_lattice_run("hertz", 0.3, 0.5)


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
