"""``mcdem run SCENE``: run a scene file (format: :mod:`mcdem.scenes.scene_file`).

``SCENE`` is a TOML file or a packaged scene (``bed``, ``compression``, ``shear``). Writes
``observables.csv`` (units in its header) and ``observables.png`` into the output directory,
and a trajectory with ``--dump`` (``.lammpstrj`` for OVITO, ``.pvd`` for ParaView).
"""

from __future__ import annotations

import json

from ..errors import InputError
from ..scenes.scene_file import load_scene, run_scene
from ._help import HelpFormatter

__all__ = ["add_parser"]


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "run", help="run a scene file (TOML)", description=__doc__, formatter_class=HelpFormatter
    )
    p.add_argument("scene", help="scene file, or a packaged scene: bed | compression | shear")
    p.add_argument(
        "--out",
        default=None,
        help="output directory (default: the scene's [output] directory, else out/<name>)",
    )
    p.add_argument("--steps", type=int, default=None, help="steps to run (default: [run] steps)")
    p.add_argument(
        "--dump",
        default=None,
        help="trajectory file in the output directory: NAME.lammpstrj | NAME.dump | "
        "NAME.pvd (default: [output] dump, else none)",
    )
    p.add_argument(
        "--dump-every",
        type=int,
        default=None,
        help="steps between trajectory frames (default: [output] dump_every, else steps/20)",
    )
    p.add_argument(
        "--observables-every",
        type=int,
        default=None,
        help="steps between rows of observables.csv (default: [output] "
        "observables_every, else steps/100)",
    )
    p.add_argument(
        "--checkpoint-every",
        type=int,
        default=None,
        help="steps between checkpoints (default: [output] checkpoint_every, else steps/10)",
    )
    p.add_argument(
        "--fresh",
        "--force",
        dest="fresh",
        action="store_true",
        help="start afresh even if --out holds a run of this scene (default: resume it; "
        "--force: the older spelling)",
    )
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(
        func=_main,
        resume_hint="The last checkpoint is kept in the output directory: "
        "rerun `{cmd}` to continue from it.",
    )


def _main(args) -> int:
    if args.steps is not None and args.steps < 0:
        raise InputError(f"--steps must be >= 0, got {args.steps}")
    for name in ("dump_every", "observables_every", "checkpoint_every"):
        v = getattr(args, name)
        if v is not None and v < 1:
            raise InputError(f"--{name.replace('_', '-')} must be >= 1, got {v}")
    scene = load_scene(args.scene)
    res = run_scene(
        scene,
        out=args.out,
        progress=not (args.no_progress or args.json),
        dump=args.dump,
        dump_every=args.dump_every,
        steps=args.steps,
        observables_every=args.observables_every,
        checkpoint_every=args.checkpoint_every,
        force=args.fresh,
    )
    if args.json:
        print(json.dumps(res, indent=1))
    else:
        f = res["final"]
        if res["resumed_from"] is not None:
            print(f"resumed from the checkpoint at step {res['resumed_from']}")
        print(
            f"scene {res['scene']}: {res['n']} particles, {res['steps']} steps of dt = "
            f"{res['dt']:.4g} s; final p = {f['pressure']:.4g} Pa, Z = {f['coordination']:.3f}, "
            f"E_kin = {f['kinetic_energy']:.4g} J"
        )
        print("wrote " + ", ".join(res["files"]))
    return 0
