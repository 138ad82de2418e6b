"""Multi-contact speed/accuracy trade-off (measures, never asserts a time).

1. Cost per step (median of --repeats, same run, OMP_NUM_THREADS=1 recommended: the machine
   is shared) of Hertz, standard MC and advanced MC (explicit, implicit) on
   a) the 514-sphere compression box (6 walls, top wall moving down),
   b) a dense periodic box at phi = 0.75: a periodic packing of --n-tile spheres tiled
      2x2x2 (default 2500 -> 20,000 spheres; --n-tile 250 for a quick run).
2. Error of explicit/implicit MC against the implicit quasi-static single-sphere answer
   (x = 0.1, nu = 0.5) as a function of dt, platen speed and fixed-point tolerance.
3. (--refresh) kernel_refresh = K of explicit standard MC: CPU time per step / Hertz at
   N = 2000 and 20,000 and the error vs K = 1 (514-sphere compression, single sphere).
4. (--stability) stability map: a periodic box compressed affinely from a random packing at
   phi = 0.6 to phi = 0.9 (steps of d_phi with relaxation) per mode and dt/t_c; where a mode
   fails, the engine must stop with a SimulationError (never NaN). Superseded by
   ``mcdem tradeoff`` (the same protocol over nu and dt/t_c per model, cached on dask, with
   its figure); this script keeps the six-mode table of README_mc.md.

The speed/accuracy trade of every knob against a reference (MC mode, kernel_refresh, MPR,
contact points, piston speed, dt/t_c, FEM level, reference kernel) is ``mcdem tradeoff``
(mcdem.workflows.tradeoff), which supersedes the ad-hoc error studies 2 and 3 below.
Writes benchmarks/out/mc_tradeoff.{json,png} (and mc_stability.{json,png}) and prints tables.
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


def contact_time(delta_over_r=0.01, r=0.5, mat=MAT):
    """t_c used for dt/t_c: mcdem.engine.timestep.contact_time (half period pi sqrt(m*/S_n) of
    an equal-sphere Hertz contact at delta/r = 0.01; ~7.4 for E = 1, rho = 1, d = 1, nu = 0.5)."""
    from mcdem.engine.timestep import contact_time as tc

    return tc(r, mat, delta_over_r)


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


def single_sphere_error(mode, speed, dt, tol=1e-10):
    R, target = 0.5, 0.07113
    mc = mcdem.MultiContact(mode=mode, contact_points="surface", tolerance=tol)
    sim = mcdem.Simulation(
        mcdem.Box((-2,) * 3, (2,) * 3),
        mcdem.ContactModel(restitution=0.5, multicontact=mc),
        dt=dt,
        force_dt=True,
    )
    sim.add_particles([[0, 0, 0]], [R], mcdem.Material(1.0, 0.5, 1.0))
    sim.add_wall((0, 0, -R), (0, 0, 1), velocity=(0, 0, speed))
    sim.add_wall((0, 0, R), (0, 0, -1), velocity=(0, 0, -speed))
    n = int(round(0.1 * R / speed / dt))
    t0 = time.perf_counter()
    sim.run(n)
    el = time.perf_counter() - t0
    return abs(np.linalg.norm(sim.wall_forces()[1]) / (R * R) / target - 1), el


# ---- kernel_refresh K (explicit standard MC): cost and error vs K = 1 --------------------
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


def compress514(K, end_phi=0.7, speed=0.002, samples=20, shadow=True, perturb=0.0):
    """The 514-sphere compression (mcdem compress defaults: hydrogel E = 23.3 kPa, nu = 0.5,
    e = 0.5, frictionless rigid box, piston at 2 mm/s, dt = hertz_dt) from phi = 0.58 to
    end_phi with explicit standard MC and kernel_refresh = K. Returns the curve and, with
    shadow, the instantaneous per-contact correction error of the cached kernels: one more step
    at the most stale phase (step % K == K - 1) from a checkpoint, once with K and once with
    the exact kernels (K = 1), same sources and positions."""
    import tempfile

    from mcdem.engine.timestep import hertz_dt
    from mcdem.scenes.compression import compression_scene, uniaxial_compression
    from mcdem.scenes.hydrogel514 import BOX_XY

    x, r, U = cached(
        "box514", lambda: mcdem.scenes.packing.box_packing(514, 0.58, BOX_XY, 0.0215, 0.0012)
    )
    mat = mcdem.Material(23.3e3, 0.5, 1000.0)
    model = mcdem.ContactModel(restitution=0.5, multicontact=mcdem.MultiContact(kernel_refresh=K))
    x = np.array(x)
    x[0, 0] += perturb  # perturb > 0: chaos floor of the comparison
    scene = compression_scene(
        x, r, BOX_XY, float(U[2]), mat, model, hertz_dt(float(np.min(r)), 1000.0, mat)
    )
    res = uniaxial_compression(scene, end_phi=end_phi, speed=speed, samples=samples)
    out = {
        "phi": res.phi.tolist(),
        "stress": res.stress.tolist(),
        "pressure": res.pressure.tolist(),
    }
    if shadow:
        sim = scene.sim
        while sim.step % K != (K - 2) % K:
            sim.run(1)
        with tempfile.TemporaryDirectory() as d:
            sim.save(f"{d}/c.h5")
            a = mcdem.Simulation.load(f"{d}/c.h5")
            b = mcdem.Simulation.load(f"{d}/c.h5")
        st = b._core.restart_state()
        b.set_model(mcdem.ContactModel(restitution=0.5, multicontact=mcdem.MultiContact()))
        b._core.set_restart_state(st)  # keeps the sources (last forces) and forces_valid
        a.run(1)
        b.run(1)
        ca, cb = a.contacts()["correction"], b.contacts()["correction"]
        scale = np.abs(cb).max()
        out["corr_err_max"] = float(np.abs(ca - cb).max() / scale)
        out["corr_err_rms"] = float(np.sqrt(np.mean((ca - cb) ** 2)) / np.sqrt(np.mean(cb**2)))
        out["shadow_step"] = int(a.step)
    return out


def single_sphere_refresh(K, contact_points="surface", x_end=0.1, speed=2e-4, dt=0.05):
    """Single sphere between two platens (nu = 0.5, gamma = 1) compressed to x = x_end at the
    platen speed of the quasi-static study; returns the platen force / (E R^2)."""
    R = 0.5
    mc = mcdem.MultiContact(contact_points=contact_points, kernel_refresh=K)
    sim = mcdem.Simulation(
        mcdem.Box((-2,) * 3, (2,) * 3),
        mcdem.ContactModel(restitution=0.5, multicontact=mc),
        dt=dt,
        force_dt=True,
    )
    sim.add_particles([[0, 0, 0]], [R], mcdem.Material(1.0, 0.5, 1.0))
    sim.add_wall((0, 0, -R), (0, 0, 1), velocity=(0, 0, speed))
    sim.add_wall((0, 0, R), (0, 0, -1), velocity=(0, 0, -speed))
    sim.run(int(round(x_end * R / speed / dt)))
    return float(np.linalg.norm(sim.wall_forces()[1]) / (R * R))


def refresh_study(a):
    res = {"cost": {}, "compress514": {}, "single_sphere": {}}
    for n_tile, tiles in ((250, 2), (160, 5)):
        make, n = periodic(n_tile, tiles)
        steps = 20 if n <= 5000 else 20
        res["cost"][n] = refresh_cost(make, a.repeats, steps)
        print(
            f"N={n}: "
            + "  ".join(
                f"{k} {v['ms_per_step']:.3f} ms ({v['ratio_to_hertz']:.2f}x)"
                for k, v in res["cost"][n].items()
            ),
            flush=True,
        )
    for K in KS:
        t0 = time.process_time()
        c = compress514(K)
        c["cpu_s"] = time.process_time() - t0
        res["compress514"][K] = c
    # floor: K = 1 with particle 0 moved by 1e-12 m (trajectory divergence of the dynamic packing)
    res["compress514"]["floor"] = compress514(1, shadow=False, perturb=1e-12)
    ref = res["compress514"][1]
    s1, p1 = np.array(ref["stress"]), np.array(ref["pressure"])
    for K in KS + ("floor",):
        c = res["compress514"][K]
        c.setdefault("corr_err_max", 0.0)
        c.setdefault("corr_err_rms", 0.0)
        c.setdefault("cpu_s", 0.0)
        s, p = np.array(c["stress"]), np.array(c["pressure"])
        c["stress_err_end"] = float(abs(s[-1] / s1[-1] - 1))
        c["pressure_err_end"] = float(abs(p[-1] / p1[-1] - 1))
        c["stress_err_curve"] = float(np.max(np.abs(s - s1)) / abs(s1[-1]))
        c["pressure_err_curve"] = float(np.max(np.abs(p - p1)) / abs(p1[-1]))
        print(
            f"514 K={K}: sigma_end {s[-1]:.5g} Pa (err {c['stress_err_end']:.2e}, "
            f"curve {c['stress_err_curve']:.2e}) "
            f"p_end {p[-1]:.5g} (err {c['pressure_err_end']:.2e}, "
            f"curve {c['pressure_err_curve']:.2e}) "
            f"corr max {c['corr_err_max']:.2e} rms {c['corr_err_rms']:.2e}  cpu {c['cpu_s']:.1f} s",
            flush=True,
        )
    for cp in ("surface", "lens"):
        f1 = single_sphere_refresh(1, cp)
        for K in KS:
            f = single_sphere_refresh(K, cp)
            res["single_sphere"][f"{cp}_K{K}"] = {"force": f, "rel_err_vs_K1": abs(f / f1 - 1)}
            print(
                f"single sphere {cp} K={K:2d}: F/(E R^2) = {f:.6f} (vs K=1: {abs(f / f1 - 1):.2e})",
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
    ap.add_argument("--no-single", action="store_true", help="skip the single-sphere error study")
    ap.add_argument(
        "--refresh",
        action="store_true",
        help="only the kernel_refresh study (cost at N = 2000 and 20,000, error vs K = 1)",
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
    err = []
    for mode in () if a.no_single else ("explicit", "implicit"):
        for speed in (2e-4, 1e-3, 5e-3):
            for dt in (0.02, 0.05, 0.2):
                for tol in (1e-10,) if mode == "explicit" else (1e-4, 1e-10):
                    e, el = single_sphere_error(mode, speed, dt, tol)
                    err.append(
                        {
                            "mode": mode,
                            "speed": speed,
                            "dt": dt,
                            "tol": tol,
                            "rel_error": e,
                            "time_s": el,
                        }
                    )
    res["single_sphere"] = err
    print(json.dumps({k: v for k, v in res.items() if k != "single_sphere"}, indent=1))
    print(f"{'mode':9s} {'speed':>7s} {'dt':>5s} {'tol':>6s} {'error %':>8s} {'time s':>7s}")
    for r in err:
        print(
            f"{r['mode']:9s} {r['speed']:7.0e} {r['dt']:5.2f} {r['tol']:6.0e} "
            f"{100 * r['rel_error']:8.3f} {r['time_s']:7.3f}"
        )
    (OUT / "mc_tradeoff.json").write_text(json.dumps(res, indent=1))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    for mode, mk in (("explicit", "o"), ("implicit", "s")):
        rr = [r for r in err if r["mode"] == mode]
        ax.loglog(
            [r["time_s"] for r in rr], [max(r["rel_error"], 1e-6) for r in rr], mk, label=mode
        )
    ax.set_xlabel("wall time of the compression [s]")
    ax.set_ylabel("relative force error at x = 0.1")
    ax.legend()
    fig.savefig(OUT / "mc_tradeoff.png", dpi=120)


if __name__ == "__main__":
    main()
