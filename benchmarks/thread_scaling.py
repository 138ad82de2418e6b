#!/usr/bin/env python
"""Where two threads gain and where they do not: per-stage seconds of the step at each
thread count, and the time of every repeat from the first step of a fresh process on (no
warm-up), for the pairwise Hertz–Mindlin step and the explicit standard multi-contact step.
Measures, never asserts.

The scene is ``engine_bench.py``'s (N = 20,000 at phi = 0.65, Hertz + Mindlin, mu = 0.3,
e = 0.5, nu = 0.3, particles in random order, packing cached in ``benchmarks/.cache``). Each
(case, threads, round) runs in its own fresh process; rounds alternate the thread counts so
that a drift of the machine hits both alike. Reported per case and thread count: the median
over rounds of the steady repeats (all but the first), the first repeat's time relative to
them, and per stage the speed-up t(1 thread) / t(k threads).

    .venv/bin/python benchmarks/thread_scaling.py                     # 1 and 2 threads
    .venv/bin/python benchmarks/thread_scaling.py --threads 1,2,4,8 --rounds 3
    .venv/bin/python benchmarks/thread_scaling.py --env OMP_WAIT_POLICY=passive
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

import engine_bench as eb

CASES = {"pairwise": None, "mc_explicit": {}}


def worker(case: str, n: int, threads: int, steps: int, repeats: int, seed: int) -> dict:
    import mcdem
    from mcdem import ContactModel, Hertz
    from mcdem.engine.parallel import num_threads

    x, r, lo, hi = eb.get_packing(n, seed, log=lambda s: print(s, file=sys.stderr))
    dt = eb.time_step()
    v = eb.initial_velocities(n, dt, seed, 0.0, x, lo)
    mc = CASES[case]
    model = ContactModel(
        normal=Hertz(),
        restitution=eb.RESTITUTION,
        friction=eb.FRICTION,
        multicontact=None if mc is None else mcdem.MultiContact(**mc),
    )
    sim = eb.periodic_simulation(x, r, lo, hi, v, model, dt)
    totals, stages = [], []
    with num_threads(threads):
        for _ in range(repeats):
            sim.stage_timing = True  # resets the timers
            t0 = time.perf_counter()
            sim.run(steps)
            totals.append(time.perf_counter() - t0)
            stages.append(dict(sim.diagnostics()["stage_seconds"]))
        team = sim.diagnostics()["threads"]
    return {"case": case, "threads": threads, "team": team, "totals": totals, "stages": stages}


def _run_worker(args, case: str, threads: int) -> dict:
    env = dict(os.environ)
    env.update(dict(kv.split("=", 1) for kv in args.env))
    cmd = [sys.executable, __file__, "--worker", json.dumps([case, threads])]
    cmd += ["--n", str(args.n), "--steps", str(args.steps), "--repeats", str(args.repeats)]
    out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def summarize(runs: list[dict], n: int, steps: int) -> dict:
    """Per (case, threads): steady ns/particle/step (median over rounds of the median of
    repeats 2..), first repeat / steady, per-stage steady seconds."""
    out: dict = {}
    for r in runs:
        out.setdefault((r["case"], r["threads"]), []).append(r)
    res = {}
    for (case, th), rs in sorted(out.items()):
        steady = [statistics.median(r["totals"][1:]) for r in rs]
        first = [r["totals"][0] / statistics.median(r["totals"][1:]) for r in rs]
        stage = {
            k: statistics.median(statistics.median(s[k] for s in r["stages"][1:]) for r in rs)
            for k in rs[0]["stages"][0]
        }
        res[f"{case}/{th}"] = {
            "case": case,
            "threads": th,
            "team": rs[0]["team"],
            "ns_per_particle_step": 1e9 * statistics.median(steady) / (n * steps),
            "first_over_steady": first,
            "stage_seconds": stage,
        }
    return res


def table(res: dict) -> str:
    lines = []
    for case in dict.fromkeys(v["case"] for v in res.values()):
        rows = [v for v in res.values() if v["case"] == case]
        base = next(v for v in rows if v["threads"] == 1)
        lines.append(f"\n{case}: ns per particle-step (speed-up vs 1 thread)")
        stages = [k for k, s in base["stage_seconds"].items() if s > 0]
        head = f"{'threads':>8} {'team':>5} {'total':>16} {'first/steady':>14} "
        lines.append(head + " ".join(f"{k:>14}" for k in stages))
        for v in rows:
            sp = base["ns_per_particle_step"] / v["ns_per_particle_step"]
            first = ", ".join(f"{x:.2f}" for x in v["first_over_steady"])
            cells = []
            for k in stages:
                s0, s = base["stage_seconds"][k], v["stage_seconds"][k]
                cells.append(f"{s0 / s:>14.2f}" if s > 0 else f"{'-':>14}")
            lines.append(
                f"{v['threads']:>8} {v['team']:>5} {v['ns_per_particle_step']:>9.1f} "
                f"({sp:4.2f}) {first:>14} " + " ".join(cells)
            )
        share = {k: base["stage_seconds"][k] / sum(base["stage_seconds"].values()) for k in stages}
        lines.append(
            "  share of the 1-thread step: "
            + ", ".join(f"{k} {100 * s:.0f} %" for k, s in share.items())
        )
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=20000)
    ap.add_argument("--threads", default="1,2")
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--repeats", type=int, default=5, help="repeats per process (first kept)")
    ap.add_argument("--rounds", type=int, default=3, help="fresh processes per case/threads")
    ap.add_argument("--cases", default=",".join(CASES))
    ap.add_argument("--env", action="append", default=[], help="KEY=VALUE for the workers")
    ap.add_argument("--json", default=None)
    ap.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.worker:
        case, threads = json.loads(a.worker)
        print(json.dumps(worker(case, a.n, threads, a.steps, a.repeats, 0)))
        return 0
    eb.get_packing(a.n, 0)  # build the cached packing once, outside the timed processes
    threads = [int(t) for t in a.threads.split(",")]
    runs = []
    for rnd in range(a.rounds):
        for case in a.cases.split(","):
            for th in threads if rnd % 2 == 0 else threads[::-1]:
                runs.append(_run_worker(a, case, th))
                print(f"round {rnd} {case} {th} threads: {runs[-1]['totals']}", file=sys.stderr)
    res = summarize(runs, a.n, a.steps)
    meta = {
        "date": time.strftime("%Y-%m-%d"),
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cpus",
        "n": a.n,
        "steps": a.steps,
        "repeats": a.repeats,
        "rounds": a.rounds,
        "env": a.env,
    }
    print(json.dumps(meta))
    print(table(res))
    if a.json:
        Path(a.json).write_text(json.dumps({"meta": meta, "results": res, "runs": runs}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
