"""The ``mcdem`` command line (the top layer: it may import every layer below, nothing
imports it).

Each sub-command lives in its own module, exposing ``add_parser(subparsers)`` (which
registers the sub-command and sets ``func`` on the parser); this module holds no logic:

* ``mcdem run SCENE``           a scene file (:mod:`.run`)
* ``mcdem compress``            uniaxial compression of a soft packing (:mod:`.compress`)
* ``mcdem shear``               dense simple shear, Lees–Edwards (:mod:`.shear`)
* ``mcdem campaign shear``      the shear matrix on dask.distributed (:mod:`.campaign`)
* ``mcdem analyze shear``       figures and the quasi-static fit (:mod:`.campaign`)
* ``mcdem reference compress``  the nonlocal quasi-static reference (:mod:`.reference`)
* ``mcdem calibrate``           gamma(nu), E(nu) against the reference (:mod:`.calibrate`)
* ``mcdem tradeoff``            the speed/accuracy atlas and stability map (:mod:`.tradeoff`)
* ``mcdem data``                fetch and list the input data not shipped (:mod:`.data`)
"""

from __future__ import annotations

import argparse
import sys

from .. import __version__
from ..errors import InputError, SimulationError
from . import calibrate, campaign, compress, data, reference, run, shear, tradeoff

__all__ = ["build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="mcdem", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"mcdem {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for mod in (run, compress, shear, campaign, calibrate, tradeoff, data):
        mod.add_parser(sub)
    rp = sub.add_parser("reference", help="nonlocal quasi-static reference solvers")
    reference.add_parser(rp.add_subparsers(dest="reference_command", metavar="COMMAND"))
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the command line; the exit status: 0 success, 1 a numerical failure of a run
    (:class:`~mcdem.SimulationError`, diagnosed) or failed campaign runs, 2 a user error
    (bad option, file, key or value: one line naming it, never a traceback), 130 interrupted
    (the message says how to resume)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    func = getattr(args, "func", None)
    if func is None:
        parser.print_help()
        return 2
    try:
        rc = func(args)
    except InputError as exc:
        print(f"mcdem: error: {exc}", file=sys.stderr)
        return 2
    except SimulationError as exc:
        print(f"mcdem: the run failed: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        hint = getattr(args, "resume_hint", None)
        cmd = "mcdem " + " ".join(argv if argv is not None else sys.argv[1:])
        print(
            "mcdem: interrupted; what was written so far is kept. "
            + (hint.format(cmd=cmd) if hint else "Nothing to resume: rerun the command."),
            file=sys.stderr,
        )
        return 130
    return int(rc or 0)


if __name__ == "__main__":
    sys.exit(main())
