"""LAMMPS data/dump readers and writers round-trip, and malformed files fail naming the line."""

import numpy as np
import pytest

from mcdem.io import read_lammps_data, read_lammps_dump, write_lammps_data, write_lammps_dump


def test_data_file_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    x = rng.random((7, 3))
    r = 0.01 + 0.001 * rng.random(7)
    write_lammps_data(tmp_path / "a.data", x, r, 11.5, (0, 0, 0), (1, 2, 3))
    d = read_lammps_data(tmp_path / "a.data")
    assert d.n == 7
    np.testing.assert_array_equal(d.positions, x)
    np.testing.assert_allclose(d.radii, r, rtol=1e-15)
    np.testing.assert_array_equal(d.box_upper, [1, 2, 3])
    assert np.all(d.densities == 11.5)


def test_data_file_errors_name_the_problem(tmp_path):
    p = tmp_path / "bad.data"
    p.write_text("x\n\n2 atoms\n\nAtoms\n\n1 1 0.02 10 0 0 0\n2 1 -0.02 10 1 0 0\n")
    with pytest.raises(ValueError, match="atom id 2 has non-positive diameter"):
        read_lammps_data(p)
    p.write_text("x\n\n2 atoms\n\nAtoms\n\n1 1 0.02 10 0 0\n")
    with pytest.raises(ValueError, match="expected 7 columns"):
        read_lammps_data(p)


def test_dump_round_trip_two_frames(tmp_path):
    rng = np.random.default_rng(1)
    x0, x1 = rng.random((5, 3)), rng.random((5, 3))
    v = rng.random((5, 3))
    r = np.full(5, 0.1)
    p = tmp_path / "t.dump"
    write_lammps_dump(p, 0, x0, r, v, (0, 0, 0), (1, 1, 1))
    write_lammps_dump(p, 10, x1, r, v, (0, 0, 0), (1, 1, 1), append=True)
    frames = read_lammps_dump(p)
    assert [f.step for f in frames] == [0, 10]
    np.testing.assert_array_equal(frames[1].positions, x1)
    np.testing.assert_array_equal(frames[0].columns["vz"], v[:, 2])
    p.write_text(p.read_text().splitlines()[0] + "\n0\nITEM: NUMBER OF ATOMS\n5\n")
    with pytest.raises(ValueError, match="malformed dump"):
        read_lammps_dump(p)
