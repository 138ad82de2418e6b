"""The calibration protocol on a tiny case: cache, resume, JSON schema, stored fit."""

from __future__ import annotations

import json

import numpy as np
import pytest

import mcdem
from mcdem.workflows import calibration as calibrate


def test_second_call_recomputes_nothing(tiny):
    spec, out, first = tiny
    assert first["provenance"]["evaluations_computed"] > 0
    again = calibrate.run_calibration(spec, out, scheduler="inline", progress=False, plots=False)
    assert again["provenance"]["evaluations_computed"] == 0
    assert (
        again["provenance"]["evaluations_cached"]
        == first["provenance"]["evaluations_computed"] + first["provenance"]["evaluations_cached"]
    )
    assert again["per_nu"][-1]["nrmse"] == first["per_nu"][-1]["nrmse"]


def test_interrupted_run_resumes(tiny, tmp_path):
    """Delete some cache files (an interrupted run) and a torn one: only those are redone."""
    spec, out, first = tiny
    import shutil

    shutil.copytree(out / "cache", tmp_path / "cache")
    files = sorted((tmp_path / "cache" / "dem").glob("*.json"))
    files[0].unlink()
    files[1].write_text("{")  # torn write
    res = calibrate.run_calibration(spec, tmp_path, scheduler="inline", progress=False, plots=False)
    assert res["provenance"]["evaluations_computed"] == 2
    assert res["per_nu"][-1]["nrmse"] == pytest.approx(first["per_nu"][-1]["nrmse"])


def test_halfspace_reference_is_the_dem_at_its_own_modulus(tiny):
    """The half-space reference and the DEM share the pair law: the fitted E scale is 1 within
    5 % at every nu (a wrong modulus or nu on either side moves it)."""
    _, _, res = tiny
    assert res["kernel"] == "halfspace"
    for row in res["per_nu"]:
        assert row["n_points"]["amc_cal"] == 3
        assert set(row["nrmse"]) == {"hertz", "mc", "amc", "amc_cal"}
        assert abs(row["e_scale"] - 1.0) < 0.05


#: the synthetic truth: between the tiny grid's gamma nodes (0.7, 1.0, 1.3; each 0.15 away) and
#: away from the default (gamma 1, E x 1)
SYNTHETIC = {"gamma": 1.15, "mpr": 0.1, "e_scale": 0.9}


def test_calibration_of_a_synthetic_reference_picks_its_gamma(tiny, tiny_kw, tmp_path):
    """Identical physics: the reference of nu = 0.5 replaced by the DEM's own curve at a known
    gamma (SYNTHETIC), the tiny calibration rerun on the session's cache (the grid is cached;
    the truth and the two verification runs are new, 12 tiny runs): the kept gamma lies
    within 0.1 of the truth (no grid point does) and is not the default candidate's."""
    import shutil

    from mcdem.io.files import write_json
    from mcdem.workflows.calibration.evaluator import Evaluator, dem_params, ref_params
    from mcdem.workflows.calibration.spec import dem_dt, load_packing

    nu = 0.5
    shutil.copytree(tiny[1] / "cache", tmp_path / "cache")
    spec = calibrate.CalibrationSpec.quick(**{**tiny_kw, "poisson": (nu,)})
    pk = load_packing(spec, spec.packings[0], tmp_path / "packings")
    ev = Evaluator(tmp_path / "cache", [pk])
    dt = dem_dt(spec, pk["radii"], nu)
    truth = ev.submit(
        dem_params(spec, nu, pk["sha"], pk["heights"], dt, "amc", **SYNTHETIC), list(pk["phi"])
    ).result()
    rp = ref_params(spec, nu, pk["sha"], pk["heights"])
    write_json(
        ev._file(rp),  # the cache is the interface: this reference is the synthetic curve
        {
            "kind": "reference",
            "params": rp,
            "code": "synthetic",
            "phi": pk["phi"].tolist(),
            "stress": truth["stress"],
            "lost": None,
            "lost_step": None,
            "kernel": "synthetic",
            "seconds": [],
            "wall_time_s": 0.0,
        },
        indent=None,
    )
    res = calibrate.run_calibration(spec, tmp_path, scheduler="inline", progress=False, plots=False)
    # the grid was cached: at most the two verification runs are new
    assert res["provenance"]["evaluations_computed"] <= 2 * spec.replicas
    (row,) = res["per_nu"]
    assert min(abs(g - SYNTHETIC["gamma"]) for g in spec.gamma_grid) > 0.1
    assert row["chosen"] != "default"
    assert row["gamma"] == pytest.approx(SYNTHETIC["gamma"], abs=0.1)
    assert row["e_scale"] == pytest.approx(SYNTHETIC["e_scale"], abs=0.03)


def test_quick_json_schema_via_cli(tmp_path, capsys, tiny, tiny_kw):
    """``mcdem calibrate --quick --json`` on the tiny block (embedded LocalCluster). The
    cache of the session's tiny run is reused but for two files (a reference and a DEM run),
    which the dask workers recompute."""
    import shutil

    from mcdem.cli import main

    shutil.copytree(tiny[1] / "cache", tmp_path / "cache")
    sorted((tmp_path / "cache" / "dem").glob("*.json"))[0].unlink()
    sorted((tmp_path / "cache" / "reference").glob("*.json"))[0].unlink()

    rc = main(
        [
            "calibrate",
            "--quick",
            "--json",
            "--packings",
            tiny_kw["packings"][0],
            "--poisson",
            "0.3,0.5",
            "--n-phi",
            "3",
            "--speed",
            str(tiny_kw["speed"]),
            "--kernel",
            "halfspace",
            "--replicas",
            str(tiny_kw["replicas"]),
            "--out",
            str(tmp_path),
            "--no-plots",
        ]
    )
    assert rc == 0
    d = json.loads(capsys.readouterr().out)
    assert set(d["nrmse"]) >= {"hertz", "mc", "amc", "amc_cal"}
    assert all(isinstance(v, float) for v in d["nrmse"].values())
    for key in ("gamma_fit", "E_fit"):
        assert isinstance(d[key]["slope"], float) and isinstance(d[key]["intercept"], float)
    assert d["nrmse_nu"] == 0.5
    stored = json.loads((tmp_path / "calibration.json").read_text())
    assert stored["schema"] == calibrate.SCHEMA and len(stored["per_nu"]) == 2
    assert stored["provenance"]["packing_sha"]
    assert d["evaluations_computed"] == 2


def _fake_calibration(path):
    d = {
        "schema": calibrate.SCHEMA,
        "mode": "explicit",
        "spec": {"mpr_bounds": [0.01, 0.3]},
        "per_nu": [{"poisson": 0.3}, {"poisson": 0.5}],
        "gamma_fit": {"slope": -1.0, "intercept": 1.5},
        "E_fit": {"slope": 2.0, "intercept": 0.1},
        "mpr_fit": {"slope": 0.0, "intercept": 0.08},
    }
    path.write_text(json.dumps(d))


def test_multicontact_calibrated_returns_stored_values(tmp_path):
    f = tmp_path / "cal.json"
    _fake_calibration(f)
    mc = mcdem.MultiContact.calibrated(0.4, path=f, closure="advanced")
    assert isinstance(mc, mcdem.MultiContact) and mc.advanced
    assert mc.gamma == pytest.approx(1.1) and mc.mpr == pytest.approx(0.08)
    model, e_scale = mcdem.calibrated_multicontact(0.4, mode="explicit", path=f, closure="advanced")
    assert model == mc and e_scale == pytest.approx(0.9)
    with pytest.warns(UserWarning, match="outside the calibrated range"):
        mcdem.MultiContact.calibrated(0.1, path=f, closure="advanced")
    with pytest.raises(mcdem.InputError):
        mcdem.MultiContact.calibrated(0.6, path=f, closure="advanced")


def test_extrapolation_to_an_invalid_model_names_nu_and_the_range():
    """The shipped table extended below its first node reaches gamma <= 0 (at nu 0.2 the
    first segment gives -0.2): the error names the poisson ratio the user gave and the
    calibrated range, not a MultiContact parameter the user never set."""
    with pytest.raises(mcdem.InputError) as err:
        mcdem.MultiContact.calibrated(0.2, closure="advanced")
    msg = str(err.value)
    assert "poisson_ratio 0.2 is outside the calibrated range [0.3, 0.5]" in msg
    assert "gamma = -0.2" in msg and "MultiContact.gamma" not in msg
    with pytest.warns(UserWarning, match="outside the calibrated range"):
        assert (
            mcdem.calibrated_parameters(0.25, closure="advanced")["gamma"] > 0
        )  # still a valid model: a warning


def test_package_calibration_is_consistent():
    """The shipped fit: MultiContact.calibrated reproduces its stored parametrisation (the
    per-nu table at its nodes, or the linear fits), and that parametrisation is the one that
    did better on held-out packings."""
    if not calibrate.DATA_PATH.is_file():
        pytest.skip("no stored calibration yet")
    d = json.loads(calibrate.DATA_PATH.read_text())
    table = {r["poisson"]: r for r in d.get("table") or []}
    for row in d["per_nu"]:
        nu = row["poisson"]
        mc, e = mcdem.calibrated_multicontact(nu, mode=d["mode"], closure="advanced")
        if d.get("parametrisation") == "table":
            t = table[nu]
            assert (mc.gamma, e, mc.mpr) == pytest.approx((t["gamma"], t["e_scale"], t["mpr"]))
        else:
            assert mc.gamma == pytest.approx(
                d["gamma_fit"]["slope"] * nu + d["gamma_fit"]["intercept"]
            )
            assert e == pytest.approx(d["E_fit"]["slope"] * nu + d["E_fit"]["intercept"])
            lo, hi = d["spec"]["mpr_bounds"]
            assert mc.mpr == pytest.approx(
                np.clip(d["mpr_fit"]["slope"] * nu + d["mpr_fit"]["intercept"], lo, hi)
            )
    assert d["provenance"]["packing"] == "hydrogel514"
    if "validation" in d:
        sm = d["validation"]["summary"]
        if d.get("parametrisation") == "table":
            assert sm["table_nrmse_out_of_sample_overall"] < sm["nrmse_out_of_sample_overall"]


def test_results_of_other_code_versions_are_counted_and_recomputable(tiny, tmp_path):
    import shutil

    spec, out, first = tiny
    shutil.copytree(out / "cache", tmp_path / "cache")
    f = sorted((tmp_path / "cache" / "dem").glob("*.json"))[0]
    d = json.loads(f.read_text())
    d["code"] = "older-engine"
    f.write_text(json.dumps(d))
    res = calibrate.run_calibration(spec, tmp_path, scheduler="inline", progress=False, plots=False)
    assert (
        res["provenance"]["evaluations_computed"] == 0
        and res["provenance"]["evaluations_stale"] == 1
    )
    res = calibrate.run_calibration(
        spec, tmp_path, scheduler="inline", progress=False, plots=False, recompute_stale=True
    )
    assert (
        res["provenance"]["evaluations_computed"] == 1
        and res["provenance"]["evaluations_stale"] == 0
    )


def test_replicas_are_distinct_runs_and_give_an_uncertainty(tiny):
    """Each DEM evaluation is an ensemble (tiny: 4 replicas from jittered positions): the
    members differ (the compression is chaotic at the 1e-6 r jitter), the curve is their mean,
    and the bootstrap gives a finite per-nu standard error that enters the weighted fits."""
    spec, out, res = tiny
    assert spec.replicas == 4
    files = list((out / "cache" / "dem").glob("*.json"))
    runs = [json.loads(f.read_text()) for f in files]
    members = [r for r in runs if r["params"].get("replica")]
    assert len(members) == 3 * (len(runs) // 4)
    by_key = {}
    for r in runs:
        key = json.dumps(
            {k: v for k, v in r["params"].items() if k not in ("replica", "replica_jitter")},
            sort_keys=True,
        )
        by_key.setdefault(key, []).append(np.asarray(r["stress"], float))
    assert all(len(v) == 4 for v in by_key.values())
    assert any(not np.array_equal(v[0], v[1]) for v in by_key.values())
    for row in res["per_nu"]:
        assert row["gamma_se"] is not None and row["gamma_se"] >= 0
        assert row["e_scale_se"] is not None and row["e_scale_se"] >= 0


def test_compress_calibrated_uses_the_stored_fit(tmp_path, capsys):
    """``mcdem compress --model amc --calibrated`` (the older spelling of ``--model amc_cal``)
    runs the advanced model with gamma(nu), MPR(nu) and E(nu) of the package fit: the same
    curve as passing them by hand."""
    from mcdem.cli import main

    if not calibrate.DATA_PATH.is_file():
        pytest.skip("no stored calibration")
    nu = 0.4
    p = calibrate.calibrated_parameters(nu, closure="advanced")
    common = [
        "compress",
        "--model",
        "amc",
        "--poisson",
        str(nu),
        "--n",
        "200",
        "--phi-start",
        "0.5",
        "--end-phi",
        "0.6",
        "--speed",
        "0.05",
        "--samples",
        "5",
        "--json",
        "--no-progress",
    ]
    curves = []
    for extra in (
        ["--calibrated"],
        [
            "--gamma",
            repr(p["gamma"]),
            "--mpr",
            repr(p["mpr"]),
            "--youngs-modulus",
            repr(23.3e3 * p["e_scale"]),
        ],
    ):
        assert main(common + extra + ["--out", str(tmp_path / str(len(curves)))]) in (0, None)
        curves.append(json.loads(capsys.readouterr().out)["results"][0]["stress"])
    assert curves[0] == curves[1] and curves[0][-1] > 0


def test_calibration_survives_the_loss_of_every_worker(tmp_path, tiny, tiny_kw):
    """Workers die on real clusters (pre-emption, OOM, a paused node past the heartbeat
    timeout). Kill every worker process while the tiny calibration runs on a local cluster:
    the nannies restart them, lost results are recomputed from their lineage, and the result
    equals the inline one."""
    import os
    import signal
    import threading
    import time

    distributed = pytest.importorskip("distributed")
    from mcdem.workflows.calibration import CalibrationSpec

    spec = CalibrationSpec.quick(**tiny_kw)
    out = tmp_path / "c"
    with (
        distributed.LocalCluster(
            n_workers=2,
            threads_per_worker=1,
            processes=True,
            dashboard_address=":0",
            silence_logs=50,
            env={"OMP_NUM_THREADS": "1"},
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        killed = []

        def killer():
            deadline = time.time() + 120
            while time.time() < deadline and not list((out / "cache" / "dem").glob("*.json")):
                time.sleep(0.05)
            pids = client.run(os.getpid)
            for pid in pids.values():
                os.kill(pid, signal.SIGKILL)
            killed.extend(pids.values())

        t = threading.Thread(target=killer)
        t.start()
        res = calibrate.run_calibration(
            spec, out, scheduler=cluster.scheduler_address, progress=False, plots=False
        )
        t.join()
    assert len(killed) == 2
    ref = tiny[2]
    for a, b in zip(res["per_nu"], ref["per_nu"]):
        assert a["nrmse"] == pytest.approx(b["nrmse"], rel=1e-12)
