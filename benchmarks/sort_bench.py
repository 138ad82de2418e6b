#!/usr/bin/env python
"""Speed of the engine's internal spatial sort: ``Simulation(spatial_sort=True)`` (the
default) against ``spatial_sort=False`` (the engine before the sort: it works in the user's
index order) on the scene of ``engine_bench.py`` (same packing, velocities, dt, skin), with
the particles in the random index order of a generated packing.

Measures, never asserts. Both simulations live in one process and are warmed up first
(the first rebuild sorts); each timed repeat then runs ``--steps`` steps of every (threads,
sort) case, the cases interleaved (and their order alternated between repeats) so that a
load change hits all of them. Reported: atom-steps/s per case (median of the repeats), the
sort-on / sort-off ratio of the medians per thread count, rebuilds and re-sorts per 1000
steps.

    .venv/bin/python benchmarks/sort_bench.py --n 20000 --steps 1000 --repeats 3

On a shared machine the timed part can be gated so that it runs inside a short window
(e.g. while other jobs are paused): with ``--gate DIR`` the worker sets up and warms up,
writes ``DIR/ready`` and then runs repeat k only when ``DIR/go.k`` appears, writing
``DIR/done.k`` after it. ``sort_bench.py --trigger DIR`` releases the next repeat and waits
for it, so that each repeat is one short command::

    .venv/bin/python benchmarks/sort_bench.py --n 20000 --gate GATE_DIR --json out.json &
    # once GATE_DIR/ready exists, per repeat (PAUSE_OTHERS: your script that pauses other jobs):
    PAUSE_OTHERS .venv/bin/python benchmarks/sort_bench.py --trigger GATE_DIR
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import engine_bench as eb


def _wait_for(path: Path, timeout: float | None = None) -> None:
    t0 = time.monotonic()
    while not path.exists():
        if timeout is not None and time.monotonic() - t0 > timeout:
            raise SystemExit(f"timed out waiting for {path}")
        time.sleep(0.02)


def trigger(gate: Path, timeout: float = 85.0) -> int:
    """Release the next repeat of a gated worker and wait until it is done."""
    _wait_for(gate / "ready", timeout)
    k = 0
    while (gate / f"done.{k}").exists():
        k += 1
    (gate / f"go.{k}").touch()
    _wait_for(gate / f"done.{k}", timeout)
    print((gate / f"done.{k}").read_text().strip())
    return 0


def measure(
    n: int,
    threads: list[int],
    repeats: int,
    steps: int,
    warmup: int,
    seed: int,
    gate: Path | None,
    log=print,
) -> dict:
    from mcdem import Box, ContactModel, Hertz, Simulation
    from mcdem.engine.parallel import num_threads

    x, r, lo, hi = eb.get_packing(n, seed=seed, log=log)
    dt = eb.time_step()
    v = eb.initial_velocities(n, dt, seed, 0.0, x, lo)
    model = ContactModel(normal=Hertz(), restitution=eb.RESTITUTION, friction=eb.FRICTION)
    sims = {}
    for sort in (False, True):
        s = Simulation(
            Box(lower=tuple(lo), upper=tuple(hi), periodic=(True, True, True)),
            model,
            dt,
            skin=eb.default_skin(r),
            spatial_sort=sort,
        )
        s.add_particles(x, r, eb.material(), velocities=v)
        with num_threads(max(threads)):
            s.run(warmup)
        sims[sort] = s
    cases = [(t, sort) for t in threads for sort in (False, True)]
    rates = {c: [] for c in cases}
    builds = {c: 0 for c in cases}
    sorts = {c: 0 for c in cases}
    if gate is not None:
        gate.mkdir(parents=True, exist_ok=True)
        (gate / "ready").touch()
    for k in range(repeats):
        if gate is not None:
            _wait_for(gate / f"go.{k}")
        t_rep = time.perf_counter()
        order = cases if k % 2 == 0 else [(t, s) for t in threads for s in (True, False)]
        line = []
        for c in order:
            t, sort = c
            sim = sims[sort]
            with num_threads(t):
                d0 = sim.diagnostics()
                t0 = time.perf_counter()
                sim.run(steps)
                el = time.perf_counter() - t0
            d1 = sim.diagnostics()
            builds[c] += d1["n_builds"] - d0["n_builds"]
            sorts[c] += d1.get("n_sorts", 0) - d0.get("n_sorts", 0)
            rates[c].append(n * steps / el)
            line.append(f"{t}t {'on' if sort else 'off'} {n * steps / el / 1e6:.3f}M")
        msg = f"repeat {k}: {', '.join(line)} ({time.perf_counter() - t_rep:.1f} s)"
        log(msg)
        if gate is not None:
            (gate / f"done.{k}").write_text(msg + "\n")
    med = {c: statistics.median(v) for c, v in rates.items()}
    key = lambda c: f"{c[0]}t_{'on' if c[1] else 'off'}"  # noqa: E731
    with open("/proc/loadavg") as f:
        load = f.read().split()[:3]
    return {
        "n": n,
        "steps": steps,
        "warmup": warmup,
        "repeats": repeats,
        "seed": seed,
        "dt": dt,
        "skin": eb.default_skin(r),
        "load_average_end": load,
        "rates": {key(c): rates[c] for c in cases},
        "median": {key(c): med[c] for c in cases},
        "ratio_on_off": {f"{t}t": med[(t, True)] / med[(t, False)] for t in threads},
        "builds_per_1000": {key(c): 1000.0 * builds[c] / (steps * repeats) for c in cases},
        "sorts_per_1000": {key(c): 1000.0 * sorts[c] / (steps * repeats) for c in cases},
        "coordination": {
            key((threads[0], s)): sims[s].observables()["coordination"] for s in (False, True)
        },
        "pressure_sort_off_on": [float(sims[s].observables()["pressure"]) for s in (False, True)],
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--n", type=int, default=20000, help="particles (default: %(default)s)")
    ap.add_argument("--threads", default="1,2", help="thread counts (default: %(default)s)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--steps", type=int, default=1000, help="timed steps per case and repeat")
    ap.add_argument("--warmup", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--gate", type=Path, default=None, help="run each repeat on DIR/go.k (see above)"
    )
    ap.add_argument(
        "--trigger", type=Path, default=None, help="release the next repeat of a gated worker"
    )
    ap.add_argument("--json", default=None, help="write the result to this JSON file")
    a = ap.parse_args(argv)
    if a.trigger is not None:
        return trigger(a.trigger)
    threads = [int(t) for t in a.threads.split(",")]
    log = lambda s: print(s, file=sys.stderr, flush=True)  # noqa: E731
    res = measure(a.n, threads, a.repeats, a.steps, a.warmup, a.seed, a.gate, log)
    print(f"N = {res['n']}, {res['steps']} steps x {res['repeats']} repeats (atom-steps/s, median)")
    for t in threads:
        print(
            f"  {t} thread(s): sort off {res['median'][f'{t}t_off'] / 1e6:.3f} M, "
            f"sort on {res['median'][f'{t}t_on'] / 1e6:.3f} M, "
            f"on/off = {res['ratio_on_off'][f'{t}t']:.2f}; "
            f"rebuilds/1000 {res['builds_per_1000'][f'{t}t_on']:.1f}, "
            f"re-sorts/1000 {res['sorts_per_1000'][f'{t}t_on']:.1f}"
        )
    if a.json:
        Path(a.json).write_text(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
