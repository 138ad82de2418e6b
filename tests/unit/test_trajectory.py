"""Trajectory output and the run hook: ``Simulation.run(every=K, callback=f)`` calls f at
every multiple of K; ``TrajectoryWriter`` writes LAMMPS dumps (read back, with boundary
flags, forces and spins) and ParaView collections (particles + contact network); an
independent reader (OVITO, optional) reads the dump."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest

import mcdem
from mcdem.io import TrajectoryWriter, read_lammps_dump
from mcdem.scenes.packing import periodic_packing

MAT = mcdem.Material(youngs_modulus=1.0e6, poisson_ratio=0.3, density=1000.0)


def sheared_box():
    pk = periodic_packing(120, 0.62, diameter=0.02, seed=3)
    sim = mcdem.Simulation(
        mcdem.Box(pk.lower, pk.upper, pk.periodic, shear_rate=2.0),
        mcdem.ContactModel(restitution=0.5, friction=0.3),
        dt=2e-5,
        force_dt=True,
    )
    sim.add_particles(pk.positions, pk.radii, MAT, ids=np.arange(120) * 10 + 7)
    sim.state.velocities[:, 0] += 2.0 * np.asarray(sim.state.positions)[:, 1]
    return sim


def walled_box():
    sim = mcdem.Simulation(
        mcdem.Box((0, 0, 0), (0.1, 0.1, 0.1)),
        mcdem.ContactModel(restitution=0.5),
        dt=1e-5,
        gravity=(0, 0, -9.81),
    )
    sim.add_wall((0, 0, 0), (0, 0, 1))
    g = (np.indices((3, 3, 2)).reshape(3, -1).T + 0.5) * 0.025
    sim.add_particles(g, np.full(len(g), 0.01), MAT)
    return sim


def test_callback_is_called_at_multiples_of_every():
    sim = sheared_box()
    seen = []
    sim.run(350, every=100, callback=lambda s: seen.append(s.step))
    assert seen == [100, 200, 300]
    sim.run(
        120, every=100, callback=[lambda s: seen.append(s.step), lambda s: seen.append(-s.step)]
    )
    assert seen[3:] == [400, -400]  # the step counter, not the steps of this call


def test_callback_may_change_the_simulation():
    sim = walled_box()
    sim.run(200, every=50, callback=lambda s: s.state.velocities.__setitem__(slice(None), 0.0))
    assert np.all(sim.state.velocities == 0.0)


@pytest.mark.parametrize(
    "kw",
    [
        dict(every=10),
        dict(callback=print, every=0),
        dict(callback=3, every=5),
        dict(callback=print, every=2.5),
    ],
)
def test_bad_hook_arguments(kw):
    with pytest.raises(mcdem.InputError):
        sheared_box().run(10, **kw)


def test_lammps_dump_frames_hold_the_state(tmp_path):
    sim = sheared_box()
    want = {}
    with TrajectoryWriter(tmp_path / "t.lammpstrj", every=50) as dump:

        def keep(s):
            want[s.step] = {k: np.array(v) for k, v in s.state.snapshot().items()}

        sim.run(200, callback=[dump, keep])
    frames = read_lammps_dump(tmp_path / "t.lammpstrj")
    assert [f.step for f in frames] == [50, 100, 150, 200]
    for f in frames:
        st = want[f.step]
        order = np.argsort(st["ids"])
        assert f.boundary == ("pp", "pp", "pp")
        np.testing.assert_array_equal(f.columns["id"], st["ids"][order])
        np.testing.assert_array_equal(f.positions, st["positions"][order])
        np.testing.assert_array_equal(
            np.column_stack([f.columns[c] for c in ("fx", "fy", "fz")]), st["forces"][order]
        )
        np.testing.assert_array_equal(f.columns["omegaz"], st["angular_velocities"][order, 2])
        np.testing.assert_array_equal(f.columns["radius"], st["radii"][order])
        assert np.abs(f.columns["fx"]).max() > 0


def test_walled_box_has_fixed_boundary_flags(tmp_path):
    sim = walled_box()
    with TrajectoryWriter(tmp_path / "w.dump") as dump:
        sim.run(20, every=10, callback=dump)
    assert read_lammps_dump(tmp_path / "w.dump")[0].boundary == ("ff", "ff", "ff")


def test_pvd_collection_with_contact_network(tmp_path):
    meshio = pytest.importorskip("meshio")
    sim = sheared_box()
    path = tmp_path / "traj.pvd"
    with TrajectoryWriter(path, contacts=True) as w:
        sim.run(100, every=50, callback=w)
    root = ET.parse(path).getroot()
    files = [d.get("file") for d in root.iter("DataSet")]
    assert files == ["traj/traj_000000.vtu", "traj/traj_000001.vtu"]
    m = meshio.read(tmp_path / files[-1])
    c = sim.contacts()
    pp = np.asarray(c["j"]) >= 0
    lines = m.cells_dict["line"]
    assert lines.shape == (int(pp.sum()), 2)
    np.testing.assert_array_equal(m.points[:120], sim.state.positions)
    fn = m.cell_data_dict["normal_force"]["line"]
    want = np.abs(np.einsum("ij,ij->i", np.asarray(c["force"])[pp], np.asarray(c["normal"])[pp]))
    np.testing.assert_allclose(fn, want, rtol=1e-12)
    # every line has the contact's length (its partner, or the partner's periodic image)
    length = np.linalg.norm(m.points[lines[:, 0]] - m.points[lines[:, 1]], axis=1)
    np.testing.assert_allclose(
        length, np.linalg.norm(np.asarray(c["branch"])[pp], axis=1), rtol=1e-12
    )
    np.testing.assert_array_equal(m.point_data["radius"][:120], sim.state.radii)


def test_writer_rejects_bad_paths(tmp_path):
    with pytest.raises(mcdem.InputError, match="unknown format"):
        TrajectoryWriter(tmp_path / "t.xyz")
    with pytest.raises(mcdem.InputError, match="does not exist"):
        TrajectoryWriter(tmp_path / "missing" / "t.dump")
    with pytest.raises(mcdem.InputError, match="pvd"):
        TrajectoryWriter(tmp_path / "t.dump", contacts=True)


def test_ovito_reads_the_dump(tmp_path):
    """Optional independent reader (``pip install ovito``)."""
    io = pytest.importorskip("ovito.io")
    sim = sheared_box()
    with TrajectoryWriter(tmp_path / "t.lammpstrj") as dump:
        sim.run(100, every=50, callback=dump)
    pipe = io.import_file(str(tmp_path / "t.lammpstrj"))
    assert pipe.source.num_frames == 2
    data = pipe.compute(1)
    order = np.argsort(sim.state.ids)
    np.testing.assert_allclose(
        np.asarray(data.particles.positions), sim.state.positions[order], rtol=0, atol=1e-12
    )
    np.testing.assert_allclose(np.asarray(data.particles["Radius"]), sim.state.radii[order])
    assert tuple(data.cell.pbc) == (True, True, True)


SHEAR = dict(
    phi=0.62,
    shear_rate_star=0.02,
    n=200,
    pre_strain=0.1,
    window_strain=0.05,
    max_transient_strain=0.1,
    sample_strain=0.1,
    samples_per_strain=100,
)


@pytest.mark.filterwarnings("ignore:shear run")
def test_interrupted_shear_run_resumes_its_trajectory(tmp_path):
    """``mcdem shear --dump``: a run interrupted after a checkpoint and resumed writes the same
    dump, byte for byte, as an uninterrupted one (frames after the checkpoint are dropped and
    written again, none twice)."""
    from mcdem.scenes.shear import ShearParams, run_shear

    p = ShearParams(**SHEAR)
    ref = TrajectoryWriter(tmp_path / "ref.lammpstrj", every=10)
    run_shear(p, tmp_path / "a", checkpoint_strain=0.05, packing_dir=tmp_path, trajectory=ref)

    def stop(strain, phase, sample):
        if strain > 0.18:
            raise KeyboardInterrupt

    cut = tmp_path / "b" / "t.lammpstrj"
    cut.parent.mkdir()
    with pytest.raises(KeyboardInterrupt):
        run_shear(
            p,
            tmp_path / "b",
            checkpoint_strain=0.05,
            packing_dir=tmp_path,
            trajectory=TrajectoryWriter(cut, every=10),
            log=stop,
        )
    run_shear(
        p,
        tmp_path / "b",
        checkpoint_strain=0.05,
        packing_dir=tmp_path,
        trajectory=TrajectoryWriter(cut, every=10),
    )
    steps = [f.step for f in read_lammps_dump(cut)]
    assert steps == sorted(set(steps)) and steps[0] == 0 and len(steps) > 5
    assert cut.read_bytes() == ref.path.read_bytes()


def test_compress_cli_writes_one_dump_per_model(tmp_path):
    from mcdem.cli import main

    assert (
        main(
            [
                "compress",
                "--n",
                "200",
                "--end-phi",
                "0.6",
                "--samples",
                "3",
                "--model",
                "hertz,mc",
                "--out",
                str(tmp_path),
                "--dump",
                "t.lammpstrj",
                "--dump-every",
                "200",
                "--no-progress",
            ]
        )
        == 0
    )
    for m in ("hertz", "mc"):
        frames = read_lammps_dump(tmp_path / f"t_{m}.lammpstrj")
        assert frames[0].step == 0 and all(f.step % 200 == 0 for f in frames) and len(frames) > 2
        assert frames[0].boundary == ("ff",) * 3
    assert main(["compress", "--n", "200", "--out", str(tmp_path), "--dump", "t.xyz"]) == 2
