"""Scene files (``mcdem run SCENE.toml``): the contract keys build the simulation a Python
script would (bitwise), only the named physics is switched on, errors name the key or the
TOML line, the packaged scenes run, and the outputs are readable."""

from __future__ import annotations

import json
import textwrap

import numpy as np
import pytest

import mcdem
from mcdem.cli import main
from mcdem.io import read_lammps_dump, write_lammps_data
from mcdem.scenes.scene_file import OBSERVABLE_COLUMNS, build_simulation, load_scene, run_scene

COLLISION = """
[box]
lower = [-1.0, -1.0, -1.0]
upper = [1.0, 1.0, 1.0]
[material]
youngs_modulus = 1.0e7
poisson_ratio = 0.3
density = 1000.0
[contact]
restitution = 0.8
friction = 0.3
[particles]
file = "pair.data"
[run]
steps = 400
dt = 2e-6
[output]
observables_every = 100
"""


def _write(tmp_path, text, name="scene.toml"):
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


@pytest.fixture
def collision(tmp_path):
    write_lammps_data(
        tmp_path / "pair.data",
        np.array([[-0.0101, 0, 0], [0.0101, 0.002, 0]]),
        np.full(2, 0.01),
        1000.0,
        (-1, -1, -1),
        (1, 1, 1),
    )
    return _write(tmp_path, COLLISION)


def test_scene_equals_the_python_script(collision):
    sim = build_simulation(load_scene(collision))
    ref = mcdem.Simulation(
        mcdem.Box((-1, -1, -1), (1, 1, 1)),
        mcdem.ContactModel(restitution=0.8, friction=0.3),
        dt=2e-6,
    )
    ref.add_particles(
        [[-0.0101, 0, 0], [0.0101, 0.002, 0]],
        [0.01, 0.01],
        mcdem.Material(1.0e7, 0.3, 1000.0),
        densities=[1000.0, 1000.0],
    )
    sim.state.velocities[...] = ref.state.velocities[...] = [[0.3, 0, 0], [-0.3, 0, 0]]
    sim.run(400)
    ref.run(400)
    for k, a in ref.state.snapshot().items():
        assert np.array_equal(a, getattr(sim.state, k)), k


def test_only_the_named_physics(tmp_path, collision):
    text = COLLISION.replace("friction = 0.3\n", "")
    sim = build_simulation(load_scene(_write(tmp_path, text, "plain.toml")))
    assert not sim.model.has_friction and sim.model.multicontact is None
    assert np.all(sim.gravity == 0) and sim.box.shear_rate == 0 and sim.n_walls == 0
    text = COLLISION + "\n[contact.multicontact]\ngamma = 1.1\nmpr = 0.1\n"
    text = text.replace("steps = 400\n", "steps = 400\ngravity = [0.0, 0.0, -9.81]\n")
    sim = build_simulation(load_scene(_write(tmp_path, text, "mc.toml")))
    assert sim.model.multicontact == mcdem.MultiContact(gamma=1.1, mpr=0.1)
    assert sim.gravity[2] == -9.81


@pytest.mark.parametrize(
    "edit, match",
    [
        (("[box]", "[box\n"), "line"),  # TOML syntax error
        (("upper = [1.0, 1.0, 1.0]", "upper = [1.0, 1.0]"), r"box\.upper"),
        (("restitution = 0.8", "restitution = 1.8"), r"contact.*restitution"),
        (("restitution = 0.8", 'restitution = "high"'), r"contact\.restitution"),
        (("density = 1000.0", "density = -1.0"), r"material"),
        (("steps = 400", "steps = 4.5"), r"run\.steps"),
        (("dt = 2e-6", "dt = 0"), r"run\.dt"),
        (("[run]", "[runs]"), r"unknown table"),
        (("friction = 0.3", "frction = 0.3"), r"contact\.frction: unknown key"),
        (('file = "pair.data"', 'file = "missing.data"'), r"particles\.file"),
        (("observables_every = 100", 'dump = "traj.xyz"'), r"output\.dump"),
    ],
)
def test_errors_name_the_key(tmp_path, collision, edit, match):
    p = _write(tmp_path, COLLISION.replace(*edit), "bad.toml")
    with pytest.raises(mcdem.InputError, match=match) as err:
        build_simulation(load_scene(p))
    assert str(p) in str(err.value)


def test_walls_by_face_and_generated_box(tmp_path):
    text = """
    [box]
    upper = [0.1, 0.1, 1.0]
    [material]
    youngs_modulus = 1.0e6
    poisson_ratio = 0.3
    density = 1000.0
    [particles.generate]
    n = 60
    phi = 0.4
    diameter = 0.02
    [[walls]]
    face = "z-"
    [[walls]]
    face = "z+"
    velocity = [0.0, 0.0, -0.01]
    [[walls]]
    point = [0.0, 0.0, 0.0]
    normal = [1.0, 0.0, 0.0]
    [run]
    steps = 10
    """
    sim = build_simulation(load_scene(_write(tmp_path, text)))
    assert sim.n_walls == 3
    top = sim.wall_point(1)[2]
    assert top == pytest.approx(sim.box.upper[2]) and top < 1.0  # the computed height
    vol = float(np.sum(4 / 3 * np.pi * sim.state.radii**3))
    assert vol / (0.01 * top) == pytest.approx(0.4)
    assert np.allclose(sim._core.wall_normal(1), (0, 0, -1))


def test_packaged_scenes_run_and_write_readable_outputs(tmp_path):
    res = run_scene(
        "compression",
        out=tmp_path / "c",
        steps=300,
        dump="t.lammpstrj",
        dump_every=100,
        observables_every=75,
    )
    head = (tmp_path / "c" / "observables.csv").read_text().splitlines()[:5]
    physics = json.loads(next(h for h in head if h.startswith("# physics: "))[11:])
    assert physics["model"]["normal"]["law"] == "hertz" and len(physics["walls"]) == 6
    assert physics["materials"][0]["youngs_modulus"] == 23.3e3 and physics["dt"] > 0
    data = np.genfromtxt(
        tmp_path / "c" / "observables.csv", delimiter=",", comments="#", names=True
    )
    assert data.dtype.names == tuple(c for c, _ in OBSERVABLE_COLUMNS)
    assert np.all(np.isfinite(data["pressure"])) and list(data["step"]) == [0, 75, 150, 225, 300]
    frames = read_lammps_dump(tmp_path / "c" / "t.lammpstrj")
    assert [f.step for f in frames] == [0, 100, 200, 300] and frames[0].boundary == ("ff",) * 3
    assert res["n"] == 514 and (tmp_path / "c" / "observables.png").is_file()
    assert load_scene("shear").data["box"]["shear_rate"] == 1.0e-3
    sh = run_scene("shear", out=tmp_path / "s", steps=50, observables_every=25)
    assert sh["n"] == 2000 and sh["final"]["step"] == 50 and sh["final"]["pressure"] > 0
    # a run that does not end on a multiple of dump_every still ends with its final frame
    run_scene("compression", out=tmp_path / "d", steps=250, dump="t.lammpstrj", dump_every=100)
    assert [f.step for f in read_lammps_dump(tmp_path / "d" / "t.lammpstrj")] == [0, 100, 200, 250]


def test_packaged_bed_generates_settles_and_dumps_its_cell(tmp_path):
    """The most common bed, periodic in x and y with a floor, gravity and an open top, as
    packaged (``mcdem run bed``): generated in the partly periodic box, it falls and comes to
    rest on the floor within its 30,000 steps, loses no particle, and the dump's cell is the
    periodic x-y cell between the floor and the box top."""
    res = run_scene("bed", out=tmp_path / "b", dump="t.lammpstrj", dump_every=10000)
    f = res["final"]
    assert res["n"] == 400
    assert f["kinetic_energy"] < 1e-5 * f["gravity_energy"]  # at rest (falling: ~1e-1)
    assert f["coordination"] > 4.0  # a packed bed, not a gas
    frames = read_lammps_dump(tmp_path / "b" / "t.lammpstrj")
    assert [fr.step for fr in frames] == [0, 10000, 20000, 30000]
    last = frames[-1]
    assert last.boundary == ("pp", "pp", "ff") and len(last.columns["id"]) == 400
    np.testing.assert_allclose(last.box_lower, 0.0, atol=1e-15)
    np.testing.assert_allclose(last.box_upper, (0.024, 0.024, 0.08), rtol=1e-12)
    x = last.positions
    assert np.all((x[:, :2] >= 0) & (x[:, :2] < 0.024))  # wrapped into the periodic cell
    assert x[:, 2].min() > 0.0 and x[:, 2].max() < 0.06  # on the floor, 5 d below the top
    assert sorted(last.columns["id"]) == list(range(1, 401))  # LAMMPS ids from 1


def test_cli_run(tmp_path, collision, capsys):
    assert (
        main(
            [
                "run",
                str(collision),
                "--out",
                str(tmp_path / "o"),
                "--json",
                "--dump",
                "t.pvd",
                "--dump-every",
                "200",
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert '"scene": "scene"' in out
    assert (tmp_path / "o" / "t.pvd").is_file() and len(
        list((tmp_path / "o" / "t").glob("*.vtu"))
    ) == 3


@pytest.mark.parametrize("dump", ["t.lammpstrj", "t.pvd"])
def test_interrupted_run_resumes_bitwise(tmp_path, collision, monkeypatch, dump):
    """Ctrl-C after the checkpoint at step 200 (and after a frame at 300 that the checkpoint
    does not cover): rerunning continues from step 200, and observables, trajectory and the
    final state equal those of an uninterrupted run byte for byte."""
    from mcdem.io import TrajectoryWriter

    kw = dict(dump=dump, dump_every=100, checkpoint_every=200, observables_every=50)
    ref = run_scene(collision, out=tmp_path / "ref", **kw)
    assert ref["resumed_from"] is None
    write = TrajectoryWriter.write

    def interrupt(self, sim):
        write(self, sim)
        if sim.step == 300:
            raise KeyboardInterrupt

    monkeypatch.setattr(TrajectoryWriter, "write", interrupt)
    with pytest.raises(KeyboardInterrupt):
        run_scene(collision, out=tmp_path / "cut", **kw)
    monkeypatch.setattr(TrajectoryWriter, "write", write)
    res = run_scene(collision, out=tmp_path / "cut", **kw)
    assert res["resumed_from"] == 200
    a, b = tmp_path / "ref", tmp_path / "cut"
    assert (a / "observables.csv").read_bytes() == (b / "observables.csv").read_bytes()
    if dump.endswith(".pvd"):
        names = sorted(p.name for p in (a / "t").glob("*.vtu"))
        assert names == sorted(p.name for p in (b / "t").glob("*.vtu")) and len(names) == 5
        assert all((a / "t" / n).read_bytes() == (b / "t" / n).read_bytes() for n in names)
    else:
        assert (a / dump).read_bytes() == (b / dump).read_bytes()
    sa = mcdem.Simulation.load(a / "checkpoint.h5")
    sb = mcdem.Simulation.load(b / "checkpoint.h5")
    assert sa.step == sb.step == 400
    for k, v in sa.state.snapshot().items():
        assert np.array_equal(v, sb.state.snapshot()[k]), k
    assert np.array_equal(sa.contacts()["force"], sb.contacts()["force"])


def test_resume_extends_and_refuses_another_scene(tmp_path, collision):
    out = tmp_path / "o"
    run_scene(collision, out=out, steps=200)
    res = run_scene(collision, out=out, steps=400)  # extend a finished run
    assert res["resumed_from"] == 200 and res["final"]["step"] == 400
    data = np.genfromtxt(out / "observables.csv", delimiter=",", comments="#", names=True)
    assert list(data["step"]) == [0, 100, 200, 300, 400]
    with pytest.raises(mcdem.InputError, match="already at step 400"):
        run_scene(collision, out=out, steps=300)
    other = collision.read_text().replace("friction = 0.3", "friction = 0.5")
    other_path = _write(tmp_path, other, "other.toml")
    with pytest.raises(mcdem.InputError, match="another scene"):
        run_scene(other_path, out=out)
    assert run_scene(other_path, out=out, force=True)["resumed_from"] is None
