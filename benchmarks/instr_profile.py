#!/usr/bin/env python
"""Instructions per particle and step of each stage of the step, counted by valgrind's
callgrind: a deterministic A/B measure for a machine whose speed drifts between runs (the same
binary, inputs and environment give the same count whatever else the machine is doing).
Measures, never asserts. Counts instructions, not time: a division or a square root counts
as one instruction, a cache miss as nothing; read it beside ``stage_profile.py``'s timings.

Each case is ``stage_profile.py``'s worker (the engine_bench scene, particles in random order,
1 thread), run under ``valgrind --tool=callgrind`` with collection on inside
``Simulation::run`` only (warm-up and timed steps; the packing load, the set-up and Python
outside ``run`` are not counted). The stage functions need symbols: build each mcdem with

    pip install . -Ccmake.build-type=RelWithDebInfo \\
        -Ccmake.define.CMAKE_CXX_FLAGS_RELWITHDEBINFO="-O3 -DNDEBUG -g"

(the release flags plus -g; a release wheel is stripped and shows only the total).

    .venv/bin/python benchmarks/instr_profile.py --builds before=A/bin/python,after=B/bin/python
    .venv/bin/python benchmarks/instr_profile.py --cases pairwise,mc_explicit --n 2000 --steps 20
    .venv/bin/python benchmarks/instr_profile.py --cases pairwise --lammps   # + both LAMMPS styles

``MCDEM_BENCH_PHI=0.75`` (read by engine_bench.py, so by every worker) runs the scene at
another solid fraction (its own cached packing).

The LAMMPS rows count inside ``Verlet::run`` (the set-up of each ``run``, its first neighbour
build and force evaluation, is outside, as mcdem's ``Simulation`` set-up is).
"""

from __future__ import annotations

import argparse
import re
import shlex
import subprocess
import sys
import tempfile
from pathlib import Path

import engine_bench as eb
import stage_profile as sp

HERE = Path(__file__).resolve().parent

#: stage -> regular expression of the function (inclusive count, its OpenMP body included)
STAGES = {
    "kick_drift": r"Simulation::kick_drift\(\)",
    "neighbors": r"Simulation::rebuild_neighbors\(\)",
    "mc_geometry": r"MultiContactStage::compute_geometry\(",
    "mc_aggregate": r"MultiContactStage::aggregate\(",
    "mc_implicit_forces": r"MultiContactStage::normal_forces<",
    "pairs": r"Simulation::pair_stage<[^>]*>\([^)]*\)$",
    "gather": r"Simulation::gather_stage<[^>]*>\([^)]*\)$",
    "kick": r"Simulation::kick_check\(",
}
RUN = r"^mcdem::Simulation::run\(long\)$"
#: the same for LAMMPS (the wheel's liblammps exports these names): stage -> pattern
LMP_STAGES = {
    "integrate": r"FixNVESphere::(initial|final)_integrate\(",
    "neighbors": r"^LAMMPS_NS::Neighbor::(decide|build)\(",
    "pairs": r"::Pair(GranHertzHistory|Granular)::compute\(int, int\)$",
    "comm": r"^LAMMPS_NS::CommBrick::(forward_comm|reverse_comm|exchange|borders)\(\)$",
}
LMP_RUN = r"^LAMMPS_NS::Verlet::run\(int\)$"


def callgrind(command, toggle: str) -> str:
    """callgrind_annotate's inclusive table of the run ``command(vg)`` (``vg``: the valgrind
    prefix, for the command to place) with collection inside ``toggle``."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "cg.out"
        vg = [
            "valgrind",
            "--tool=callgrind",
            f"--callgrind-out-file={out}",
            "--collect-atstart=no",
            f"--toggle-collect={toggle}",
        ]
        subprocess.run(command(vg), check=True, capture_output=True, text=True)
        return subprocess.run(
            ["callgrind_annotate", "--inclusive=yes", "--threshold=100", str(out)],
            check=True,
            capture_output=True,
            text=True,
        ).stdout


def per_stage(ann: str, stages: dict, run: str, atom_steps: int) -> dict:
    incl: dict[str, int] = {}
    clones: dict[str, int] = {}
    for line in ann.splitlines():
        # "IR (PCT)  FILE:FUNCTION [OBJECT]": one line per function with its object; lines
        # without the object are the parts inlined from other files. "[clone ._omp_fn.N]" is
        # an OpenMP body, inside its function's inclusive count; it stands for the function
        # only where the compiler inlined the function itself into its caller
        m = re.match(r"\s*([\d,]+)\s+\([^)]*\)\s+[^:]*:(.*) \[/[^\]]*\]$", line)
        if not m:
            continue
        ir = int(m.group(1).replace(",", ""))
        fn = m.group(2).strip()
        clone = "[clone" in fn
        fn = re.sub(r"\s*\[clone [^\]]*\]", "", fn)
        for stage, pat in {**stages, "total": run}.items():
            if re.search(pat, fn):
                into = clones if clone else incl
                into[stage] = into.get(stage, 0) + ir
    for stage, ir in clones.items():
        incl.setdefault(stage, ir)
    return {k: v / atom_steps for k, v in incl.items()}


def count(python: str, case: str, n: int, steps: int, warmup: int) -> dict:
    ann = callgrind(
        lambda vg: (
            vg
            + [
                python,
                str(HERE / "stage_profile.py"),
                "--worker",
                case,
                "--n",
                str(n),
                "--threads",
                "1",
                "--steps",
                str(steps),
                "--warmup",
                str(warmup),
                "--repeats",
                "1",
            ]
        ),
        "mcdem::Simulation::run(long)",
    )
    return per_stage(ann, STAGES, RUN, n * (steps + warmup))


def count_lammps(lmp_python: str, style: str, n: int, steps: int, warmup: int) -> dict:
    """The same scene in LAMMPS (engine_bench's input: same packing, velocities, dt, skin)."""
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "packing.data"
        p = eb.write_lammps_input_data(data, n, 0, 0.0)
        cmd = [
            lmp_python,
            str(HERE / "lammps_granular.py"),
            "--data",
            str(data),
            "--dt",
            repr(p["dt"]),
            "--skin",
            repr(p["skin"]),
            "--steps",
            str(steps),
            "--warmup",
            str(warmup),
            "--repeats",
            "1",
            "--youngs",
            repr(eb.YOUNGS),
            "--poisson",
            repr(eb.POISSON),
            "--restitution",
            repr(eb.RESTITUTION),
            "--friction",
            repr(eb.FRICTION),
            "--style",
            style,
        ]
        # valgrind wraps the lmp executable, not the python that starts it
        ann = callgrind(lambda vg: cmd + ["--wrap", shlex.join(vg)], "LAMMPS_NS::Verlet::run(int)")
    return per_stage(ann, LMP_STAGES, LMP_RUN, n * (steps + warmup))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument(
        "--builds",
        default=None,
        help="LABEL=PYTHON,... (default: this interpreter); the first is the reference",
    )
    ap.add_argument(
        "--cases", default="pairwise,mc_explicit", help=f"comma-separated, of {', '.join(sp.CASES)}"
    )
    ap.add_argument("--n", type=int, default=2000)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--warmup", type=int, default=5)
    ap.add_argument(
        "--lammps",
        action="store_true",
        help="also count LAMMPS gran/hertz/history and pair granular on the same scene "
        "(a LAMMPS python from --lammps-python or $MCDEM_LAMMPS_PYTHON)",
    )
    ap.add_argument("--lammps-python", default=None)
    a = ap.parse_args(argv)
    eb.get_packing(a.n, 0)
    builds = (
        dict(b.split("=", 1) for b in a.builds.split(",")) if a.builds else {"": sys.executable}
    )
    cases = a.cases.split(",")
    res = {(c, b): count(py, c, a.n, a.steps, a.warmup) for c in cases for b, py in builds.items()}
    if a.lammps:
        lp = eb.find_lammps_python(a.lammps_python)
        if lp is None:
            ap.error("--lammps: no LAMMPS python found")
        for style in ("gran/hertz/history", "granular"):
            res[(f"LAMMPS {style}", "")] = count_lammps(lp, style, a.n, a.steps, a.warmup)
    stages = [
        s
        for s in dict.fromkeys((*STAGES, *LMP_STAGES, "total"))
        if any(s in r for r in res.values())
    ]
    ref = next(iter(builds))
    head = (
        ["case", "build"]
        + [f"{s}" for s in stages]
        + ([f"total / {ref}"] if len(builds) > 1 else [])
    )
    print("| " + " | ".join(head) + " |\n|" + "---|" * len(head))
    for c in cases:
        for b in builds:
            r = res[(c, b)]
            cells = [c, b] + [f"{r.get(s, 0.0):.0f}" for s in stages]
            if len(builds) > 1:
                cells.append(f"{r['total'] / res[(c, ref)]['total']:.3f}")
            print("| " + " | ".join(cells) + " |")
    for (c, _), r in res.items():
        if c.startswith("LAMMPS"):
            cells = (
                [c, "-"]
                + [f"{r.get(s, 0.0):.0f}" for s in stages]
                + (["-"] if len(builds) > 1 else [])
            )
            print("| " + " | ".join(cells) + " |")
    print(
        f"\ninstructions per particle and step (callgrind, inclusive), N = {a.n}, "
        f"phi = {eb.PHI}, 1 thread, {a.warmup} + {a.steps} steps"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
