"""Every result file says what it holds and what made it: each HDF5 dataset of the results of
``mcdem compress``, ``mcdem shear`` and ``mcdem run`` has a ``units`` attribute, each CSV a
``# units:`` line, and each result carries the physics (material, contact model, dt, box,
walls) and the mcdem version; ``--packing FILE`` records the file's SHA-256 and uses the
file's own box (the measured hydrogel514 packing keeps its container)."""

from __future__ import annotations

import hashlib
import json

import h5py
import numpy as np
import pytest

from mcdem.cli import main
from mcdem.io import write_lammps_data
from mcdem.scenes.packing import box_packing

CHECKPOINTS = ("checkpoint",)  # the checkpoint format is documented in mcdem.engine.checkpoint


def _walk_results(folder):
    """(HDF5 datasets without units, CSV files without a units line) of a result folder."""
    no_units, no_csv_units = [], []
    for f in sorted(folder.rglob("*.h5")):
        if f.name.startswith(CHECKPOINTS):
            continue
        with h5py.File(f, "r") as h:
            h.visititems(
                lambda name, obj, f=f: (
                    no_units.append(f"{f.name}:{name}")
                    if isinstance(obj, h5py.Dataset) and "units" not in obj.attrs
                    else None
                )
            )
    for f in sorted(folder.rglob("*.csv")):
        if not f.read_text().splitlines()[1].startswith("# units:"):
            no_csv_units.append(f.name)
    return no_units, no_csv_units


def test_compress_from_a_data_file_uses_its_box_and_records_it(tmp_path):
    pk = box_packing(60, 0.45, (0.05, 0.04), 0.008, seed=1)
    lo = np.array([-0.01, 0.02, 0.0])  # a box not at the origin
    data = tmp_path / "p.data"
    write_lammps_data(data, pk.positions + lo, pk.radii, 1000.0, lo, lo + np.asarray(pk.upper))
    out = tmp_path / "out"
    argv = ["compress", "--packing", str(data), "--end-phi", "0.5", "--samples", "2"]
    assert main([*argv, "--out", str(out), "--no-progress"]) == 0
    with h5py.File(out / "compress.h5", "r") as f:
        assert f.attrs["mcdem_version"] and "git_commit" in f.attrs
        info = json.loads(f["hertz"].attrs["info"])
    assert info["input"] == {
        "packing": str(data),
        "sha256": hashlib.sha256(data.read_bytes()).hexdigest(),
        "container": "the data file's box",
    }
    walls = info["physics"]["walls"]
    assert walls[1]["point"][0] == pytest.approx(0.05) and walls[3]["point"][1] == pytest.approx(
        0.04
    )
    assert info["physics"]["materials"][0]["youngs_modulus"] > 0
    assert info["physics"]["model"]["normal"]["law"] == "hertz"
    assert _walk_results(out) == ([], [])
    csv = (out / "compress_hertz.csv").read_text().splitlines()
    assert any(line.startswith("# info: ") and '"physics"' in line for line in csv[:4])


@pytest.mark.filterwarnings("ignore:shear run")
def test_shear_and_run_results_have_units_and_physics(tmp_path):
    argv = ["shear", "--phi", "0.62", "--shear-rate-star", "0.02", "--n", "150"]
    argv += ["--pre-strain", "0.05", "--window-strain", "0.05", "--max-transient-strain", "0.05"]
    argv += ["--strain", "0.05", "--out", str(tmp_path / "s"), "--no-progress"]
    assert main(argv) == 0
    assert (
        main(["run", "bed", "--steps", "200", "--out", str(tmp_path / "r"), "--no-progress"]) == 0
    )
    for d in ("s", "r"):
        assert _walk_results(tmp_path / d) == ([], []), d
    with h5py.File(tmp_path / "s" / "series.h5", "r") as f:
        assert json.loads(f.attrs["physics"])["mcdem_version"]
    head = (tmp_path / "r" / "observables.csv").read_text().splitlines()[:5]
    assert any(h.startswith("# physics: ") for h in head)
