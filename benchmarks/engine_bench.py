#!/usr/bin/env python
"""Engine throughput benchmark: a dense periodic Hertz + friction box.

Measures (never asserts) atom-steps/s of ``Simulation.run`` for a relaxed random packing at
solid fraction phi = 0.65 (Hertz, Mindlin tangential history, mu = 0.3, e = 0.5, nu = 0.3)
on 1 and 2 threads, the median of several repeats, the neighbour rebuilds per 1000 steps and
the peak resident memory per particle. Optionally the same packing, velocities, dt and skin
run in LAMMPS (``pair_style granular``) for a speed ratio; see ``benchmarks/README.md``.

    .venv/bin/python benchmarks/engine_bench.py                    # N = 2k, 20k, 200k
    .venv/bin/python benchmarks/engine_bench.py --sizes 2000 --repeats 3 --no-lammps
    .venv/bin/python benchmarks/engine_bench.py --sizes 20000 --shear

Each (N, variant) runs in a fresh worker process, so that the memory figure (VmHWM growth
over the RSS before the Simulation exists, from /proc/self/status) belongs to that case only.
Packings are cached under ``benchmarks/.cache/`` (not tracked). Sizes above 5,000 are built
by tiling a random packing of N/k^3 <= 5,000 particles k x k x k (20,000 = 2,500 x 2^3,
200,000 = 3,125 x 4^3). The copies are periodic images, so the tiled box is a valid (if
periodic on the tile scale, ~13 diameters) packing with the same local structure; the
index order is then shuffled, as in a generated packing (random insertion); growing 20,000+
spheres with ``periodic_packing`` takes tens of minutes on two cores.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from lammps_granular import find_lammps_python

HERE = Path(__file__).resolve().parent

CACHE = HERE / ".cache"

# The scene (SI units): soft 1 mm spheres, 10% diameter dispersion.
DIAMETER = 1e-3  # mean diameter [m]
STD_DIAMETER = 0.1e-3  # diameter standard deviation [m]
PHI = float(os.environ.get("MCDEM_BENCH_PHI", 0.65))  # solid fraction [-] (env: another phi)
YOUNGS = 1e6  # E [Pa]
POISSON = 0.3  # nu [-]
DENSITY = 1000.0  # rho [kg/m^3]
FRICTION = 0.3  # mu [-]
RESTITUTION = 0.5  # e [-]
STEPS_PER_PERIOD = 50.0  # dt = hertz_dt(..., steps_per_period=50)
TILE_ABOVE = 5_000  # larger N: tile a packing of N/k^3 <= TILE_ABOVE particles k x k x k
V_REL = 1e-4  # random velocity scale: V_REL * mean diameter per time step
SHEAR_STRAIN_PER_STEP = 1e-4  # --shear default: shear_rate * dt


# ---- scene --------------------------------------------------------------------------------


def _packing_path(n: int, seed: int) -> Path:
    return CACHE / f"periodic_n{n}_phi{PHI}_d{DIAMETER:g}_sd{STD_DIAMETER:g}_s{seed}.npz"


def tiling(n: int) -> int:
    """k of the k x k x k tiling that builds N (1: generated directly)."""
    if n <= TILE_ABOVE:
        return 1
    for k in range(2, 50):
        if n % k**3 == 0 and n // k**3 <= TILE_ABOVE:
            return k
    raise SystemExit(
        f"--sizes: N = {n} > {TILE_ABOVE} is built by tiling N/k^3 <= {TILE_ABOVE} "
        "particles k x k x k, so it must be divisible by such a cube"
    )


def get_packing(n: int, seed: int = 0, log=print):
    """(positions, radii, lower, upper) of the cached packing, generating it if needed."""
    from mcdem.scenes.packing import periodic_packing

    path = _packing_path(n, seed)
    if path.exists():
        z = np.load(path)
        return z["positions"], z["radii"], z["lower"], z["upper"]
    CACHE.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    k = tiling(n)
    if k > 1:
        x0, r0, lo0, hi0 = get_packing(n // k**3, seed, log)
        L0 = hi0 - lo0
        shifts = (
            np.array([[a, b, c] for a in range(k) for b in range(k) for c in range(k)], float) * L0
        )
        x = np.concatenate([x0 + s for s in shifts])
        r = np.tile(r0, k**3)
        # A generated packing has a random index order (random insertion); plain tiling
        # would keep each tile's particles contiguous in memory (an L2-sized working set),
        # flattering the cache behaviour. Shuffle to restore the random order.
        perm = np.random.default_rng(2000 + seed).permutation(n)
        x, r = x[perm], r[perm]
        lo, hi = lo0, lo0 + k * L0
        how = f"tiled {k}x{k}x{k} from N = {n // k**3}, index order shuffled"
    else:
        log(f"  generating packing N = {n} (phi = {PHI}); cached in {path.name} ...")
        p = periodic_packing(n, PHI, diameter=DIAMETER, std_diameter=STD_DIAMETER, seed=seed)
        x, r = p.positions, p.radii
        lo, hi = np.asarray(p.lower, float), np.asarray(p.upper, float)
        how = "periodic_packing"
    np.savez(path, positions=x, radii=r, lower=lo, upper=hi)
    log(f"  packing N = {n}: {how}, {time.perf_counter() - t0:.1f} s")
    return x, r, lo, hi


def material():
    from mcdem import Material

    return Material(YOUNGS, POISSON, DENSITY)


def time_step() -> float:
    from mcdem.engine.timestep import hertz_dt

    return hertz_dt(0.5 * DIAMETER, DENSITY, material(), steps_per_period=STEPS_PER_PERIOD)


def default_skin(radii) -> float:
    """The engine's default skin (0.2 r_max = 10% of the largest diameter), passed
    explicitly so that LAMMPS gets the same number."""
    return 0.2 * float(np.max(radii))


def initial_velocities(n: int, dt: float, seed: int, shear_rate: float, positions, lower):
    """Small random translational velocities (Gaussian, std V_REL d / dt per component)
    plus, when sheared, the Lees–Edwards stream g (y - y_lo) e_x."""
    rng = np.random.default_rng(1000 + seed)
    v = rng.normal(0.0, V_REL * DIAMETER / dt, size=(n, 3))
    v -= v.mean(axis=0)
    if shear_rate:
        v[:, 0] += shear_rate * (positions[:, 1] - lower[1])
    return v


def morton_order(x, lo, hi, cell: float) -> np.ndarray:
    """Permutation sorting particles along a Morton (Z-order) curve of cells of size ``cell``:
    neighbours in space become neighbours in memory (what LAMMPS' ``atom_modify sort`` does;
    mcdem's default ``spatial_sort=True`` now does it internally, so ``--order morton`` only
    changes the user order; ``sort_bench.py`` measures the sort itself)."""
    nc = np.maximum(1, np.floor((hi - lo) / cell)).astype(np.int64)
    c = np.clip(np.floor((x - lo) / (hi - lo) * nc).astype(np.int64), 0, nc - 1)
    key = np.zeros(len(x), dtype=np.int64)
    for bit in range(21):
        for a in range(3):
            key |= ((c[:, a] >> bit) & 1) << (3 * bit + a)
    return np.argsort(key, kind="stable")


# ---- measurement (worker process) ---------------------------------------------------------


def periodic_simulation(x, r, lo, hi, v, model, dt: float, shear_rate: float = 0.0):
    """The benchmarks' scene as a Simulation: the fully periodic box [lo, hi) (Lees–Edwards
    at ``shear_rate``), the default skin, the particles of ``material()`` with velocities
    ``v``."""
    from mcdem import Box, Simulation

    sim = Simulation(
        Box(lower=tuple(lo), upper=tuple(hi), periodic=(True, True, True), shear_rate=shear_rate),
        model,
        dt,
        skin=default_skin(r),
    )
    sim.add_particles(x, r, material(), velocities=v)
    return sim


def _proc_status_kb(key: str) -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(key + ":"):
                return int(line.split()[1])
    return -1


def worker(
    n: int,
    threads: list[int],
    repeats: int,
    steps: int,
    warmup: int,
    shear: float,
    seed: int,
    order: str = "random",
    multicontact: bool = False,
) -> dict:
    import mcdem
    from mcdem import ContactModel, Hertz
    from mcdem.engine.parallel import num_threads

    x, r, lo, hi = get_packing(n, seed, log=lambda s: print(s, file=sys.stderr))
    dt = time_step()
    g = shear / dt if shear else 0.0
    v = initial_velocities(n, dt, seed, g, x, lo)
    if order == "morton":
        perm = morton_order(x, lo, hi, 2.0 * DIAMETER)
        x, r, v = x[perm], r[perm], v[perm]
    model = ContactModel(
        normal=Hertz(),
        restitution=RESTITUTION,
        friction=FRICTION,
        multicontact=mcdem.MultiContact() if multicontact else None,  # explicit standard MC
    )
    rss0 = _proc_status_kb("VmRSS")
    hwm0 = _proc_status_kb("VmHWM")
    sim = periodic_simulation(x, r, lo, hi, v, model, dt, shear_rate=g)
    del v
    with num_threads(max(threads)):
        sim.run(warmup)
    rates: dict[int, list[float]] = {t: [] for t in threads}
    builds = {t: 0 for t in threads}
    done = {t: 0 for t in threads}
    for _ in range(repeats):
        for t in threads:  # interleaved, so that a load change hits all thread counts
            with num_threads(t):
                b0 = sim.diagnostics()["n_builds"]
                t0 = time.perf_counter()
                sim.run(steps)
                el = time.perf_counter() - t0
                builds[t] += sim.diagnostics()["n_builds"] - b0
                done[t] += steps
                rates[t].append(n * steps / el)
    rss1 = _proc_status_kb("VmRSS")
    hwm1 = _proc_status_kb("VmHWM")
    o = sim.observables()
    n_pairs = int(np.asarray(sim._core.restart_state()["nl_j"]).size)
    return {
        "engine": "mcdem",
        "n": n,
        "order": order,
        "multicontact": multicontact,
        "shear_rate": g,
        "shear_strain_per_step": shear,
        "dt": dt,
        "skin": sim.skin,
        "steps": steps,
        "warmup": warmup,
        "repeats": repeats,
        "rates": {str(t): rates[t] for t in threads},
        "median": {str(t): statistics.median(rates[t]) for t in threads},
        "builds_per_1000": {str(t): 1000.0 * builds[t] / done[t] for t in threads},
        "rss_bytes_per_particle": 1024.0 * (rss1 - rss0) / n,
        "peak_bytes_per_particle": 1024.0 * (max(hwm1, rss1) - max(rss0, 0)) / n,
        "hwm_before_kb": hwm0,
        "rss_before_kb": rss0,
        "coordination": o["coordination"],
        "neighbour_pairs_per_particle": n_pairs / n,
        "max_overlap_ratio": o["max_overlap_ratio"],
        "mcdem_version": getattr(mcdem, "__version__", "?"),
    }


# ---- LAMMPS -------------------------------------------------------------------------------


def write_lammps_input_data(path: Path, n: int, seed: int, shear: float) -> dict:
    from mcdem.io import write_lammps_data

    x, r, lo, hi = get_packing(n, seed, log=lambda s: print(s, file=sys.stderr))
    dt = time_step()
    v = initial_velocities(n, dt, seed, 0.0, x, lo)
    # mcdem wraps positions into [lo, hi); LAMMPS wants them inside the box too
    L = hi - lo
    xw = lo + np.mod(x - lo, L)
    write_lammps_data(path, xw, r, DENSITY, lo, hi)
    with open(path, "a") as f:
        f.write("\nVelocities\n\n")
        for k in range(n):
            f.write(f"{k + 1} {v[k, 0]:.17g} {v[k, 1]:.17g} {v[k, 2]:.17g} 0 0 0\n")
    return {"dt": dt, "skin": default_skin(r)}


LAMMPS_STYLES = ("gran/hertz/history", "granular")


def run_lammps(
    lmp_python: str,
    n: int,
    ranks: list[int],
    repeats: int,
    steps: int,
    warmup: int,
    seed: int,
    timeout: float,
    style: str = "granular",
) -> dict:
    with tempfile.TemporaryDirectory(prefix="mcdem_lmp_") as tmp:
        data = Path(tmp) / "packing.data"
        p = write_lammps_input_data(data, n, seed, 0.0)
        out = {}
        for np_ in ranks:
            cmd = [
                lmp_python,
                str(HERE / "lammps_granular.py"),
                "--data",
                str(data),
                "--dt",
                repr(p["dt"]),
                "--skin",
                repr(p["skin"]),
                "--steps",
                str(steps),
                "--warmup",
                str(warmup),
                "--repeats",
                str(repeats),
                "--ranks",
                str(np_),
                "--youngs",
                repr(YOUNGS),
                "--poisson",
                repr(POISSON),
                "--restitution",
                repr(RESTITUTION),
                "--friction",
                repr(FRICTION),
                "--style",
                style,
            ]
            res = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
            if res.returncode != 0:
                out[str(np_)] = {"error": (res.stderr or res.stdout)[-2000:]}
                continue
            out[str(np_)] = json.loads(res.stdout.strip().splitlines()[-1])
        return out


# ---- driver -------------------------------------------------------------------------------


def default_steps(n: int, work: float) -> int:
    return max(50, int(round(work / n)))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument(
        "--sizes", default="2000,20000,200000", help="comma-separated N (default: %(default)s)"
    )
    ap.add_argument("--threads", default="1,2", help="thread counts (default: %(default)s)")
    ap.add_argument(
        "--repeats", type=int, default=3, help="timed repeats per thread count (>= 3 for a median)"
    )
    ap.add_argument(
        "--work",
        type=float,
        default=1e7,
        help="atom-steps per timed repeat: steps = max(50, work / N) (default: %(default)g)",
    )
    ap.add_argument(
        "--steps", type=int, default=None, help="timed steps per repeat (overrides --work)"
    )
    ap.add_argument(
        "--warmup", type=int, default=None, help="warm-up steps (default: max(50, steps / 4))"
    )
    ap.add_argument(
        "--shear",
        nargs="?",
        const=SHEAR_STRAIN_PER_STEP,
        type=float,
        default=None,
        metavar="G_DT",
        help="also run the Lees–Edwards sheared variant with shear_rate * dt = "
        f"G_DT (default {SHEAR_STRAIN_PER_STEP:g})",
    )
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--order",
        choices=["random", "morton", "both"],
        default="random",
        help="particle index order handed to mcdem: random (as generated; default), "
        "morton (pre-sorted along a Z curve, as LAMMPS sorts its atoms), both",
    )
    ap.add_argument("--no-lammps", action="store_true", help="skip the LAMMPS comparison")
    ap.add_argument(
        "--lammps-python",
        default=None,
        help="python of a venv with the PyPI `lammps` package (default: this python if it "
        "imports lammps, else $MCDEM_LAMMPS_PYTHON)",
    )
    ap.add_argument(
        "--mc",
        action="store_true",
        help="also run the explicit standard multi-contact step (MultiContact()) on the same scene",
    )
    ap.add_argument(
        "--rounds",
        type=int,
        default=1,
        help="repeat the whole comparison (mcdem and LAMMPS alternating first) this many times "
        "and report per-round ratios and their median (default: %(default)s)",
    )
    ap.add_argument("--json", default=None, help="write all results to this JSON file")
    ap.add_argument("--worker", type=int, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--worker-mc", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--worker-shear", type=float, default=0.0, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    threads = [int(t) for t in a.threads.split(",")]
    if a.repeats < 1:
        ap.error("--repeats must be >= 1")

    if a.worker is not None:
        steps = a.steps or default_steps(a.worker, a.work)
        warm = a.warmup if a.warmup is not None else max(50, steps // 4)
        res = worker(
            a.worker, threads, a.repeats, steps, warm, a.worker_shear, a.seed, a.order, a.worker_mc
        )
        print(json.dumps(res))
        return 0

    sizes = [int(s) for s in a.sizes.split(",")]
    lmp_py = None if a.no_lammps else find_lammps_python(a.lammps_python, include_current=True)
    with open("/proc/loadavg") as f:
        load = f.read().split()[:3]
    print(
        f"mcdem engine benchmark: Hertz + Mindlin friction (mu = {FRICTION}, e = {RESTITUTION}, "
        f"nu = {POISSON}), periodic, phi = {PHI}"
    )
    print(
        f"cpus: {os.cpu_count()}   load average (1/5/15 min): {' '.join(load)}   "
        f"LAMMPS: {lmp_py or 'not available'}"
    )
    # Generate packings in this process first (worker logs would be hidden otherwise).
    for n in sizes:
        get_packing(n, a.seed)
    orders = ["random", "morton"] if a.order == "both" else [a.order]
    # (shear strain per step, order, multi-contact)
    variants = [(0.0, o, False) for o in orders]
    variants += [(a.shear, orders[0], False)] if a.shear is not None else []
    variants += [(0.0, orders[0], True)] if a.mc else []
    results = []
    for rnd in range(a.rounds):
        if a.rounds > 1:
            print(f"--- round {rnd + 1} / {a.rounds}", flush=True)
        for n in sizes:
            results += _one_size(a, n, variants, orders, threads, lmp_py, rnd)
    if a.rounds > 1:
        _print_rounds(results, threads, orders[0])
    else:
        _print_table(results, threads)
    if a.json:
        Path(a.json).write_text(
            json.dumps({"load_average": load, "cpus": os.cpu_count(), "results": results}, indent=1)
        )
    return 0


def _one_size(a, n: int, variants, orders, threads, lmp_py, rnd: int) -> list[dict]:
    """One round at one N: every mcdem variant in its fresh worker, then each LAMMPS style (the
    order of the two engines alternates between rounds, so a drift of the machine hits both)."""
    steps = a.steps or default_steps(n, a.work)
    warm = a.warmup if a.warmup is not None else max(50, steps // 4)
    out: list[dict] = []

    def run_mcdem():
        for sh, order, mc in variants:
            cmd = [
                sys.executable,
                __file__,
                "--worker",
                str(n),
                "--worker-shear",
                repr(sh),
                "--order",
                order,
                "--threads",
                a.threads,
                "--repeats",
                str(a.repeats),
                "--steps",
                str(steps),
                "--warmup",
                str(warm),
                "--seed",
                str(a.seed),
            ] + (["--worker-mc"] if mc else [])
            res = subprocess.run(cmd, capture_output=True, text=True)
            if res.returncode != 0:
                print(res.stderr, file=sys.stderr)
                raise SystemExit(f"worker N = {n} failed")
            r = json.loads(res.stdout.strip().splitlines()[-1])
            r["round"] = rnd
            out.append(r)
            _print_mcdem(r, threads)

    def run_peer():
        for style in LAMMPS_STYLES if lmp_py else ():
            lr = run_lammps(
                lmp_py, n, threads, a.repeats, steps, warm, a.seed, timeout=3600, style=style
            )
            out.append({"engine": "lammps", "style": style, "n": n, "by_ranks": lr, "round": rnd})

    for part in (run_mcdem, run_peer) if rnd % 2 == 0 else (run_peer, run_mcdem):
        part()
    base = _pick(out, n, rnd, orders[0], False)
    for r in out:
        if r["engine"] == "lammps" and base is not None:
            _print_lammps(r, base, threads)
    return out


def _pick(results, n: int, rnd: int, order: str, mc: bool):
    """The static mcdem result of (N, round, order, multi-contact), or None."""
    for r in results:
        if (
            r["engine"] == "mcdem"
            and r["n"] == n
            and r.get("round", 0) == rnd
            and r["order"] == order
            and not r["shear_rate"]
            and r.get("multicontact", False) == mc
        ):
            return r
    return None


def _print_rounds(results, threads, order: str) -> None:
    """Summary of several rounds: per round the ratios of rates measured in that round (each
    the median of its repeats), then the median over rounds, with the rounds' values."""
    rounds = sorted({r["round"] for r in results})
    sizes = sorted({r["n"] for r in results})
    t1, tk = str(threads[0]), str(threads[-1])

    def med(vals):
        vals = [v for v in vals if v is not None]
        return (statistics.median(vals), vals) if vals else (float("nan"), [])

    def show(label, vals):
        m, v = med(vals)
        print(f"  {label}: {m:.2f}  (rounds: {', '.join(f'{x:.2f}' for x in v)})")

    print(f"\nSummary over {len(rounds)} rounds (ratios within a round; median of rounds):")
    for n in sizes:
        print(f"N = {n}")
        pw = [_pick(results, n, k, order, False) for k in rounds]
        mc = [_pick(results, n, k, order, True) for k in rounds]
        rate = [p["median"][t1] for p in pw if p]
        print(
            f"  mcdem pairwise {t1} thread: {_fmt(statistics.median(rate))} atom-steps/s "
            f"(rounds: {', '.join(_fmt(x) for x in rate)})"
        )
        if len(threads) > 1:
            show(
                f"mcdem pairwise {tk}/{t1} threads",
                [p["median"][tk] / p["median"][t1] for p in pw if p],
            )
        if any(mc):
            for t in (t1, tk) if len(threads) > 1 else (t1,):
                show(
                    f"explicit MC step / pairwise step, {t} thread(s)",
                    [p["median"][t] / m["median"][t] for p, m in zip(pw, mc) if p and m],
                )
        for st in LAMMPS_STYLES:
            lm = {
                r["round"]: r["by_ranks"]
                for r in results
                if r["engine"] == "lammps" and r["n"] == n and r["style"] == st
            }
            if not lm:
                continue
            ok = lambda b, t: "median" in b.get(t, {})  # noqa: E731
            for t in (t1, tk) if len(threads) > 1 else (t1,):
                show(
                    f"mcdem / LAMMPS {st}, {t} thread(s) / rank(s)",
                    [
                        p["median"][t] / lm[p["round"]][t]["median"]
                        for p in pw
                        if p and p["round"] in lm and ok(lm[p["round"]], t)
                    ],
                )
            if len(threads) > 1:
                show(
                    f"LAMMPS {st} {tk}/{t1} ranks",
                    [
                        b[tk]["median"] / b[t1]["median"]
                        for b in lm.values()
                        if ok(b, t1) and ok(b, tk)
                    ],
                )
        peak = [p["peak_bytes_per_particle"] for p in pw if p]
        print(f"  peak memory, pairwise: {statistics.median(peak):.0f} B/particle")
        if any(mc):
            peak = [m["peak_bytes_per_particle"] for m in mc if m]
            print(f"  peak memory, explicit MC: {statistics.median(peak):.0f} B/particle")
    if len(sizes) > 1:
        lo, hi = sizes[0], sizes[-1]
        for mcv in (False, True):
            vals = []
            for k in rounds:
                a_, b_ = _pick(results, lo, k, order, mcv), _pick(results, hi, k, order, mcv)
                if a_ and b_:
                    vals.append(a_["median"][t1] / b_["median"][t1])
            if vals:
                show(
                    f"per-particle cost N = {hi} / N = {lo}, {'explicit MC' if mcv else 'pairwise'}"
                    f", {t1} thread",
                    vals,
                )


def _fmt(x: float) -> str:
    return f"{x / 1e6:.3f} M"


def _print_mcdem(r: dict, threads) -> None:
    kind = f"sheared (g dt = {r['shear_strain_per_step']:g})" if r["shear_rate"] else "static"
    kind += f", {r['order']} order" + (", explicit MC" if r.get("multicontact") else "")
    t1 = str(threads[0])
    line = [
        f"mcdem N = {r['n']:>7d} {kind}: steps {r['steps']} x {r['repeats']}, "
        f"dt = {r['dt']:.3g} s, skin = {r['skin']:.3g} m, Z = {r['coordination']:.2f}, "
        f"pairs/particle = {r['neighbour_pairs_per_particle']:.2f}"
    ]
    for t in threads:
        s = str(t)
        sp = r["median"][s] / r["median"][t1]
        line.append(
            f"    {t} thread(s): {_fmt(r['median'][s])} atom-steps/s (median; all "
            f"{', '.join(_fmt(x) for x in r['rates'][s])}), speed-up {sp:.2f}, "
            f"rebuilds/1000 steps {r['builds_per_1000'][s]:.1f}"
        )
    line.append(
        f"    memory: peak {r['peak_bytes_per_particle']:.0f} B/particle, "
        f"resident after run {r['rss_bytes_per_particle']:.0f} B/particle"
    )
    print("\n".join(line), flush=True)


def _print_lammps(r: dict, m: dict, threads) -> None:
    for t in threads:
        x = r["by_ranks"].get(str(t), {})
        if "error" in x:
            err = x["error"].strip()
            print(f"    LAMMPS {t} rank(s): failed: {err.splitlines()[-1] if err else '?'}")
            continue
        ratio = m["median"][str(t)] / x["median"]
        print(
            f"    LAMMPS {r.get('style', 'granular')}, {t} MPI rank(s): "
            f"{_fmt(x['median'])} atom-steps/s (all "
            f"{', '.join(_fmt(v) for v in x['rates'])}), rebuilds/1000 steps "
            f"{x['builds_per_1000']:.1f}  ->  mcdem/LAMMPS = {ratio:.2f}",
            flush=True,
        )


def _print_table(results, threads) -> None:
    print("\nSummary (atom-steps/s, median):")
    hdr = (
        "| N | variant | "
        + " | ".join(f"{t} thr" for t in threads)
        + " | speed-up | rebuilds/1000 | peak B/particle |"
    )
    styles = [st for st in LAMMPS_STYLES if any(r.get("style") == st for r in results)]
    for st in styles:
        hdr += (
            " "
            + " | ".join(f"{st} {t}" for t in threads)
            + " | "
            + " | ".join(f"ratio {t}" for t in threads)
            + " |"
        )
    print(hdr)
    print("|" + "---|" * (hdr.count("|") - 1))
    for r in results:
        if r["engine"] != "mcdem":
            continue
        s = [str(t) for t in threads]
        row = (
            f"| {r['n']} | {'shear' if r['shear_rate'] else 'static'}, {r['order']}"
            + (", explicit MC" if r.get("multicontact") else "")
            + " | "
            + " | ".join(_fmt(r["median"][t]) for t in s)
        )
        row += (
            f" | {r['median'][s[-1]] / r['median'][s[0]]:.2f} | {r['builds_per_1000'][s[0]]:.1f}"
            f" | {r['peak_bytes_per_particle']:.0f} |"
        )
        for st in styles:
            lm = [
                x
                for x in results
                if x["engine"] == "lammps" and x["n"] == r["n"] and x.get("style") == st
            ]
            if (
                lm
                and not r["shear_rate"]
                and not r.get("multicontact")
                and r["order"] == results[0].get("order")
            ):
                b = lm[0]["by_ranks"]
                row += " " + " | ".join(
                    _fmt(b[t]["median"]) if "median" in b.get(t, {}) else "-" for t in s
                )
                row += (
                    " | "
                    + " | ".join(
                        f"{r['median'][t] / b[t]['median']:.2f}"
                        if "median" in b.get(t, {})
                        else "-"
                        for t in s
                    )
                    + " |"
                )
        print(row)


if __name__ == "__main__":
    sys.exit(main())
