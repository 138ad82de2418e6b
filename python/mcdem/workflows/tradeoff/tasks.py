"""The atlas's own kinds of task (the compression and the nonlocal reference are the
calibration's :func:`~mcdem.workflows.calibration.tasks.dem_task` and
:func:`~mcdem.workflows.calibration.tasks.reference_task`): one sphere between two platens
against its quasi-static fixed point, and one single-sphere FEM solve. Each writes its
result to its cache file; :func:`code_of` is the code hash stored with every result.

Cost: ``cpu_time_s`` is :func:`time.process_time` of the measured part only (the DEM run,
the FEM solve), in a worker on one thread (``OMP_NUM_THREADS=1``,
:func:`mcdem.parallel.num_threads`); for runs of milliseconds it is the median of
``timing_repeats`` identical runs.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
import warnings
from pathlib import Path

import numpy as np

from ... import _core
from ...engine import Box, ContactModel, Material, Simulation, parallel
from ...errors import SimulationError, TimestepWarning
from ...io.files import write_json
from ...reference import compression as fem_compression
from ...reference import forms as fem_forms
from ...reference import mesh as fem_mesh
from ...reference import sphere_compression
from ..calibration import code_hash, code_kind, dem_task, hash_sources, multicontact_of
from . import stability as _stability

__all__ = ["sphere_task", "fem_task", "dem_task_quiet", "code_of", "FIXED_POINT_TOLERANCE"]

#: tolerance of the implicit solve that gives the single sphere's quasi-static fixed point
FIXED_POINT_TOLERANCE = 1e-12


def _sphere_sim(p: dict, model: ContactModel, gap: float, dt: float) -> Simulation:
    """One sphere of radius R at the origin, platens at z = -(R - gap) (normal +z) and
    z = +(R - gap) (normal -z)."""
    R = p["radius"]
    mat = Material(p["youngs_modulus"] * p["e_scale"], p["poisson"], p["density"])
    sim = Simulation(Box((-2 * R,) * 3, (2 * R,) * 3), model, dt=dt, force_dt=True)
    sim.add_particles(np.zeros((1, 3)), np.array([R]), mat)
    sim.add_wall((0.0, 0.0, -(R - gap)), (0.0, 0.0, 1.0))
    sim.add_wall((0.0, 0.0, R - gap), (0.0, 0.0, -1.0))
    return sim


def sphere_task(params: dict, cache_file: str, code: str | None = None) -> dict:
    """One sphere compressed between two platens to delta/R = ``x_end`` per platen at
    ``platen_speed`` (each platen) with the model of ``params`` (the keys of
    :func:`~mcdem.workflows.calibration.tasks.multicontact_of` + ``e_scale``, ``restitution``),
    time step ``dt``; the error is the platen force at the end against the quasi-static fixed
    point of the same model at the same platen positions (implicit, tolerance
    :data:`FIXED_POINT_TOLERANCE`, velocities zero: no damping, no lag). A run stopped by the
    engine is a result (``failure``, cached: it is deterministic)."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    p = params
    R, x, v, dt = p["radius"], p["x_end"], p["platen_speed"], p["dt"]
    mc = multicontact_of(p)
    model = ContactModel(restitution=p["restitution"], friction=0.0, multicontact=mc)
    n = int(math.ceil(x * R / (v * dt)))
    v_exact = x * R / (n * dt)  # lands exactly on delta = x R
    out = {"kind": "sphere", "params": params, "code": code, "steps": n, "failure": None}
    cpu = []
    with parallel.num_threads(1), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # TimestepWarning at the large dt/t_c values
        try:
            for _ in range(int(p.get("timing_repeats", 1))):
                sim = _sphere_sim(p, model, 0.0, dt)
                sim.set_wall_velocity(0, (0.0, 0.0, v_exact))
                sim.set_wall_velocity(1, (0.0, 0.0, -v_exact))
                c0 = time.process_time()
                sim.run(n)
                cpu.append(time.process_time() - c0)
            force = float(np.linalg.norm(sim.wall_forces()[1]))
        except SimulationError as exc:
            out["failure"] = {"kind": exc.kind, "step": exc.step, "message": str(exc)}
            force = float("nan")
        fp_mc = (
            None
            if mc is None
            else dataclasses.replace(
                multicontact_of(
                    {
                        **p,
                        "mode": "implicit",
                        "tolerance": FIXED_POINT_TOLERANCE,
                        "kernel_refresh": 1,
                    }
                ),
                max_iterations=10000,
            )
        )
        fp = _sphere_sim(
            p,
            ContactModel(restitution=p["restitution"], friction=0.0, multicontact=fp_mc),
            x * R,
            dt,
        )
        try:
            fp.evaluate_forces()
            f_ref = float(np.linalg.norm(fp.wall_forces()[1]))
        except SimulationError as exc:  # no fixed point: the error is undefined
            out["failure"] = out["failure"] or {
                "kind": exc.kind,
                "step": exc.step,
                "message": f"fixed point: {exc}",
            }
            f_ref = float("nan")
    ok = math.isfinite(force) and math.isfinite(f_ref) and f_ref > 0
    out.update(
        force=force,
        force_fixed_point=f_ref,
        error=abs(force / f_ref - 1.0) if ok else None,
        force_over_ER2=force / (p["youngs_modulus"] * p["e_scale"] * R * R),
        cpu_time_s=float(np.median(cpu)) if cpu else None,
        cpu_times_s=cpu,
    )
    write_json(Path(cache_file), out, indent=None)
    return out


def dem_task_quiet(*args):
    """The calibration's :func:`~mcdem.workflows.calibration.tasks.dem_task` without its
    :class:`~mcdem.TimestepWarning` (the atlas runs large dt/t_c on purpose; the warning
    would fill the workers' logs)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TimestepWarning)
        return dem_task(*args)


def fem_task(params: dict, cache_file: str, code: str | None = None) -> dict:
    """One single-sphere FEM solve (:func:`mcdem.reference.sphere_compression`: ``mode``,
    ``poisson``, ``displacements``, ``refinement``). Solves under a second take
    ``timing_repeats`` times (median CPU time)."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    p = params
    cpu = []
    with parallel.num_threads(1):
        while True:
            c0 = time.process_time()
            r = sphere_compression(
                p["mode"], p["poisson"], p["displacements"], refinement=p["refinement"]
            )
            cpu.append(time.process_time() - c0)
            if cpu[0] > 1.0 or len(cpu) >= int(p.get("timing_repeats", 1)):
                break
    out = {
        "kind": "fem",
        "params": params,
        "code": code,
        "force": r.force.tolist(),
        "contact_radius": r.contact_radius.tolist(),
        "n_dofs": int(r.n_dofs),
        "cpu_time_s": float(np.median(cpu)),
        "cpu_times_s": cpu,
    }
    write_json(Path(cache_file), out, indent=None)
    return out


_HASHES: dict = {}


def code_of(params: dict) -> str:
    """The code hash stored with a result: the calibration's for its kinds (``dem``,
    ``reference``); for the atlas's kinds the contents of the engine and the protocol's
    module (``sphere``: this module; ``stability``: :mod:`.stability`) or of the FEM
    (``fem``: reference/compression.py, mesh.py, forms.py)."""
    kind = params["kind"]
    if kind in ("dem", "reference"):
        return code_hash(code_kind(params))
    if kind not in _HASHES:
        files = {
            "sphere": [_core.__file__, __file__],
            "stability": [_core.__file__, _stability.__file__],
            "fem": [fem_compression.__file__, fem_mesh.__file__, fem_forms.__file__],
        }[kind]
        _HASHES[kind] = hash_sources(files)
    return _HASHES[kind]
