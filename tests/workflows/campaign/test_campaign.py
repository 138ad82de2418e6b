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


def test_relative_floor_keeps_the_densest_points_from_fixing_the_fit():
    """The study's plateau errors fall from ~10 % near phi_C to ~0.1 % at phi = 0.9. A 4 %
    systematic bump on one dense point then drags an unfloored fit's phi_C and beta away; with
    the 5 % floor the fit recovers the law within its errors."""
    from mcdem.errors import InputError
    from mcdem.workflows.campaign.study import QS_REL_FLOOR, qs_errors

    phi = np.array([0.625, 0.65, 0.7, 0.75, 0.8, 0.85, 0.9])
    p = qs_law(phi, 0.3, 0.585, 1.8)
    rel = np.array([0.1, 0.05, 0.03, 0.01, 0.01, 0.001, 0.001])
    rng = np.random.default_rng(3)
    noisy = p * (1 + 0.03 * rng.normal(size=phi.size))
    noisy[-2] *= 1.04
    raw = fit_quasistatic(phi, noisy, rel * p)
    floored = fit_quasistatic(phi, noisy, rel * p, rel_floor=QS_REL_FLOOR)
    assert floored["ok"] and raw["ok"]
    for k, v in (("alpha_qs", 0.3), ("phi_c", 0.585), ("beta", 1.8)):
        assert abs(floored[k] - v) < 3 * floored[k + "_err"], (k, floored[k], floored[k + "_err"])
    assert abs(raw["phi_c"] - 0.585) > abs(floored["phi_c"] - 0.585)
    with pytest.raises(InputError, match="rel_floor"):
        fit_quasistatic(phi, p, rel * p, rel_floor=-0.1)
    # the preparation spread enters from phi = 0.8 on, in quadrature
    plateau = [{"phi": a, "p_qs": b, "p_qs_err": 0.01 * b} for a, b in zip(phi, p)]
    e = qs_errors(plateau, 0.08)
    np.testing.assert_allclose(e[phi < 0.8], 0.01 * p[phi < 0.8])
    np.testing.assert_allclose(e[phi >= 0.8], np.hypot(0.01, 0.08) * p[phi >= 0.8])
    np.testing.assert_allclose(qs_errors(plateau, None), 0.01 * p)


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


def _series(p, n_pre=20):
    """A series dict with ``n_pre`` transient samples (phase 1) and ``p`` sampled (phase 2)."""
    p = np.asarray(p, float)
    return {"phase": [1] * n_pre + [2] * p.size, "p": [9.9] * n_pre + list(p)}


def test_sample_halves_measures_drift_and_two_batch_error():
    from mcdem.scenes.shear.series import sample_halves

    rng = np.random.default_rng(0)
    flat = sample_halves(_series(1.0 + 0.01 * rng.standard_normal(80)))
    assert abs(flat["drift"]) < 0.01 and flat["err_halves"] < 0.005
    ramp = sample_halves(_series(np.linspace(0.9, 1.1, 80)))  # +20 % over the sample
    # the halves' means are 0.95 and 1.05 (to 1/80): drift 0.10, two-batch error 0.05
    assert ramp["drift"] == pytest.approx(0.1, rel=0.03)
    assert ramp["err_halves"] == pytest.approx(0.05, rel=0.03)
    assert sample_halves(_series(np.linspace(1.1, 0.9, 80)))["drift"] < 0  # sign: later - earlier
    assert np.isnan(sample_halves(_series([1.0, 1.0, 1.0]))["drift"])


def test_table_judges_stationarity_on_the_sampled_interval(tmp_path):
    """gather_table: a run whose sampled pressure drifts by 10 % is not steady whatever its
    on-line flag said; a flat one is steady although its on-line detection gave up."""
    from mcdem.scenes.shear import ShearParams
    from mcdem.scenes.shear.series import SERIES, write_series
    from mcdem.workflows.campaign.study import p_star_error
    from mcdem.workflows.campaign.table import gather_table

    runs = [ShearParams(phi=0.7, shear_rate_star=r, n=200) for r in (1e-3, 1e-2)]
    shapes = {runs[0].key(): np.linspace(0.95, 1.05, 80), runs[1].key(): np.full(80, 1.0)}
    online = {runs[0].key(): True, runs[1].key(): False}
    for p in runs:
        rd = tmp_path / "runs" / p.key()
        rd.mkdir(parents=True)
        ser = _series(shapes[p.key()])
        full = {k: ser.get(k, [0.0] * len(ser["phase"])) for k in SERIES}
        write_series(rd / "series.h5", full, {})
        (rd / "summary.json").write_text(
            json.dumps(
                {"status": "done", "steady": online[p.key()], "p_star": 2e-3, "p_star_err": 1e-6}
            )
        )
    rows = {r["key"]: r for r in gather_table(tmp_path, runs)}
    a, b = rows[runs[0].key()], rows[runs[1].key()]
    assert a["steady_transient"] is True and a["steady"] is False
    assert a["drift"] == pytest.approx(0.05, rel=0.05)
    assert a["p_star_err_halves"] == pytest.approx(0.025 * 2e-3, rel=0.05)
    assert p_star_error(a) == a["p_star_err_halves"]  # the slow error dominates the blocking one
    assert b["steady_transient"] is False and b["steady"] is True and b["drift"] == 0.0
    assert p_star_error(b) == 1e-6
    back = {r["key"]: r for r in read_table(tmp_path)}
    assert back[runs[0].key()]["steady"] is False and back[runs[1].key()]["steady"] is True


def test_analyze_prints_fits_without_an_error_estimate():
    """A QS fit through exactly 3 plateau points has no error estimate (None): the summary
    line says so instead of failing (it raised TypeError on the first partial study)."""
    from mcdem.cli.campaign import value_pm

    assert value_pm(0.0538, None, ".4g") == "0.0538 (no error estimate)"
    assert value_pm(0.5993, float("nan"), ".4f") == "0.5993 (no error estimate)"
    assert value_pm(1.919, 0.092, ".3f") == "1.919 +- 0.092"


def test_both_preparation_protocols_at_one_phi_get_their_own_packing(tmp_path):
    """Runs that share (n, phi, std, seed) but not the preparation protocol need two packing
    tasks: the paper study's compress block once hung every dense run on the compress packing."""
    from mcdem.scenes.packing import solid_fraction

    spec_file = tmp_path / "two_protocols.toml"
    spec_file.write_text("""
[campaign]
name = "two_protocols"
[base]
n = 200
pre_strain = 0.05
window_strain = 0.05
max_transient_strain = 0.05
sample_strain = 0.1
samples_per_strain = 60
[matrix]
phi = [0.85]
shear_rate_star = [0.03]
model = ["hertz"]
friction = [0.3]
poisson = [0.3]
preparation = ["grow", "compress"]
""")
    d = tmp_path / "camp"
    msgs = []
    rep = run_campaign(load_spec(spec_file), d, progress=False, echo=msgs.append)
    assert not rep["failed"] and not rep["retried"] and msgs == []
    packs = sorted(p.name for p in (d / "packings").glob("*.npz"))
    assert len(packs) == 2 and any("_compress_mu0.3" in n for n in packs)
    for name in packs:
        z = np.load(d / "packings" / name)
        assert solid_fraction(z["radii"], (float(z["length"]),) * 3) == pytest.approx(
            0.85, rel=1e-9
        )
    assert {r["preparation"] for r in read_table(d)} == {"grow", "compress"}


def test_runs_go_in_the_spec_order(tmp_path):
    """One worker, runs on two packings in the order packing A, B, A, B of the spec: each
    run starts before anything later in the spec (its packing at the priority of its first
    run), so the second packing is made after the first run has finished, not up front."""
    spec_file = tmp_path / "order.toml"
    spec_file.write_text("""[campaign]
name = "order"
[base]
n = 60
pre_strain = 0.02
window_strain = 0.02
max_transient_strain = 0.02
sample_strain = 0.04
samples_per_strain = 100
[matrix]
seed = [0, 1]
shear_rate_star = [0.03, 0.05]
phi = [0.7]
model = ["hertz"]
friction = [0.3]
poisson = [0.3]
[cluster]
n_workers = 1
""")
    spec = load_spec(spec_file)
    d = tmp_path / "camp"
    rep = run_campaign(spec, d, progress=False, echo=lambda s: None)
    assert not rep["failed"]
    from mcdem.workflows.campaign.runner import packing_path

    runs = spec.runs()
    done = [(d / "runs" / p.key() / "summary.json").stat().st_mtime_ns for p in runs]
    assert done == sorted(done)
    second = packing_path(d / "packings", runs[2]).stat().st_mtime_ns
    assert [p.seed for p in runs] == [0, 0, 1, 1] and second > done[0]
