#!/usr/bin/env python
"""LAMMPS side of ``tests/scenes/shear/test_lammps_crosscheck.py``: simple shear of a periodic
frictional Hertz packing in a deforming triclinic box.

Runs under the python of a separate venv holding the PyPI ``lammps`` wheel (never a project
dependency; see ``benchmarks/README.md``)::

    $MCDEM_LAMMPS_PYTHON benchmarks/lammps_shear.py --data packing.data --length 9.30 \\
        --shear-rate 0.01 --dt 0.11 --steps 36000 --every 90 --skin 0.1 \\
        --youngs 1 --poisson 0.3 --friction 0.3 --tsuji-e 0.6013 --tangential-damping 0.9075 \\
        --out series.json

Standard library only. Writes a LAMMPS input, runs the wheel's ``lmp`` executable (the
``lammps_paths`` helper of ``lammps_granular.py``: the mpich wheel's ``libmpi.so.12`` goes on
``LD_LIBRARY_PATH``; one MPI rank, one OpenMP thread, no ``mpiexec``) and writes the thermo
series as JSON: ``strain``, ``p``, ``pxx`` .. ``pyz`` (compute pressure with the
peculiar-velocity temperature ``temp/deform``), ``Z`` (``compute contact/atom`` summed / N),
with ``lammps_version`` (from the log's banner), ``input`` (the LAMMPS input script, data
file by name) and ``provenance``: the UTC date, this script and its arguments (data and output
files by name), the ``lammps`` wheel version, the build (``lmp -h``: banner, git branch, OS,
compiler, MPI library, whether GRANULAR is installed), the MPI ranks and the loop time of the
run (from the log's ``Loop time of T on R procs``).

Set-up: ``atom_style sphere``, the box made triclinic after ``read_data``, ``velocity ramp``
on the linear profile v_x = G (y - y_lo), ``fix deform 1 xy erate G remap v`` (flow x,
gradient y: mcdem's Lees–Edwards convention), ``fix nve/sphere``, ``pair_style granular`` with
``hertz/material E e_L nu tangential mindlin NULL x_t mu damping tsuji``. With ``damping
tsuji`` the second coefficient e_L only selects Tsuji's fitted alpha(e_L) of
F_d = -alpha sqrt(m* F_n/delta) v_n; the caller passes the e_L whose alpha equals mcdem's
exact damping (the test documents the mapping). ``x_t`` scales the tangential damping
(LAMMPS: x_t * the normal prefactor).
"""

from __future__ import annotations

import argparse
import datetime
import importlib.metadata
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

from lammps_granular import lammps_paths, run_lammps

INPUT = """\
units           si
atom_style      sphere
atom_modify     map array
boundary        p p p
comm_modify     vel yes
read_data       {data}
change_box      all triclinic
pair_style      granular
pair_coeff      * * hertz/material {E!r} {e!r} {nu!r} tangential mindlin NULL {xt!r} {mu!r} damping tsuji
neighbor        {skin!r} bin
neigh_modify    delay 0 every 1 check yes
velocity        all ramp vx 0.0 {vtop!r} y 0.0 {L!r} sum no units box
fix             integrate all nve/sphere
fix             shear all deform 1 xy erate {G!r} remap v
compute         tdef all temp/deform
compute         press all pressure tdef
compute         cont all contact/atom
compute         zsum all reduce sum c_cont
timestep        {dt!r}
thermo_style    custom step c_press c_press[1] c_press[2] c_press[3] c_press[4] c_press[5] c_press[6] c_zsum
thermo_modify   lost error norm no flush yes format float %.12g
thermo          {every}
run             {steps}
"""  # noqa: E501 - a LAMMPS input: one command per line, kept verbatim

COLS = ("step", "p", "pxx", "pyy", "pzz", "pxy", "pxz", "pyz", "zsum")


def lmp_command() -> tuple[list[str], dict]:
    env = dict(os.environ)
    env["OMP_NUM_THREADS"] = "1"
    try:
        lmp, _, lib = lammps_paths()
        if lmp.exists():
            env["LD_LIBRARY_PATH"] = f"{lib}:{env.get('LD_LIBRARY_PATH', '')}"
            return [str(lmp)], env
    except SystemExit:
        pass
    exe = shutil.which("lmp") or shutil.which("lmp_serial")
    if exe is None:
        raise SystemExit("no LAMMPS executable found")
    return [exe], env


def build_info(cmd: list[str], env: dict) -> dict:
    """What ``lmp -h`` says about the executable's build (the lines that identify it)."""
    try:
        res = subprocess.run(cmd + ["-h"], capture_output=True, text=True, env=env, timeout=60)
        lines = [ln.rstrip() for ln in res.stdout.splitlines()]
    except (OSError, subprocess.SubprocessError) as exc:
        return {"error": f"{type(exc).__name__}: {exc}"}
    keep = ("Large-scale Atomic", "Git info", "OS:", "Compiler:", "C++ standard:", "MPI v")
    info = {"lines": [ln.strip() for ln in lines if ln.strip().startswith(keep)]}
    if "Installed packages:" in lines:
        pk = lines[lines.index("Installed packages:") + 1 :]
        names = " ".join(pk[: next((k for k, ln in enumerate(pk) if k and not ln), len(pk))])
        info["GRANULAR_installed"] = "GRANULAR" in names.split()
    return info


def parse_thermo(text: str) -> dict:
    rows, on = [], False
    for ln in text.splitlines():
        s = ln.split()
        if s[:1] == ["Step"]:
            on = True
            continue
        if on and ln.startswith("Loop time"):
            on = False
            continue
        if on and len(s) == len(COLS):
            try:
                rows.append([float(v) for v in s])
            except ValueError:
                pass
    return {c: [r[k] for r in rows] for k, c in enumerate(COLS)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    for name in (
        "length",
        "shear-rate",
        "dt",
        "skin",
        "youngs",
        "poisson",
        "friction",
        "tsuji-e",
        "tangential-damping",
    ):
        ap.add_argument(f"--{name}", type=float, required=True)
    ap.add_argument("--data", required=True, help="atom_style sphere data file, box [0, L)^3")
    ap.add_argument("--steps", type=int, required=True)
    ap.add_argument("--every", type=int, required=True, help="thermo output interval [steps]")
    ap.add_argument("--out", required=True, help="JSON series file")
    ap.add_argument("--keep-log", default=None)
    a = ap.parse_args(argv)

    cmd, env = lmp_command()
    started = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
    script = INPUT.format(
        data=Path(a.data).resolve(),
        E=a.youngs,
        e=a.tsuji_e,
        nu=a.poisson,
        xt=a.tangential_damping,
        mu=a.friction,
        skin=a.skin,
        vtop=a.shear_rate * a.length,
        L=a.length,
        G=a.shear_rate,
        dt=a.dt,
        every=a.every,
        steps=a.steps,
    )
    text = run_lammps(cmd, env, script, "lmp_shear_", a.keep_log, err_tail=2000)
    if text is None:
        return 1
    s = parse_thermo(text)
    m = re.search(r"(\d+) atoms", text)
    n = int(m.group(1)) if m else 0
    if not s["step"] or n == 0:
        print("could not parse the LAMMPS log", file=sys.stderr)
        return 1
    s["strain"] = [st * a.dt * a.shear_rate for st in s["step"]]
    s["Z"] = [z / n for z in s["zsum"]]
    s["n"] = n
    v = re.search(r"LAMMPS \((.+?)\)", text)
    s["lammps_version"] = v.group(1) if v else "unknown"
    s["input"] = script.replace(str(Path(a.data).resolve()), Path(a.data).name)
    loop = re.search(r"Loop time of (\S+) on (\d+) procs", text)
    args = list(sys.argv[1:] if argv is None else argv)
    for k, v in enumerate(args[:-1]):  # files by name: the record does not name this machine
        if v in ("--data", "--out", "--keep-log"):
            args[k + 1] = Path(args[k + 1]).name
    try:
        wheel = importlib.metadata.version("lammps")
    except importlib.metadata.PackageNotFoundError:
        wheel = None
    s["provenance"] = {
        "date_utc": started,
        "script": "benchmarks/lammps_shear.py",
        "arguments": args,
        "lammps_wheel": wheel,
        "lammps_build": build_info(cmd, env),
        "mpi_ranks": int(loop.group(2)) if loop else None,
        "omp_threads": int(env.get("OMP_NUM_THREADS", "1")),
        "loop_time_s": float(loop.group(1)) if loop else None,
    }
    Path(a.out).write_text(json.dumps(s))
    return 0


if __name__ == "__main__":
    sys.exit(main())
