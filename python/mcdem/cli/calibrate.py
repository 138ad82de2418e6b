"""``mcdem calibrate``: gamma(nu), E(nu) and MPR of the advanced multi-contact model fitted
to the nonlocal quasi-static reference (the workflow: :mod:`mcdem.workflows.calibration`)."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

from ..engine.calibration import DATA_PATH, PATCH_DATA_PATH
from ..errors import InputError
from ..workflows import calibration
from ..workflows.calibration import (
    CalibrationSpec,
    format_closure,
    format_table,
    run_calibration,
    run_closure_calibration,
    summary,
)
from ._help import HelpFormatter

__all__ = ["add_parser"]


def add_parser(sub) -> None:
    p = sub.add_parser(
        "calibrate",
        help="fit gamma(nu), E(nu) of MC-DEM to the nonlocal reference",
        description=calibration.__doc__,
        formatter_class=HelpFormatter,
    )
    p.add_argument(
        "--poisson", default=None, help="comma-separated nu values (default 0.3,...,0.5)"
    )
    g = p.add_mutually_exclusive_group()
    g.add_argument(
        "--quick",
        action="store_true",
        help="reduced calibration: nu 0.3, 0.5; 5 load steps to phi 0.68; 2x faster "
        "piston; hydrogel514 + one generated packing, 2 replicas each",
    )
    g.add_argument(
        "--paper",
        action="store_true",
        help="the paper's set-up: hydrogel514 only, 8 replicas (no out-of-sample error)",
    )
    p.add_argument(
        "--closure",
        choices=("advanced", "sphere_patch"),
        default="advanced",
        help="advanced (default): the half-space advanced model, gamma, E and MPR fitted to "
        "the compression ensemble; sphere_patch: the patch closure, gamma and E fitted to the "
        "lattice FEM, checked out of sample on the ensemble at --poisson",
    )
    p.add_argument(
        "--kernel",
        choices=("sphere", "halfspace"),
        default="sphere",
        help="reference kernel: sphere (finite sphere, default) or halfspace (Boussinesq)",
    )
    p.add_argument(
        "--packings",
        default=None,
        help="comma-separated packing ensemble (default hydrogel514 and box:1..box:5): "
        "hydrogel514, box:SEED[:STD_MM] (generated, hydrogel514 statistics), "
        "fcc:NX,NY,NZ[:SEED]",
    )
    p.add_argument(
        "--packing-path", default=None, help="LAMMPS data file of the hydrogel514 packing"
    )
    p.add_argument(
        "--end-phi",
        "--phi-end",
        dest="phi_end",
        metavar="PHI",
        type=float,
        default=None,
        help="last phi of the grid (--phi-end: the older spelling)",
    )
    p.add_argument("--n-phi", type=int, default=None, help="reference load steps (phi grid points)")
    p.add_argument("--speed", type=float, default=None, help="DEM piston speed [m/s]")
    p.add_argument(
        "--steps-per-period",
        type=float,
        default=None,
        help="DEM dt: steps per period of a contact at 15%% overlap (default 50)",
    )
    p.add_argument("--mode", choices=("explicit", "implicit"), default="explicit")
    p.add_argument(
        "--replicas",
        type=int,
        default=None,
        help="DEM runs per evaluation and packing, averaged (default 4, --quick 2, "
        "--paper 8; 1 = single run)",
    )
    p.add_argument(
        "--hold-steps",
        type=int,
        default=None,
        help="quasi-static DEM: sample at the reference heights after a hold of N steps",
    )
    p.add_argument(
        "--bootstrap",
        type=int,
        default=None,
        help="bootstrap resamples (packings, replicas) for the uncertainties (default 200)",
    )
    p.add_argument("--optimizer", choices=("surface", "scipy"), default=None)
    p.add_argument("--gamma-grid", default=None, help="comma-separated gamma values (surface)")
    p.add_argument("--mpr-grid", default=None, help="comma-separated MPR values (surface)")
    p.add_argument(
        "--scheduler",
        default=None,
        help="dask scheduler address; 'inline' runs in this process (default: LocalCluster)",
    )
    p.add_argument("--workers", type=int, default=2, help="LocalCluster workers (1 thread each)")
    p.add_argument("--out", type=Path, default=Path("out/calibrate"), help="output + cache folder")
    p.add_argument(
        "--store",
        action="store_true",
        help=f"also write the fit to the package ({DATA_PATH.name}, or {PATCH_DATA_PATH.name} "
        "with --closure sphere_patch; read by mcdem.calibrated)",
    )
    p.add_argument(
        "--recompute-stale",
        action="store_true",
        help="recompute cached evaluations made by another engine/solver version",
    )
    p.add_argument("--json", action="store_true", help="print a JSON summary instead of the table")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--no-plots", action="store_true")
    p.set_defaults(
        func=run,
        resume_hint="Every finished evaluation is cached in --out: rerun the "
        "same command to continue ({cmd}).",
    )


def _floats(s):
    return tuple(float(v) for v in s.split(",") if v.strip())


def spec_from_args(args) -> CalibrationSpec:
    kw = {"kernel": args.kernel, "mode": args.mode}
    for name in ("poisson", "gamma_grid", "mpr_grid"):
        if getattr(args, name):
            kw[name] = _floats(getattr(args, name))
    if args.packings:
        kw["packings"] = tuple(v.strip() for v in _split_packings(args.packings))
    for name in (
        "packing_path",
        "phi_end",
        "n_phi",
        "speed",
        "steps_per_period",
        "optimizer",
        "replicas",
        "hold_steps",
        "bootstrap",
    ):
        if getattr(args, name) is not None:
            kw[name] = getattr(args, name)
    if args.quick:
        return CalibrationSpec.quick(**kw)
    return CalibrationSpec.paper(**kw) if args.paper else CalibrationSpec(**kw)


def _split_packings(s: str) -> list[str]:
    """Names separated by commas, where ``fcc:NX,NY,NZ`` keeps its own commas."""
    out: list[str] = []
    for part in s.split(","):
        if out and out[-1].startswith("fcc:") and out[-1].count(",") < 2:
            out[-1] += "," + part
        else:
            out.append(part)
    return [p for p in out if p.strip()]


def _run_closure(args) -> int:
    if args.quick or args.paper or args.optimizer or args.gamma_grid or args.mpr_grid:
        raise InputError(
            "--closure sphere_patch fits on the lattice FEM: --quick, --paper, --optimizer, "
            "--gamma-grid and --mpr-grid do not apply"
        )
    spec = spec_from_args(args)
    result = run_closure_calibration(
        spec,
        args.out,
        scheduler=args.scheduler,
        n_workers=args.workers,
        progress=not (args.no_progress or args.json),
        recompute_stale=args.recompute_stale,
    )
    src = Path(args.out) / "calibration_patch.json"
    if args.store:
        PATCH_DATA_PATH.write_text(src.read_text())
    if args.json:
        print(json.dumps(result["packings"]["per_nu"], indent=1, default=str))
    else:
        print(format_closure(result))
        print(f"\nwrote {src}" + (f"; stored {PATCH_DATA_PATH}" if args.store else ""))
    return 0


def run(args) -> int:
    if args.closure == "sphere_patch":
        return _run_closure(args)
    spec = spec_from_args(args)
    with warnings.catch_warnings():
        if args.json:
            warnings.simplefilter("ignore")
        result = run_calibration(
            spec,
            args.out,
            scheduler=args.scheduler,
            n_workers=args.workers,
            progress=not (args.no_progress or args.json),
            plots=not args.no_plots,
            recompute_stale=args.recompute_stale,
        )
    if args.store:
        DATA_PATH.parent.mkdir(parents=True, exist_ok=True)
        DATA_PATH.write_text((Path(args.out) / "calibration.json").read_text())
    if args.json:
        print(json.dumps(summary(result), indent=1))
    else:
        print(format_table(result))
        print(
            f"\nkernel {result['kernel']}, mode {result['mode']}; "
            f"{result['provenance']['evaluations_computed']} evaluations computed, "
            f"{result['provenance']['evaluations_cached']} from the cache; "
            f"wall {result['provenance']['wall_time_s']:.0f} s\nwrote {args.out}/calibration.json, "
            f"nrmse.png, stress_phi.png, gamma_E_fit.png"
            + (f"; stored {DATA_PATH}" if args.store else "")
        )
    return 0
