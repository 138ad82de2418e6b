"""``mcdem shear``: one dense simple-shear run (Lees–Edwards), resumable.

Example::

    mcdem shear --phi 0.75 --shear-rate-star 1e-3 --model hertz --friction 0.3 \\
        --poisson 0.3 --n 20000 --strain 2 --out runs/phi075 --json

Writes ``DIR/checkpoint.h5`` (every ``--checkpoint-strain``), ``DIR/series.h5`` (the time
series), ``DIR/summary.json``; rerunning with the same ``--out`` resumes from the
checkpoint. See :mod:`mcdem.scenes.shear` for the protocol, units and sign conventions.
"""

from __future__ import annotations

import json
import sys

from ..engine import parallel
from ..scenes.shear import MODELS, ShearParams, run_shear

_KEYS = ("p_star", "p_k_star", "tau_star", "mu_eff", "Z", "Z_nr", "T_star")


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("shear", help="dense simple shear with Lees–Edwards boundaries",
                              description=__doc__.splitlines()[0])
    p.add_argument("--phi", type=float, required=True, help="solid fraction")
    p.add_argument("--shear-rate-star", type=float, required=True,
                   help="gamma_dot* = gamma_dot sqrt(rho d^3 / k)")
    p.add_argument("--model", choices=MODELS, default="hertz")
    p.add_argument("--friction", type=float, default=0.3)
    p.add_argument("--poisson", type=float, default=0.3)
    p.add_argument("--restitution", type=float, default=0.7)
    p.add_argument("--n", type=int, default=2000, help="number of spheres")
    p.add_argument("--std-diameter", type=float, default=0.0, help="polydispersity (std d / d)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--pre-strain", type=float, default=1.0)
    p.add_argument("--window-strain", type=float, default=0.5,
                   help="window of the steady-state test")
    p.add_argument("--max-transient-strain", type=float, default=3.0)
    p.add_argument("--strain", type=float, default=2.0, help="sampled strain (after steady)")
    p.add_argument("--samples-per-strain", type=int, default=100)
    p.add_argument("--checkpoint-strain", type=float, default=0.25,
                   help="strain between checkpoints")
    p.add_argument("--threads", type=int, default=None, help="OpenMP threads (default: all)")
    p.add_argument("--out", required=True, help="run directory (resumes if it holds a run)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=_main)


def _main(args) -> int:
    params = ShearParams(phi=args.phi, shear_rate_star=args.shear_rate_star, model=args.model,
                         friction=args.friction, poisson=args.poisson,
                         restitution=args.restitution, n=args.n,
                         std_diameter=args.std_diameter, seed=args.seed,
                         pre_strain=args.pre_strain, window_strain=args.window_strain,
                         max_transient_strain=args.max_transient_strain,
                         sample_strain=args.strain, samples_per_strain=args.samples_per_strain)
    if args.threads:
        parallel.set_num_threads(args.threads)
    s = run_shear(params, args.out, progress=not args.no_progress,
                  checkpoint_strain=args.checkpoint_strain)
    if args.json:
        print(json.dumps(s, indent=1))
    else:
        for k in _KEYS:
            if k in s:
                print(f"{k:10s} = {s[k]:.6g} +- {s[k + '_err']:.2g}")
        print(f"steady     = {s['steady']}   (run dir {args.out})", file=sys.stdout)
    return 0
