"""Every example in examples/ runs at reduced size and gives its one number (scikit-fem's
tests/test_examples.py idea: examples cannot silently rot)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def load(name: str):
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert mod.__doc__ and "What it shows" in mod.__doc__
    return mod


def test_every_example_is_tested():
    tested = {
        "hydrogel_compression",
        "sheared_bed_for_ovito",
        "restitution_collision",
        "custom_protocol",
        "read_liggghts_data",
        "scene_file",
    }
    assert {p.stem for p in EXAMPLES.glob("*.py")} == tested


def test_hydrogel_compression(tmp_path):
    r = load("hydrogel_compression").main(quick=True, out=tmp_path)
    assert r["mc_over_hertz"] > 1.2  # multi-contact stiffens the dense packing
    assert (tmp_path / "hydrogel_compression.png").is_file()


def test_sheared_bed_for_ovito(tmp_path):
    from mcdem.io import read_lammps_dump

    r = load("sheared_bed_for_ovito").main(quick=True, out=tmp_path)
    assert r["frames"] == 6 and r["pressure"] > 0 and r["strain"] == pytest.approx(1.0)
    frames = read_lammps_dump(tmp_path / "sheared_bed.lammpstrj")
    assert len(frames) == 6 and frames[0].step == 0  # the initial state, then every 200 steps
    assert frames[-1].tilt[0] != 0.0  # the Lees–Edwards cell is triclinic
    assert (tmp_path / "sheared_bed.pvd").is_file()


def test_restitution_collision():
    assert load("restitution_collision").main(quick=True)["max_error"] < 1e-3


def test_custom_protocol(tmp_path):
    r = load("custom_protocol").main(quick=True, out=tmp_path)
    assert r["max_force"] > 0 and r["dissipated"] > 0  # a hysteresis loop dissipates


def test_read_liggghts_data(tmp_path):
    r = load("read_liggghts_data").main(quick=True, out=tmp_path)
    assert r["n"] == 48 and r["floor_over_weight"] == pytest.approx(1.0, abs=0.005)


def test_scene_file(tmp_path):
    r = load("scene_file").main(quick=True, out=tmp_path)
    assert r["final"]["coordination"] > 2 and (tmp_path / "observables.csv").is_file()
