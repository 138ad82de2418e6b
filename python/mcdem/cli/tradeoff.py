"""``mcdem tradeoff``: the speed/accuracy atlas — the cost and the error of every setting that
trades speed for accuracy, against a reference, and the stability map of every model (the
workflow: :mod:`mcdem.workflows.tradeoff`).

Writes OUT/tradeoff.json, OUT/tradeoff.png (error against cost, one series per knob, the
Pareto front, the default marked) and OUT/stability.png; prints a table (or the JSON with
--json). The full atlas takes about 12 minutes on 2 idle cores (375 evaluations; measured 697 s);
--quick 1.5 min (81 evaluations, 88 s). Every
finished evaluation is cached in OUT/cache: rerunning the command resumes.
"""

from __future__ import annotations

import json
import sys
import warnings
from pathlib import Path

from ..errors import InputError
from ..workflows import tradeoff
from ..workflows.tradeoff import SIZES, TradeoffSpec, contract, format_table, run_tradeoff
from ..workflows.tradeoff.knobs import knob_names
from ._help import HelpFormatter

__all__ = ["add_parser"]


def add_parser(sub) -> None:
    p = sub.add_parser(
        "tradeoff",
        help="the speed/accuracy atlas: cost and error of every knob, and the stability map",
        description=__doc__ + "\n" + tradeoff.__doc__.split("\n\n")[1],
        formatter_class=HelpFormatter,
    )
    g = p.add_mutually_exclusive_group()
    g.add_argument(
        "--quick",
        action="store_true",
        help="reduced atlas (1.5 min on 2 idle cores): hydrogel514 to phi 0.66, 1 replica, "
        "3 values per knob, stability map of 200 spheres over 3 nu x 3 dt/t_c",
    )
    g.add_argument(
        "--size",
        choices=SIZES,
        default="full",
        help="full, quick (= --quick) or test (the quick values on a 32-sphere block: "
        "the test suite's size)",
    )
    p.add_argument(
        "--knobs",
        default=None,
        help=f"comma-separated knobs to vary (default all: {', '.join(knob_names())})",
    )
    p.add_argument(
        "--replicas",
        type=int,
        default=None,
        help="DEM runs per compression setting, averaged (default 8; --quick 1)",
    )
    p.add_argument(
        "--repeats",
        type=int,
        default=None,
        help="runs of the default setting, for the cost noise (default 3)",
    )
    p.add_argument(
        "--packing-path", default=None, help="LAMMPS data file of the hydrogel514 packing"
    )
    p.add_argument("--no-stability", action="store_true", help="skip the stability map")
    p.add_argument(
        "--scheduler",
        default=None,
        help="dask scheduler address; 'inline' runs in this process (default: LocalCluster)",
    )
    p.add_argument("--workers", type=int, default=2, help="LocalCluster workers (1 thread each)")
    p.add_argument("--out", type=Path, default=Path("out/tradeoff"), help="output + cache folder")
    p.add_argument(
        "--recompute-stale",
        action="store_true",
        help="recompute cached evaluations made by another engine/solver version",
    )
    p.add_argument(
        "--json", action="store_true", help="print the JSON (tradeoff.json) instead of the table"
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-plots", action="store_true", help="no figures")
    p.set_defaults(
        func=run,
        resume_hint="Every finished evaluation is cached in --out: rerun the "
        "same command to continue ({cmd}).",
    )

    def one_line_error(message):  # bad options: one line, exit 2 (no usage block)
        print(f"mcdem tradeoff: error: {message}", file=sys.stderr)
        sys.exit(2)

    p.error = one_line_error


def spec_from_args(args) -> TradeoffSpec:
    size = "quick" if args.quick else args.size
    kw = {}
    for name in ("replicas", "repeats", "packing_path"):
        v = getattr(args, name)
        if v is not None:
            kw[name] = v
    if args.knobs is not None:
        names = [k.strip() for k in args.knobs.split(",") if k.strip()]
        known = knob_names()
        bad = [k for k in names if k not in known]
        if bad or not names:
            raise InputError(
                f"--knobs: unknown knob(s) {', '.join(bad) or '(none given)'} "
                f"(known: {', '.join(known)})"
            )
        kw["knobs"] = tuple(names)
    if args.workers < 1:
        raise InputError(f"--workers must be >= 1, got {args.workers}")
    try:
        return TradeoffSpec.of_size(size, **kw)
    except InputError as exc:
        raise InputError(f"--replicas/--repeats: {exc}") from None


def run(args) -> int:
    spec = spec_from_args(args)
    with warnings.catch_warnings():
        if args.json:
            warnings.simplefilter("ignore")
        result = run_tradeoff(
            spec,
            args.out,
            scheduler=args.scheduler,
            n_workers=args.workers,
            progress=not (args.no_progress or args.json),
            plots=not args.no_plots,
            recompute_stale=args.recompute_stale,
            stability=not args.no_stability,
        )
    if args.json:
        print(json.dumps(contract(result), indent=1))
    else:
        print(format_table(result))
        pv = result["provenance"]
        print(
            f"\n{pv['evaluations_computed']} evaluations computed, {pv['evaluations_cached']} from "
            f"the cache; wall {pv['wall_time_s']:.0f} s\nwrote {args.out}/tradeoff.json"
            + "".join(f", {f}" for f in result.get("figures", []))
        )
    for b in result["bugs"]:
        print(
            f"mcdem tradeoff: ENGINE BUG (non-finite state not caught by the guard): "
            f"{b['message']}",
            file=sys.stderr,
        )
    for e in result["errors"]:
        print(
            f"mcdem tradeoff: evaluation failed ({e['scene']} {e['key']}): {e['message']}",
            file=sys.stderr,
        )
    return 1 if result["bugs"] or result["errors"] else 0
