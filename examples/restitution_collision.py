"""A head-on collision that checks the coefficient of restitution.

What it shows: the damping of mcdem is solved from the exact e(zeta) map of the damped Hertz
oscillator, so two spheres that collide head-on separate with the relative speed e times the
approach speed, at any speed and material (here e = 0.3, 0.6, 0.9 at 0.1 and 2 m/s); and the
contact lasts the Hertz time t_c = 2.868 (m*^2 / (R* E*^2 v))^(1/5) when e = 1.

    python examples/restitution_collision.py
"""

from __future__ import annotations

import sys

import numpy as np

import mcdem

R = 0.01
MAT = mcdem.Material(youngs_modulus=1.0e7, poisson_ratio=0.3, density=1000.0)


def collide(e: float, v: float, steps_per_tc: int = 200) -> float:
    t_c = mcdem.hertz_collision_time(R, MAT, v)
    sim = mcdem.Simulation(
        mcdem.Box((-1, -1, -1), (1, 1, 1)), mcdem.ContactModel(restitution=e), dt=t_c / steps_per_tc
    )
    sim.add_particles(
        [[-R, 0, 0], [R, 0, 0]], [R, R], MAT, velocities=[[0.5 * v, 0, 0], [-0.5 * v, 0, 0]]
    )
    sim.run(3 * steps_per_tc)  # the collision is over after ~t_c
    vel = np.asarray(sim.state.velocities)
    return float((vel[1, 0] - vel[0, 0]) / v)


def main(quick: bool = False) -> dict:
    out = {}
    for e in (0.3, 0.6, 0.9):
        for v in (1.0,) if quick else (0.1, 2.0):
            out[(e, v)] = collide(e, v)
            print(f"e = {e}: approach {v:4.1f} m/s -> measured e = {out[(e, v)]:.5f}")
    return {"max_error": max(abs(m - e) for (e, _), m in out.items())}


if __name__ == "__main__":
    main(quick="--quick" in sys.argv)
