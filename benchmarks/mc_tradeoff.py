"""Multi-contact cost per step (measures, never asserts a time); see README_mc.md.

1. Cost per step (median of --repeats, same run, OMP_NUM_THREADS=1 recommended: the machine
   is shared) of Hertz, standard MC and advanced MC (explicit, implicit) on
   a) the 514-sphere compression box (6 walls, top wall moving down),
   b) a dense periodic box at phi = 0.75: a periodic packing of --n-tile spheres tiled
      --tiles^3 (default 2500 x 2^3 = 20,000 spheres; --n-tile 250 for a quick run).
2. (--refresh) kernel_refresh = K of explicit standard MC: CPU time per step / Hertz at
   N = 2000 and 20,000.
3. (--stability) stability map: a periodic box compressed affinely from a random packing at
   phi = 0.6 to phi = 0.9 (steps of d_phi with relaxation) per mode and dt/t_c; where a mode
   fails, the engine must stop with a SimulationError (never NaN). The protocol is
   ``mcdem.workflows.tradeoff.stability.compress_periodic``; ``mcdem tradeoff`` runs it over
   nu and dt/t_c per model, and this script keeps the six-mode table of README_mc.md.

The error of every speed/accuracy knob against a reference (MC mode, implicit tolerance,
kernel_refresh, MPR, contact points, piston speed, dt/t_c, FEM level, reference kernel) is
``mcdem tradeoff`` (mcdem.workflows.tradeoff; docs/tradeoff.rst), which replaced this
script's single-sphere and kernel_refresh error studies.
Writes benchmarks/out/mc_tradeoff.json, mc_refresh.json (--refresh) and
mc_stability.{json,png} (--stability), and prints tables.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import mcdem
import mcdem.scenes.packing

OUT = Path(__file__).parent / "out"


def cached(name, make):
    OUT.mkdir(exist_ok=True)
    f = OUT / f"{name}.npz"
    if f.exists():
        z = np.load(f)
        return z["x"], z["r"], z["U"]
    pk = make()
    np.savez(f, x=pk.positions, r=pk.radii, U=np.asarray(pk.upper))
    return pk.positions, pk.radii, np.asarray(pk.upper)


MODELS = {
    "hertz": None,
    "mc_std_explicit": mcdem.MultiContact(),
    "mc_std_implicit": mcdem.MultiContact(mode="implicit", tolerance=1e-6),
    "mc_adv_explicit": mcdem.MultiContact(mpr=0.1, action="cap"),
    "mc_adv_implicit": mcdem.MultiContact(mpr=0.1, action="cap", mode="implicit", tolerance=1e-6),
}


def cost(make_sim, repeats, steps):
    sims = {k: make_sim(mc) for k, mc in MODELS.items()}
    t = {k: [] for k in MODELS}
    for _ in range(repeats):
        for k, s in sims.items():
            try:
                t0 = time.perf_counter()
                s.run(steps)
                t[k].append((time.perf_counter() - t0) / steps)
            except mcdem.SimulationError as e:
                t[k].append(np.nan)
                print(k, "stopped:", str(e)[:100])
    med = {k: float(np.nanmedian(v)) if np.any(np.isfinite(v)) else None for k, v in t.items()}
    return {
        k: {
            "ms_per_step": None if v is None else 1e3 * v,
            "ratio_to_hertz": None if v is None else v / med["hertz"],
        }
        for k, v in med.items()
    }


def box514(mc):
    x, r, U = cached(
        "box514",
        lambda: mcdem.scenes.packing.box_packing(
            514, 0.58, (0.165190844117647, 0.165833589215686), 0.0215, 0.0012
        ),
    )
    sim = mcdem.Simulation(
        mcdem.Box((0, 0, 0), tuple(U)),
        mcdem.ContactModel(restitution=0.5, multicontact=mc),
        dt=2e-4,
        force_dt=True,
    )
    sim.add_particles(x, r, mcdem.Material(23.3e3, 0.5, 1000.0))
    for a in range(3):
        lo, hi = np.zeros(3), np.zeros(3)
        hi[a] = U[a]
        sim.add_wall(lo, np.eye(3)[a])
        sim.add_wall(hi, -np.eye(3)[a], velocity=-0.01 * np.eye(3)[a] if a == 2 else (0, 0, 0))
    return sim


def periodic(n_tile, tiles=2):
    x, r, U = cached(
        f"periodic_{n_tile}_075",
        lambda: mcdem.scenes.packing.periodic_packing(n_tile, 0.75, seed=1),
    )
    L = U[0]
    sh = np.array([[i, j, k] for i in range(tiles) for j in range(tiles) for k in range(tiles)]) * L
    X = (x[None] + sh[:, None]).reshape(-1, 3)
    Rr = np.tile(r, tiles**3)

    def make(mc):
        sim = mcdem.Simulation(
            mcdem.Box((0, 0, 0), (tiles * L,) * 3, (True,) * 3),
            mcdem.ContactModel(restitution=0.5, multicontact=mc),
            dt=0.02,
            force_dt=True,
        )
        sim.add_particles(X, Rr, mcdem.Material(1.0, 0.5, 1.0))
        sim.run(2)
        return sim

    return make, len(Rr)


STAB_MODES = {
    "hertz": None,
    "std_explicit": mcdem.MultiContact(),
    "std_implicit": mcdem.MultiContact(mode="implicit", tolerance=1e-6),
    "adv_explicit_fallback": mcdem.MultiContact(mpr=0.1),
    "adv_explicit_cap": mcdem.MultiContact(mpr=0.1, action="cap"),
    "adv_implicit_cap": mcdem.MultiContact(mpr=0.1, action="cap", mode="implicit", tolerance=1e-6),
}
MAT = mcdem.Material(1.0, 0.5, 1.0)  # E = 1, nu = 0.5, rho = 1; diameter 1


def compress(mc, dt_over_tc, n=200, phi0=0.6, phi1=0.9, dphi=0.01, relax_tc=2.0, seed=3):
    """The stability protocol of ``mcdem tradeoff`` (mcdem.workflows.tradeoff.stability.
    compress_periodic, which superseded this function's body): a periodic random packing
    compressed affinely from phi0 to phi1 in steps of dphi, each followed by relax_tc contact
    times of relaxation. Returns phi reached, the outcome ('ok', or the SimulationError kind;
    a non-finite state the engine misses raises) and the largest multi-contact correction / r."""
    from mcdem.workflows.tradeoff.stability import compress_periodic

    res = compress_periodic(
        mc,
        dt_over_tc,
        MAT.poisson_ratio,
        n=n,
        phi0=phi0,
        phi1=phi1,
        dphi=dphi,
        relax_tc=relax_tc,
        seed=seed,
    )
    return {
        "phi_reached": round(res["phi_reached"], 4),
        "outcome": "ok" if res["stop_kind"] == "none" else res["stop_kind"],
        "max_mc_ratio": res["max_mc_ratio"],
        "max_force": res["max_force"],
        "L_ratio": res["L_ratio"],
    }


def stability(dts=(0.01, 0.02, 0.05, 0.1, 0.2, 0.3), n=200):
    rows = []
    for name, mc in STAB_MODES.items():
        for r in dts:
            t0 = time.perf_counter()
            res = compress(mc, r, n=n)
            res.update(mode=name, dt_over_tc=r, time_s=time.perf_counter() - t0)
            rows.append(res)
            print(
                f"{name:22s} dt/tc={r:5.2f} phi={res['phi_reached']:.3f} {res['outcome']:12s} "
                f"max w/r={res['max_mc_ratio']:.3f} ({res['time_s']:.1f} s)",
                flush=True,
            )
    (OUT / "mc_stability.json").write_text(json.dumps(rows, indent=1))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for k, name in enumerate(STAB_MODES):
        rr = [r for r in rows if r["mode"] == name]
        x = np.array([r["dt_over_tc"] for r in rr]) * (1 + 0.04 * (k - 2.5))
        ax.plot(x, [r["phi_reached"] for r in rr], "o-", label=name)
        for xx, r in zip(x, rr):
            if r["outcome"] != "ok":
                ax.annotate(r["outcome"][:5], (xx, r["phi_reached"]), fontsize=6)
    ax.set_xscale("log")
    ax.set_xlabel("dt / t_c")
    ax.set_ylabel("phi reached (target 0.9)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(OUT / "mc_stability.png", dpi=120)
    return rows


# ---- kernel_refresh K (explicit standard MC): cost vs Hertz ---------------------------------
KS = (1, 2, 5, 10, 20)


def refresh_cost(make, repeats, steps, ks=KS):
    """CPU time per step (time.process_time; OMP_NUM_THREADS=1 expected) of Hertz and explicit
    standard MC with kernel_refresh = K, interleaved in one loop; steps is a multiple of
    max(ks) so that every repeat covers whole refresh periods."""
    names = ["hertz"] + [f"K{k}" for k in ks]
    sims = {"hertz": make(None)}
    for k in ks:
        sims[f"K{k}"] = make(mcdem.MultiContact(kernel_refresh=k))
    t = {k: [] for k in names}
    for _ in range(repeats):
        for k in names:
            t0 = time.process_time()
            sims[k].run(steps)
            t[k].append((time.process_time() - t0) / steps)
    med = {k: float(np.median(v)) for k, v in t.items()}
    return {k: {"ms_per_step": 1e3 * v, "ratio_to_hertz": v / med["hertz"]} for k, v in med.items()}


def refresh_study(a):
    res = {"cost": {}}
    for n_tile, tiles in ((250, 2), (160, 5)):
        make, n = periodic(n_tile, tiles)
        res["cost"][n] = refresh_cost(make, a.repeats, 20)
        print(
            f"N={n}: "
            + "  ".join(
                f"{k} {v['ms_per_step']:.3f} ms ({v['ratio_to_hertz']:.2f}x)"
                for k, v in res["cost"][n].items()
            ),
            flush=True,
        )
    (OUT / "mc_refresh.json").write_text(json.dumps(res, indent=1))
    return res


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument(
        "--n-tile", type=int, default=2500, help="periodic packing size, tiled --tiles^3"
    )
    ap.add_argument(
        "--tiles", type=int, default=2, help="tiles per axis (--n-tile 160 --tiles 5: 20,000)"
    )
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--stability", action="store_true", help="only the stability sweep (part 3)")
    ap.add_argument(
        "--refresh",
        action="store_true",
        help="only the kernel_refresh cost study (N = 2000 and 20,000, part 2)",
    )
    a = ap.parse_args()
    OUT.mkdir(exist_ok=True)
    if a.refresh:
        refresh_study(a)
        return
    if a.stability:
        stability()
        return
    res = {"box514": cost(box514, a.repeats, a.steps)}
    make, n = periodic(a.n_tile, a.tiles)
    res[f"periodic_{n}_phi075"] = cost(make, a.repeats, a.steps)
    print(json.dumps(res, indent=1))
    (OUT / "mc_tradeoff.json").write_text(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
