"""The shear campaign end to end through an embedded dask LocalCluster (tiny spec)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mcdem.analysis.fits import fit_quasistatic, qs_law
from mcdem.workflows.campaign import estimate_cost, load_spec, read_table, run_campaign


def test_tiny_campaign_runs_resumes_and_analyzes(tmp_path):
    spec = load_spec("tiny")
    d = tmp_path / "camp"
    rep = run_campaign(spec, d, progress=False, echo=lambda s: None)
    assert rep["n_runs"] == 4 and len(rep["computed"]) == 4 and not rep["failed"]
    rows = read_table(d)
    assert len(rows) == 4 and all(r["status"] == "done" for r in rows)
    assert all(r["p_star"] > 0 and r["Z"] > 3 for r in rows)
    # a second invocation recomputes nothing
    mtimes = {p: p.stat().st_mtime_ns for p in (d / "runs").glob("*/summary.json")}
    rep2 = run_campaign(spec, d, progress=False, echo=lambda s: None)
    assert rep2["computed"] == [] and len(rep2["skipped"]) == 4
    assert {p: p.stat().st_mtime_ns for p in (d / "runs").glob("*/summary.json")} == mtimes
    # a crashing run is reported, retried once, listed as failed; the others are untouched
    victim = d / "runs" / rows[0]["key"]
    (victim / "summary.json").unlink()
    (victim / "checkpoint.h5").write_bytes(b"not an hdf5 file")
    msgs = []
    rep3 = run_campaign(spec, d, progress=False, echo=msgs.append)
    assert rep3["retried"] == [rows[0]["key"]] and list(rep3["failed"]) == [rows[0]["key"]]
    assert len(msgs) == 2 and "failed" in msgs[0]
    assert json.loads((d / "failures.json").read_text())
    assert read_table(d)[0]["status"] == "missing"
    # analysis: figures and fit.json
    from mcdem.cli import main

    assert main(["analyze", "shear", str(d)]) == 0
    assert (d / "analysis" / "fit.json").exists()
    assert len(list((d / "analysis").glob("*.png"))) >= 5


def test_fit_quasistatic_recovers_parameters():
    phi = np.array([0.66, 0.7, 0.75, 0.8, 0.85, 0.9])
    p = qs_law(phi, 0.3, 0.62, 1.6)
    rng = np.random.default_rng(0)
    err = 0.02 * p
    f = fit_quasistatic(phi, p * (1 + 0.02 * rng.normal(size=phi.size)), err)
    assert f["ok"]
    for k, v in (("alpha_qs", 0.3), ("phi_c", 0.62), ("beta", 1.6)):
        assert abs(f[k] - v) < 4 * f[k + "_err"] + 1e-9, (k, f[k], f[k + "_err"])


@pytest.mark.parametrize("name", ["default", "full"])
def test_packaged_specs_and_cost(name):
    spec = load_spec(name)
    runs = spec.runs()
    assert {r.phi for r in runs} <= {0.625, 0.65, 0.7, 0.75, 0.8, 0.85, 0.9}
    assert len({r.shear_rate_star for r in runs}) >= 6
    rates = sorted({r.shear_rate_star for r in runs})
    assert rates[-1] / rates[0] >= 100
    est = estimate_cost(spec, atom_steps_per_s=1.5e6)
    if name == "default":
        assert est["wall_hours"] < 1.0
