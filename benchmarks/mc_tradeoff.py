"""Multi-contact speed/accuracy trade-off (measures, never asserts a time).

1. Cost per step (median of --repeats, same run, OMP_NUM_THREADS=1 recommended: the machine
   is shared) of Hertz, standard MC and advanced MC (explicit, implicit) on
   a) the 514-sphere compression box (6 walls, top wall moving down),
   b) a dense periodic box at phi = 0.75: a periodic packing of --n-tile spheres tiled
      2x2x2 (default 2500 -> 20,000 spheres; --n-tile 250 for a quick run).
2. Error of explicit/implicit MC against the implicit quasi-static single-sphere answer
   (x = 0.1, nu = 0.5) as a function of dt, platen speed and fixed-point tolerance.
Writes benchmarks/out/mc_tradeoff.{json,png} and prints a table.
"""
from __future__ import annotations

import argparse, json, time
from pathlib import Path

import numpy as np
import mcdem
import mcdem.packing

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
    "mc_adv_explicit": mcdem.MultiContact(mpr=0.1, action="cap"),
    "mc_adv_implicit": mcdem.MultiContact(mpr=0.1, action="cap", mode="implicit", tolerance=1e-6),
}


def cost(make_sim, repeats, steps):
    sims = {k: make_sim(mc) for k, mc in MODELS.items()}
    t = {k: [] for k in MODELS}
    for _ in range(repeats):
        for k, s in sims.items():
            try:
                t0 = time.perf_counter(); s.run(steps); t[k].append((time.perf_counter() - t0) / steps)
            except mcdem.SimulationError as e:
                t[k].append(np.nan); print(k, "stopped:", str(e)[:100])
    med = {k: float(np.nanmedian(v)) if np.any(np.isfinite(v)) else None for k, v in t.items()}
    return {k: {"ms_per_step": None if v is None else 1e3 * v,
                "ratio_to_hertz": None if v is None else v / med["hertz"]} for k, v in med.items()}


def box514(mc):
    x, r, U = cached("box514", lambda: mcdem.packing.box_packing(
        514, 0.58, (0.165190844117647, 0.165833589215686), 0.0215, 0.0012))
    sim = mcdem.Simulation(mcdem.Box((0, 0, 0), tuple(U)), mcdem.ContactModel(restitution=0.5, multicontact=mc),
                           dt=2e-4, force_dt=True)
    sim.add_particles(x, r, mcdem.Material(23.3e3, 0.5, 1000.0))
    for a in range(3):
        lo, hi = np.zeros(3), np.zeros(3); hi[a] = U[a]
        sim.add_wall(lo, np.eye(3)[a]); sim.add_wall(hi, -np.eye(3)[a], velocity=-0.01 * np.eye(3)[a] if a == 2 else (0, 0, 0))
    return sim


def periodic(n_tile):
    x, r, U = cached(f"periodic_{n_tile}_075", lambda: mcdem.packing.periodic_packing(n_tile, 0.75, seed=1))
    L = U[0]
    sh = np.array([[i, j, k] for i in range(2) for j in range(2) for k in range(2)]) * L
    X = (x[None] + sh[:, None]).reshape(-1, 3); Rr = np.tile(r, 8)

    def make(mc):
        sim = mcdem.Simulation(mcdem.Box((0, 0, 0), (2 * L,) * 3, (True,) * 3),
                               mcdem.ContactModel(restitution=0.5, multicontact=mc), dt=0.02, force_dt=True)
        sim.add_particles(X, Rr, mcdem.Material(1.0, 0.5, 1.0)); sim.run(2)
        return sim
    return make, len(Rr)


def single_sphere_error(mode, speed, dt, tol=1e-10):
    R, target = 0.5, 0.07113
    mc = mcdem.MultiContact(mode=mode, contact_points="surface", tolerance=tol)
    sim = mcdem.Simulation(mcdem.Box((-2,) * 3, (2,) * 3), mcdem.ContactModel(restitution=0.5, multicontact=mc),
                           dt=dt, force_dt=True)
    sim.add_particles([[0, 0, 0]], [R], mcdem.Material(1.0, 0.5, 1.0))
    sim.add_wall((0, 0, -R), (0, 0, 1), velocity=(0, 0, speed)); sim.add_wall((0, 0, R), (0, 0, -1), velocity=(0, 0, -speed))
    n = int(round(0.1 * R / speed / dt))
    t0 = time.perf_counter(); sim.run(n); el = time.perf_counter() - t0
    return abs(np.linalg.norm(sim.wall_forces()[1]) / (R * R) / target - 1), el


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--n-tile", type=int, default=2500, help="periodic packing size, tiled 2x2x2")
    ap.add_argument("--repeats", type=int, default=5); ap.add_argument("--steps", type=int, default=10)
    a = ap.parse_args()
    res = {"box514": cost(box514, a.repeats, a.steps)}
    make, n = periodic(a.n_tile)
    res[f"periodic_{n}_phi075"] = cost(make, a.repeats, a.steps)
    err = []
    for mode in ("explicit", "implicit"):
        for speed in (2e-4, 1e-3, 5e-3):
            for dt in (0.02, 0.05, 0.2):
                for tol in ((1e-10,) if mode == "explicit" else (1e-4, 1e-10)):
                    e, el = single_sphere_error(mode, speed, dt, tol)
                    err.append({"mode": mode, "speed": speed, "dt": dt, "tol": tol, "rel_error": e, "time_s": el})
    res["single_sphere"] = err
    print(json.dumps({k: v for k, v in res.items() if k != "single_sphere"}, indent=1))
    print(f"{'mode':9s} {'speed':>7s} {'dt':>5s} {'tol':>6s} {'error %':>8s} {'time s':>7s}")
    for r in err:
        print(f"{r['mode']:9s} {r['speed']:7.0e} {r['dt']:5.2f} {r['tol']:6.0e} {100 * r['rel_error']:8.3f} {r['time_s']:7.3f}")
    (OUT / "mc_tradeoff.json").write_text(json.dumps(res, indent=1))
    import matplotlib; matplotlib.use("Agg"); import matplotlib.pyplot as plt
    fig, ax = plt.subplots()
    for mode, mk in (("explicit", "o"), ("implicit", "s")):
        rr = [r for r in err if r["mode"] == mode]
        ax.loglog([r["time_s"] for r in rr], [max(r["rel_error"], 1e-6) for r in rr], mk, label=mode)
    ax.set_xlabel("wall time of the compression [s]"); ax.set_ylabel("relative force error at x = 0.1")
    ax.legend(); fig.savefig(OUT / "mc_tradeoff.png", dpi=120)


if __name__ == "__main__":
    main()
