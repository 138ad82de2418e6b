"""Bitwise fingerprint of a fixed scene set: the check that a refactor changed no result.

Runs the protocols (the uniaxial compression with each model preset, a Lees–Edwards shear
run, the packaged bed scene file, each through its checkpoint and resume) and every engine
path a refactor of the core can touch (pairwise Hertz/Hooke with and
without friction, walls and a moving platen, Lees–Edwards shear, the multi-contact stage in
every mode: explicit, explicit with cached kernels, implicit, and the advanced model with
each MPR action, scope, side and sign, both contact-point rules, a restart from a
checkpoint) and writes the SHA-256 of every state array, contact table, observable and
diagnostic, plus the checkpoint's restart arrays, to a JSON file.

Usage (from the repository root, with the package built)::

    python scripts/fingerprint.py --write before.json     # on the old code
    python scripts/fingerprint.py --compare before.json   # on the new code: exit 1 on any change

Threads: run with ``OMP_NUM_THREADS=1`` and ``=2`` for the thread-count identity; the scenes
with 4,096 particles are above the engine's parallel threshold.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

import mcdem

GEL = mcdem.Material(youngs_modulus=1.0, poisson_ratio=0.5, density=1.0)
GEL3 = mcdem.Material(youngs_modulus=1.0, poisson_ratio=0.3, density=1.0)


def _fcc(nc: int, phi: float, jitter: float, seed: int = 0):
    """A jittered face-centred cubic packing of 4 nc^3 unit-ish spheres at packing fraction
    phi in a cube [0, L)^3 (radii 0.95-1.05, positions jittered by jitter * spacing)."""
    rng = np.random.default_rng(seed)
    base = np.array([[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]])
    cells = np.indices((nc,) * 3).reshape(3, -1).T
    frac = (cells[:, None, :] + base[None]).reshape(-1, 3) / nc
    r = rng.uniform(0.95, 1.05, len(frac))
    L = (4.0 / 3.0 * np.pi * np.sum(r**3) / phi) ** (1.0 / 3.0)
    x = (frac + rng.uniform(-jitter, jitter, frac.shape) / nc) * L
    return np.mod(x, L), r, L


def _dense(mc, *, nc=3, phi=0.74, friction=0.3, walls=False, mat=GEL, shear=0.0, seed=0):
    x, r, L = _fcc(nc, phi, 0.02, seed)
    per = (True, True, not walls)
    lo, hi = (0.0, 0.0, 0.0), (L, L, L)
    if walls:
        # the open z axis holds the layers whole; each wall presses into its outer layer
        # by 0.05 radius
        zlo, zhi = float(np.min(x[:, 2] - r)) + 0.05, float(np.max(x[:, 2] + r)) - 0.05
        lo, hi = (0.0, 0.0, zlo - 1.0), (L, L, zhi + 1.0)
    box = mcdem.Box(lo, hi, per, shear_rate=shear)
    model = mcdem.ContactModel(restitution=0.5, friction=friction, multicontact=mc)
    sim = mcdem.Simulation(box, model, dt=0.02, force_dt=True)
    if walls:
        sim.add_wall(point=(0, 0, zlo), normal=(0, 0, 1))
        sim.add_wall(point=(0, 0, zhi), normal=(0, 0, -1), velocity=(0, 0, -1e-3))
    v = np.random.default_rng(seed + 1).normal(scale=1e-3, size=(len(r), 3))
    sim.add_particles(x, r, mat, velocities=v)
    return sim


def _platen(normal=None, friction=0.4):
    rng = np.random.default_rng(5)
    box = mcdem.Box((0, 0, 0), (0.04, 0.04, 0.06), (True, True, False))
    model = mcdem.ContactModel(normal=normal or mcdem.Hertz(), restitution=0.6, friction=friction)
    sim = mcdem.Simulation(box, model, dt=2e-5, gravity=(0, 0, -9.81))
    sim.add_wall(point=(0, 0, 0), normal=(0, 0, 1))
    sim.add_wall(point=(0, 0, 0.0403), normal=(0, 0, -1), velocity=(0, 0, -0.15))
    g = (np.indices((4, 4, 4)).reshape(3, -1).T + 0.5) * 0.01
    mat = mcdem.Material(youngs_modulus=1.0e6, poisson_ratio=0.3, density=1000.0)
    sim.add_particles(
        g + rng.uniform(-5e-4, 5e-4, g.shape),
        0.005 * rng.uniform(0.9, 1.0, len(g)),
        mat,
        velocities=rng.uniform(-0.1, 0.1, g.shape),
    )
    return sim


MC = mcdem.MultiContact

#: name -> (builder, steps). Dense boxes: 108 particles (nc 3), or 4,096 (nc 10, above the
#: parallel threshold) where threads matter.
SCENES = {
    "hertz_platen": (lambda: _platen(), 400),
    "hertz_frictionless_platen": (lambda: _platen(friction=0.0), 400),
    "hooke_platen": (lambda: _platen(normal=mcdem.Hooke(stiffness=2.0e3)), 400),
    "hertz_lees_edwards": (lambda: _dense(None, phi=0.66, shear=1e-3), 200),
    "mc_explicit": (lambda: _dense(MC()), 60),
    "mc_explicit_walls": (lambda: _dense(MC(), walls=True), 60),
    "mc_explicit_nu03": (lambda: _dense(MC(gamma=1.2), mat=GEL3), 60),
    "mc_surface_points": (lambda: _dense(MC(contact_points="surface")), 60),
    "mc_kernel_refresh5": (lambda: _dense(MC(kernel_refresh=5), walls=True), 60),
    "mc_implicit": (lambda: _dense(MC(mode="implicit"), phi=0.70), 30),
    "mc_implicit_walls": (lambda: _dense(MC(mode="implicit"), phi=0.70, walls=True), 30),
    "amc_fallback": (lambda: _dense(MC(mpr=0.01)), 60),
    "amc_cap": (lambda: _dense(MC(mpr=0.01, action="cap"), walls=True), 60),
    "amc_absolute": (lambda: _dense(MC(mpr=0.01, sign="absolute")), 60),
    "amc_combined": (lambda: _dense(MC(mpr=0.01, side="combined"), walls=True), 60),
    "amc_combined_cap": (lambda: _dense(MC(mpr=0.01, side="combined", action="cap")), 60),
    "amc_term": (lambda: _dense(MC(mpr=0.004, scope="term"), walls=True), 60),
    "amc_term_refresh5": (lambda: _dense(MC(mpr=0.004, scope="term", kernel_refresh=5)), 60),
    "amc_implicit_cap": (
        lambda: _dense(MC(mpr=0.01, action="cap", mode="implicit"), phi=0.72),
        30,
    ),
    "amc_implicit_term": (
        lambda: _dense(MC(mpr=0.009, scope="term", mode="implicit"), phi=0.72, walls=True),
        30,
    ),
    "mc_lees_edwards": (lambda: _dense(MC(mpr=0.006), phi=0.70, shear=1e-3), 60),
    "mc_large_explicit": (lambda: _dense(MC(mpr=0.01), nc=10, phi=0.70), 20),
    "mc_large_implicit": (lambda: _dense(MC(mode="implicit"), nc=10, phi=0.68), 10),
}


def _compression(model_kw: str):
    """A 108-sphere jittered fcc bed compressed 5 % by the uniaxial protocol (through its
    checkpoint and resume path: 2 increments, then the rest resumed)."""
    from mcdem import reference
    from mcdem.engine.timestep import hertz_dt
    from mcdem.scenes.compression import compression_scene, uniaxial_compression

    mat = mcdem.Material(23.3e3, 0.5, 1000.0)
    if model_kw == "amc_cal":
        mc, e_scale = mcdem.calibrated_multicontact(0.5, closure="advanced")
        mat = mcdem.Material(23.3e3 * e_scale, 0.5, 1000.0)
    else:
        mc = {"hertz": None, "mc": MC(), "amc": MC(mpr=0.1)}[model_kw]
    model = mcdem.ContactModel(restitution=0.5, friction=0.2, multicontact=mc)

    def scene():
        x, r, box = reference.jittered_fcc_packing((3, 3, 3), 0.01, seed=3)
        lxy, h0 = tuple(box.lengths[:2]), float(box.upper[2])
        dt = hertz_dt(0.0097, 1000.0, mat)
        return compression_scene(x, r, lxy, h0, mat, model, dt), h0

    kw = dict(speed=0.01, samples=6, settle_steps=100)
    with tempfile.TemporaryDirectory() as d:
        ck = Path(d) / "ck.h5"
        sc, h0 = scene()
        uniaxial_compression(sc, end_height=0.95 * h0, checkpoint=ck, max_increments=2, **kw)
        sc, h0 = scene()
        res = uniaxial_compression(sc, end_height=0.95 * h0, checkpoint=ck, resume=True, **kw)
    cols = ("phi", "stress", "stress_bottom", "coordination", "time", "max_overlap")
    return {f"curve.{c}": getattr(res, c) for c in cols if hasattr(res, c)}


def _shear(model: str):
    """A 200-sphere Lees–Edwards run (reduced units) through its checkpoint: interrupted
    past 0.27 strain and resumed; the series and the summary's numbers."""
    import h5py

    from mcdem.scenes.shear import ShearParams, run_shear

    kw = dict(phi=0.7, shear_rate_star=0.02, n=200, pre_strain=0.2, window_strain=0.1)
    kw.update(max_transient_strain=0.2, sample_strain=0.2, samples_per_strain=50, model=model)
    p = ShearParams.resolve(**kw)

    class Stop(Exception):
        pass

    def stop(strain, phase, sample):
        if strain > 0.27:
            raise Stop

    with tempfile.TemporaryDirectory() as d:
        try:
            run_shear(p, d, checkpoint_strain=0.1, log=stop)
        except Stop:
            pass
        summary = run_shear(p, d, checkpoint_strain=0.1)
        with h5py.File(Path(d) / "series.h5") as f:
            out = {f"series.{k}": f[k][...] for k in f}
    timing = ("time", "wall", "per_s")  # the machine's speed, not the run's result
    for k, v in summary.items():
        if isinstance(v, (int, float)) and not any(t in k for t in timing):
            out[f"summary.{k}"] = v
    return out


def _scene_file():
    """The packaged bed scene (gravity, floor, periodic x-y, friction), 400 steps."""
    from mcdem.scenes.scene_file import run_scene

    with tempfile.TemporaryDirectory() as d:
        res = run_scene("bed", out=d, steps=400)
        rows = np.loadtxt(Path(d) / "observables.csv", delimiter=",", comments="#", skiprows=1)
    return {"observables.csv": rows, "final.pressure": res["final"]["pressure"]}


#: name -> a function returning {array name: array} of a protocol run
PROTOCOLS = {
    **{
        f"compression_{m}": (lambda m=m: _compression(m)) for m in ("hertz", "mc", "amc", "amc_cal")
    },
    **{f"shear_{m}": (lambda m=m: _shear(m)) for m in ("hertz", "amc_cal")},
    "scene_bed": _scene_file,
}


def _digest(a) -> str:
    a = np.ascontiguousarray(np.asarray(a))
    h = hashlib.sha256(str(a.dtype).encode() + str(a.shape).encode())
    h.update(a.tobytes())
    return h.hexdigest()[:20]


def _arrays(sim: mcdem.Simulation) -> dict[str, object]:
    out: dict[str, object] = {}
    for k, v in sim.state.snapshot().items():
        out[f"state.{k}"] = v
    for k, v in sim.contacts().items():
        out[f"contacts.{k}"] = v
    out["wall_forces"] = sim.wall_forces()
    for k, v in sim.observables().items():
        out[f"observables.{k}"] = v
    for k, v in sim.diagnostics().items():
        if isinstance(v, (int, float, np.ndarray, np.number)):
            out[f"diagnostics.{k}"] = v
    rs = sim._core.restart_state()
    for k, v in rs.items():
        if isinstance(v, (np.ndarray, int, float)):
            out[f"restart.{k}"] = v
    return out


def fingerprint(names=None, protocols=True) -> dict[str, dict[str, str]]:
    result = {}
    for name, run in PROTOCOLS.items() if protocols else ():
        if names and name not in names:
            continue
        arrays = run()
        result[name] = {k: _digest(v) for k, v in arrays.items()}
        print(f"{name:28s} {len(arrays):3d} arrays", file=sys.stderr)
    for name, (build, steps) in SCENES.items():
        if names and name not in names:
            continue
        sim = build()
        sim.run(steps // 2)
        with tempfile.TemporaryDirectory() as d:
            path = Path(d) / "c.h5"
            sim.save(path)
            sim.run(steps - steps // 2)
            arrays = _arrays(sim)
            again = mcdem.Simulation.load(path)
            again.run(steps - steps // 2)
            restarted = _arrays(again)
        for k in arrays:
            # diagnostics count events since the object was made (sorts, list builds)
            if k.startswith("diagnostics.") or k == "restart.n_builds":
                continue
            if _digest(arrays[k]) != _digest(restarted[k]):
                raise SystemExit(f"{name}: the restart is not bit-identical in {k}")
        result[name] = {k: _digest(v) for k, v in arrays.items()}
        print(f"{name:28s} {len(arrays):3d} arrays", file=sys.stderr)
    return result


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--write", type=Path, help="write the fingerprint here")
    g.add_argument("--compare", type=Path, help="compare with this fingerprint")
    ap.add_argument("--scene", action="append", help="only these scenes (repeatable)")
    ap.add_argument(
        "--engine-only",
        action="store_true",
        help="skip the protocol runs (compression, shear, scene file: about a minute)",
    )
    a = ap.parse_args(argv)
    fp = fingerprint(a.scene, protocols=not a.engine_only)
    if a.write:
        a.write.write_text(json.dumps(fp, indent=1, sort_keys=True) + "\n")
        n = sum(len(v) for v in fp.values())
        print(f"{len(fp)} scenes, {n} arrays -> {a.write}")
        return 0
    ref = json.loads(a.compare.read_text())
    bad, n = [], 0
    for name, arrays in fp.items():
        for k, h in arrays.items():
            n += 1
            if ref.get(name, {}).get(k) != h:
                bad.append(f"{name}: {k}")
    missing = [f"{s}: {k}" for s in fp for k in ref.get(s, {}) if k not in fp[s]]
    for b in bad + [f"{m} (missing)" for m in missing]:
        print("DIFFERS", b)
    print(f"{len(fp)} scenes, {n} arrays compared, {len(bad) + len(missing)} differ")
    return 1 if bad or missing else 0


if __name__ == "__main__":
    sys.exit(main())
