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
from pathlib import Path

from ..engine import parallel
from ..errors import InputError
from ..io.trajectory import FORMATS, TrajectoryWriter
from ..scenes.shear import MODELS, ShearParams, run_shear, shear_timestep
from ..scenes.shear.series import plot_series
from ._help import HelpFormatter

_KEYS = ("p_star", "p_k_star", "tau_star", "mu_eff", "Z", "Z_nr", "T_star")


#: above this reduced rate the flow is a dilute gas (I >> 1) and the time-step rule's
#: collision overlap dominates; beyond it a run needs --force
MAX_RATE_STAR = 1.0


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "shear",
        help="dense simple shear with Lees–Edwards boundaries",
        description=__doc__,
        formatter_class=HelpFormatter,
    )
    p.add_argument("--phi", type=float, required=True, help="solid fraction phi [-], 0.05-0.95")
    p.add_argument(
        "--shear-rate-star",
        type=float,
        required=True,
        help="reduced shear rate gamma_dot* = gamma_dot sqrt(rho d^3 / k) [-]",
    )
    p.add_argument(
        "--model",
        choices=MODELS,
        default="hertz",
        help="contact model: hertz (pairwise), mc (standard multi-contact, gamma 1), amc "
        "(advanced, gamma 1, MPR 0.1), amc_cal (advanced with the stored "
        "calibration at --poisson), hooke (linear spring), mc_patch (patch closure, gamma 1), "
        "mc_patch_cal (patch closure with its stored calibration: mcdem.calibrated)",
    )
    p.add_argument("--friction", type=float, default=0.3, help="Coulomb friction mu [-]")
    p.add_argument("--poisson", type=float, default=0.3, help="Poisson ratio nu [-]")
    p.add_argument(
        "--restitution", type=float, default=0.7, help="coefficient of restitution e [-]"
    )
    p.add_argument("--n", type=int, default=2000, help="number of spheres")
    p.add_argument(
        "--std-diameter",
        type=float,
        default=0.0,
        help="polydispersity: s.d. of the diameter / mean diameter [-]",
    )
    p.add_argument("--seed", type=int, default=0, help="packing seed")
    p.add_argument(
        "--preparation",
        choices=("grow", "compress"),
        default="grow",
        help="packing protocol: frictionless radius growth, or affine compression "
        "with the run's friction",
    )
    p.add_argument(
        "--conservative",
        action="store_true",
        help="patch models: the closure derived from an energy (three-body forces; docs/dense.rst)",
    )
    p.add_argument(
        "--mc-mode",
        choices=("explicit", "implicit"),
        default="explicit",
        help="multi-contact mode: lagged sources, or the fixed point every step",
    )
    p.add_argument(
        "--mc-onset",
        choices=("geometric", "deformed"),
        default="geometric",
        help="where a multi-contact contact starts: undeformed spheres meet (force jumps), "
        "or deformed surfaces meet (zero force)",
    )
    p.add_argument(
        "--pre-strain",
        type=float,
        default=1.0,
        help="strain sheared before the steady-state test [-]",
    )
    p.add_argument(
        "--window-strain",
        type=float,
        default=0.5,
        help="strain of each window of the steady-state test [-]",
    )
    p.add_argument(
        "--max-transient-strain",
        type=float,
        default=3.0,
        help="strain after which sampling starts even if not steady [-]",
    )
    p.add_argument("--strain", type=float, default=2.0, help="strain sampled once steady [-]")
    p.add_argument(
        "--max-sample-strain",
        type=float,
        default=0.0,
        help="with a value > --strain, a sample whose halves disagree moves on until they "
        "agree or this much was sampled (0: no extension) [-]",
    )
    p.add_argument("--samples-per-strain", type=int, default=100, help="samples per unit strain")
    p.add_argument(
        "--checkpoint-strain", type=float, default=0.25, help="strain between checkpoints [-]"
    )
    p.add_argument(
        "--threads", type=int, default=None, help="OpenMP threads (default: all the machine has)"
    )
    p.add_argument(
        "--force",
        action="store_true",
        help=f"run a shear rate above {MAX_RATE_STAR:g} (a dilute granular gas)",
    )
    p.add_argument(
        "--out",
        required=True,
        help="run directory: checkpoint.h5, series.h5, summary.json, series.png "
        "(an existing run there is resumed)",
    )
    p.add_argument(
        "--fresh",
        action="store_true",
        help="start afresh: the run files in --out are removed first (default: resume)",
    )
    p.add_argument(
        "--dump",
        default=None,
        help="trajectory file in the run directory: NAME.lammpstrj | NAME.dump (OVITO) "
        "| NAME.pvd (ParaView)",
    )
    p.add_argument(
        "--dump-every",
        type=int,
        default=None,
        help="steps between trajectory frames (default: every 0.05 of strain)",
    )
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(
        func=_main,
        resume_hint="The run directory holds its checkpoint: rerun the same "
        "command to resume ({cmd}).",
    )


#: the files of a run directory that ``--fresh`` removes (those run_shear resumes from)
RUN_FILES = ("checkpoint.h5", "series.h5", "progress.json", "params.json", "summary.json")


def _main(args) -> int:
    if not (args.shear_rate_star > 0):
        raise InputError(f"--shear-rate-star must be > 0, got {args.shear_rate_star}")
    if args.shear_rate_star > MAX_RATE_STAR and not args.force:
        raise InputError(
            f"--shear-rate-star {args.shear_rate_star:g} is above {MAX_RATE_STAR:g}: the "
            "bed is then a dilute gas far outside the dense regime; pass --force to run it"
        )
    if args.dump_every is not None and args.dump_every < 1:
        raise InputError(f"--dump-every must be >= 1, got {args.dump_every}")
    if args.dump is not None and Path(args.dump).suffix.lower() not in FORMATS:
        raise InputError(
            f"--dump {args.dump}: unknown trajectory format (use {', '.join(FORMATS)})"
        )
    if args.threads is not None and args.threads < 1:
        raise InputError(f"--threads must be >= 1, got {args.threads}")
    kw = dict(
        phi=args.phi,
        shear_rate_star=args.shear_rate_star,
        model=args.model,
        friction=args.friction,
        poisson=args.poisson,
        restitution=args.restitution,
        n=args.n,
        std_diameter=args.std_diameter,
        seed=args.seed,
        pre_strain=args.pre_strain,
        window_strain=args.window_strain,
        max_transient_strain=args.max_transient_strain,
        sample_strain=args.strain,
        max_sample_strain=args.max_sample_strain,
        samples_per_strain=args.samples_per_strain,
        preparation=args.preparation,
        conservative=args.conservative,
        mc_mode=args.mc_mode,
        mc_onset=args.mc_onset,
    )
    params = ShearParams.resolve(**kw)
    if args.threads:
        parallel.set_num_threads(args.threads)
    if args.fresh:
        for f in RUN_FILES:
            (Path(args.out) / f).unlink(missing_ok=True)
        if args.dump:
            (Path(args.out) / Path(args.dump).name).unlink(missing_ok=True)
    writer = None
    if args.dump:
        Path(args.out).mkdir(parents=True, exist_ok=True)
        every = args.dump_every or max(
            1, round(0.05 / (params.shear_rate_star * shear_timestep(params)))
        )
        writer = TrajectoryWriter(Path(args.out) / Path(args.dump).name, every=every)
    s = run_shear(
        params,
        args.out,
        progress=not (args.no_progress or args.json),
        checkpoint_strain=args.checkpoint_strain,
        trajectory=writer,
    )
    plot = plot_series(Path(args.out), params)
    if args.json:
        print(json.dumps({**s, "plot": str(plot)}, indent=1))
    else:
        for k in _KEYS:
            if s.get(k) is not None:
                print(f"{k:10s} = {s[k]:.6g} +- {s.get(k + '_err') or float('nan'):.2g}")
        print(f"steady     = {s['steady']}   (run dir {args.out}, time series {plot})")
        if s.get("failure"):
            f = s["failure"]
            print(
                f"STOPPED at strain {f['strain']:.3g} ({f['kind']}): {f['message']}",
                file=sys.stderr,
            )
        elif not s["steady"]:
            where = (
                f"the sample's halves still disagreed after --max-sample-strain "
                f"{params.max_sample_strain:g}"
                if s.get("sample_drift")
                else f"no steady state within --max-transient-strain "
                f"{params.max_transient_strain:g}"
            )
            print(
                f"warning: {where}: the averages are over a drifting signal "
                "(raise it, or the pre-strain)",
                file=sys.stderr,
            )
    return 0
