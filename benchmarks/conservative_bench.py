"""Cost of the conservative patch closure and of the deformed contact onset per shear step.

One sheared box of the study (N = 2,000 at phi 0.85, nu 0.5, mu 0.3, gamma_dot* 3e-3, the
calibrated patch closure's gamma and E scale; the packing of ``mcdem.scenes.shear``), each
variant warmed up and then timed over ``--steps`` steps, the variants interleaved within each
of ``--repeats`` rounds, one thread. Prints the median ms per step of each variant and its
ratio to the plain patch closure of the same round (median over rounds). Measures only.

    .venv/bin/python benchmarks/conservative_bench.py [--steps 100] [--repeats 3] [--implicit]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import mcdem
from mcdem.scenes.shear import ShearParams, build_simulation, load_packing

BASE = dict(phi=0.85, shear_rate_star=3e-3, friction=0.3, poisson=0.5, restitution=0.7, n=2000)
VARIANTS = {
    "hertz": dict(model="hertz"),
    "patch": dict(model="mc_patch_cal"),
    "patch, deformed onset": dict(model="mc_patch_cal", mc_onset="deformed"),
    "conservative": dict(model="mc_patch_cal", conservative=True),
    "conservative, deformed onset": dict(
        model="mc_patch_cal", conservative=True, mc_onset="deformed"
    ),
}
IMPLICIT = {
    "patch, implicit": dict(model="mc_patch_cal", mc_mode="implicit"),
    "conservative, implicit": dict(model="mc_patch_cal", conservative=True, mc_mode="implicit"),
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--warmup", type=int, default=20)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--implicit", action="store_true", help="add the implicit modes (slow)")
    ap.add_argument("--packings", default=None, help="packing cache directory")
    a = ap.parse_args()
    variants = {**VARIANTS, **(IMPLICIT if a.implicit else {})}
    cache = Path(a.packings or tempfile.mkdtemp(prefix="mcdem_bench_"))
    sims = {}
    with mcdem.parallel.num_threads(1):
        for name, kw in variants.items():
            p = ShearParams.resolve(**BASE, **kw)
            x, r, length = load_packing(p, cache)
            sims[name] = build_simulation(p, x, r, length)
            sims[name].run(a.warmup)
        times = {name: [] for name in variants}
        for _ in range(a.repeats):
            for name, sim in sims.items():
                t = time.perf_counter()
                sim.run(a.steps)
                times[name].append(1e3 * (time.perf_counter() - t) / a.steps)
    print(
        f"N = {BASE['n']}, phi {BASE['phi']}, nu {BASE['poisson']}, one thread, "
        f"{a.repeats} rounds of {a.steps} steps"
    )
    for name, ts in times.items():
        ratio = statistics.median(t / p for t, p in zip(ts, times["patch"]))
        print(f"  {name:32s} {statistics.median(ts):8.2f} ms/step   x{ratio:5.2f} the plain patch")


if __name__ == "__main__":
    main()
