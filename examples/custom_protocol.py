"""A loading protocol of your own through the run hook: cyclic compression of a walled bed.

What it shows: ``Simulation.run(n, every=K, callback=f)`` calls ``f(sim)`` every K steps, so a
protocol is a small function. Here the top plate oscillates (its velocity follows a cosine,
set by the callback), the callback also samples the plate force, and the loop ends with a
hysteresis loop of force against displacement (``custom_protocol.png``) whose enclosed area is
the energy dissipated per cycle by the contacts' damping.

    python examples/custom_protocol.py
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

import mcdem
from mcdem._plot import pyplot, save_figure
from mcdem.scenes.packing import box_packing


def main(quick: bool = False, out: Path = Path(".")) -> dict:
    n = 80 if quick else 400
    pk = box_packing(n, 0.62, (0.1, 0.1), 0.012, 0.001, seed=3)
    mat = mcdem.Material(youngs_modulus=1.0e6, poisson_ratio=0.4, density=1000.0)
    sim = mcdem.Simulation(
        mcdem.Box((0, 0, 0), (0.1, 0.1, pk.upper[2]), (True, True, False)),
        mcdem.ContactModel(restitution=0.5, friction=0.3),
        dt=2e-5,
    )
    sim.add_wall((0, 0, 0), (0, 0, 1))
    top = sim.add_wall((0, 0, pk.upper[2]), (0, 0, -1))
    sim.add_particles(pk.positions, pk.radii, mat)
    period, amplitude = (0.05, 4e-4) if quick else (0.2, 8e-4)
    z0 = sim.wall_point(top)[2]
    samples = []

    def oscillate(s):
        t = s.time
        # z(t) = z0 - A (1 - cos(2 pi t / T)): pressed in and released, cycle after cycle
        v = -amplitude * 2 * math.pi / period * math.sin(2 * math.pi * t / period)
        s.set_wall_velocity(top, (0.0, 0.0, v))
        samples.append((z0 - s.wall_point(top)[2], s.wall_forces()[top][2]))

    cycles = 1 if quick else 3
    sim.run(int(cycles * period / sim.dt), every=20, callback=oscillate)
    d, f = np.array(samples).T
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(5, 4))
    ax.plot(d * 1e3, f)
    ax.set_xlabel("plate displacement [mm]")
    ax.set_ylabel("plate force [N]")
    ax.set_title(f"cyclic loading of {n} spheres through the run hook", fontsize=9)
    save_figure(fig, Path(out) / "custom_protocol.png")
    last = slice(len(d) - len(d) // cycles, None)
    work = float(np.trapezoid(f[last], d[last]))  # loop area: dissipated per cycle [J]
    print(f"{len(samples)} samples, max force {f.max():.3g} N, dissipated per cycle {work:.3g} J")
    return {"max_force": float(f.max()), "dissipated": work}


if __name__ == "__main__":
    main(quick="--quick" in sys.argv)
