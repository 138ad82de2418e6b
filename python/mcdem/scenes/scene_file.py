"""Scene files: a simulation composed from TOML tables (``mcdem run SCENE.toml``).

The format (every key is optional unless marked; units SI)::

    [scene]
    name = "my_scene"                # default: the file name

    [box]                            # required
    lower = [0.0, 0.0, 0.0]          # [m]
    upper = [0.1, 0.1, 0.1]          # [m] (computed when [particles.generate] makes the box)
    periodic = [false, false, false]
    shear_rate = 0.0                 # Lees–Edwards rate [1/s] (needs periodic x and y)

    [material]                       # required (the particles')
    youngs_modulus = 1.0e6           # [Pa]
    poisson_ratio = 0.3
    density = 1000.0                 # [kg/m^3]

    [contact]
    normal = "hertz"                 # or {law = "hooke", stiffness = 1e3,
                                     #     tangential_ratio = 0.2857}
    restitution = 0.8                # head-on coefficient of restitution
    friction = 0.0                   # Coulomb mu (0: no tangential history, no torques)
    [contact.multicontact]           # present = the multi-contact correction is on
    gamma = 1.0
    mode = "explicit"                # or "implicit"
    mpr = 0.1                        # present = the advanced model (MPR switch)

    [particles]                      # required: exactly one of file / [particles.generate]
    file = "packing.data"            # LAMMPS/LIGGGHTS data file (atom_style sphere), relative
                                     # to the scene file; its densities are used
    [particles.generate]
    n = 500                          # spheres
    phi = 0.6                        # solid fraction
    diameter = 0.01                  # mean diameter [m]
    std_diameter = 0.0               # [m]
    seed = 0

    [[walls]]                        # any number
    point = [0.0, 0.0, 0.0]          # [m]
    normal = [0.0, 0.0, 1.0]         # into the domain
    velocity = [0.0, 0.0, 0.0]       # [m/s]
    # or, instead of point and normal, a face of the box (its computed height included):
    # face = "z+"                    # one of x-, x+, y-, y+, z-, z+

    [run]
    steps = 10000                    # required
    dt = 1e-5                        # [s]; default: the normal law's recommended dt
                                     # (50 steps per period of a contact at 15 % overlap)
    gravity = [0.0, 0.0, -9.81]      # [m/s^2]; default none
    lost = "error"                   # a particle leaving through an open face stops the run;
                                     # "remove": it is removed (an open boundary)

    [output]
    directory = "out/my_scene"       # default out/<name>, relative to the current directory
    dump = "traj.lammpstrj"          # or traj.pvd; relative to directory; default none
    dump_every = 1000                # steps
    observables_every = 100          # steps; observables.csv + observables.png
    checkpoint_every = 1000          # steps; default steps/10: checkpoint.h5 + run_state.json,
                                     # from which the same command resumes (run_scene)

Generated particles: in a box periodic on all axes, :func:`~mcdem.scenes.packing.periodic_packing`
makes a cube whose side follows from n, phi and the diameter (``box.upper`` must not be set);
otherwise :func:`~mcdem.scenes.packing.box_packing` fills the x, y extent of the box (periodic
axes wrapped, the others walled while the packing grows) up to the height H that phi sets.
In a box open on all axes the height of the box is H (``box.upper[2]`` is replaced: the
container is the packing's own); in a box with a periodic axis and open z (a bed, periodic in
x and y) the packing fills [lower z, lower z + H] and ``box.upper[2]`` stays the box's top,
which must not be below it. The walls of a scene are only those listed in ``[[walls]]``;
a particle that leaves the box through an open face stops the run (``lost`` below).

Only the physics a scene names is switched on: no friction, multi-contact correction,
gravity, walls or shear unless its key is present. Errors are :class:`~mcdem.InputError`
naming the key (``box.upper``, ``walls[2].normal``) or, for a TOML syntax error, the line.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import tomllib

from .._plot import pyplot, save_figure
from ..engine import NORMAL_LAWS, Box, ContactModel, Material, MultiContact, Simulation
from ..errors import InputError
from ..io.files import check_output_dir, stable_hash, to_jsonable, write_csv
from ..io.lammps import read_lammps_data
from ..io.trajectory import TrajectoryWriter
from .packing import box_packing, periodic_packing
from .resume import ResumableRun

__all__ = [
    "Scene",
    "load_scene",
    "build_simulation",
    "run_scene",
    "scene_digest",
    "SCENE_TABLES",
    "OBSERVABLE_COLUMNS",
    "resolve_scene_path",
]

#: the tables of a scene file and their keys (the contract of the format)
SCENE_TABLES = {
    "scene": {"name"},
    "box": {"lower", "upper", "periodic", "shear_rate"},
    "material": {"youngs_modulus", "poisson_ratio", "density"},
    "contact": {"normal", "restitution", "friction", "multicontact"},
    "particles": {"file", "generate"},
    "walls": {"point", "normal", "velocity", "face"},
    "run": {"steps", "dt", "gravity", "lost"},
    "output": {"directory", "dump", "dump_every", "observables_every", "checkpoint_every"},
}
_GENERATE = {"n", "phi", "diameter", "std_diameter", "seed"}
_FACES = {
    "x-": (0, False),
    "x+": (0, True),
    "y-": (1, False),
    "y+": (1, True),
    "z-": (2, False),
    "z+": (2, True),
}
_MULTICONTACT = {
    "gamma",
    "mode",
    "mpr",
    "scope",
    "side",
    "sign",
    "action",
    "contact_points",
    "kernel",
    "tolerance",
    "max_iterations",
    "relaxation",
    "runaway_ratio",
    "kernel_refresh",
}

#: columns of observables.csv with their units
OBSERVABLE_COLUMNS = (
    ("step", "-"),
    ("time", "s"),
    ("pressure", "Pa"),
    ("kinetic_pressure", "Pa"),
    ("sxx", "Pa"),
    ("syy", "Pa"),
    ("szz", "Pa"),
    ("sxy", "Pa"),
    ("sxz", "Pa"),
    ("syz", "Pa"),
    ("coordination", "-"),
    ("n_contacts", "-"),
    ("kinetic_energy", "J"),
    ("rotational_energy", "J"),
    ("elastic_energy", "J"),
    ("gravity_energy", "J"),
    ("total_energy", "J"),
    ("max_overlap_ratio", "-"),
    ("volume", "m^3"),
)


@dataclass
class Scene:
    """A parsed, validated scene file (see the module docstring)."""

    name: str
    path: Path
    data: dict
    steps: int
    dt: float | None
    gravity: tuple
    output: dict = field(default_factory=dict)
    lost: str = "error"


def resolve_scene_path(path: str | Path) -> Path:
    """A scene file path, or the name of a packaged scene (``bed``, ``compression``, ``shear``)."""
    p = Path(path)
    if p.is_file():
        return p
    from importlib import resources

    for cand in (str(path), f"{path}.toml"):
        res = resources.files("mcdem") / "data" / "scenes" / cand
        if res.is_file():
            return Path(str(res))
    if p.suffix == ".toml" or "/" in str(path):
        raise InputError(f"{path}: no such scene file")
    names = sorted(
        f.name[:-5]
        for f in (resources.files("mcdem") / "data" / "scenes").iterdir()
        if f.name.endswith(".toml")
    )
    raise InputError(
        f"scene {path!r}: no such file or packaged scene (packaged: {', '.join(names)})"
    )


def _err(key: str, msg: str) -> InputError:
    return InputError(f"{key}: {msg}")


def _number(
    d: dict, key: str, where: str, default=None, positive=False, integer=False, minimum=None
):
    if key not in d:
        if default is None:
            raise _err(f"{where}.{key}", "required")
        return default
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise _err(f"{where}.{key}", f"expected a number, got {v!r}")
    if integer and int(v) != v:
        raise _err(f"{where}.{key}", f"expected an integer, got {v!r}")
    if not math.isfinite(v):
        raise _err(f"{where}.{key}", f"must be finite, got {v!r}")
    if positive and not v > 0:
        raise _err(f"{where}.{key}", f"must be > 0, got {v!r}")
    if minimum is not None and v < minimum:
        raise _err(f"{where}.{key}", f"must be >= {minimum}, got {v!r}")
    return int(v) if integer else float(v)


def _vec(d: dict, key: str, where: str, default=None, kind=float):
    if key not in d:
        if default is None:
            raise _err(f"{where}.{key}", "required")
        return default
    v = d[key]
    ok_type = (bool,) if kind is bool else (int, float)
    if (
        not isinstance(v, list)
        or len(v) != 3
        or any(not isinstance(c, ok_type) or (kind is not bool and isinstance(c, bool)) for c in v)
    ):
        want = "3 booleans" if kind is bool else "3 numbers"
        raise _err(f"{where}.{key}", f"expected a list of {want}, got {v!r}")
    if kind is not bool and not all(math.isfinite(c) for c in v):
        raise _err(f"{where}.{key}", f"must be finite, got {v!r}")
    return tuple(kind(c) for c in v)


def _known(d, allowed, where):
    if not isinstance(d, dict):
        raise _err(where, f"expected a table, got {d!r}")
    unknown = sorted(set(d) - set(allowed))
    if unknown:
        raise _err(f"{where}.{unknown[0]}", f"unknown key (known: {', '.join(sorted(allowed))})")


def load_scene(path: str | Path) -> Scene:
    """Read and check a scene file (:func:`resolve_scene_path` names work too)."""
    p = resolve_scene_path(path)
    try:
        with open(p, "rb") as f:
            d = tomllib.load(f)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{p}: TOML syntax error: {exc}") from None
    except OSError as exc:
        raise InputError(f"{p}: cannot read the scene file: {exc}") from None
    try:
        return _check(d, p)
    except InputError as exc:
        raise InputError(f"{p}: {exc}") from None


def _check(d: dict, p: Path) -> Scene:
    unknown = sorted(set(d) - set(SCENE_TABLES))
    if unknown:
        raise _err(unknown[0], f"unknown table (known: {', '.join(SCENE_TABLES)})")
    for name in ("box", "material", "particles", "run"):
        if name not in d:
            raise _err(name, "required table missing")
    for name, keys in SCENE_TABLES.items():
        if name in d and name != "walls":
            _known(d[name], keys, name)
    walls = d.get("walls", [])
    if not isinstance(walls, list):
        raise _err("walls", "expected an array of tables ([[walls]])")
    for k, w in enumerate(walls):
        _known(w, SCENE_TABLES["walls"], f"walls[{k}]")
    parts = d["particles"]
    if ("file" in parts) == ("generate" in parts):
        raise _err("particles", "give exactly one of 'file' or a [particles.generate] table")
    if "generate" in parts:
        _known(parts["generate"], _GENERATE, "particles.generate")
    mc = d.get("contact", {}).get("multicontact")
    if mc is not None:
        _known(mc, _MULTICONTACT, "contact.multicontact")
    run = d["run"]
    steps = _number(run, "steps", "run", integer=True, minimum=0)
    dt = _number(run, "dt", "run", default=0.0)
    if "dt" in run and not dt > 0:
        raise _err("run.dt", f"must be > 0, got {run['dt']!r}")
    gravity = _vec(run, "gravity", "run", default=(0.0, 0.0, 0.0))
    lost = run.get("lost", "error")
    if lost not in ("error", "remove"):
        raise _err("run.lost", f'must be "error" or "remove", got {lost!r}')
    out = dict(d.get("output", {}))
    for key in ("dump_every", "observables_every", "checkpoint_every"):
        if key in out:
            _number(out, key, "output", integer=True, minimum=1)
    if "dump" in out and not isinstance(out["dump"], str):
        raise _err("output.dump", f"expected a file name, got {out['dump']!r}")
    if "dump" in out and Path(out["dump"]).suffix.lower() not in (".lammpstrj", ".dump", ".pvd"):
        raise _err(
            "output.dump", f"unknown trajectory format of {out['dump']!r} (.lammpstrj, .dump, .pvd)"
        )
    name = str(d.get("scene", {}).get("name", p.stem))
    return Scene(
        name=name,
        path=p,
        data=d,
        steps=steps,
        dt=dt or None,
        gravity=gravity,
        output=out,
        lost=lost,
    )


def _material(d: dict) -> Material:
    m = d["material"]
    try:
        return Material(
            _number(m, "youngs_modulus", "material"),
            _number(m, "poisson_ratio", "material"),
            _number(m, "density", "material"),
        )
    except InputError as exc:
        raise _err("material", str(exc)) from None


def _normal_law(normal):
    """A law of the registry (:data:`mcdem.engine.contact.NORMAL_LAWS`): its name, or a
    table ``{law = NAME, <the law's parameters>}``; every parameter is a number, the ones
    without a default are required."""
    spec = {"law": normal} if isinstance(normal, str) else normal
    if not isinstance(spec, dict) or spec.get("law") not in NORMAL_LAWS:
        names = ", ".join(f'"{k}"' for k in NORMAL_LAWS)
        raise _err(
            "contact.normal", f"expected one of {names} or {{law = NAME, ...}}, got {normal!r}"
        )
    cls = NORMAL_LAWS[spec["law"]]
    fields = dataclasses.fields(cls)
    _known(spec, {"law", *(f.name for f in fields)}, "contact.normal")
    kw = {}
    for f in fields:
        default = None if f.default is dataclasses.MISSING else f.default
        kw[f.name] = _number(spec, f.name, "contact.normal", default=default)
    return cls(**kw)


def _model(d: dict) -> ContactModel:
    c = d.get("contact", {})
    try:
        law = _normal_law(c.get("normal", "hertz"))
        mc = None
        if "multicontact" in c:
            try:
                mc = MultiContact(**c["multicontact"])
            except TypeError as exc:
                raise _err("contact.multicontact", f"wrong type of a value: {exc}") from None
        return ContactModel(
            normal=law,
            restitution=_number(c, "restitution", "contact", default=1.0),
            friction=_number(c, "friction", "contact", default=0.0),
            multicontact=mc,
        )
    except InputError as exc:
        msg = str(exc)
        raise (exc if msg.startswith("contact") else _err("contact", msg)) from None


def _particles(d: dict, scene_dir: Path, box: dict):
    """(positions, radii, densities or None, lower, upper)."""
    parts = d["particles"]
    lower = _vec(box, "lower", "box", default=(0.0, 0.0, 0.0))
    periodic = _vec(box, "periodic", "box", default=(False, False, False), kind=bool)
    if "file" in parts:
        f = scene_dir / str(parts["file"])
        try:
            data = read_lammps_data(f)
        except (OSError, ValueError) as exc:
            raise _err("particles.file", f"{f}: {exc}") from None
        return data.positions, data.radii, data.densities, lower, _vec(box, "upper", "box")
    g = parts["generate"]
    n = _number(g, "n", "particles.generate", integer=True, minimum=1)
    phi = _number(g, "phi", "particles.generate", positive=True)
    diam = _number(g, "diameter", "particles.generate", positive=True)
    std = _number(g, "std_diameter", "particles.generate", default=0.0, minimum=0.0)
    seed = _number(g, "seed", "particles.generate", default=0, integer=True)
    if all(periodic):
        if "upper" in box:
            raise _err(
                "box.upper",
                "is computed from particles.generate (n, phi, diameter) in a "
                "periodic box: remove it",
            )
        pk = periodic_packing(n, phi, diameter=diam, std_diameter=std, seed=seed)
        shift = np.asarray(lower)
        return pk.positions + shift, pk.radii, None, lower, tuple(np.add(pk.upper, shift))
    upper = _vec(box, "upper", "box")
    lxy = (upper[0] - lower[0], upper[1] - lower[1])
    if not (lxy[0] > 0 and lxy[1] > 0):
        raise _err("box.upper", f"must exceed box.lower in x and y, got {upper}")
    pk = box_packing(n, phi, lxy, diam, std, seed=seed, periodic=tuple(periodic))
    shift = np.asarray(lower)
    top = pk.upper[2] + shift[2]
    if any(periodic) and not periodic[2]:
        # a bed: the packing fills [lower z, lower z + H]; the box keeps its own top above it
        if upper[2] < top:
            raise _err(
                "box.upper",
                f"z = {upper[2]:g} m is below the generated packing's height "
                f"{top:g} m (n, phi, diameter and the x-y size fix it): raise it",
            )
        top = upper[2]
    return (
        pk.positions + shift,
        pk.radii,
        None,
        lower,
        (pk.upper[0] + shift[0], pk.upper[1] + shift[1], top),
    )


def build_simulation(scene: Scene) -> Simulation:
    """The :class:`~mcdem.Simulation` a scene describes (particles added, walls placed);
    :class:`~mcdem.InputError` naming the file and the key."""
    try:
        return _build(scene)
    except InputError as exc:
        raise InputError(f"{scene.path}: {exc}") from None


def _build(scene: Scene) -> Simulation:
    d = scene.data
    box_d = d["box"]
    mat = _material(d)
    model = _model(d)
    x, r, rho, lower, upper = _particles(d, scene.path.parent, box_d)
    try:
        box = Box(
            lower=lower,
            upper=upper,
            periodic=_vec(box_d, "periodic", "box", default=(False, False, False), kind=bool),
            shear_rate=_number(box_d, "shear_rate", "box", default=0.0),
        )
    except InputError as exc:
        raise _err("box", str(exc)) from None
    dens = rho if rho is not None else np.full(len(r), mat.density)
    dt = scene.dt or model.normal.recommended_dt(r, dens, mat)
    try:
        sim = Simulation(box, model, dt, gravity=scene.gravity, lost=scene.lost)
    except InputError as exc:
        raise _err("run.dt" if "dt" in str(exc) else "run", str(exc)) from None
    for k, w in enumerate(d.get("walls", [])):
        where = f"walls[{k}]"
        if "face" in w:
            if "point" in w or "normal" in w:
                raise _err(where, "give either face or point and normal")
            face = w["face"]
            if face not in _FACES:
                raise _err(f"{where}.face", f"expected one of {', '.join(_FACES)}, got {face!r}")
            a, upper_side = _FACES[face]
            point = np.array(upper if upper_side else lower, float)
            normal = np.zeros(3)
            normal[a] = -1.0 if upper_side else 1.0
        else:
            point, normal = _vec(w, "point", where), _vec(w, "normal", where)
        try:
            sim.add_wall(point, normal, _vec(w, "velocity", where, default=(0.0, 0.0, 0.0)))
        except InputError as exc:
            raise _err(where, str(exc)) from None
    try:
        sim.add_particles(x, r, mat, densities=rho)
    except InputError as exc:
        raise _err("particles", str(exc)) from None
    if box.shear_rate:  # start on the imposed linear profile
        sim.state.velocities[:, 0] += box.shear_rate * (
            np.asarray(sim.state.positions)[:, 1] - box.lower[1]
        )
    return sim


def _observables_row(sim) -> dict:
    o = sim.observables()
    s = o["stress"]
    return {
        "step": sim.step,
        "time": sim.time,
        "pressure": o["pressure"],
        "kinetic_pressure": o["kinetic_pressure"],
        "sxx": s[0, 0],
        "syy": s[1, 1],
        "szz": s[2, 2],
        "sxy": s[0, 1],
        "sxz": s[0, 2],
        "syz": s[1, 2],
        "coordination": o["coordination"],
        "n_contacts": o["n_contacts"],
        "kinetic_energy": o["kinetic_energy"],
        "rotational_energy": o["rotational_energy"],
        "elastic_energy": o["elastic_energy"],
        "gravity_energy": o["gravity_energy"],
        "volume": o["volume"],
        "total_energy": o["total_energy"],
        "max_overlap_ratio": o["max_overlap_ratio"],
    }


#: files of a scene run that :func:`run_scene` resumes from
CHECKPOINT_FILE = "checkpoint.h5"
RUN_STATE_FILE = "run_state.json"


def scene_digest(scene: Scene) -> str:
    """Identity of a scene's physics for resuming: every table but ``[output]`` and
    ``run.steps`` (a resumed run may be extended or write other outputs)."""
    d = {k: v for k, v in scene.data.items() if k != "output"}
    d["run"] = {k: v for k, v in d["run"].items() if k != "steps"}
    if "file" in d["particles"]:  # the data file's content, not its name
        d["particles"] = {
            "file_sha": hashlib.sha256(
                (scene.path.parent / d["particles"]["file"]).read_bytes()
            ).hexdigest()
        }
    return stable_hash(d)


def run_scene(
    scene: Scene | str | Path,
    out: str | Path | None = None,
    progress: bool = False,
    dump: str | None = None,
    dump_every: int | None = None,
    steps: int | None = None,
    observables_every: int | None = None,
    checkpoint_every: int | None = None,
    force: bool = False,
) -> dict:
    """Build and run a scene; writes ``observables.csv`` (+ ``observables.png``; every
    ``observables_every`` steps and at the end) and the trajectory the ``[output]`` table (or
    ``dump``, ``dump_every``) asks for into the output directory. The keyword arguments
    override the scene's values. Returns a summary dict (final observables, files,
    ``resumed_from``).

    Resuming: every ``checkpoint_every`` steps (``[output] checkpoint_every``, default a
    tenth of the run) and at the end the directory gets ``checkpoint.h5`` (the simulation,
    contact history included) and ``run_state.json`` (the state file of
    :class:`mcdem.scenes.resume.ResumableRun`: the scene's digest, the step, the observables
    so far and the trajectory's length). Running the same scene into the same directory
    again continues from there, bit-identically to an uninterrupted run, and frames an
    interrupted run wrote after its last checkpoint are dropped; a larger ``steps`` extends
    a finished run.
    ``force=True`` starts afresh; a directory holding a run of a different scene (other
    physics, see :func:`scene_digest`) is an :class:`~mcdem.InputError` unless forced."""
    sc = scene if isinstance(scene, Scene) else load_scene(scene)
    o = sc.output
    d = check_output_dir(out or o.get("directory") or Path("out") / sc.name, "output directory")
    n = sc.steps if steps is None else int(steps)
    if n < 0:
        raise InputError(f"steps must be >= 0, got {n}")
    every = int(observables_every or o.get("observables_every", max(1, n // 100) if n else 1))
    ck_every = int(checkpoint_every or o.get("checkpoint_every", max(1, n // 10) if n else 1))
    dump = dump or o.get("dump")
    dump_every = (
        int(dump_every or o.get("dump_every", max(1, n // 20) if n else 1)) if dump else None
    )
    digest = scene_digest(sc)
    run = ResumableRun(
        d / CHECKPOINT_FILE,
        d / RUN_STATE_FILE,
        {"scene_digest": digest},
        mismatch="{dir} holds a run of another scene (other physics: saved {saved}, "
        "requested {requested}); use another --out",
        fresh_hint="rerun with --force to start afresh",
        legacy=lambda old: old if old.get("scene_digest") == digest else None,
    )
    writer = TrajectoryWriter(d / dump) if dump else None
    continued = None if force else run.load()
    if continued is not None:
        sim, prev = continued
        if sim.step > n:
            raise InputError(
                f"{d}: the run there is already at step {sim.step} > steps = {n}; "
                f"give more steps or --force to start afresh"
            )
        rows = prev["rows"]
        if writer is not None:
            tr = prev.get("trajectory")
            if tr is None or tr.get("file") != writer.path.name:
                raise InputError(
                    f"{d}: the run there wrote no trajectory {writer.path.name}; "
                    f"rerun with its outputs or with --force"
                )
            writer.resume(tr)
    else:
        run.clear()
        sim = build_simulation(sc)
        rows = [_observables_row(sim)]
        if writer is not None:
            writer.write(sim)
    start = sim.step
    hooks = {}
    if writer is not None:
        hooks[dump_every] = [writer]
    hooks.setdefault(every, []).append(lambda s: rows.append(_observables_row(s)))

    def save(s):
        run.save(
            s,
            {
                "scene": sc.name,
                "rows": rows,
                "trajectory": None
                if writer is None
                else dict(writer.resume_state(), file=writer.path.name),
            },
        )

    hooks.setdefault(ck_every, []).append(save)
    # one hook at the finest cadence dispatching to each at its own multiple (the step
    # counter is absolute, so a resumed run keeps the cadence of the first)
    base = math.gcd(*hooks)

    def dispatch(s):
        for k, fs in hooks.items():
            if s.step % k == 0:
                for f in fs:
                    f(s)

    sim.run(n - start, progress=progress, every=base, callback=dispatch)
    if rows[-1]["step"] != sim.step:  # the final state is always the last row
        rows.append(_observables_row(sim))
    if writer is not None:
        writer.write(sim)  # and the last frame (a no-op when this step was just written)
    save(sim)  # the end state, its final row and frame included
    csv_path = d / "observables.csv"
    write_csv(
        csv_path,
        OBSERVABLE_COLUMNS,
        rows,
        [
            f"mcdem run {sc.path.name}: scene {sc.name}, N = {sim.state.n}, dt = {sim.dt:.6g} s",
            "scene: "
            + json.dumps(
                {
                    "file": str(sc.path),
                    "sha256": hashlib.sha256(sc.path.read_bytes()).hexdigest(),
                    "scene_digest": digest,
                    "steps": n,
                }
            ),
            "physics: " + json.dumps(to_jsonable(sim.provenance())),
        ],
    )
    png = _plot(rows, d / "observables.png", sc.name, sim.state.n)
    files = [str(csv_path), str(png)] + ([str(writer.path)] if writer is not None else [])
    return {
        "scene": sc.name,
        "n": sim.state.n,
        "steps": n,
        "dt": sim.dt,
        "final": rows[-1],
        "files": files,
        "resumed_from": start if continued is not None else None,
    }


def _plot(rows, path: Path, name: str, n: int) -> Path:
    plt = pyplot()
    t = np.array([r["time"] for r in rows])
    fig, axs = plt.subplots(3, 1, figsize=(6, 7.5), sharex=True)
    axs[0].plot(t, [r["pressure"] for r in rows], label="p")
    for c in ("sxx", "syy", "szz"):
        axs[0].plot(t, [r[c] for r in rows], lw=0.8, label=c)
    axs[0].set_ylabel("stress [Pa]")
    axs[0].legend(fontsize=7)
    axs[1].plot(t, [r["coordination"] for r in rows])
    axs[1].set_ylabel("coordination Z")
    for c in ("kinetic_energy", "rotational_energy", "elastic_energy", "total_energy"):
        axs[2].plot(t, [r[c] for r in rows], label=c.replace("_energy", ""))
    axs[2].set_ylabel("energy [J]")
    axs[2].set_xlabel("time [s]")
    axs[2].legend(fontsize=7)
    axs[0].set_title(f"scene {name}, N = {n}", fontsize=9)
    for ax in axs:
        ax.grid(alpha=0.3)
    return save_figure(fig, path)
