"""The two kinds of task a calibration runs on dask (or inline), each writing its result to
its cache file: the nonlocal reference curve of one nu, and one DEM compression; and the
hash of the code a result was computed with."""

from __future__ import annotations

import hashlib
import os
import time
import traceback
from pathlib import Path

import numpy as np

from ... import _core, reference
from ...engine import ContactModel, Material, MultiContact, parallel
from ...engine.presets import DEFAULT_ACTION, preset_multicontact
from ...errors import InputError
from ...io.files import write_json
from ...reference import ReferenceBox, compress_packing
from ...scenes import compression as compression_protocol
from ...scenes.compression import compression_scene, uniaxial_compression
from .spec import make_kernel

__all__ = [
    "reference_task",
    "dem_task",
    "code_hash",
    "code_kind",
    "hash_sources",
    "multicontact_of",
    "MC_OPTION_DEFAULTS",
]


def reference_task(params: dict, packing: dict, cache_file: str, code: str | None = None) -> dict:
    """The nonlocal reference curve of one nu (a dask task; writes its cache file)."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    t0 = time.perf_counter()
    c0 = time.process_time()
    lx, ly = packing["lengths_xy"]
    heights = np.asarray(packing["heights"], float)
    box = ReferenceBox([0.0, 0.0, 0.0], [lx, ly, heights[0]])
    ref = compress_packing(
        np.asarray(packing["positions"]),
        np.asarray(packing["radii"]),
        box,
        params["youngs_modulus"],
        params["poisson"],
        make_kernel(params["kernel"], params["poisson"]),
        heights,
        contact_points=params["contact_points"],
        on_lost="stop",
    )
    out = {
        "kind": "reference",
        "params": params,
        "code": code,
        "phi": ref.phi.tolist(),
        "stress": ref.stress.tolist(),
        "lost": ref.lost,
        "lost_step": ref.lost_step,
        "kernel": ref.kernel,
        "seconds": ref.seconds.tolist(),
        "wall_time_s": time.perf_counter() - t0,
        "cpu_time_s": time.process_time() - c0,
    }
    write_json(Path(cache_file), out, indent=None)
    return out


def dem_task(
    params: dict, packing: dict, phi_grid, cache_file: str, code: str | None = None
) -> dict:
    """One DEM compression (a dask task; writes its cache file). ``params``: model
    (hertz | mc | amc), gamma, mpr, e_scale, poisson, dt, speed, ... ; the stress is
    returned on ``phi_grid`` (NaN past a truncated end)."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    try:
        return _dem_run(params, packing, phi_grid, cache_file, code)
    except Exception as exc:  # noqa: BLE001 - reported in the row, not cached (a rerun retries)
        return {
            "kind": "dem",
            "params": params,
            "stress": [float("nan")] * len(phi_grid),
            "failure": {
                "kind": "error",
                "message": f"{type(exc).__name__}: {exc}",
                "traceback": traceback.format_exc(),
            },
            "max_correction": None,
        }


#: multi-contact options a DEM evaluation may carry beyond model/gamma/mpr/mode (the speed/
#: accuracy atlas varies them); a key is present in ``params`` only when it differs from this
#: default, so the keys of evaluations that do not set it (every calibration) are unchanged
MC_OPTION_DEFAULTS = {
    "action": DEFAULT_ACTION,
    "contact_points": "lens",
    "kernel_refresh": 1,
    "tolerance": 1e-10,
}


def multicontact_of(p: dict) -> MultiContact | None:
    """The multi-contact model of evaluation parameters ``p`` (``model`` hertz | mc | amc |
    mc_patch, ``gamma``, ``mpr``, ``mode`` and the optional :data:`MC_OPTION_DEFAULTS` keys):
    the preset (:mod:`mcdem.engine.presets`) with these values."""
    if p["model"] not in ("hertz", "mc", "amc", "mc_patch"):
        raise InputError(f"unknown model {p['model']!r}")
    if p["model"] == "hertz":
        return None
    if p["model"] == "amc" and p["mpr"] is None:
        raise InputError("model 'amc' needs an mpr")
    opt = {k: p.get(k, v) for k, v in MC_OPTION_DEFAULTS.items()}
    mc, _ = preset_multicontact(
        p["model"],
        gamma=p["gamma"],
        mode=p["mode"],
        mpr=p["mpr"] if p["model"] == "amc" else None,
        action=opt["action"],
        contact_points=opt["contact_points"],
        kernel_refresh=int(opt["kernel_refresh"]),
        tolerance=float(opt["tolerance"]),
    )
    return mc


def _dem_run(params: dict, packing: dict, phi_grid, cache_file: str, code) -> dict:
    t0 = time.perf_counter()
    p = params
    mc = multicontact_of(p)
    model = ContactModel(restitution=p["restitution"], friction=0.0, multicontact=mc)
    mat = Material(p["youngs_modulus"] * p["e_scale"], p["poisson"], p["density"])
    heights = np.asarray(packing["heights"], float)
    x = np.asarray(packing["positions"], float)
    radii = np.asarray(packing["radii"], float)
    if p.get("replica"):  # ensemble member k: a seeded sub-micron jitter of the positions
        rng = np.random.default_rng([int(p["replica"]), 20261214])
        x = x + p["replica_jitter"] * float(radii.mean()) * rng.standard_normal(x.shape)
    with parallel.num_threads(1):
        c0 = time.process_time()  # the DEM part: scene set-up and compression
        scene = compression_scene(x, radii, packing["lengths_xy"], heights[0], mat, model, p["dt"])
        hold = int(p.get("hold_steps", 0))
        if hold:  # quasi-static: one sample at each reference height, after the hold
            res = uniaxial_compression(
                scene,
                speed=p["speed"],
                sample_heights=heights[1:],
                hold_steps=hold,
                settle_steps=p["settle_steps"],
                model_name=p["model"],
                on_failure="truncate",
            )
            s = np.full(len(heights), np.nan)
            s[: res.stress.size] = res.stress
        else:
            res = uniaxial_compression(
                scene,
                end_height=float(heights[-1]),
                speed=p["speed"],
                samples=p["samples_per_step"] * (len(heights) - 1),
                settle_steps=p["settle_steps"],
                model_name=p["model"],
                on_failure="truncate",
            )
            s = res.at_phi(np.asarray(phi_grid, float))
            s[0] = res.stress[0]
        cpu = time.process_time() - c0
    out = {
        "kind": "dem",
        "params": params,
        "code": code,
        "stress": s.tolist(),
        "phi_raw": res.phi.tolist(),
        "stress_raw": res.stress.tolist(),
        "max_correction": float(np.max(res.max_correction)),
        "max_overlap": float(np.max(res.max_overlap)),
        "failure": res.info.get("failure"),
        "steps": res.info["steps"],
        "wall_time_s": time.perf_counter() - t0,
        "cpu_time_s": cpu,
    }
    write_json(Path(cache_file), out, indent=None)
    return out


def code_kind(params: dict) -> str:
    """Which source set an evaluation depends on (:func:`code_hash`)."""
    if params["kind"] == "dem":
        return "dem"
    return "reference-sphere" if params.get("kernel") == "sphere" else "reference"


_CODE_HASHES: dict = {}
_REFERENCE = Path(reference.__file__).parent


def _source_set(kind: str) -> list[Path]:
    if kind == "reference-sphere":  # every reference source: the sphere kernel rests on the FEM
        return sorted(_REFERENCE.rglob("*.py"))
    if kind == "reference":  # the half-space path: solver, kernels, protocol, boxes
        return sorted((_REFERENCE / "nonlocal_solver").glob("*.py")) + [
            _REFERENCE / f for f in ("kernels.py", "compress_packing.py", "geometry.py")
        ]
    # the compiled engine and the compression protocol
    return [Path(_core.__file__), Path(compression_protocol.__file__)]


def code_hash(kind: str) -> str:
    """A hash of the code an evaluation runs, stored with its result (not part of the key:
    in a tree where the engine and the solver are rebuilt often, a key on the code would
    make every rebuild discard the cache). Results of other code versions are used and
    counted as ``evaluations_stale``; ``--recompute-stale`` recomputes them.

    ``kind`` (:func:`code_kind`): ``reference`` (the half-space path: the nonlocal solver,
    kernels, protocol, boxes), ``reference-sphere`` (every reference source: the sphere kernel
    rests on the FEM), ``dem`` (the compiled engine and the compression protocol). The hash is
    of the *contents* of the source set, independent of file names and their order, so moving
    code between files of the set without changing it keeps the hash."""
    if kind not in _CODE_HASHES:
        _CODE_HASHES[kind] = hash_sources(_source_set(kind))
    return _CODE_HASHES[kind]


def hash_sources(files) -> str:
    """The hash of the *contents* of a set of files, independent of their names and order
    (the code hash of :func:`code_hash`; other workflows hash their own source sets with it)."""
    digests = sorted(hashlib.sha256(Path(f).read_bytes()).digest() for f in files)
    return hashlib.sha256(b"".join(digests)).hexdigest()[:16]
