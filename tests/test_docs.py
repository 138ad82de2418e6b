"""The documentation builds with every cross-reference resolved (``-n``) and warnings as
errors (``-W``): a renamed function, a broken docstring, a reference to a name that is not
documented or a CLI option that no longer parses fails here instead of on the published site.
The build writes nothing into the source tree (the command-line page is generated in memory)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

DOCS = Path(__file__).resolve().parents[1] / "docs"


def _tree(root: Path) -> dict[str, int]:
    """Every file under ``root`` (ignored ones included) and its modification time."""
    return {
        str(p.relative_to(root)): p.stat().st_mtime_ns
        for p in root.rglob("*")
        if p.is_file() and "__pycache__" not in p.parts
    }


def test_docs_build_without_warnings(tmp_path):
    pytest.importorskip("sphinx")
    before = _tree(DOCS)
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "sphinx",
            "-E",
            "-n",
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
    assert _tree(DOCS) == before, "the docs build wrote into docs/"
    html = tmp_path / "html"
    api = (html / "api.html").read_text()
    # autodoc really imported the package (a failed import renders an empty page).
    for name in (
        "mcdem.engine.simulation.Simulation",
        "mcdem.scenes.shear.ShearParams",
        "mcdem.rheology.pressure",
        "mcdem.io.lammps.read_lammps_data",
        "mcdem.io.datasets.fetch",
    ):
        assert f'id="{name}"' in api, name
    # a public re-export (mcdem.Simulation in a docstring) links to the documented definition
    state = api.split('id="mcdem.engine.state.State"')[1][:3000]
    assert 'href="#mcdem.engine.simulation.Simulation"' in state
    outputs = (html / "outputs.html").read_text()
    assert 'id="mcdem.io.trajectory.TrajectoryWriter"' in outputs
    scenes = (html / "scenes.html").read_text()
    assert 'id="mcdem.scenes.scene_file.load_scene"' in scenes
    cli = (html / "cli.html").read_text()
    for sub in (
        "mcdem compress",
        "mcdem shear",
        "mcdem calibrate",
        "mcdem campaign shear",
        "mcdem tradeoff",
        "mcdem data fetch",
    ):
        assert sub in cli, sub
    atlas = (html / "tradeoff.html").read_text()
    assert 'id="mcdem.workflows.tradeoff.stability.compress_periodic"' in atlas
    assert "quasi-static fixed point" in atlas
    # every result page, and the figures they show, are in the build
    for page in ("data", "calibration", "results_shear", "testing"):
        assert (html / f"{page}.html").is_file(), page
    for fig in ("tradeoff.png", "stability.png", "surface.png", "runaway_map.png"):
        assert list(html.rglob(fig)), fig
