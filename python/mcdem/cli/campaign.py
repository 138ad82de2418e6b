"""``mcdem campaign shear SPEC`` and ``mcdem analyze shear DIR`` (see :mod:`mcdem.workflows.campaign`).

Examples::

    mcdem campaign shear default --dir runs/shear_default        # packaged reduced-N spec
    mcdem campaign shear my.toml --scheduler tcp://host:8786     # an existing dask cluster
    mcdem campaign shear full --jobqueue slurm                   # dask-jobqueue on Slurm
    mcdem campaign shear full --estimate                         # cost only, runs nothing
    mcdem analyze shear runs/shear_default
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from ..engine import parallel
from ..scenes.shear import ShearParams, build_simulation, load_packing
from ..workflows.campaign import analyze, estimate_cost, load_spec, run_campaign


def add_parser(subparsers) -> None:
    c = subparsers.add_parser("campaign", help="parameter campaigns on dask.distributed")
    cs = c.add_subparsers(dest="campaign_command", metavar="KIND")
    p = cs.add_parser("shear", help="the dense-shear matrix phi x rate x model x mu x nu")
    p.add_argument("spec", help="TOML spec path, or a packaged spec: default | full | tiny")
    p.add_argument("--dir", default=None, help="campaign directory (default ./campaign_<name>)")
    p.add_argument("--scheduler", default=None, help="address of an existing dask scheduler")
    p.add_argument("--jobqueue", default=None, choices=["slurm"], help="dask-jobqueue cluster")
    p.add_argument("--workers", type=int, default=None, help="workers (default spec, 2)")
    p.add_argument("--estimate", action="store_true",
                   help="print the estimated cost (a short measured run) and exit")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=_campaign)
    c.set_defaults(func=lambda a: (c.print_help(), 2)[1])

    a = subparsers.add_parser("analyze", help="analysis of campaign results")
    asub = a.add_subparsers(dest="analyze_command", metavar="KIND")
    q = asub.add_parser("shear", help="figures + quasi-static fit of a shear campaign")
    q.add_argument("dir", help="campaign directory")
    q.add_argument("--out", default=None, help="figure directory (default DIR/analysis)")
    q.set_defaults(func=_analyze)
    a.set_defaults(func=lambda a_: (a.print_help(), 2)[1])


def _measure_rate() -> float:
    """Single-thread atom-steps/s of a short sheared run (N = 2000, phi = 0.65)."""
    p = ShearParams(phi=0.65, shear_rate_star=1e-3, n=2000)
    with parallel.num_threads(1):
        x, r, L = load_packing(p, Path.home() / ".cache" / "mcdem")
        sim = build_simulation(p, x, r, L)
        sim.run(100)
        t = time.perf_counter()
        sim.run(500)
        return 2000 * 500 / (time.perf_counter() - t)


def _campaign(args) -> int:
    spec = load_spec(args.spec)
    if args.estimate:
        rate = _measure_rate()
        est = estimate_cost(spec, rate, args.workers or spec.cluster.get("n_workers", 2))
        est["measured_atom_steps_per_s_1thread"] = rate
        print(json.dumps(est, indent=1))
        return 0
    d = Path(args.dir or f"campaign_{spec.name}")
    rep = run_campaign(spec, d, scheduler=args.scheduler, jobqueue=args.jobqueue,
                       n_workers=args.workers, progress=not args.no_progress,
                       echo=lambda s: print(s, file=sys.stderr))
    print(f"{spec.name}: {rep['n_runs']} runs, {len(rep['computed'])} computed, "
          f"{len(rep['skipped'])} already done, {len(rep['retried'])} retried, "
          f"{len(rep['failed'])} failed; table {rep['table']} "
          f"({rep['wall_time_s']:.1f} s)")
    return 1 if rep["failed"] else 0


def _analyze(args) -> int:
    res = analyze(args.dir, args.out)
    for g in res["groups"]:
        f = g["fit"]
        head = f"{g['model']:6s} mu={g['friction']:g} nu={g['poisson']:g}:"
        if f.get("ok"):
            print(f"{head} p_QS/k = alpha |phi - phi_C|^beta: alpha = {f['alpha_qs']:.4g} "
                  f"+- {f['alpha_qs_err']:.2g}, phi_C = {f['phi_c']:.4f} +- {f['phi_c_err']:.2g}, "
                  f"beta = {f['beta']:.3f} +- {f['beta_err']:.2g} ({f['n']} plateau points)")
        else:
            print(f"{head} no fit ({f.get('reason')})")
    print(f"figures and fit.json in {args.out or Path(args.dir) / 'analysis'}"
          + ("  [reduced N]" if res["reduced_n"] else ""))
    return 0
