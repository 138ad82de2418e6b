"""The speed/accuracy atlas's stability map (docs/tradeoff.rst, "Stability") for models the
atlas does not carry, beside the atlas's own rows rerun in the same run.

A periodic box of ``--n`` spheres (diameter 1, E = 1, rho = 1; ``periodic_packing(n, 0.6,
seed 3)``, the atlas's packing) is compressed affinely in steps of 0.01 in phi to 0.9, each
step followed by 2 t_c of relaxation (``mcdem.workflows.tradeoff.stability.compress_periodic``,
the atlas's protocol), for every model x nu x dt/t_c. Entry: phi reached and what stopped the
run. Measures; asserts nothing.

    .venv/bin/python benchmarks/stability_map.py [--n 500] [--models mc_patch amc_cap hertz]
        (~6 min on 1 core for the default three models; writes out/stability_map.json)
"""

import argparse
import json
import time
from pathlib import Path

from mcdem.engine import MultiContact
from mcdem.workflows.tradeoff.stability import MODELS, compress_periodic, make_packing

OUT = Path(__file__).with_name("out")

#: the atlas's models plus the patch closure (explicit and implicit)
CANDIDATES = {
    **{k: v[0] for k, v in MODELS.items()},
    "mc_patch": MultiContact(gamma=1.0, kernel="sphere_patch"),
    "mc_patch_implicit": MultiContact(gamma=1.0, kernel="sphere_patch", mode="implicit"),
}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=500)
    ap.add_argument("--models", nargs="+", default=["mc_patch", "amc_cap", "hertz"])
    ap.add_argument("--poisson", type=float, nargs="+", default=[0.0, 0.25, 0.4, 0.49, 0.5])
    ap.add_argument("--dt", type=float, nargs="+", default=[0.02, 0.05, 0.1, 0.2, 0.3])
    a = ap.parse_args()
    pk = make_packing(a.n, 0.6, 3)
    rows = []
    for name in a.models:
        for dt in a.dt:
            for nu in a.poisson:
                t0 = time.perf_counter()
                r = compress_periodic(CANDIDATES[name], dt, nu, n=a.n, packing=pk)
                r.update(model=name, dt_over_tc=dt, poisson=nu, time_s=time.perf_counter() - t0)
                rows.append(r)
                print(
                    f"{name:18s} dt/tc={dt:4.2f} nu={nu:4.2f} phi={r['phi_reached']:.2f} "
                    f"{r['stop_kind']:12s} max w/r={r['max_mc_ratio']:.3f} ({r['time_s']:.1f} s)",
                    flush=True,
                )
    OUT.mkdir(exist_ok=True)
    (OUT / "stability_map.json").write_text(json.dumps(rows, indent=1, default=str))
    print("\n| model | " + " | ".join(f"dt/t_c {dt:g}" for dt in a.dt) + " |")
    print("|---|" + "---|" * len(a.dt))
    for name in a.models:
        cells = []
        for dt in a.dt:
            rr = [r for r in rows if r["model"] == name and r["dt_over_tc"] == dt]
            stop = lambda r: "" if r["stop_kind"] == "none" else f" {r['stop_kind']}"  # noqa: E731
            cells.append(", ".join(f"{r['phi_reached']:.2f}{stop(r)}" for r in rr))
        print(f"| {name} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
