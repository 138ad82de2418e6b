"""The ``mcdem`` command line.

Sub-commands are contributed by feature modules, each exposing ``add_parser(subparsers)``
(which registers its sub-command and sets ``func`` on the parser) — the CLI itself holds no
logic:

* ``mcdem compress``            uniaxial compression of a soft packing (:mod:`mcdem.compress`)
* ``mcdem shear``               dense simple shear, Lees–Edwards (:mod:`mcdem.shear_cli`)
* ``mcdem campaign shear``      the shear matrix on dask.distributed (:mod:`mcdem.campaign_cli`)
* ``mcdem analyze shear``       figures and the quasi-static fit (:mod:`mcdem.campaign_cli`)
* ``mcdem reference compress``  the nonlocal quasi-static reference (:mod:`mcdem.reference.cli`)
* ``mcdem calibrate``           gamma(nu), E(nu) against the reference (:mod:`mcdem.calibrate`)
"""

from __future__ import annotations

import argparse
import importlib
import sys

_MODULES = ("mcdem.compress", "mcdem.shear_cli", "mcdem.campaign_cli", "mcdem.calibrate")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="mcdem", description=__doc__.splitlines()[0])
    from . import __version__

    parser.add_argument("--version", action="version", version=f"mcdem {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in _MODULES:
        try:
            mod = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:
                continue
            raise
        mod.add_parser(sub)
    try:
        ref = importlib.import_module("mcdem.reference.cli")
    except ModuleNotFoundError as exc:
        if exc.name not in ("mcdem.reference.cli",):
            raise
    else:
        rp = sub.add_parser("reference", help="nonlocal quasi-static reference solvers")
        ref.add_parser(rp.add_subparsers(dest="reference_command", metavar="COMMAND"))
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    func = getattr(args, "func", None)
    if func is None:
        parser.print_help()
        return 2
    from .errors import InputError, SimulationError

    try:
        rc = func(args)
    except (InputError, SimulationError) as exc:
        print(f"mcdem: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("mcdem: interrupted (checkpoints written so far are kept; compress --resume continues)",
              file=sys.stderr)
        return 130
    return int(rc or 0)


if __name__ == "__main__":
    sys.exit(main())
