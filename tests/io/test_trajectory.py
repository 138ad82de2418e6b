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

        keep(sim)
        sim.run(200, callback=[dump, keep])
    frames = read_lammps_dump(tmp_path / "t.lammpstrj")
    assert [f.step for f in frames] == [0, 50, 100, 150, 200]  # the initial state first
    for f in frames:
        st = want[f.step]
        order = np.argsort(st["ids"])
        assert f.boundary == ("pp", "pp", "pp")
        np.testing.assert_array_equal(f.columns["id"], st["ids"][order] + 1)  # LAMMPS: >= 1
        np.testing.assert_array_equal(f.positions, st["positions"][order])
        np.testing.assert_array_equal(
            np.column_stack([f.columns[c] for c in ("fx", "fy", "fz")]), st["forces"][order]
        )
        np.testing.assert_array_equal(f.columns["omegaz"], st["angular_velocities"][order, 2])
        np.testing.assert_array_equal(f.columns["radius"], st["radii"][order])
        assert f.step == 0 or np.abs(f.columns["fx"]).max() > 0


def test_walled_box_has_fixed_boundary_flags(tmp_path):
    sim = walled_box()
    with TrajectoryWriter(tmp_path / "w.dump") as dump:
        sim.run(20, every=10, callback=dump)
    assert read_lammps_dump(tmp_path / "w.dump")[0].boundary == ("ff", "ff", "ff")


def _contacts_in_cell(frame) -> int:
    """Overlapping pairs of a dump frame found with the frame's own cell (an independent
    reader of the triclinic convention): minimum image across y first, shifting x by the
    xy tilt, then across x and z."""
    x, r = frame.positions, frame.columns["radius"]
    L = frame.box_upper - frame.box_lower
    xy = frame.tilt[0]
    d = x[:, None, :] - x[None, :, :]
    ky = np.round(d[..., 1] / L[1])
    d[..., 0] -= ky * xy
    d[..., 1] -= ky * L[1]
    d[..., 0] -= L[0] * np.round(d[..., 0] / L[0])
    d[..., 2] -= L[2] * np.round(d[..., 2] / L[2])
    dist = np.linalg.norm(d, axis=-1)
    iu = np.triu_indices(len(r), 1)
    return int(np.sum(dist[iu] < (r[:, None] + r[None, :])[iu]))


def test_lees_edwards_dump_is_the_triclinic_cell(tmp_path):
    """The dump of a sheared box carries the Lees–Edwards offset as LAMMPS' xy tilt: the
    contacts a reader finds with the dump's own cell are the engine's. With an orthogonal
    cell (the old dump) the pairs across the y faces are wrong."""
    sim = sheared_box()
    with TrajectoryWriter(tmp_path / "t.lammpstrj") as dump:
        sim.run(4000, every=2000, callback=dump)
    text = (tmp_path / "t.lammpstrj").read_text()
    assert "ITEM: BOX BOUNDS xy xz yz pp pp pp" in text
    f = read_lammps_dump(tmp_path / "t.lammpstrj")[-1]
    lx = sim.box.upper[0] - sim.box.lower[0]
    off = sim.shear_offset
    assert 0.05 * lx < off < 0.95 * lx  # a real tilt, not a multiple of the cell
    assert f.tilt[0] == pytest.approx(off if off <= lx / 2 else off - lx, abs=1e-15)
    np.testing.assert_allclose(f.box_lower, sim.box.lower, atol=1e-15)
    np.testing.assert_allclose(f.box_upper, sim.box.upper, atol=1e-15)
    n_engine = sim.observables()["n_contacts"]
    assert n_engine > 100
    assert _contacts_in_cell(f) == n_engine
    orthogonal = type(f)(f.step, f.box_lower, f.box_upper, f.columns, f.boundary)
    assert _contacts_in_cell(orthogonal) != n_engine


def test_dump_cell_is_the_container_and_follows_the_piston(tmp_path):
    """Walled on all sides inside a padded engine box, the piston (top wall) moving down: each
    frame's cell is the container at that step, not the engine's box."""
    sim = mcdem.Simulation(
        mcdem.Box((-0.01, -0.01, -0.01), (0.11, 0.11, 0.11)),
        mcdem.ContactModel(restitution=0.5),
        dt=1e-5,
    )
    for a in range(3):
        nrm = np.eye(3)[a]
        sim.add_wall(np.zeros(3), nrm)
        sim.add_wall(0.1 * np.ones(3), -nrm, velocity=(0, 0, -0.5) if a == 2 else (0, 0, 0))
    g = (np.indices((3, 3, 3)).reshape(3, -1).T + 0.5) * 0.03
    sim.add_particles(g, np.full(len(g), 0.01), MAT)
    with TrajectoryWriter(tmp_path / "c.lammpstrj") as dump:
        sim.run(2000, every=500, callback=dump)
    frames = read_lammps_dump(tmp_path / "c.lammpstrj")
    assert [f.step for f in frames] == [0, 500, 1000, 1500, 2000]
    for f in frames:
        np.testing.assert_allclose(f.box_lower, 0.0, atol=1e-15)
        np.testing.assert_allclose(f.box_upper[:2], 0.1, atol=1e-15)
        assert f.box_upper[2] == pytest.approx(0.1 - 0.5 * 1e-5 * f.step, abs=1e-12)


def test_written_step_is_never_repeated_and_the_end_can_be_added(tmp_path):
    sim = walled_box()
    with TrajectoryWriter(tmp_path / "w.dump") as dump:
        sim.run(25, every=10, callback=dump)
        dump.write(sim)  # the final state, step 25
        dump.write(sim)  # nothing: step 25 is the last frame
        sim.run(5, every=10, callback=dump)  # start(): the file has frames, no repeat
    assert [f.step for f in read_lammps_dump(tmp_path / "w.dump")] == [0, 10, 20, 25, 30]


def test_pvd_collection_with_contact_network(tmp_path):
    meshio = pytest.importorskip("meshio")
    sim = sheared_box()
    path = tmp_path / "traj.pvd"
    with TrajectoryWriter(path, contacts=True) as w:
        sim.run(100, every=50, callback=w)
    root = ET.parse(path).getroot()
    files = [d.get("file") for d in root.iter("DataSet")]
    assert files == ["traj/traj_000000.vtu", "traj/traj_000001.vtu", "traj/traj_000002.vtu"]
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
    # image points are not particles: id -1, kind 1 (particles: their ids, kind 0)
    kind, ids = m.point_data["kind"], m.point_data["id"]
    assert m.points.shape[0] > 120 and np.all(kind[120:] == 1) and np.all(ids[120:] == -1)
    assert np.all(kind[:120] == 0)
    np.testing.assert_array_equal(ids[:120], sim.state.ids)
    np.testing.assert_array_equal(m.point_data["radius"][:120], sim.state.radii)


def test_pvd_frames_carry_the_walls(tmp_path):
    meshio = pytest.importorskip("meshio")
    sim = walled_box()
    with TrajectoryWriter(tmp_path / "w.pvd") as w:
        sim.run(5000, every=2500, callback=w)  # the bottom layer lands on the floor
    m = meshio.read(tmp_path / "w" / "w_000002.vtu")
    quads = m.cells_dict["quad"]
    assert quads.shape == (1, 4)  # the floor
    np.testing.assert_allclose(m.points[quads[0]][:, 2], 0.0)
    assert np.all(m.point_data["kind"][quads[0]] == 2)
    wall = m.cell_data_dict["wall"]["quad"]
    fn = m.cell_data_dict["normal_force"]["quad"]
    assert list(wall) == [0]
    assert fn[0] == pytest.approx(-sim.wall_forces()[0][2], rel=1e-12) and fn[0] != 0


def test_writer_rejects_bad_paths(tmp_path):
    with pytest.raises(mcdem.InputError, match="unknown format"):
        TrajectoryWriter(tmp_path / "t.xyz")
    with pytest.raises(mcdem.InputError, match="does not exist"):
        TrajectoryWriter(tmp_path / "missing" / "t.dump")
    with pytest.raises(mcdem.InputError, match="pvd"):
        TrajectoryWriter(tmp_path / "t.dump", contacts=True)


def test_ovito_reads_the_dump(tmp_path):
    """Optional independent reader (``pip install ovito``): positions, radii, the periodic
    triclinic cell of a sheared box with the Lees–Edwards tilt, and the contacts OVITO's own
    neighbour finder sees in it are the engine's."""
    io = pytest.importorskip("ovito.io")
    from ovito.data import CutoffNeighborFinder

    sim = sheared_box()
    with TrajectoryWriter(tmp_path / "t.lammpstrj") as dump:
        sim.run(4000, every=2000, callback=dump)
    pipe = io.import_file(str(tmp_path / "t.lammpstrj"))
    assert pipe.source.num_frames == 3
    data = pipe.compute(2)
    order = np.argsort(sim.state.ids)
    np.testing.assert_allclose(
        np.asarray(data.particles.positions), sim.state.positions[order], rtol=0, atol=1e-12
    )
    r = np.asarray(data.particles["Radius"])
    np.testing.assert_allclose(r, sim.state.radii[order])
    assert tuple(data.cell.pbc) == (True, True, True)
    lx = sim.box.upper[0] - sim.box.lower[0]
    xy = sim.shear_offset if sim.shear_offset <= lx / 2 else sim.shear_offset - lx
    assert np.asarray(data.cell)[0, 1] == pytest.approx(xy, abs=1e-12) and abs(xy) > 0.05 * lx
    finder = CutoffNeighborFinder(2.0001 * r.max(), data)
    n = sum(
        1
        for i in range(len(r))
        for nb in finder.find(i)
        if nb.index > i and nb.distance < r[i] + r[nb.index]
    )
    assert n == sim.observables()["n_contacts"] > 100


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
