"""The README's scene file runs as written (``mcdem run scene.toml``), to the end, and does
what its comments say: the piston moves 14 mm in 10,000 steps and phi goes from 0.55 to ~0.67."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

import mcdem
from mcdem.scenes.scene_file import build_simulation, load_scene, run_scene

README = Path(__file__).resolve().parents[1] / "README.md"


def test_readme_scene_runs_as_written(tmp_path):
    blocks = re.findall(r"```toml\n(.*?)```", README.read_text(), flags=re.S)
    assert len(blocks) == 1, "the README has one scene file"
    path = tmp_path / "scene.toml"
    path.write_text(blocks[0])
    scene = load_scene(path)
    start = build_simulation(scene)
    vol = float(np.sum(4 / 3 * np.pi * start.state.radii**3))
    area = 0.05 * 0.05
    h0 = float(start.wall_point(5)[2])
    assert vol / (area * h0) == pytest.approx(0.55, rel=1e-9)
    res = run_scene(scene, out=tmp_path / "out")  # every step, as written
    assert res["steps"] == 10000
    sim = mcdem.Simulation.load(tmp_path / "out" / "checkpoint.h5")
    h = float(sim.wall_point(5)[2])
    assert h0 - h == pytest.approx(0.014, rel=0.05)
    assert vol / (area * h) == pytest.approx(0.67, abs=0.01)
    assert sim.state.n == 400 and res["final"]["pressure"] > 0
