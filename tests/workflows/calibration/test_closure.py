"""The patch closure's calibration workflow (``mcdem calibrate --closure sphere_patch``) end to
end on a small packing: the lattice half is the lattice fit, the packing half runs the closure
with the interpolated table against the reference, the command stores nothing without
``--store`` and refuses the options of the other fit."""

import json

import numpy as np
import pytest

import mcdem
from mcdem.cli import main
from mcdem.engine.calibration import interpolate_table
from mcdem.workflows.calibration.closure import LATTICE_POISSON, lattice_fit


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    out = tmp_path_factory.mktemp("closure")
    rc = main(
        [
            "calibrate",
            "--closure",
            "sphere_patch",
            "--packings",
            "fcc:3,3,2,fcc:3,3,2:2",
            "--poisson",
            "0.42",
            "--replicas",
            "2",
            "--n-phi",
            "4",
            "--scheduler",
            "inline",
            "--no-progress",
            "--out",
            str(out),
        ]
    )
    assert rc == 0
    return out, json.loads((out / "calibration_patch.json").read_text())


def test_the_result_file(result):
    out, d = result
    assert d["schema"] == "mcdem.closure_calibration/1"
    assert (d["closure"], d["action"], d["mode"]) == ("sphere_patch", "none", "explicit")
    assert [r["poisson"] for r in d["table"]] == list(LATTICE_POISSON)
    fresh = lattice_fit(n_boot=2)
    for row, new in zip(d["table"], fresh):
        assert (row["gamma"], row["e_scale"]) == pytest.approx((new["gamma"], new["e_scale"]))
    # the same file is what the reader takes
    p = mcdem.calibrated_parameters(0.42, path=out / "calibration_patch.json")
    assert p["gamma"] == pytest.approx(interpolate_table(d["table"], 0.42, ("gamma",))["gamma"])


def test_the_packing_half_runs_the_interpolated_table(result):
    _, d = result
    (row,) = d["packings"]["per_nu"]
    want = interpolate_table(d["table"], 0.42, ("gamma", "e_scale"))
    assert (row["gamma"], row["e_scale"]) == pytest.approx((want["gamma"], want["e_scale"]))
    assert [r["packing"] for r in row["per_packing"]] == ["fcc:3,3,2", "fcc:3,3,2:2"]
    errs = np.array([r["nrmse"] for r in row["per_packing"]])
    assert np.all(np.isfinite(errs)) and row["nrmse"] == pytest.approx(np.sqrt(np.mean(errs**2)))
    assert row["nrmse_se"] is not None and np.isfinite(row["e_scale_packings"])
    for r in row["per_packing"]:
        assert len(r["stress"]) == len(r["reference"]) == len(r["phi"]) == 4
        assert r["failures"] == 0
    assert d["provenance"]["evaluations_computed"] == 2 * (1 + 2)  # refs + 2 replicas each


def test_resume_computes_nothing(result):
    out, _ = result
    args = ["calibrate", "--closure", "sphere_patch", "--packings", "fcc:3,3,2,fcc:3,3,2:2"]
    args += ["--poisson", "0.42", "--replicas", "2", "--n-phi", "4", "--scheduler", "inline"]
    assert main(args + ["--no-progress", "--out", str(out)]) == 0
    d = json.loads((out / "calibration_patch.json").read_text())
    assert d["provenance"]["evaluations_computed"] == 0


def test_options_of_the_other_fit_are_refused(tmp_path, capsys):
    assert main(["calibrate", "--closure", "sphere_patch", "--quick", "--out", str(tmp_path)]) == 2
    assert "do not apply" in capsys.readouterr().err
    assert not (tmp_path / "calibration_patch.json").exists()
