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
* ``mcdem reference lattice``   engine models against the FEM on a dense lattice (:mod:`.lattice`)
* ``mcdem calibrate``           gamma(nu), E(nu) against the reference (:mod:`.calibrate`)
* ``mcdem tradeoff``            the speed/accuracy atlas and stability map (:mod:`.tradeoff`)
* ``mcdem data``                fetch and list the input data not shipped (:mod:`.data`)
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

from .. import __version__
from ..errors import InputError, SimulationError
from ..io.files import check_output_dir
from . import calibrate, campaign, compress, data, lattice, reference, run, shear, tradeoff

__all__ = ["build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="mcdem", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"mcdem {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for mod in (run, compress, shear, campaign, calibrate, tradeoff, data):
        mod.add_parser(sub)
    rp = sub.add_parser("reference", help="nonlocal quasi-static reference solvers")
    rsub = rp.add_subparsers(dest="reference_command", metavar="COMMAND")
    reference.add_parser(rsub)
    lattice.add_parser(rsub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the command line; the exit status: 0 success, 1 a numerical failure of a run
    (:class:`~mcdem.SimulationError`, diagnosed) or failed campaign runs, 2 a user error
    (bad option, file, key or value: one line naming it, never a traceback), 130 interrupted
    (the message says how to resume)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    restore = _console(args)
    try:
        return _dispatch(parser, args, argv)
    finally:
        restore()


def _dispatch(parser, args, argv) -> int:
    func = getattr(args, "func", None)
    if func is None:
        parser.print_help()
        return 2
    made: list[Path] = []
    try:
        if getattr(args, "out", None) is not None:  # every command's output folder
            made = _missing_folders(Path(args.out))
            check_output_dir(args.out)
        rc = func(args)
    except InputError as exc:
        print(f"mcdem: error: {exc}", file=sys.stderr)
        _remove_empty(made)
        return 2
    except OSError as exc:  # a file operation that failed during the run: one line
        where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
        print(f"mcdem: error: {where}{exc.strerror or exc}", file=sys.stderr)
        _remove_empty(made)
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


def _missing_folders(p: Path) -> list[Path]:
    """The folders of ``p`` (itself and its parents) that do not exist yet, deepest first."""
    out = []
    while not p.exists() and p != p.parent:
        out.append(p)
        p = p.parent
    return out


def _remove_empty(folders: list[Path]) -> None:
    """A command refused as bad input leaves no empty folder of its own making behind."""
    for f in folders:
        try:
            f.rmdir()  # only if empty
        except OSError:
            return


def _format_warning(message, category, filename, lineno, line=None) -> str:
    return f"mcdem: warning: {message}\n"


def _stderr_is_terminal() -> bool:
    return sys.stderr.isatty()


def _console(args):
    """What a user at a console sees while a command runs: warnings as one line (no source
    file and line), and progress bars only on a terminal (a command's bar is off, as with
    ``--no-progress``, when stderr is a file or a pipe: a log gets no bar). Returns the
    function that restores the warning format."""
    old_format = warnings.formatwarning
    warnings.formatwarning = _format_warning
    if hasattr(args, "no_progress") and not _stderr_is_terminal():
        args.no_progress = True

    def restore() -> None:
        warnings.formatwarning = old_format

    return restore


if __name__ == "__main__":
    sys.exit(main())
