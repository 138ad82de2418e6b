"""A scene file, written and run from Python (the same as ``mcdem run SCENE.toml``).

What it shows: the TOML scene format (``mcdem.scenes.scene_file``): a box, a material, a
frictional Hertz contact model with the advanced multi-contact correction, generated
particles, walls on the six faces with a moving piston, gravity, and the outputs (observables
every 100 steps as CSV and PNG, a LAMMPS dump). Only what the scene names is switched on.

    python examples/scene_file.py            # then: mcdem run examples_out/piston.toml
"""

from __future__ import annotations

import sys
from pathlib import Path

from mcdem.scenes.scene_file import load_scene, run_scene

SCENE = """
[scene]
name = "piston"

[box]
lower = [0.0, 0.0, 0.0]
upper = [0.08, 0.08, 1.0]             # the height follows from phi

[material]
youngs_modulus = 5.0e5
poisson_ratio = 0.45
density = 1100.0

[contact]
normal = "hertz"
restitution = 0.4
friction = 0.2
[contact.multicontact]
gamma = 1.0
mpr = 0.1

[particles.generate]
n = {n}
phi = 0.60
diameter = 0.01
std_diameter = 0.0005
seed = 4

[[walls]]
face = "z-"
[[walls]]
face = "z+"
velocity = [0.0, 0.0, -0.01]
[[walls]]
face = "x-"
[[walls]]
face = "x+"
[[walls]]
face = "y-"
[[walls]]
face = "y+"

[run]
steps = {steps}
gravity = [0.0, 0.0, -9.81]

[output]
dump = "piston.lammpstrj"
dump_every = 1000
observables_every = 100
"""


def main(quick: bool = False, out: Path = Path("examples_out")) -> dict:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "piston.toml"
    path.write_text(SCENE.format(n=150 if quick else 600, steps=1000 if quick else 8000))
    res = run_scene(load_scene(path), out=out)
    f = res["final"]
    print(
        f"{res['n']} spheres, {res['steps']} steps: p = {f['pressure']:.3g} Pa, "
        f"Z = {f['coordination']:.2f}; wrote {', '.join(res['files'])}"
    )
    return res


if __name__ == "__main__":
    main(quick="--quick" in sys.argv)
