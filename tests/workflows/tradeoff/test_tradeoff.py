"""``mcdem tradeoff`` through the command line on the default LocalCluster, at the ``test``
size in the default suite (~1 min on 2 cores) and at the ``--quick`` size on the measured
packing in the validation tier (6.2 min; it was in the default suite until the suite passed
its 15-minute budget):
the JSON contract is complete and finite, the Pareto front is the non-dominated subset, the
cost ratios are ordered as the work (bounds with ~2x margins), the figures exist, a rerun
computes nothing, an interrupted run resumes, bad options are one line with exit status 2.
Not checked: any particular number (they are timings and chaotic curves)."""

from __future__ import annotations

import json
import math
import shutil

import numpy as np
import pytest

from mcdem.cli import build_parser, main
from mcdem.workflows.tradeoff import KNOBS, TradeoffSpec
from mcdem.workflows.tradeoff.evaluation import pareto_front
from mcdem.workflows.tradeoff.knobs import default_settings, knob_values
from mcdem.workflows.tradeoff.spec import COMPRESS_DEFAULTS
from mcdem.workflows.tradeoff.stability import MODELS, UncaughtNonFinite, compress_periodic

pytest.importorskip("mcdem.reference")

STOP_KINDS = {"none", "overlap", "multicontact", "nan"}
SIZE = "test"  # the default tier's atlas (a 32-sphere block, ~1 min); --quick: validation


def run_atlas(size: str, out) -> dict:
    """``mcdem tradeoff --size SIZE --json`` into ``out``: the printed JSON document."""
    import io
    from contextlib import redirect_stdout

    buf = io.StringIO()
    with redirect_stdout(buf):
        rc = main(["tradeoff", "--size", size, "--json", "--no-progress", "--out", str(out)])
    assert rc == 0
    return json.loads(buf.getvalue())


@pytest.fixture(scope="module")
def atlas(tmp_path_factory):
    out = tmp_path_factory.mktemp("tradeoff")
    return out, run_atlas(SIZE, out)


@pytest.mark.validate
def test_quick_atlas_on_the_measured_packing(tmp_path, validation):
    """The ``--quick`` atlas (hydrogel514 to phi = 0.66, FEM levels 1-3 against 4, a
    200-sphere stability map; 6.2 min on 2 idle cores, 2026-12-21, most of it the nonlocal
    reference of the compression): every check of the default tier's test-size atlas, the
    cost ratios with the campaigns' bounds."""
    from tests.conftest import require_dataset

    require_dataset("hydrogel514")  # the quick atlas compresses the measured packing
    d = run_atlas("quick", tmp_path)
    validation.value("bugs + errors", len(d["bugs"]) + len(d["errors"]), "<=", 0)
    validation.value("failed settings", len(d["failed"]), "<=", 0)
    check_contract_keys_and_finite_numbers(d)
    check_recommendations_are_the_cheapest_within_each_target(d)
    check_every_knob_has_three_settings(d)
    check_stability_map_covers_models_nu_and_dt(d)
    check_pareto_front_is_the_non_dominated_subset(d)
    check_cost_ratios_follow_the_work(d, nonlocal_margin=0.5)


def check_contract_keys_and_finite_numbers(d):
    assert {"points", "pareto", "stability"} <= set(d)
    assert d["bugs"] == [] and d["errors"] == []
    assert "process_time" in d["cost_measure"]
    for p in d["points"]:
        assert {"knob", "value", "cost_ratio", "error", "reference"} <= set(p)
        assert isinstance(p["reference"], str) and p["reference"]
        assert math.isfinite(p["cost_ratio"]) and p["cost_ratio"] > 0
        assert math.isfinite(p["error"]) and p["error"] >= 0
    for r in d["stability"]:
        assert {"model", "nu", "dt_over_tc", "phi_reached", "stop_kind"} <= set(r)
        assert math.isfinite(r["phi_reached"]) and 0.6 - 1e-9 <= r["phi_reached"] <= 0.9 + 1e-9
        assert r["stop_kind"] in STOP_KINDS
        assert (r["stop_kind"] == "none") == (r["phi_reached"] > 0.9 - 1e-9)


def test_contract_keys_and_finite_numbers(atlas):
    check_contract_keys_and_finite_numbers(atlas[1])


def check_recommendations_are_the_cheapest_within_each_target(d):
    for r in d["recommended"]:
        pts = [p for p in d["points"] if p["scene"] == r["scene"] and p["error"] <= r["target"]]
        if r["knob"] is None:
            assert not pts
        else:
            assert r["error"] <= r["target"]
            assert r["cost_ratio"] == min(p["cost_ratio"] for p in pts)


def test_recommendations_are_the_cheapest_within_each_target(atlas):
    check_recommendations_are_the_cheapest_within_each_target(atlas[1])


def check_every_knob_has_three_settings(d):
    for k in KNOBS:
        n = sum(1 for p in d["points"] if p["knob"] == k.name and p["scene"] == k.scene)
        n_failed = sum(1 for f in d["failed"] if f["knob"] == k.name and f["scene"] == k.scene)
        want = len(k.quick) if k.exhaustive else 3
        assert n + n_failed >= want, (k.name, k.scene)
        assert n >= min(want, 3 if not k.exhaustive else want) - n_failed, (k.name, k.scene)
    assert not d["failed"]  # the quick settings all finish


def test_every_knob_has_three_settings(atlas):
    check_every_knob_has_three_settings(atlas[1])


def check_stability_map_covers_models_nu_and_dt(d):
    rows = d["stability"]
    nus = {r["nu"] for r in rows}
    dts = {r["dt_over_tc"] for r in rows}
    models = {r["model"] for r in rows}
    assert len(nus) >= 3 and len(dts) >= 3
    assert models == set(MODELS)
    assert len(rows) == len(nus) * len(dts) * len(models)


def test_stability_map_covers_models_nu_and_dt(atlas):
    check_stability_map_covers_models_nu_and_dt(atlas[1])


def check_pareto_front_is_the_non_dominated_subset(d):
    pts, front = d["points"], d["pareto"]
    assert front and all(p in pts for p in front)
    for p in front:
        rivals = [q for q in pts if q["scene"] == p["scene"] and q["setting"] != p["setting"]]
        assert not any(
            q["cost_ratio"] <= p["cost_ratio"]
            and q["error"] <= p["error"]
            and (q["cost_ratio"] < p["cost_ratio"] or q["error"] < p["error"])
            for q in rivals
        ), p
    for q in pts:  # and every point off the front is dominated by one on it
        if not any(q["setting"] == p["setting"] and q["scene"] == p["scene"] for p in front):
            assert any(
                p["scene"] == q["scene"]
                and p["cost_ratio"] <= q["cost_ratio"]
                and p["error"] <= q["error"]
                for p in front
            ), q


def test_pareto_front_is_the_non_dominated_subset(atlas):
    check_pareto_front_is_the_non_dominated_subset(atlas[1])


def check_cost_ratios_follow_the_work(d, nonlocal_margin: float = 0.5):
    """The cost axis against work known without a clock: fewer steps, no multi-contact stage,
    a coarser mesh, no nonlocal coupling cost less. (It replaces a check that the default
    costs 1 within its noise, which no timing can fail: the default point is repeat 0 over
    the mean of its 3 repeats, so |r - 1| <= 2/sqrt(3) rel_sd always, and the FEM default is
    its own base.) The bounds leave ~2x of the ratios observed in two campaigns (quoted) for
    CPU-time noise: on 2 cores at load ~12 the same work was timed up to 35 % apart."""
    cost = {}
    for p in d["points"]:
        cost.setdefault((p["scene"], p["knob"]), {})[p["value"]] = p["cost_ratio"]
    for sc in ("compression", "single_sphere", "fem", "nonlocal"):
        dflt = [p for p in d["points"] if p["scene"] == sc and p["default"]]
        assert dflt and len({p["setting"] for p in dflt}) == 1, sc
    # compression: the pairwise law skips the multi-contact stage (0.24, 0.32), an implicit
    # fixed point per step costs more than the explicit default (tol 1e-4: 2.6, 2.4)
    model, mode = cost[("compression", "model")], cost[("compression", "mode")]
    assert model["hertz"] < 0.6
    assert min(v for k, v in mode.items() if k.startswith("implicit")) > 1.3
    # 4x the piston speed: 3.3x fewer steps (the 2,000 settle steps are common) (2.8, 3.3)
    speed = cost[("compression", "piston_speed")]
    assert speed[min(speed)] / speed[max(speed)] > 1.5
    # single sphere: dt/t_c 0.3 takes 12x fewer steps than the default 0.024 (0.12, 0.08)
    ss = cost[("single_sphere", "dt_over_tc")]
    assert ss[max(ss)] < 0.5 * ss[min(ss)]
    # FEM: each finer mesh level costs more (0.05, 0.14, 1 for levels 1, 2, 3; twice)
    fem = cost[("fem", "fem_level")]
    levels = sorted(fem)
    assert len(levels) >= 3 and all(fem[a] < fem[b] for a, b in zip(levels, levels[1:]))
    # nonlocal: plain Hertz (no coupling) against the cheaper kernel (0.16, 0.19)
    nl = cost[("nonlocal", "reference_kernel")]
    assert nl["none"] < nonlocal_margin * min(nl["halfspace"], nl["sphere"])


def test_cost_ratios_follow_the_work(atlas):
    """:func:`check_cost_ratios_follow_the_work` on the test-size atlas: its 32-sphere block's
    nonlocal reference has less coupling to save (plain Hertz took 0.57 of the half-space
    kernel's time, measured 2026-12-21), so the margin there is 0.8; the quick atlas keeps
    0.5."""
    check_cost_ratios_follow_the_work(atlas[1], nonlocal_margin=0.8)


def test_figures_exist(atlas):
    out, d = atlas
    for name in ("tradeoff.png", "stability.png"):
        f = out / name
        assert f.exists() and f.stat().st_size > 20_000
        assert f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert json.loads((out / "tradeoff.json").read_text())["points"] == d["points"]


def test_second_call_recomputes_nothing(atlas, capsys):
    out, d = atlas
    rc = main(
        [
            "tradeoff",
            "--size",
            SIZE,
            "--json",
            "--no-progress",
            "--no-plots",
            "--scheduler",
            "inline",
            "--out",
            str(out),
        ]
    )
    assert rc == 0
    again = json.loads(capsys.readouterr().out)
    assert again["provenance"]["evaluations_computed"] == 0
    assert again["provenance"]["evaluations_cached"] == d["provenance"]["evaluations"]
    assert again["points"] == d["points"] and again["stability"] == d["stability"]


def test_interrupted_run_resumes(atlas, tmp_path, capsys):
    """Cache files deleted (an interrupted run) or torn: only those are recomputed."""
    out, d = atlas
    shutil.copytree(out / "cache", tmp_path / "cache")
    shutil.copytree(out / "packings", tmp_path / "packings")
    sph = sorted((tmp_path / "cache" / "sphere").glob("*.json"))
    sph[0].unlink()
    sorted((tmp_path / "cache" / "stability").glob("*.json"))[0].write_text("{")
    rc = main(
        [
            "tradeoff",
            "--size",
            SIZE,
            "--json",
            "--no-progress",
            "--no-plots",
            "--scheduler",
            "inline",
            "--out",
            str(tmp_path),
        ]
    )
    assert rc == 0
    res = json.loads(capsys.readouterr().out)
    assert res["provenance"]["evaluations_computed"] == 2
    assert res["stability"] == d["stability"]
    for a, b in zip(res["points"], d["points"]):
        assert (a["knob"], a["value"], a["error"]) == (b["knob"], b["value"], b["error"])


@pytest.mark.parametrize(
    "argv, names",
    [
        (["--workers", "0"], "--workers"),
        (["--workers", "x"], "--workers"),
        (["--knobs", "model,foo"], "foo"),
        (["--replicas", "0"], "replicas"),
        (["--size", "huge"], "--size"),
        (["--quick", "--size", "test"], "--size"),
    ],
)
def test_bad_options_are_one_line_exit_2(tmp_path, capsys, argv, names):
    try:
        rc = main(["tradeoff", *argv, "--out", str(tmp_path / "o"), "--no-progress"])
    except SystemExit as exc:  # argparse errors exit from the parser
        rc = exc.code
    err = capsys.readouterr().err
    assert rc == 2, err
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert len(lines) == 1 and names in lines[0] and "Traceback" not in err, err
    assert not (tmp_path / "o").exists()


def test_defaults_are_those_of_mcdem_compress():
    """The atlas's default setting is what ``mcdem compress --model amc_cal`` runs."""
    sub = next(a for a in build_parser()._actions if a.dest == "command").choices["compress"]
    ns = sub.parse_args([])
    assert (
        ns.speed == COMPRESS_DEFAULTS["speed"]
        and ns.restitution == COMPRESS_DEFAULTS["restitution"]
    )
    assert ns.mode == COMPRESS_DEFAULTS["mode"] and ns.mpr_action == COMPRESS_DEFAULTS["action"]
    from mcdem.cli.compress import model_for

    ns.model, ns.poisson = "amc_cal", 0.5
    model, mat = model_for("amc_cal", ns)
    spec = TradeoffSpec.of_size("test")
    dflt = default_settings(spec)["compression"]
    mc = model.multicontact
    assert (
        mc.gamma,
        mc.mpr,
        mc.mode.value,
        mc.action.value,
        mc.contact_points.value,
        mc.kernel_refresh,
    ) == (
        dflt["gamma"],
        dflt["mpr"],
        dflt["mode"],
        dflt["action"],
        dflt["contact_points"],
        dflt["kernel_refresh"],
    )
    assert mat.youngs_modulus == pytest.approx(spec.youngs_modulus * dflt["e_scale"])


def test_quick_and_full_values_have_three_per_knob():
    for size in ("quick", "full"):
        spec = TradeoffSpec.of_size(size)
        d = default_settings(spec)
        for k in KNOBS:
            vals = knob_values(k, spec, d)
            assert len(vals) >= (2 if k.exhaustive else 3), (size, k.name)
        assert len(spec.stability_poisson) >= 3 and len(spec.stability_dt) >= 3
    full = TradeoffSpec.of_size("full")
    assert set(full.stability_poisson) == {0.0, 0.25, 0.4, 0.49, 0.5}
    assert set(full.stability_dt) == {0.02, 0.05, 0.1, 0.2, 0.3}


def test_pareto_front_of_synthetic_points():
    pts = [
        {"scene": "a", "setting": s, "cost_ratio": c, "error": e}
        for s, c, e in (
            ("p", 1.0, 0.1),
            ("q", 0.5, 0.2),
            ("r", 2.0, 0.05),
            ("s", 2.0, 0.3),
            ("t", 0.5, 0.25),
            ("p", 1.0, 0.1),
        )
    ]
    pts.append({"scene": "b", "setting": "u", "cost_ratio": 9.0, "error": 9.0})
    front = pareto_front(pts)
    assert [p["setting"] for p in front] == ["q", "p", "r", "u"]


def test_a_nan_the_engine_misses_is_raised_not_recorded(monkeypatch):
    """The stability protocol checks the state after every step: a non-finite value the
    engine's guard did not report raises UncaughtNonFinite naming a reproducer."""
    import mcdem
    from mcdem.workflows.tradeoff.stability import make_packing

    pk = make_packing(20, 0.6, 3)  # before the patch: its generation runs the engine too
    real_run = mcdem.Simulation.run

    def run_then_poison(self, n, **kw):
        real_run(self, n, **kw)
        if self.step > 20:
            self.state.velocities[0, 0] = np.nan  # behind the engine's back

    monkeypatch.setattr(mcdem.Simulation, "run", run_then_poison)
    with pytest.raises(UncaughtNonFinite, match="reproduce: R"):
        compress_periodic(None, 0.1, n=20, packing=pk, reproducer="R")
