"""The cost of the lost-particle check in a scene with open axes (measures, never asserts).

A box of N soft spheres walled on all six faces (so every axis is open and the check runs on
every particle at every step), Hertz–Mindlin with friction, e = 0.5. Times ``Simulation.run``
(atom-steps/s), the median of the repeats. Run it with two builds to compare, each checkout's
own interpreter (an editable install finds its own sources first, whatever PYTHONPATH says),
alternating the two:

    .venv/bin/python benchmarks/lost_check_bench.py --n 20000 --steps 300 --repeats 5
    ../other-checkout/.venv/bin/python benchmarks/lost_check_bench.py --n 20000 ...

and divide the medians (the check is fused into the kick-drift pass, so the expected cost is a
few comparisons per particle per step).
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np

import mcdem


def scene(n: int, seed: int = 0) -> mcdem.Simulation:
    rng = np.random.default_rng(seed)
    m = int(np.ceil(n ** (1 / 3)))
    a = 1.0e-3
    g = np.indices((m, m, m)).reshape(3, -1).T[:n]
    x = (g + 0.5) * a + rng.uniform(-0.02, 0.02, (n, 3)) * a
    r = 0.5 * a * (1.02 + 0.02 * rng.uniform(-1, 1, n))
    L = m * a
    mat = mcdem.Material(1.0e6, 0.3, 1000.0)
    sim = mcdem.Simulation(
        mcdem.Box((0, 0, 0), (L, L, L)),
        mcdem.ContactModel(restitution=0.5, friction=0.3),
        dt=2e-6,
        force_dt=True,
    )
    for ax in range(3):
        nrm = np.eye(3)[ax]
        sim.add_wall(np.zeros(3), nrm)
        sim.add_wall(np.full(3, L), -nrm)
    sim.add_particles(x, r, mat, velocities=rng.normal(0, 1e-3, (n, 3)))
    return sim


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=20000)
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args()
    rates = []
    with mcdem.parallel.num_threads(a.threads):
        sim = scene(a.n)
        sim.run(50)  # warm-up: first list build, first-touch
        for _ in range(a.repeats):
            t0 = time.perf_counter()
            sim.run(a.steps)
            rates.append(a.n * a.steps / (time.perf_counter() - t0))
    print(
        json.dumps(
            {
                "mcdem": mcdem.__file__,
                "n": a.n,
                "threads": a.threads,
                "median_atom_steps_per_s": statistics.median(rates),
                "rates": rates,
            }
        )
    )


if __name__ == "__main__":
    main()
