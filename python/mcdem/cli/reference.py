"""``mcdem reference compress``: quasi-static compression with the nonlocal reference solver.

Packing: ``--packing FILE`` (a LAMMPS ``atom_style sphere`` data file, or a dataset name of
``mcdem data list``, compressed in the
hydrogel514 container); by default the measured hydrogel514 packing, fetched into the data
cache on first use (:func:`mcdem.scenes.hydrogel514.load`, ``mcdem data fetch``). If it cannot
be had the command
fails with a clear message rather than silently generating a different packing (a
different packing would give a different curve under the same name); ``--generate N``
asks explicitly for a jittered-fcc packing of ~N spheres in a tight walled box.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from .._plot import pyplot, save_figure
from ..errors import InputError
from ..io import datasets
from ..io.files import to_jsonable, write_csv, write_json
from ..io.lammps import read_lammps_data
from ..reference import (
    HalfSpaceKernel,
    PatchSphereKernel,
    SphereKernel,
    compress_packing,
    heights_for_phi,
    jittered_fcc_packing,
)
from ..scenes import hydrogel514
from ._help import HelpFormatter

__all__ = ["add_parser", "main"]

#: compress.csv: (column, unit); the same names as ``mcdem compress``'s CSV where they mean
#: the same quantity (``height``, ``phi``, ``stress``)
CSV_COLUMNS = (
    ("height", "m"),
    ("phi", "-"),
    ("stress", "Pa"),
    ("platen_force", "N"),
    ("bottom_force", "N"),
    ("n_contacts", "-"),
    ("n_wall_contacts", "-"),
    ("coordination", "-"),
    ("n_rattlers", "-"),
    ("converged", ""),
    ("iterations", "-"),
    ("gmres_iterations", "-"),
    ("residuals", "-"),
    ("seconds", "s"),
)
TABLE_KEY = {"height": "heights"}  # ReferenceCompressionResult.table() names


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "compress",
        help="quasi-static nonlocal compression (stress vs phi)",
        description=__doc__,
        formatter_class=HelpFormatter,
    )
    p.add_argument(
        "--kernel",
        choices=["sphere", "sphere_patch", "halfspace", "none"],
        default="sphere",
        help="influence kernel: sphere (finite sphere, point loads: the calibration's default), "
        "sphere_patch (the finite-sphere kernel averaged over the contact patches: the "
        "closure that holds in the dense regime, docs/dense.rst), halfspace (Boussinesq) or "
        "none (plain Hertz)",
    )
    p.add_argument(
        "--poisson", type=float, default=hydrogel514.POISSON_RATIO, help="particle Poisson ratio"
    )
    p.add_argument(
        "--youngs-modulus",
        "--youngs",
        dest="youngs",
        metavar="PA",
        type=float,
        default=hydrogel514.YOUNGS_MODULUS,
        help="particle Young's modulus [Pa] (--youngs: the older spelling)",
    )
    p.add_argument("--gamma", type=float, default=1.0, help="kernel prefactor (sphere, halfspace)")
    p.add_argument("--steps", type=int, default=8, help="number of load steps (heights)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--end-phi", type=float, default=None, help="final volume fraction")
    g.add_argument("--end-height", type=float, default=None, help="final piston height [m]")
    p.add_argument("--packing", type=Path, default=None, help="LAMMPS data file")
    p.add_argument(
        "--generate",
        type=int,
        default=None,
        metavar="N",
        help="use a generated jittered-fcc packing of about N spheres instead",
    )
    p.add_argument("--contact-points", choices=["lens", "surface"], default="lens")
    p.add_argument("--out", type=Path, default=None, help="directory for CSV, PNG, JSON")
    p.add_argument("--json", action="store_true", help="print a JSON summary on stdout")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=main)
    return p


def _kernel(args):
    if args.kernel == "none":
        return None
    if args.kernel == "halfspace":
        return HalfSpaceKernel(args.gamma)
    if args.kernel == "sphere_patch":
        return PatchSphereKernel(args.gamma)
    return SphereKernel(args.gamma)  # nu comes from the packing's material at each contact


def main(args) -> int:
    if args.generate:
        c = max(1, int(round((args.generate / 4) ** (1 / 3))))
        pos, radii, box = jittered_fcc_packing((c, c, c), 0.0107, seed=0)
        z0 = box.upper[2]
        z1 = z0 * 0.9
    else:
        try:
            if args.packing is not None:
                try:
                    d = read_lammps_data(datasets.file_or_dataset(args.packing))
                except FileNotFoundError:
                    raise InputError(f"--packing {args.packing}: no such file") from None
                except (OSError, ValueError, UnicodeDecodeError) as exc:
                    raise InputError(
                        f"--packing {args.packing}: not a LAMMPS data file ({exc})"
                    ) from None
                pos, radii = d.positions, d.radii
            else:
                pos, radii, _ = hydrogel514.load()
        except InputError as e:
            print(
                f"mcdem reference compress: {e}; use --packing FILE or --generate N",
                file=sys.stderr,
            )
            return 2
        box = hydrogel514.reference_box()
        z0, z1 = hydrogel514.PISTON_START, hydrogel514.PISTON_END
    if args.end_phi is not None:
        z1 = float(heights_for_phi(radii, box, args.end_phi))
    elif args.end_height is not None:
        z1 = args.end_height
    heights = np.linspace(z0, z1, args.steps)
    bar = None
    progress = None
    if not args.no_progress:
        from tqdm import tqdm

        bar = tqdm(total=args.steps, desc="load steps", unit="step", file=sys.stderr)
        progress = lambda k: bar.update(1)  # noqa: E731
    try:
        res = compress_packing(
            pos,
            radii,
            box,
            args.youngs,
            args.poisson,
            _kernel(args),
            heights,
            contact_points=args.contact_points,
            progress=progress,
        )
    finally:
        if bar is not None:
            bar.close()
    tab = res.table()
    summary = {
        "kernel": res.kernel,
        "poisson_ratio": res.poisson_ratio,
        "gamma": res.gamma,
        "youngs_modulus": res.youngs_modulus,
        "n_particles": int(len(radii)),
        "steps": args.steps,
        "converged_steps": int(res.converged.sum()),
        "lost": res.lost,
        "phi": tab["phi"],
        "stress": tab["stress"],
        "units": {"stress": "Pa", "youngs_modulus": "Pa"},
    }
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        write_csv(
            args.out / "compress.csv",
            CSV_COLUMNS,
            zip(*[tab[TABLE_KEY.get(c, c)] for c, _ in CSV_COLUMNS]),
            [
                f"mcdem reference compress: kernel {res.kernel}, nu = {res.poisson_ratio}, "
                f"E = {res.youngs_modulus:g} Pa, N = {len(radii)}"
            ],
        )
        write_json(args.out / "compress.json", summary)
        plt = pyplot()

        fig, ax = plt.subplots(figsize=(5, 3.6))
        ok = res.converged
        ax.plot(res.phi[ok], res.stress[ok], "o-", label=f"{res.kernel}, nu={res.poisson_ratio}")
        ax.set_xlabel(r"$\phi$")
        ax.set_ylabel(r"$\sigma_{zz}$ [Pa]")
        ax.set_title("nonlocal quasi-static compression")
        ax.legend()
        save_figure(fig, args.out / "compress.png", 120)
    if args.json:
        print(json.dumps(to_jsonable(summary)))
    else:
        print(f"{'phi':>8} {'sigma_zz[Pa]':>13} {'contacts':>9} {'Z':>6} {'newton':>6}")
        for k in range(len(res.phi)):
            print(
                f"{res.phi[k]:8.4f} {res.stress[k]:13.4f} {res.n_contacts[k]:9d} "
                f"{res.coordination[k]:6.2f} {res.iterations[k]:6d}"
            )
        if res.lost:
            print(res.lost)
    return 0 if res.lost is None else 1
