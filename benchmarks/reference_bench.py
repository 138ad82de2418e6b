"""Time per load step of the nonlocal quasi-static reference solver.

Cases (each: a short load path, the first step from the given positions, later steps by
continuation; the time per step reported is the median over the continuation steps):

* ``hydro514-hertz`` / ``hydro514-hs``: the measured 514-sphere hydrogel packing
  (shared/data/hydrogel514, ``mcdem.scenes.hydrogel514.load``), piston steps of ``--dz`` (default
  0.4 mm), plain Hertz and the half-space kernel with gamma = 1;
* ``lattice-walled-N``: polydisperse spheres (2 %) on the fcc lattice sites with 1 % overlap
  in a tight walled box (the set-up of tests/reference/test_nonlocal_scaling.py), piston
  0.25 % of the height per step: Newton converges without FIRE, so this isolates the
  sparse linear algebra;
* ``fcc-walled-N`` / ``fcc-periodic-N``: jittered polydisperse fcc packings of about N
  spheres (``jittered_fcc_packing``), plain Hertz (or ``--kernel hs``), walled box compressed
  by the piston (0.25 % of the height per step) / periodic box compressed isotropically
  (0.1 % of the lengths per step).

Reported per case: N, contacts, seconds per step (all steps and median of the continuation
steps), Newton / GMRES iterations per step, FIRE steps, LU factorisations, nnz of the Schur
complement and of its LU factor, and the load average of the machine before/after.

    .venv/bin/python benchmarks/reference_bench.py                # all cases
    .venv/bin/python benchmarks/reference_bench.py --cases fcc-walled-2000 --steps 3
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from mcdem.reference.geometry import ReferenceBox as Box
from mcdem.reference.geometry import jittered_fcc_packing
from mcdem.reference.kernels import HalfSpaceKernel
from mcdem.reference.nonlocal_solver import NonlocalSolver
from mcdem.scenes import hydrogel514

E = 23.3e3
NU = 0.5


def loadavg() -> str:
    try:
        return Path("/proc/loadavg").read_text().split(" ")[0:3].__str__()
    except OSError:
        return "n/a"


def fcc_cells(n: int):
    """fcc cells (a, a, b) with 4 a^2 b close to n."""
    a = max(1, int(round((n / 4.0) ** (1.0 / 3.0))))
    b = max(1, int(round(n / (4.0 * a * a))))
    return (a, a, b)


def case_setup(name: str, kernel_opt: str):
    kern = HalfSpaceKernel(1.0) if kernel_opt == "hs" else None
    if name.startswith("hydro514"):
        pos, rad, _ = hydrogel514.load()
        box = hydrogel514.reference_box()
        kern = HalfSpaceKernel(1.0) if name.endswith("-hs") else None
        return pos, rad, box, kern, "piston"
    kind, n = name.rsplit("-", 1)
    cells = fcc_cells(int(n))
    if kind == "lattice-walled":  # on the lattice sites (as test_nonlocal_scaling): no FIRE
        pos, rad, box = jittered_fcc_packing(
            cells, 0.01, polydispersity=0.02, jitter=0.0, overlap=0.01, seed=1
        )
        return pos, rad, box, kern, "piston"
    periodic = kind == "fcc-periodic"
    pos, rad, box = jittered_fcc_packing(
        cells, 0.01, polydispersity=0.03, jitter=0.02, overlap=0.01, seed=0, periodic=periodic
    )
    return pos, rad, box, kern, ("iso" if periodic else "piston")


def boxes_for(box: Box, mode: str, steps: int, dz: float | None):
    out = []
    for k in range(steps):
        if mode == "piston":
            h = box.upper[2] - box.lower[2]
            step = dz if dz is not None else 0.0025 * h
            out.append(box.with_top(box.upper[2] - k * step))
        else:
            s = 1.0 - 0.001 * k
            c = 0.5 * (box.lower + box.upper)
            out.append(Box(c + s * (box.lower - c), c + s * (box.upper - c), box.periodic))
    return out


def run_case(name: str, steps: int, kernel_opt: str, dz: float | None, verbose=True):
    pos, rad, box, kern, mode = case_setup(name, kernel_opt)
    if name.startswith("hydro514") and dz is None:
        dz = 4e-4
    solver = NonlocalSolver(rad, E, NU, kern)
    boxes = boxes_for(box, mode, steps, dz)
    rows = []
    la0 = loadavg()

    def cb(k, st, dt):
        rows.append(
            dict(
                step=k,
                seconds=dt,
                newton=st.iterations,
                gmres=st.gmres_iterations,
                fire=st.fire_steps,
                contacts=st.n_contacts,
                wall_contacts=st.n_wall_contacts,
                residual=st.residual,
                factorizations=solver.stats["factorizations"],
            )
        )
        if verbose:
            print(
                f"  {name} step {k}: {dt:.2f} s, Newton {st.iterations}, GMRES "
                f"{st.gmres_iterations}, FIRE {st.fire_steps}, contacts {st.n_contacts}, "
                f"factorisations so far {solver.stats['factorizations']}",
                flush=True,
            )

    t0 = time.perf_counter()
    states, lost = solver.solve_path(pos, boxes, callback=cb, on_lost="stop")
    total = time.perf_counter() - t0
    sec = [r["seconds"] for r in rows]
    cont = sec[1:] if len(sec) > 1 else sec
    return dict(
        case=name,
        n=int(rad.size),
        kernel="halfspace(1.0)" if kern is not None else "none",
        steps=len(rows),
        lost=None if lost is None else str(lost),
        total_seconds=total,
        median_step_seconds=float(np.median(cont)) if cont else None,
        first_step_seconds=sec[0] if sec else None,
        newton_per_step=[r["newton"] for r in rows],
        gmres_per_step=[r["gmres"] for r in rows],
        fire_per_step=[r["fire"] for r in rows],
        contacts=rows[-1]["contacts"] if rows else None,
        factorizations=solver.stats["factorizations"],
        nnz_S=solver.stats["nnz_S"],
        nnz_LU=solver.stats["nnz_LU"],
        loadavg_before=la0,
        loadavg_after=loadavg(),
        rows=rows,
    )


def main(argv=None):
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument(
        "--cases", default="hydro514-hertz,hydro514-hs,fcc-walled-10000,fcc-periodic-10000"
    )
    ap.add_argument(
        "--steps", type=int, default=4, help="load steps per case (first + continuation)"
    )
    ap.add_argument(
        "--kernel", default="none", choices=["none", "hs"], help="kernel of the fcc cases"
    )
    ap.add_argument("--dz", type=float, default=None, help="piston step [m] (hydro514: 0.4 mm)")
    ap.add_argument("--out", default=str(Path(__file__).parent / "out" / "reference_bench.json"))
    a = ap.parse_args(argv)
    results = []
    for name in a.cases.split(","):
        print(f"{name}: load {loadavg()}", flush=True)
        r = run_case(name.strip(), a.steps, a.kernel, a.dz)
        print(
            f"{name}: N={r['n']} median {r['median_step_seconds']:.2f} s/step (first "
            f"{r['first_step_seconds']:.2f} s), Newton {r['newton_per_step']}, GMRES "
            f"{r['gmres_per_step']}, FIRE {r['fire_per_step']}, LU {r['factorizations']}, "
            f"nnz(LU) {r['nnz_LU']}, lost {r['lost']}",
            flush=True,
        )
        results.append(r)
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(results, indent=1))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
