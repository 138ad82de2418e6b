"""Thread determinism above the parallel threshold: every state-changing loop runs in parallel
only from ``kParallelMin`` = 2048 items on, so these scenes have 4,913 particles (and more
pairs), the engine reports the OpenMP team that ran its gather (``diagnostics()["threads"]``),
and the neighbour list is rebuilt during the run. 1 and 2 threads give bit-identical
positions, velocities, spins, forces, torques, contact history and energy ledger, for pairwise
friction, Lees–Edwards shear, walls with a moving platen, and explicit and implicit
multi-contact (the conservative patch closure's three-body forces included).
The ``shuffled_*`` scenes hand the particles in a random index order with sliding layers, so
the engine's spatial sort (on by default) permutes them and re-sorts during the run
(asserted).

At the threshold itself (``test_the_parallel_threshold``): kParallelMin - 1 particles run on
one thread even when 2 are set, kParallelMin particles on the 2-thread team, bit-identical
to 1 thread. The threshold is read from ``cpp/include/mcdem/parallel.hpp``."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

import mcdem

MAT = mcdem.Material(youngs_modulus=1.0e6, poisson_ratio=0.3, density=1000.0)
M, A = 17, 0.019  # 17^3 = 4913 lattice sites
FIELDS = ("positions", "velocities", "angular_velocities", "forces", "torques")
HEADER = Path(__file__).resolve().parents[2] / "cpp" / "include" / "mcdem" / "parallel.hpp"
PARALLEL_MIN = int(re.search(r"kParallelMin = (\d+);", HEADER.read_text()).group(1))


def scene(kind: str, n: int | None = None) -> mcdem.Simulation:
    """``n`` particles (default M^3) on the first n sites of an m^3 lattice, m^3 >= n."""
    rng = np.random.default_rng(7)
    m = M if n is None else next(k for k in range(1, n + 1) if k**3 >= n)
    n = m**3 if n is None else n
    g = np.indices((m, m, m)).reshape(3, -1).T[:n]
    x = (g + 0.5) * A + rng.uniform(-0.02, 0.02, (n, 3)) * A
    r = 0.5 * A * (1.02 + 0.02 * rng.uniform(-1, 1, n))
    v = rng.uniform(-0.2, 0.2, (n, 3))
    w = rng.uniform(-20, 20, (n, 3))
    if kind.startswith("shuffled_"):
        # random index order, and layers sliding along x so that particles change cells
        perm = rng.permutation(n)
        x, r, v, w = x[perm], r[perm], v[perm], w[perm]
        v[:, 0] += 1.5 * np.sin(2 * np.pi * x[:, 2] / (m * A))
        kind = kind[len("shuffled_") :]
    mc = None
    if kind == "explicit_mc":
        mc = mcdem.MultiContact(gamma=1.0)
    elif kind == "implicit_mc":
        mc = mcdem.MultiContact(gamma=1.0, mode="implicit", mpr=0.1)
    elif kind.endswith("conservative_mc"):  # the three-body forces, gathered per particle
        mode = "implicit" if kind.startswith("implicit") else "explicit"
        onset = "deformed" if mode == "explicit" else "geometric"  # both target sets
        mc = mcdem.MultiContact(
            gamma=1.0, mode=mode, kernel="sphere_patch", conservative=True, onset=onset
        )
    model = mcdem.ContactModel(restitution=0.5, friction=0.5, multicontact=mc)
    L = m * A
    if kind.endswith("walls"):
        box = mcdem.Box((0, 0, 0), (L, L, L * 1.02), (True, True, False))
        sim = mcdem.Simulation(box, model, dt=1e-4, skin=3e-4, gravity=(0, 0, -9.81))
        sim.add_wall((0, 0, 0), (0, 0, 1))
        sim.add_wall((0, 0, L * 1.01), (0, 0, -1), velocity=(0, 0, -0.3))
    else:
        rate = 20.0 if kind == "lees_edwards" else 0.0
        box = mcdem.Box((0, 0, 0), (L, L, L), (True, True, True), shear_rate=rate)
        sim = mcdem.Simulation(box, model, dt=1e-4, skin=3e-4)
        v[:, 0] += rate * x[:, 1]
    sim.add_particles(x, r, MAT, velocities=v, angular_velocities=w)
    return sim


def final_state(kind: str, threads: int, steps: int, n: int | None = None) -> dict:
    with mcdem.parallel.num_threads(threads):
        sim = scene(kind, n)
        sim.energy_tracking = True  # its two block sums run in parallel too
        builds0 = sim.diagnostics()["n_builds"]
        sim.run(steps)
        out = {k: np.array(v) for k, v in sim.state.snapshot().items()}
        rs = sim._core.restart_state()
        for k in ("pair_history", "pair_fn", "pair_correction", "wall_history"):
            out[k] = np.asarray(rs[k])
        d = sim.diagnostics()
        out["threads"], out["builds"], out["sorts"] = (
            d["threads"],
            d["n_builds"] - builds0,
            d["n_sorts"],
        )
        out["n_contacts"] = sim.observables()["n_contacts"]
        out["max_mc"] = d["max_mc_ratio"]
        led = sim._core.energy_ledger()
        out["ledger"] = np.array([v for k, v in sorted(led.items()) if k != "start"])
    return out


@pytest.mark.parametrize(
    "kind, steps",
    [
        ("pairwise", 60),
        ("lees_edwards", 60),
        ("walls", 60),
        ("explicit_mc", 40),
        ("implicit_mc", 12),
        ("shuffled_pairwise", 60),
        ("shuffled_lees_edwards", 60),
        ("shuffled_walls", 60),
        ("shuffled_explicit_mc", 40),
        ("shuffled_conservative_mc", 30),
        ("implicit_conservative_mc", 12),
    ],
)
def test_one_vs_two_threads_bit_identical_above_the_threshold(kind, steps):
    a, b = final_state(kind, 1, steps), final_state(kind, 2, steps)
    assert a["threads"] == 1 and b["threads"] == 2  # the parallel path really ran
    assert a["positions"].shape[0] > 2 * 2048 and a["n_contacts"] > 4000
    assert a["builds"] >= 2, "the neighbour list must be rebuilt during the run"
    if kind.startswith("shuffled_"):
        assert a["sorts"] >= 2, "the engine must re-sort during the run"
    if kind.endswith("lees_edwards"):
        assert a["sorts"] >= 3
    assert np.abs(a["pair_history"]).max() > 0
    if kind.endswith("_mc"):
        assert a["max_mc"] > 0 and np.abs(a["pair_correction"]).max() > 0
    if kind.endswith("walls"):
        assert np.abs(a["wall_history"]).max() > 0
    assert np.count_nonzero(a["ledger"]) >= 3
    for k in (*FIELDS, "pair_history", "pair_fn", "pair_correction", "wall_history", "ledger"):
        assert a[k].shape == b[k].shape and a[k].tobytes() == b[k].tobytes(), k


@pytest.mark.parametrize("n", [PARALLEL_MIN - 1, PARALLEL_MIN])
def test_the_parallel_threshold(n):
    """One particle below kParallelMin the step runs serially on a 2-thread setting; at
    kParallelMin it runs on the 2-thread team. Both bit-identical to 1 thread."""
    a, b = final_state("pairwise", 1, 30, n=n), final_state("pairwise", 2, 30, n=n)
    assert a["threads"] == 1 and b["threads"] == (2 if n >= PARALLEL_MIN else 1)
    assert a["positions"].shape[0] == n and a["n_contacts"] > 2 * n
    assert a["builds"] >= 2 and np.abs(a["pair_history"]).max() > 0
    for k in (*FIELDS, "pair_history", "pair_fn", "wall_history"):
        assert a[k].shape == b[k].shape and a[k].tobytes() == b[k].tobytes(), k
