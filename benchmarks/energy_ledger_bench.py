"""Cost of the energy ledger (``Simulation.energy_tracking``): the step time with the ledger on
over the step time with it off, in the sheared box of the shear study (N spheres at phi, Lees–
Edwards, Hertz–Mindlin mu 0.3, and a multi-contact model), one thread; the two variants
interleaved in each repeat, medians of the repeats. Results: benchmarks/README_shear.md.

    .venv/bin/python benchmarks/energy_ledger_bench.py --n 2000 --phi 0.85 --repeats 5
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import mcdem
from mcdem.scenes.shear import ShearParams, build_simulation, load_packing


def timed(sim, steps: int) -> float:
    t0 = time.perf_counter()
    sim.run(steps)
    return time.perf_counter() - t0


def bench(n: int, phi: float, steps: int, repeats: int, models, cache: Path) -> list[dict]:
    out = []
    for model in models:
        p = ShearParams(phi=phi, shear_rate_star=3e-3, n=n, model=model, poisson=0.5)
        x, r, length = load_packing(p, cache)
        sims = {}
        for on in (False, True):
            sim = build_simulation(p, x, r, length)
            sim.run(steps)  # warm-up: list built, sheared state
            sim.energy_tracking = on
            sims[on] = sim
        t = {False: [], True: []}
        for _ in range(repeats):
            for on in (False, True):
                t[on].append(timed(sims[on], steps))
        off, on = statistics.median(t[False]), statistics.median(t[True])
        out.append(
            {
                "model": model,
                "n": n,
                "phi": phi,
                "off_atom_steps_per_s": n * steps / off,
                "ratio_on_over_off": on / off,
            }
        )
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=2000)
    ap.add_argument("--phi", type=float, default=0.85)
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--models", default="hertz,mc_patch")
    ap.add_argument("--cache", default=None, help="packing directory (default: a temporary one)")
    a = ap.parse_args(argv)
    with mcdem.parallel.num_threads(1), tempfile.TemporaryDirectory() as tmp:
        cache = Path(a.cache) if a.cache else Path(tmp)
        rows = bench(a.n, a.phi, a.steps, a.repeats, a.models.split(","), cache)
    print("| model | N | phi | atom-steps/s, ledger off | ledger on / off (time) |")
    print("|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['model']} | {r['n']} | {r['phi']} | {r['off_atom_steps_per_s']:.3g} | "
            f"{r['ratio_on_over_off']:.3f} |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
