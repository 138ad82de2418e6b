#!/usr/bin/env python
"""LAMMPS side of ``engine_bench.py``: the same periodic Hertz + friction box in LAMMPS.

Runs under the python of a separate venv holding the PyPI ``lammps`` wheel (never a project
dependency)::

    python3 -m venv ../lmp && ../lmp/bin/pip install "lammps[mpi]"
    export MCDEM_LAMMPS_PYTHON=$PWD/../lmp/bin/python
    $MCDEM_LAMMPS_PYTHON benchmarks/lammps_granular.py --data packing.data --dt 1e-5 --skin 1e-4 \\
        --steps 1000 --ranks 1

It uses only the standard library: it writes a LAMMPS input, runs the wheel's ``lmp``
executable (under the wheel's ``mpiexec`` for ``--ranks`` > 1: the granular pair style has no
OpenMP variant, so LAMMPS' parallelism here is MPI) and parses the ``Loop time`` and
``Neighbor list builds`` lines. Prints one JSON line.

Model (``--style granular``, the default): ``pair_style granular`` with
``hertz/material E e nu`` (e is the restitution because of ``damping tsuji``),
``tangential mindlin NULL 1.0 mu`` (k_t = 8 G* a from the material, tangential damping ratio
1), no rolling/twisting resistance; ``fix nve/sphere``; ``neighbor SKIN bin`` with
``neigh_modify delay 0 every 1 check yes`` (rebuild when an atom moved more than skin/2: the
same rule as mcdem's 2 d_max >= skin).

``--style gran/hertz/history`` runs LAMMPS's fastest granular style instead (the peer the
performance targets name): ``pair_style gran/hertz/history Kn Kt gamma_n gamma_t mu 1`` with
Kn = 4/3 E* (so that its F_n = Kn sqrt(R* delta) delta is the same Hertz force), Kt = 2/7 Kn,
gamma_n = 0.2 / dt and gamma_t = gamma_n / 2. The damping constants are for timing only (not
matched to e, which does not change the work per contact); the pairs and contacts are those
of the same packing.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import re
import shlex
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path


def find_lammps_python(arg: str | None = None, include_current: bool = False) -> str | None:
    """A Python interpreter that can import ``lammps``, or None: ``arg`` if given, else (with
    ``include_current``) this interpreter, then ``$MCDEM_LAMMPS_PYTHON``."""
    if arg is None and include_current and importlib.util.find_spec("lammps") is not None:
        return sys.executable
    cand = [arg] if arg else [os.environ.get("MCDEM_LAMMPS_PYTHON")]
    for c in cand:
        if c and Path(c).exists():
            ok = subprocess.run(
                [c, "-c", "import importlib.util as u; assert u.find_spec('lammps')"],
                capture_output=True,
            )
            if ok.returncode == 0:
                return c
    return None


INPUT = """\
units           si
atom_style      sphere
atom_modify     map array
boundary        p p p
comm_modify     vel yes
read_data       {data}
{pair}
neighbor        {skin!r} bin
neigh_modify    delay 0 every 1 check yes
fix             integrate all nve/sphere
timestep        {dt!r}
thermo          0
thermo_modify   lost error
run             {warmup}
{runs}
"""

LOOP = re.compile(r"Loop time of (\S+) on (\d+) procs for (\d+) steps with (\d+) atoms")
BUILDS = re.compile(r"Neighbor list builds = (\d+)")


def lammps_paths() -> tuple[Path, Path, Path]:
    """(lmp executable, mpiexec, the venv's lib dir holding libmpi) of this python's venv."""
    spec = importlib.util.find_spec("lammps")
    if spec is None or not spec.submodule_search_locations:
        raise SystemExit("the `lammps` package is not installed in this python")
    pkg = Path(list(spec.submodule_search_locations)[0])
    lmp = pkg / "lmp"
    venv = Path(sys.prefix)
    return lmp, venv / "bin" / "mpiexec", venv / "lib"


def run_lammps(
    cmd: list, env: dict, script: str, prefix: str, keep_log=None, err_tail: int = 1000
) -> str | None:
    """Run LAMMPS (``cmd`` + ``-in/-log/-screen none``) on ``script`` in a temporary folder and
    return its log text; on failure print its last ERROR line (or the stderr tail) and return
    None. ``keep_log``: copy the log there."""
    with tempfile.TemporaryDirectory(prefix=prefix) as tmp:
        inp, log = Path(tmp) / "in.lammps", Path(tmp) / "log.lammps"
        inp.write_text(script)
        res = subprocess.run(
            cmd + ["-in", str(inp), "-log", str(log), "-screen", "none"],
            capture_output=True,
            text=True,
            env=env,
            cwd=tmp,
        )
        text = log.read_text() if log.exists() else ""
    if keep_log:
        Path(keep_log).write_text(text)
    if res.returncode != 0:
        err = [ln for ln in text.splitlines() if "ERROR" in ln] or [res.stderr[-err_tail:]]
        print(err[-1], file=sys.stderr)
        return None
    return text


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--data", required=True, help="atom_style sphere data file (with Velocities)")
    ap.add_argument("--dt", type=float, required=True)
    ap.add_argument("--skin", type=float, required=True)
    ap.add_argument("--steps", type=int, required=True, help="steps per timed run")
    ap.add_argument("--warmup", type=int, default=100)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--ranks", type=int, default=1, help="MPI ranks (1 = no mpiexec)")
    ap.add_argument("--youngs", type=float, required=True)
    ap.add_argument("--poisson", type=float, required=True)
    ap.add_argument("--restitution", type=float, required=True)
    ap.add_argument("--friction", type=float, required=True)
    ap.add_argument("--keep-log", default=None, help="copy the LAMMPS log here")
    ap.add_argument(
        "--wrap",
        default=None,
        help="command prefix for the LAMMPS run, e.g. a valgrind call (instr_profile.py)",
    )
    ap.add_argument(
        "--style",
        choices=["granular", "gran/hertz/history"],
        default="granular",
        help="LAMMPS pair style (default: %(default)s)",
    )
    a = ap.parse_args(argv)

    lmp, mpiexec, lib = lammps_paths()
    env = dict(os.environ)
    env["LD_LIBRARY_PATH"] = (
        f"{lib}:{env.get('LD_LIBRARY_PATH', '')}"  # libmpi.so.12 of the mpich wheel
    )
    env["OMP_NUM_THREADS"] = "1"
    cmd = [str(lmp)] if a.ranks <= 1 else [str(mpiexec), "-n", str(a.ranks), str(lmp)]
    if a.wrap:
        cmd = shlex.split(a.wrap) + cmd
    if a.style == "granular":
        pair = (
            "pair_style      granular\n"
            f"pair_coeff      * * hertz/material {a.youngs!r} {a.restitution!r} {a.poisson!r} "
            f"tangential mindlin NULL 1.0 {a.friction!r} damping tsuji"
        )
    else:
        kn = 4.0 / 3.0 * a.youngs / (2.0 * (1.0 - a.poisson**2))
        gn = 0.2 / a.dt
        pair = (
            f"pair_style      gran/hertz/history {kn!r} {2.0 / 7.0 * kn!r} {gn!r} {0.5 * gn!r} "
            f"{a.friction!r} 1\npair_coeff      * *"
        )
    script = INPUT.format(
        data=a.data,
        pair=pair,
        skin=a.skin,
        dt=a.dt,
        warmup=a.warmup,
        runs="\n".join(f"run             {a.steps}" for _ in range(a.repeats)),
    )
    text = run_lammps(cmd, env, script, "lmp_gran_", a.keep_log)
    if text is None:
        return 1
    loops = LOOP.findall(text)
    builds = [int(b) for b in BUILDS.findall(text)]
    if len(loops) != a.repeats + 1 or len(builds) != a.repeats + 1:
        print("could not parse the LAMMPS log", file=sys.stderr)
        return 1
    timed = loops[1:]
    n_atoms = int(timed[0][3])
    rates = [n_atoms * int(s) / float(t) for t, _, s, _ in timed]
    print(
        json.dumps(
            {
                "engine": "lammps",
                "style": a.style,
                "ranks": a.ranks,
                "n": n_atoms,
                "steps": a.steps,
                "rates": rates,
                "median": statistics.median(rates),
                "builds_per_1000": 1000.0 * sum(builds[1:]) / (a.steps * a.repeats),
                "warmup_builds": builds[0],
            }
        )
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
