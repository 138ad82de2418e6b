"""The stress of a scene with walls is divided by the volume the walls and periodic axes
enclose now, not by the initial box: a compression run as a scene file (``mcdem run``) and the
same compression run by the compression protocol (``mcdem compress``'s
``uniaxial_compression``) agree on sigma_zz at the same phi, and both agree with the piston's
force over its area."""

from __future__ import annotations

import textwrap

import numpy as np
import pytest

import mcdem
from mcdem.scenes.compression import compression_scene, uniaxial_compression
from mcdem.scenes.scene_file import build_simulation, load_scene, run_scene

SPEED, STEPS = 0.05, 6000

SCENE = f"""
[scene]
name = "piston"
[box]
upper = [0.06, 0.06, 1.0]
[material]
youngs_modulus = 2.0e5
poisson_ratio = 0.45
density = 1000.0
[contact]
normal = "hertz"
restitution = 0.3
[particles.generate]
n = 150
phi = 0.55
diameter = 0.01
std_diameter = 0.0005
seed = 2
[[walls]]
face = "x-"
[[walls]]
face = "x+"
[[walls]]
face = "y-"
[[walls]]
face = "y+"
[[walls]]
face = "z-"
[[walls]]
face = "z+"
velocity = [0.0, 0.0, -{SPEED}]
[run]
steps = {STEPS}
dt = 2.0e-5
[output]
observables_every = {STEPS}
"""


def test_enclosed_volume_follows_the_walls():
    box = mcdem.Box((0, 0, 0), (1.0, 2.0, 3.0), (True, False, False))
    sim = mcdem.Simulation(box, mcdem.ContactModel(), 1e-5)
    assert sim.enclosed_volume() == pytest.approx(6.0)
    sim.add_wall((0, 0, 0.5), (0, 0, 1))  # floor at 0.5
    sim.add_wall((0, 0, 2.5), (0, 0, -1))  # ceiling at 2.5
    sim.add_wall((0.3, 0, 0), (1, 0, 0))  # on the periodic axis: bounds nothing
    sim.add_wall((0, 0, 0), (0, 1, 1))  # inclined: bounds nothing
    assert sim.enclosed_volume() == pytest.approx(1.0 * 2.0 * 2.0)
    sim.set_wall_point(1, (0, 0, 1.5))
    assert sim.enclosed_volume() == pytest.approx(1.0 * 2.0 * 1.0)
    assert sim.observables()["volume"] == pytest.approx(2.0)
    sim.set_wall_point(1, (0, 0, 0.4))
    with pytest.raises(mcdem.InputError, match="walls along z enclose no volume"):
        sim.enclosed_volume()


def test_scene_file_and_compression_protocol_agree_on_the_stress(tmp_path):
    path = tmp_path / "piston.toml"
    path.write_text(textwrap.dedent(SCENE))
    scene = load_scene(path)
    start = build_simulation(scene)
    h0 = float(start.wall_point(5)[2])
    res = run_scene(scene, out=tmp_path / "run")
    final = res["final"]
    sim = mcdem.Simulation.load(tmp_path / "run" / "checkpoint.h5")
    h = float(sim.wall_point(5)[2])
    assert h0 - h == pytest.approx(SPEED * STEPS * 2.0e-5, rel=1e-9)
    area = 0.06 * 0.06
    piston = sim.wall_forces()[5][2] / area
    assert final["volume"] == pytest.approx(area * h, rel=1e-12)  # not the start box A h0
    assert h / h0 < 0.87  # a compression in which the two volumes differ by > 13 %
    # the virial over the enclosed volume is the boundary stress (quasi-static: a few %)
    assert final["szz"] == pytest.approx(piston, rel=0.05)

    # the compression protocol from the same particles, to the same height, at the same speed
    x, r = np.array(start.state.positions), np.array(start.state.radii)
    mat = mcdem.Material(2.0e5, 0.45, 1000.0)
    cs = compression_scene(x, r, (0.06, 0.06), h0, mat, mcdem.ContactModel(restitution=0.3), 2.0e-5)
    curve = uniaxial_compression(cs, end_height=h, speed=SPEED, samples=1)
    assert curve.phi[-1] == pytest.approx(
        float(np.sum(4 / 3 * np.pi * r**3)) / (area * h), rel=1e-9
    )
    assert final["szz"] == pytest.approx(curve.stress[-1], rel=0.05)
    assert curve.info["physics"]["model"]["restitution"] == 0.3
