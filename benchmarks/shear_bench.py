"""Sheared-box benchmark: atom-steps/s, thread scaling, Lees–Edwards overhead, and the wall
time per unit strain (measures, never asserts; see README_shear.md).

    .venv/bin/python benchmarks/shear_bench.py                 # N = 20,000 (packings cached)
    .venv/bin/python benchmarks/shear_bench.py --n 2000 --json out.json

For each phi (0.65, 0.85): a Hertz–Mindlin box (mu = 0.3, nu = 0.3, e = 0.7) at
gamma_dot* = 1e-3, warmed up, then timed in interleaved repeats (LE 1 thread, plain 1
thread, LE 2 threads, ...) so that load from other processes on a shared machine hits all
variants alike; medians are reported. "plain" is the same state in a periodic box without
shear (peculiar velocities only): the LE overhead is median(LE) / median(plain) - 1. It mixes
two things: the LE code paths (image shifts, x-range cell search across y, stream
subtraction) and the physics of a sheared state (sliding contacts take the Coulomb branch;
the affine term gamma_dot r_cut t of the skin rule forces extra neighbour rebuilds). The
variant "le_machinery" (same state, LE on at gamma_dot = 1e-12) isolates the first.
The wall time per unit strain of an N-particle run at gamma_dot* = 1e-3 is extrapolated
from the measured 1-thread rate: N / rate / (gamma_dot* dt).
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time
from pathlib import Path

import numpy as np

import mcdem
from mcdem.scenes.shear import ShearParams, build_simulation, load_packing


def _clone_plain(sim, shear_rate: float = 0.0):
    """The same particles in a plain periodic box (no shear), with peculiar velocities;
    ``shear_rate`` > 0 keeps the LE code paths on at a negligible rate (machinery only)."""
    box = mcdem.Box(sim.box.lower, sim.box.upper, (True, True, True), shear_rate=shear_rate)
    s = mcdem.Simulation(
        box, sim.model, dt=sim.dt, skin=sim.skin, max_overlap_ratio=0.9, force_dt=True
    )
    v = np.array(sim.state.velocities)
    v[:, 0] -= sim.box.shear_rate * (np.asarray(sim.state.positions)[:, 1] - sim.box.lower[1])
    s.add_particles(
        np.array(sim.state.positions),
        np.array(sim.state.radii),
        sim._materials[0],
        velocities=v,
        angular_velocities=np.array(sim.state.angular_velocities),
    )
    s.evaluate_forces()
    return s


def _builds(sim) -> int:
    return int(sim._core.restart_state()["nl_n_builds"])


def bench(n: int, phi: float, steps: int, repeats: int, threads: list[int], cache: Path) -> dict:
    p = ShearParams(phi=phi, shear_rate_star=1e-3, n=n, friction=0.3, poisson=0.3)
    t0 = time.perf_counter()
    with mcdem.parallel.num_threads(1):
        x, r, L = load_packing(p, cache)
    t_pack = time.perf_counter() - t0
    le = build_simulation(p, x, r, L)
    with mcdem.parallel.num_threads(1):
        le.run(max(50, steps // 2))  # warm-up: contacts, history, first rebuilds
    plain = _clone_plain(le)
    le0 = _clone_plain(le, 1e-12)
    variants = (("le", le), ("le_machinery", le0), ("plain", plain))
    times: dict = {}
    builds0 = {k: _builds(s) for k, s in variants}
    for _ in range(repeats):
        for th in threads:
            for name, sim in variants:
                with mcdem.parallel.num_threads(th):
                    t = time.perf_counter()
                    sim.run(steps)
                    times.setdefault((name, th), []).append(time.perf_counter() - t)
    nsteps = repeats * len(threads) * steps
    builds = {k: (_builds(s) - builds0[k]) / nsteps * 1000 for k, s in variants}
    out = {
        "n": n,
        "phi": phi,
        "rebuilds_per_1000_steps": builds,
        "dt": le.dt,
        "steps_per_repeat": steps,
        "repeats": repeats,
        "packing_s": t_pack,
    }
    for (name, th), ts in times.items():
        med = statistics.median(ts)
        out[f"{name}_{th}t_atom_steps_per_s"] = n * steps / med
    for th in threads:
        out[f"le_overhead_{th}t"] = (
            statistics.median(times[("le", th)]) / statistics.median(times[("plain", th)]) - 1.0
        )
        out[f"le_machinery_overhead_{th}t"] = (
            statistics.median(times[("le_machinery", th)]) / statistics.median(times[("plain", th)])
            - 1.0
        )
    if len(threads) > 1:
        out["speedup_le_2t"] = statistics.median(times[("le", 1)]) / statistics.median(
            times[("le", threads[1])]
        )
    rate = out["le_1t_atom_steps_per_s"]
    out["steps_per_unit_strain"] = 1.0 / (p.shear_rate_star * le.dt)
    out["wall_per_unit_strain_s_1t"] = n / rate * out["steps_per_unit_strain"]
    out["wall_per_unit_strain_s_1t_N20000"] = 20000 / rate * out["steps_per_unit_strain"]
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=20000)
    ap.add_argument("--phi", type=float, nargs="+", default=[0.65, 0.85])
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--cache", default=str(Path.home() / ".cache" / "mcdem"))
    ap.add_argument("--json", default=None, help="also write the results here")
    a = ap.parse_args(argv)
    res = {
        "host": platform.node(),
        "cpu_count": __import__("os").cpu_count(),
        "date": time.strftime("%Y-%m-%d %H:%M"),
        "runs": [],
    }
    for phi in a.phi:
        r = bench(a.n, phi, a.steps, a.repeats, a.threads, Path(a.cache))
        res["runs"].append(r)
        print(json.dumps(r, indent=1), flush=True)
    if a.json:
        Path(a.json).write_text(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
