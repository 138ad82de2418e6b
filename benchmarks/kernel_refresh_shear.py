#!/usr/bin/env python
"""What ``MultiContact(kernel_refresh=K)`` costs in accuracy on steady dense shear, and what
it saves in time (issue #29: choose it by measured error, not by speed). Measures, never
asserts.

For each state point: the shear scene's packing and Lees–Edwards box
(:mod:`mcdem.scenes.shear`, N spheres, reduced units), sheared ``--pre`` strain units with
exact per-step kernels (K = 1) to a steady state, checkpointed; then from that one state each
K of ``--refresh`` shears ``--sample`` strain units and samples p*, Z and p_k* every 0.01
strain. Reported per K: the means with their blocking errors, the difference from K = 1 in
units of the combined error (the trajectories separate within a strain, so the difference is
a statistical comparison of two steady means, not a pointwise one), and the wall time per
strain relative to K = 1 (the cases run in turn in one process: read it only on an idle
machine).

    .venv/bin/python benchmarks/kernel_refresh_shear.py                      # the #29 check
    .venv/bin/python benchmarks/kernel_refresh_shear.py --phi 0.85 --poisson 0.5 --refresh 1,10
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

import mcdem
from mcdem.analysis.stats import block_mean
from mcdem.scenes.shear import ShearParams
from mcdem.scenes.shear.preparation import build_simulation, load_packing
from mcdem.scenes.shear.series import sample_observables

HERE = Path(__file__).resolve().parent


def _params(a, phi: float, nu: float) -> ShearParams:
    kw = dict(
        n=a.n,
        phi=phi,
        shear_rate_star=a.rate,
        friction=a.friction,
        poisson=nu,
        restitution=0.7,
    )
    if a.model == "amc_cal":
        return ShearParams.calibrated(**kw)
    return ShearParams(model=a.model, **kw)


def _with_refresh(model: mcdem.ContactModel, k: int) -> mcdem.ContactModel:
    return dataclasses.replace(
        model, multicontact=dataclasses.replace(model.multicontact, kernel_refresh=k)
    )


def _shear(sim, strain: float, g: float, every: float = 0.01) -> dict:
    steps = max(1, round(every / (g * sim.dt)))
    n = max(1, round(strain / every))
    rows = []
    t0 = time.perf_counter()
    for _ in range(n):
        sim.run(steps)
        rows.append(sample_observables(sim, g))
    wall = time.perf_counter() - t0
    out = {"wall_per_strain": wall / (n * steps * g * sim.dt)}
    for key in ("p", "Z", "p_k"):
        m, e = block_mean(np.array([r[key] for r in rows]))
        out[key], out[key + "_err"] = float(m), float(e)
    return out


def one_point(a, phi: float, nu: float, cache: Path, log=print) -> dict:
    params = _params(a, phi, nu)
    x, r, length = load_packing(params, cache)
    sim = build_simulation(params, x, r, length)
    g = params.shear_rate_star
    base = sim.model
    t0 = time.perf_counter()
    _shear(sim, a.pre, g)
    log(f"  phi {phi} nu {nu}: pre-shear {a.pre} strain in {time.perf_counter() - t0:.0f} s")
    with tempfile.TemporaryDirectory() as tmp:
        ck = Path(tmp) / "steady.h5"
        sim.save(ck)
        res = {}
        for k in a.refresh:
            s = mcdem.Simulation.load(ck)
            s.set_model(_with_refresh(base, k))
            res[k] = _shear(s, a.sample, g)
            log(
                f"    K = {k:>3d}: p* {res[k]['p']:.5g} ± {res[k]['p_err']:.2g}, "
                f"Z {res[k]['Z']:.3f}, p_k* {res[k]['p_k']:.3g}, "
                f"{res[k]['wall_per_strain']:.0f} s per strain"
            )
    ref = res[a.refresh[0]]
    for v in res.values():
        err = (v["p_err"] ** 2 + ref["p_err"] ** 2) ** 0.5
        v["dp_rel"] = v["p"] / ref["p"] - 1.0
        v["dp_sigma"] = (v["p"] - ref["p"]) / err if err > 0 else float("nan")
        v["dZ"] = v["Z"] - ref["Z"]
        v["time_ratio"] = v["wall_per_strain"] / ref["wall_per_strain"]
    return {"phi": phi, "poisson": nu, "params": params.to_dict(), "by_refresh": res}


def table(points: list[dict]) -> str:
    lines = [
        "| phi | nu | K | p* | dp*/p* vs K=1 | in combined errors | Z | dZ | p_k* | time / K=1 |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for pt in points:
        for k, v in pt["by_refresh"].items():
            lines.append(
                f"| {pt['phi']} | {pt['poisson']} | {k} | {v['p']:.5g} ± {v['p_err']:.2g} | "
                f"{100 * v['dp_rel']:+.2f} % | {v['dp_sigma']:+.1f} | {v['Z']:.3f} | "
                f"{v['dZ']:+.3f} | {v['p_k']:.3g} | {v['time_ratio']:.2f} |"
            )
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--phi", default="0.75,0.85", help="comma-separated (default: %(default)s)")
    ap.add_argument("--poisson", default="0.3,0.5", help="comma-separated (default: %(default)s)")
    ap.add_argument("--model", default="amc_cal", choices=["mc", "amc", "amc_cal"])
    ap.add_argument("--refresh", default="1,10,20", help="K values; the first is the reference")
    ap.add_argument("--n", type=int, default=2000)
    ap.add_argument("--rate", type=float, default=3e-3, help="gamma_dot* (default: %(default)g)")
    ap.add_argument("--friction", type=float, default=0.3)
    ap.add_argument("--pre", type=float, default=1.0, help="strain with K = 1 before sampling")
    ap.add_argument("--sample", type=float, default=1.0, help="strain sampled per K")
    ap.add_argument("--cache", default=str(HERE / ".cache" / "shear_packings"))
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    a.refresh = [int(k) for k in a.refresh.split(",")]
    cache = Path(a.cache)
    cache.mkdir(parents=True, exist_ok=True)
    points = []
    for phi in (float(s) for s in a.phi.split(",")):
        for nu in (float(s) for s in a.poisson.split(",")):
            points.append(one_point(a, phi, nu, cache))
    print(table(points))
    ratios = [v["time_ratio"] for pt in points for k, v in pt["by_refresh"].items() if k != 1]
    if ratios:
        print(f"median time ratio K > 1 / K = 1: {statistics.median(ratios):.2f}")
    if a.json:
        Path(a.json).write_text(json.dumps(points, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
