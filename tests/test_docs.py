"""The documentation builds with warnings as errors: a renamed function, a broken docstring or
a CLI option that no longer parses fails here instead of on the published site."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

DOCS = Path(__file__).resolve().parents[1] / "docs"


def test_docs_build_without_warnings(tmp_path):
    pytest.importorskip("sphinx")
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "sphinx",
            "-E",
            "-W",
            "--keep-going",
            "-q",
            "-b",
            "html",
            str(DOCS),
            str(tmp_path / "html"),
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr[-4000:]
    api = (tmp_path / "html" / "api.html").read_text()
    # autodoc really imported the package (a failed import renders an empty page).
    for name in (
        "mcdem.engine.simulation.Simulation",
        "mcdem.scenes.shear.ShearParams",
        "mcdem.rheology.pressure",
        "mcdem.io.lammps.read_lammps_data",
    ):
        assert f'id="{name}"' in api, name
    outputs = (tmp_path / "html" / "outputs.html").read_text()
    assert 'id="mcdem.io.trajectory.TrajectoryWriter"' in outputs
    scenes = (tmp_path / "html" / "scenes.html").read_text()
    assert 'id="mcdem.scenes.scene_file.load_scene"' in scenes
    cli = (tmp_path / "html" / "_generated" / "cli.html").read_text()
    for sub in (
        "mcdem compress",
        "mcdem shear",
        "mcdem calibrate",
        "mcdem campaign shear",
        "mcdem tradeoff",
    ):
        assert sub in cli, sub
    atlas = (tmp_path / "html" / "tradeoff.html").read_text()
    assert 'id="mcdem.workflows.tradeoff.stability.compress_periodic"' in atlas
    assert "quasi-static fixed point" in atlas
