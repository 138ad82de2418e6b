"""``mcdem compress``: uniaxial compression of a soft packing (the paper's calibration scene).

Default scene: 514 polydisperse spheres (diameters ~ N(21.5 mm, 1.2 mm)), hydrogel
E = 23.3 kPa, nu = 0.5, rho = 1000 kg/m^3, in a rigid frictionless box of 0.165 m x 0.166 m,
generated at phi = 0.58 without gravity; the piston moves down quasi-statically to
phi = 0.75. ``--packing FILE`` reads a LAMMPS data file instead, ``--packing hydrogel514`` the
measured packing (downloaded into the data cache on first use; ``--published-setup`` then
applies the hydrogel experiment's published parameters: gravity with the file's
buoyancy-reduced density, walls E = 50 MPa, e = 0.95, mu = 0.03, dt = 1e-5 s, piston from
0.1676430125 m to 0.1375165625 m at 0.1004 m/s).
"""

from __future__ import annotations

import hashlib
import json
import math
import sys
from pathlib import Path

import numpy as np

from ..engine import ContactModel, Material, Simulation
from ..engine.presets import (
    ALIASES,
    DEFAULT_ACTION,
    DEFAULT_GAMMA,
    DEFAULT_MPR,
    PRESETS,
    preset_model,
    preset_name,
)
from ..engine.timestep import hertz_dt
from ..errors import InputError
from ..io import datasets
from ..io.files import to_jsonable
from ..io.lammps import read_lammps_data
from ..io.trajectory import FORMATS, TrajectoryWriter
from ..scenes.compression import (
    CompressionSetup,
    check_piston_speed,
    compression_scene,
    plot_compression,
    uniaxial_compression,
)
from ..scenes.hydrogel514 import (
    BOX_XY,
    DENSITY,
    MEAN_DIAMETER,
    POISSON_RATIO,
    PUBLISHED,
    STD_DIAMETER,
    YOUNGS_MODULUS,
    published_setup,
)
from ..scenes.packing import box_packing, cached_arrays
from ._help import HelpFormatter


def add_parser(sub) -> None:
    p = sub.add_parser(
        "compress",
        help="uniaxial compression of a soft packing",
        description=__doc__,
        formatter_class=HelpFormatter,
    )
    p.add_argument(
        "--model",
        default="hertz",
        help="comma-separated list of hertz, mc (standard multi-contact), amc "
        "(advanced), amc_cal (advanced, calibrated), mc_patch (patch closure), mc_patch_cal "
        "(patch closure, calibrated: mcdem.calibrated); all go on one plot",
    )
    p.add_argument(
        "--mode",
        default="explicit",
        choices=("explicit", "implicit"),
        help="multi-contact force lag (mc, amc)",
    )
    p.add_argument(
        "--gamma", type=float, default=DEFAULT_GAMMA, help="multi-contact prefactor gamma [-]"
    )
    p.add_argument(
        "--mpr", type=float, default=DEFAULT_MPR, help="MPR = delta_max / r of the amc model [-]"
    )
    p.add_argument(
        "--mpr-action",
        default=DEFAULT_ACTION,
        choices=("fallback", "cap"),
        help="amc: past delta_max fall back to the pairwise law (the paper's switch, "
        "default) or clip the correction at delta_max (smoother; reaches phi = 0.9, "
        "see benchmarks/README_mc.md)",
    )
    p.add_argument(
        "--calibrated",
        action="store_true",
        help="deprecated spelling of --model amc_cal (amc with gamma, E and MPR from the "
        "stored calibration); say --model amc_cal",
    )
    p.add_argument("--friction", type=float, default=0.0, help="Coulomb friction mu [-]")
    p.add_argument(
        "--restitution", type=float, default=0.5, help="coefficient of restitution e [-]"
    )
    p.add_argument("--youngs-modulus", type=float, default=YOUNGS_MODULUS, help="particle E [Pa]")
    p.add_argument(
        "--poisson", type=float, default=POISSON_RATIO, help="particle Poisson ratio [-]"
    )
    p.add_argument("--density", type=float, default=DENSITY, help="particle density [kg/m^3]")
    p.add_argument(
        "--n",
        type=int,
        default=514,
        help="particles of the generated packing (any N >= 1; the container is the "
        "hydrogel experiment's 0.165 m x 0.166 m)",
    )
    p.add_argument(
        "--phi-start",
        type=float,
        default=0.58,
        help="solid fraction of the generated packing [-], 0 < phi < 0.64",
    )
    p.add_argument("--end-phi", type=float, default=0.75, help="final solid fraction [-]")
    p.add_argument(
        "--speed",
        type=float,
        default=0.002,
        help="piston speed [m/s] (at most the stability estimate: 2 %% of the smallest "
        "radius per step and 5 %% of the wave speed sqrt(E/rho), unless --force)",
    )
    p.add_argument(
        "--dt",
        type=float,
        default=None,
        help="time step [s] (default: 50 steps per period of a contact at 15%% overlap)",
    )
    p.add_argument(
        "--force", action="store_true", help="run a piston speed above the stability estimate"
    )
    p.add_argument("--samples", type=int, default=40, help="points on the stress-phi curve")
    p.add_argument(
        "--hold-steps", type=int, default=0, help="relaxation steps after each increment"
    )
    p.add_argument("--seed", type=int, default=0, help="packing seed")
    p.add_argument(
        "--packing",
        type=Path,
        default=None,
        help="LAMMPS/LIGGGHTS data file (atom_style sphere) instead of a generated packing, or "
        "a dataset name: hydrogel514 (the measured packing, fetched on first use)",
    )
    p.add_argument(
        "--published-setup",
        action="store_true",
        help="with --packing: the hydrogel experiment's published parameters",
    )
    p.add_argument("--out", type=Path, default=Path("out/compress"), help="output folder")
    p.add_argument(
        "--dump",
        default=None,
        help="trajectory file in --out: NAME.lammpstrj | NAME.dump (OVITO) | NAME.pvd "
        "(ParaView); with several models one file per model, NAME_<model>.<ext>",
    )
    p.add_argument(
        "--dump-every",
        type=int,
        default=None,
        help="steps between trajectory frames (default: ~100 frames over the run)",
    )
    p.add_argument("--json", action="store_true", help="print a JSON summary instead of the table")
    p.add_argument(
        "--fresh",
        action="store_true",
        help="start afresh (default: continue a run of the same set-up from its checkpoint "
        "in --out, as mcdem run and mcdem shear do)",
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="the default; kept for older scripts",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(
        func=run,
        resume_hint="The compression checkpoints are in --out: rerun the same command to "
        "continue ({cmd}).",
    )


#: the presets this command compresses with (mcdem.engine.presets)
MODELS = ("hertz", "mc", "amc", "amc_cal", "mc_patch", "mc_patch_cal")


def model_for(name: str, args) -> tuple[ContactModel, Material | None]:
    """The contact model of a --model name (a preset, mcdem.engine.presets) and a
    replacement particle material, if the preset scales its modulus (amc_cal, mc_patch_cal)."""
    name = model_name(name, args)
    calibrated = PRESETS[name].calibrated
    model, e_scale = preset_model(
        name,
        restitution=args.restitution,
        friction=args.friction,
        mode=args.mode,
        poisson_ratio=args.poisson,
        # a calibrated preset carries its own gamma (and MPR)
        gamma=None if calibrated else args.gamma,
        mpr=None if calibrated else args.mpr,
        action=None if calibrated else args.mpr_action,
    )
    mat = (
        Material(args.youngs_modulus * e_scale, args.poisson, args.density) if calibrated else None
    )
    return model, mat


def model_name(name: str, args) -> str:
    """The preset name of a --model entry (``amc --calibrated`` is ``amc_cal``); InputError for a
    name this command does not run. ``run`` resolves every entry before the first runs."""
    name = preset_name(name) if name in ALIASES else name
    if name == "amc" and args.calibrated:
        print(
            "mcdem compress: --model amc --calibrated is spelled --model amc_cal now",
            file=sys.stderr,
        )
        return "amc_cal"
    if name not in MODELS:
        raise InputError(f"--model: unknown model {name!r} ({', '.join(MODELS)})")
    return name


def load_packing(args, progress: bool):
    """(positions, radii, densities or None, lengths_xy, piston start height)."""
    if args.packing is not None:
        try:
            path = datasets.file_or_dataset(args.packing, progress=progress)
            d = read_lammps_data(path)
        except FileNotFoundError:
            raise InputError(f"--packing {args.packing}: no such file") from None
        except (OSError, ValueError, UnicodeDecodeError) as exc:
            raise InputError(f"--packing {args.packing}: not a LAMMPS data file ({exc})") from None
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
        measured = digest == datasets.REGISTRY["hydrogel514"].sha256
        x = d.positions
        if measured or args.published_setup:
            # the measured packing (by name or by path): its data file's box is the padded
            # simulation domain of the experiment's set-up, the container is the hydrogel's
            lxy, box = BOX_XY, "the hydrogel514 container"
        else:  # any other file: its own box, its lower corner moved to the origin
            lo, hi = np.asarray(d.box_lower, float), np.asarray(d.box_upper, float)
            x = x - lo
            lxy, box = (float(hi[0] - lo[0]), float(hi[1] - lo[1])), "the data file's box"
        top = float(np.max(x[:, 2] + d.radii))
        start = PUBLISHED["piston_start"] if args.published_setup else top
        args.input_info = {"packing": str(path), "sha256": digest, "container": box}
        return x, d.radii, d.densities, lxy, start
    key = hashlib.sha1(
        json.dumps([args.n, args.phi_start, args.seed, BOX_XY]).encode()
    ).hexdigest()[:10]

    def make():
        pk = box_packing(
            args.n,
            args.phi_start,
            BOX_XY,
            MEAN_DIAMETER,
            STD_DIAMETER,
            seed=args.seed,
            progress=progress,
        )
        return {"positions": pk.positions, "radii": pk.radii, "height": np.asarray(pk.upper[2])}

    z = cached_arrays(args.out / f"packing_{key}.npz", make)
    return z["positions"], z["radii"], None, BOX_XY, float(z["height"])


def _check_args(args) -> None:
    if args.dt is not None and not (math.isfinite(args.dt) and args.dt > 0):
        raise InputError(f"--dt must be > 0, got {args.dt}")
    if not (math.isfinite(args.speed) and args.speed > 0):
        raise InputError(f"--speed must be > 0 [m/s], got {args.speed}")
    if args.n < 1 or args.samples < 1 or args.hold_steps < 0:
        raise InputError(
            f"--n and --samples must be >= 1 and --hold-steps >= 0, got "
            f"{args.n}, {args.samples}, {args.hold_steps}"
        )
    if args.packing is None and not (0 < args.phi_start < 0.64):
        raise InputError(
            f"--phi-start must lie in (0, 0.64) (a loose generated packing), got {args.phi_start}"
        )
    if args.dump_every is not None and args.dump_every < 1:
        raise InputError(f"--dump-every must be >= 1, got {args.dump_every}")
    if args.dump is not None and Path(args.dump).suffix.lower() not in FORMATS:
        raise InputError(
            f"--dump {args.dump}: unknown trajectory format (use {', '.join(FORMATS)})"
        )
    if args.published_setup and args.packing is None:
        raise InputError(
            "--published-setup needs --packing hydrogel514 (or FILE: the measured packing)"
        )


def _own_setup(args, mat: Material, radii, densities) -> CompressionSetup:
    """The set-up of the command's options: --dt or 50 steps per contact period at 15 %
    overlap of the smallest (lightest) particle, --speed, no gravity, walls of the particles'
    material."""
    rho_ref = float(np.min(densities)) if densities is not None else mat.density
    dt = args.dt or hertz_dt(float(np.min(radii)), rho_ref, mat)
    return CompressionSetup(
        dt=dt, speed=args.speed, restitution=args.restitution, friction=args.friction
    )


def _continued_or_fresh(scene, **kw):
    """uniaxial_compression, its resume refusals (another piston plan, files out of step)
    ending with the option that starts afresh."""
    try:
        return uniaxial_compression(scene, **kw)
    except InputError as exc:
        if str(exc).startswith("resume:"):
            raise InputError(f"{exc}; rerun with --fresh to start afresh") from None
        raise


def _same_physics(ckpt: Path, sim, name: str) -> None:
    """A checkpoint continued by default must hold this model, material, dt and container:
    the protocol's own check compares only the piston plan."""
    try:
        old = Simulation.load(ckpt)
    except InputError:
        return  # unreadable: the compression's own resume check reports it
    want, have = sim.provenance(), old.provenance()
    for key in ("model", "materials", "dt", "gravity"):
        if want[key] != have[key]:
            raise InputError(
                f"{ckpt} holds a compression of {name} with another {key} "
                f"({have[key]} != {want[key]}): rerun with --fresh to start afresh, or "
                "use another --out"
            )


def run(args) -> int:
    _check_args(args)
    progress = not args.no_progress and not args.json
    names = [model_name(m.strip(), args) for m in args.model.split(",") if m.strip()]
    if not names:
        raise InputError(f"--model: give at least one of {', '.join(MODELS)}")
    args.out.mkdir(parents=True, exist_ok=True)
    published = published_setup()
    x, r, rho, lxy, h0 = load_packing(args, progress)
    pub = args.published_setup
    if pub:
        args.restitution, args.friction = published.restitution, published.friction
    results = []
    for name in names:
        model, mat_override = model_for(name, args)
        mat = mat_override or Material(args.youngs_modulus, args.poisson, args.density)
        setup = published if pub else _own_setup(args, mat, r, rho)
        dt, speed, end_h = setup.dt, setup.speed, setup.end_height
        r_min = float(np.min(r))
        check_piston_speed(speed, dt, r_min, mat, force=args.force, names=("--speed", "--force"))
        ckpt = args.out / f"checkpoint_{name}.h5"
        if ckpt.exists() and args.fresh:
            print(f"mcdem compress: {ckpt}: starting afresh (--fresh)", file=sys.stderr)
        scene = compression_scene(
            x,
            r,
            lxy,
            h0,
            mat,
            model,
            dt,
            densities=rho,
            gravity=setup.gravity,
            wall_material=setup.wall_material,
            force_dt=args.force,
        )
        if ckpt.exists() and not args.fresh:
            _same_physics(ckpt, scene.sim, name)
        writer = None
        if args.dump:
            d = Path(args.dump)
            name_d = d.name if len(names) == 1 else f"{d.stem}_{name}{d.suffix}"
            h_end = (
                end_h if end_h is not None else scene.particle_volume / (scene.area * args.end_phi)
            )
            every = args.dump_every or max(1, int((scene.height - h_end) / (speed * dt)) // 100)
            writer = TrajectoryWriter(args.out / name_d, every=every)
        res = _continued_or_fresh(
            scene,
            end_phi=None if pub else args.end_phi,
            end_height=end_h,
            speed=speed,
            samples=args.samples,
            hold_steps=args.hold_steps,
            progress=progress,
            model_name=name,
            checkpoint=ckpt,
            on_failure="truncate",
            resume=not args.fresh,
            trajectory=writer,
        )
        res.info["input"] = getattr(args, "input_info", {"packing": "generated", "seed": args.seed})
        # the calibrated model scales the particles' modulus: the nominal one and the factor
        res.info["youngs_modulus_nominal"] = args.youngs_modulus
        res.info["e_scale"] = mat.youngs_modulus / args.youngs_modulus
        res.to_csv(args.out / f"compress_{name}.csv")
        res.to_hdf5(args.out / "compress.h5", group=name)
        results.append(res)
    plot_path = args.out / "compress.png"
    plot_compression(results, plot_path)
    if args.json:
        print(
            json.dumps(
                to_jsonable(
                    {
                        "results": [
                            dict(res.summary(), phi=res.phi.tolist(), stress=res.stress.tolist())
                            for res in results
                        ],
                        "plot": str(plot_path),
                    }
                ),
                indent=1,
            )
        )
    else:
        print_table(results)
        print(
            f"\nwrote {args.out}/compress_*.csv, compress.h5 and {plot_path}"
            + (f" (trajectory: {args.dump})" if args.dump else "")
        )
    return 0


def print_table(results) -> None:
    base = results[0]
    idx = np.unique(np.linspace(0, len(base.phi) - 1, 11).round().astype(int))
    head = (
        f"{'phi':>7} "
        + " ".join(f"{'sigma_' + r.model + ' [Pa]':>18}" for r in results)
        + f" {'Z_' + base.model:>8} {'max d/r':>8}"
    )
    print(head)
    print("-" * len(head))
    for k in idx:
        phi = base.phi[k]
        cols = [f"{r.at_phi(phi) if r is not base else base.stress[k]:18.4g}" for r in results]
        print(
            f"{phi:7.4f} "
            + " ".join(cols)
            + f" {base.coordination[k]:8.3f} {base.max_overlap[k]:8.4f}"
        )
    for r in results:
        print(
            f"{r.model}: {r.info['steps']} steps of dt = {r.info['dt']:.3g} s in "
            f"{r.info['wall_time_s']:.1f} s wall time"
        )
        if "failure" in r.info:
            f = r.info["failure"]
            print(f"{r.model}: STOPPED at phi = {f['phi']:.4f} ({f['kind']}): {f['message']}")
