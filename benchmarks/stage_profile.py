#!/usr/bin/env python
"""Per-stage profile of the step: ns per neighbour pair, per contact and per particle of each
stage (the engine's stage timers, ``Simulation.stage_timing``), for the pairwise Hertz–Mindlin
step, the explicit standard and advanced multi-contact step and the implicit one, in a static
box and sheared (Lees–Edwards); and the memory per particle of each case. Measures, never
asserts.

The scene is ``engine_bench.py``'s (phi = 0.65 Hertz + Mindlin, mu = 0.3, e = 0.5, nu = 0.3,
particles in random order, the packing cached in ``benchmarks/.cache``). Every case runs in a
fresh worker process (so that the memory figure, the VmHWM growth over the RSS before the
Simulation exists, belongs to it), warmed, then timed over ``--repeats`` runs of ``--steps``;
the table reports medians.

    .venv/bin/python benchmarks/stage_profile.py                      # N = 20,000, 1 thread
    .venv/bin/python benchmarks/stage_profile.py --n 2000 --threads 2 --json out.json
    .venv/bin/python benchmarks/stage_profile.py --builds default=.venv/bin/python,native=PY \\
        --rounds 3
    .venv/bin/python benchmarks/stage_profile.py --builds a=PY_A,b=PY_B --rounds 6 --concurrent

(On a machine whose speed drifts between runs, instr_profile.py counts instructions instead.)
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import engine_bench as eb

#: case -> (multi-contact settings or None, sheared[, friction])
CASES = {
    "pairwise": (None, False),
    "pairwise_le": (None, True),
    "frictionless": (None, False, 0.0),
    "frictionless_le": (None, True, 0.0),
    "mc_explicit": ({}, False),
    "amc_explicit": ({"mpr": 0.1, "action": "cap"}, False),
    "mc_implicit": ({"mode": "implicit", "tolerance": 1e-6}, False),
    "amc_explicit_le": ({"mpr": 0.1, "action": "cap"}, True),
    # the speed knob of docs/tradeoff.rst "Choosing settings": kernel matrices kept for 10 steps
    "mc_explicit_refresh10": ({"kernel_refresh": 10}, False),
    "amc_explicit_refresh10": ({"mpr": 0.1, "action": "cap", "kernel_refresh": 10}, False),
    # the finite-sphere patch kernel (MultiContact(kernel="sphere_patch"), docs/dense.rst)
    "mcpatch_explicit": ({"kernel": "sphere_patch"}, False),
    "amcpatch_explicit": ({"kernel": "sphere_patch", "mpr": 0.1, "action": "cap"}, False),
}


def worker(
    case: str, n: int, threads: int, steps: int, warmup: int, repeats: int, seed: int
) -> dict:
    import mcdem
    from mcdem import ContactModel, Hertz
    from mcdem.engine.parallel import num_threads

    mc, sheared, *fr = CASES[case]
    friction = fr[0] if fr else eb.FRICTION
    x, r, lo, hi = eb.get_packing(n, seed, log=lambda s: print(s, file=sys.stderr))
    dt = eb.time_step()
    g = eb.SHEAR_STRAIN_PER_STEP / dt if sheared else 0.0
    v = eb.initial_velocities(n, dt, seed, g, x, lo)
    rss0 = eb._proc_status_kb("VmRSS")
    model = ContactModel(
        normal=Hertz(),
        restitution=eb.RESTITUTION,
        friction=friction,
        multicontact=None if mc is None else mcdem.MultiContact(**mc),
    )
    sim = eb.periodic_simulation(x, r, lo, hi, v, model, dt, shear_rate=g)
    with num_threads(threads):
        sim.run(warmup)
        per_rep, totals = [], []
        for _ in range(repeats):
            sim.stage_timing = True  # resets the timers
            t0 = time.perf_counter()
            sim.run(steps)
            totals.append(time.perf_counter() - t0)
            per_rep.append(dict(sim.diagnostics()["stage_seconds"]))
        sim.stage_timing = False
    hwm1 = eb._proc_status_kb("VmHWM")
    d = sim.diagnostics()
    o = sim.observables()
    n_pairs = d["n_pairs"]
    contacts = o["coordination"] * n / 2.0
    med = {k: statistics.median(r[k] for r in per_rep) for k in per_rep[0]}
    return {
        "case": case,
        "n": n,
        "threads": threads,
        "steps": steps,
        "repeats": repeats,
        "seconds_per_step": statistics.median(totals) / steps,
        "atom_steps_per_s": n * steps / statistics.median(totals),
        "stage_ns_per_particle": {k: 1e9 * s / steps / n for k, s in med.items()},
        "stage_ns_per_pair": {k: 1e9 * s / steps / n_pairs for k, s in med.items()},
        "n_pairs_per_particle": n_pairs / n,
        "contacts_per_particle": contacts / n,
        "peak_bytes_per_particle": 1024.0 * (hwm1 - rss0) / n,
    }


def table(results: list[dict]) -> str:
    stages = [
        s
        for s in (
            "kick_drift",
            "sort",
            "neighbors",
            "mc_geometry",
            "mc_aggregate",
            "pairs",
            "gather",
            "kick",
            "sync",
        )
        if any(r["stage_ns_per_particle"].get(s, 0) > 0 for r in results)
    ]
    builds = list(dict.fromkeys(r.get("build", "") for r in results))
    head = (
        ["case", "atom-steps/s", "cost / pairwise"]
        + [f"{s} ns/particle" for s in stages]
        + ["ns per pair (pairs stage)", "bytes/particle"]
    )
    if len(builds) > 1:
        head[1:1] = ["build", f"speed / {builds[0]}"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in results:
        same = [q for q in results if q.get("build", "") == r.get("build", "")]
        base = next((q for q in same if q["case"] == "pairwise"), same[0])
        cells = [
            r["case"],
            f"{r['atom_steps_per_s']:.3g}",
            f"{r['seconds_per_step'] / base['seconds_per_step']:.2f}",
        ]
        if len(builds) > 1:
            ref = next(
                q for q in results if q["case"] == r["case"] and q.get("build", "") == builds[0]
            )
            cells[1:1] = [r["build"], f"{r['atom_steps_per_s'] / ref['atom_steps_per_s']:.3f}"]
        cells += [f"{r['stage_ns_per_particle'].get(s, 0.0):.0f}" for s in stages]
        cells += [
            f"{r['stage_ns_per_pair'].get('pairs', 0.0):.1f}",
            f"{r['peak_bytes_per_particle']:.0f}",
        ]
        lines.append("| " + " | ".join(cells) + " |")
    r0 = results[0]
    rounds = f", the median of {r0['rounds']} interleaved rounds" if r0.get("rounds", 1) > 1 else ""
    lines.append(
        f"\nN = {r0['n']}, {r0['threads']} thread(s), {r0['steps']} steps x {r0['repeats']} "
        f"(median{rounds}); {r0['n_pairs_per_particle']:.1f} neighbour pairs and "
        f"{r0['contacts_per_particle']:.2f} contacts per particle"
    )
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--n", type=int, default=20000)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--warmup", type=int, default=100)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--cases", default=",".join(CASES), help="comma-separated (default: all)")
    ap.add_argument(
        "--builds",
        default=None,
        help="LABEL=PYTHON,... : run every case under each interpreter (another build "
        "of mcdem, e.g. one configured with -DMCDEM_NATIVE=ON), interleaved; the "
        "first is the reference (default: this interpreter only)",
    )
    ap.add_argument(
        "--rounds",
        type=int,
        default=1,
        help="interleaved rounds over cases and builds; the table takes, per case and "
        "build, the round with the median speed",
    )
    ap.add_argument(
        "--concurrent",
        action="store_true",
        help="with --threads 1: run the builds' workers of one case at the same time, "
        "each pinned to its own core (swapped every round), so that both see the "
        "same machine; the table adds the median of the per-round paired ratios "
        "(for a machine whose speed drifts between runs)",
    )
    ap.add_argument("--json", default=None)
    ap.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.worker:
        print(json.dumps(worker(a.worker, a.n, a.threads, a.steps, a.warmup, a.repeats, a.seed)))
        return 0
    eb.get_packing(a.n, a.seed)  # build/cache the packing once, outside the timed workers
    builds = (
        dict(b.split("=", 1) for b in a.builds.split(",")) if a.builds else {"": sys.executable}
    )
    cases = a.cases.split(",")
    ref = next(iter(builds))  # the reference build of the paired ratios
    runs: dict = {}
    paired: dict = {}
    if a.concurrent and (a.threads != 1 or len(builds) > (os.cpu_count() or 1)):
        ap.error("--concurrent needs --threads 1 and a core per build")
    for k in range(a.rounds):
        for case in cases:
            cmds = {
                label: [
                    python,
                    __file__,
                    "--worker",
                    case,
                    "--n",
                    str(a.n),
                    "--threads",
                    str(a.threads),
                    "--steps",
                    str(a.steps),
                    "--warmup",
                    str(a.warmup),
                    "--repeats",
                    str(a.repeats),
                    "--seed",
                    str(a.seed),
                ]
                for label, python in builds.items()
            }
            if a.concurrent:
                # build b on core (b + k) mod ncores: every build visits every core
                nc = os.cpu_count() or 1
                procs = {
                    label: subprocess.Popen(
                        ["taskset", "-c", str((b + k) % nc)] + cmd,
                        text=True,
                        stdout=subprocess.PIPE,
                        stderr=subprocess.PIPE,
                    )
                    for b, (label, cmd) in enumerate(cmds.items())
                }
                outs = {}
                for label, pr in procs.items():
                    out, err = pr.communicate()
                    if pr.returncode:
                        raise RuntimeError(f"worker {case} {label} failed:\n{err}")
                    outs[label] = out
            else:
                outs = {
                    label: subprocess.run(cmd, capture_output=True, text=True, check=True).stdout
                    for label, cmd in cmds.items()
                }
            this = {}
            for label, out in outs.items():
                r = json.loads(out.strip().splitlines()[-1])
                r.update(build=label, rounds=a.rounds)
                runs.setdefault((case, label), []).append(r)
                this[label] = r["atom_steps_per_s"]
                print(
                    f"  round {k + 1} {case} {label}: {r['atom_steps_per_s']:.3g} atom-steps/s",
                    file=sys.stderr,
                )
            for label in builds:
                paired.setdefault((case, label), []).append(this[label] / this[ref])
    results = []
    for case in cases:
        for label in builds:
            rs = sorted(runs[(case, label)], key=lambda r: r["atom_steps_per_s"])
            results.append(rs[(len(rs) - 1) // 2])
    print(table(results))
    if len(builds) > 1:
        print(
            f"\nper-round paired speed ratios against {ref}"
            f"{' (run concurrently, one core each)' if a.concurrent else ''}: median (all rounds)"
        )
        for case in cases:
            for label in list(builds)[1:]:
                v = paired[(case, label)]
                runs = ", ".join(f"{x:.3f}" for x in v)
                print(f"  {case} {label}: {statistics.median(v):.3f} ({runs})")
    if a.json:
        Path(a.json).write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
