"""The stability map: how far each model gets when a periodic random packing is compressed
toward phi = 0.9, per Poisson ratio and time step, and how it stops.

Protocol (the one of ``benchmarks/mc_tradeoff.py --stability``, which now calls
:func:`compress_periodic`): ``n`` spheres of diameter 1 (E = 1, rho = 1, Poisson ratio nu;
e = 0.3, frictionless, a weak background drag 0.02 / t_c) in a cubic periodic box, from the
relaxed random packing :func:`mcdem.scenes.packing.periodic_packing` at phi0 = 0.6, compressed
affinely (``Simulation.set_box(..., scale_positions=True)``) in steps of 0.01 in phi, each
followed by 2 t_c of relaxation, to phi1 = 0.9. t_c = :func:`mcdem.engine.timestep.contact_time`
(two equal spheres at 1 % overlap; it depends on nu through E*), dt = (dt/t_c) t_c.

Recorded: the phi of the last completed stage (``phi_reached``) and what stopped the run
(``stop_kind``): ``"none"`` when it reached phi1, otherwise the ``kind`` of the engine's
:class:`~mcdem.SimulationError` (``"overlap"``: the overlap guard, ``"multicontact"``: a
multi-contact runaway or a failed implicit iteration, ``"nan"``: the engine's own
non-finite-state guard). Every step the state (positions, velocities, forces) is checked: a
non-finite value that the engine did not report is an engine bug, raised as
:class:`UncaughtNonFinite` with a reproducer, never recorded as a stop.

Models (:data:`MODELS`): Hertz; standard MC (gamma = 1) explicit and implicit (default
tolerance 1e-10); advanced MC (gamma = 1, MPR = 0.1, explicit) with the fallback (the
paper's switch) and the cap action — the ``mcdem compress --model mc/amc`` defaults.
"""

from __future__ import annotations

import json
import math
import os
import time
import warnings
from pathlib import Path

import numpy as np

from ...engine import Box, ContactModel, Material, Simulation, parallel
from ...engine.presets import preset_multicontact
from ...engine.timestep import contact_time
from ...errors import SimulationError
from ...io.files import write_json
from ...scenes.packing import periodic_packing

__all__ = [
    "MODELS",
    "UncaughtNonFinite",
    "compress_periodic",
    "stability_task",
    "make_packing",
    "reproduce",
]

#: the stability map's models: name -> (multi-contact model or None, legend label)
MODELS = {
    "hertz": (None, "Hertz"),
    "mc_explicit": (preset_multicontact("mc")[0], "standard MC, explicit"),
    "mc_implicit": (preset_multicontact("mc", mode="implicit")[0], "standard MC, implicit"),
    "amc_fallback": (preset_multicontact("amc")[0], "advanced MC, fallback"),
    "amc_cap": (preset_multicontact("amc", action="cap")[0], "advanced MC, cap"),
}


class UncaughtNonFinite(AssertionError):
    """A non-finite value in the state that the engine's guard did not report (a bug)."""


def make_packing(n: int, phi0: float, seed: int) -> dict:
    """The start packing: ``{"positions", "radii", "length"}`` (diameter 1, cubic box)."""
    pk = periodic_packing(n, phi0, seed=seed)
    return {"positions": pk.positions, "radii": pk.radii, "length": np.asarray(pk.upper[0])}


def compress_periodic(
    mc,
    dt_over_tc: float,
    poisson: float = 0.5,
    n: int = 200,
    phi0: float = 0.6,
    phi1: float = 0.9,
    dphi: float = 0.01,
    relax_tc: float = 2.0,
    seed: int = 3,
    packing: dict | None = None,
    reproducer: str = "",
) -> dict:
    """One run of the stability protocol (module docstring) with multi-contact model ``mc``
    (``None``: Hertz). Returns ``{"phi_reached", "stop_kind", "message", "max_mc_ratio",
    "max_force", "steps", "L_ratio"}``. Raises :class:`UncaughtNonFinite` (with
    ``reproducer`` in its message) if a non-finite state escapes the engine."""
    pk = packing if packing is not None else make_packing(n, phi0, seed)
    x, r = np.asarray(pk["positions"], float), np.asarray(pk["radii"], float)
    L0 = float(pk["length"])
    mat = Material(1.0, poisson, 1.0)
    tc = contact_time(0.5, mat)
    sim = Simulation(
        Box((0.0, 0.0, 0.0), (L0,) * 3, (True,) * 3),
        ContactModel(restitution=0.3, multicontact=mc),
        dt=dt_over_tc * tc,
        force_dt=True,
        background_damping=0.02 / tc,
    )
    sim.add_particles(x, r, mat)
    vol = float(np.sum(4.0 / 3.0 * np.pi * r**3))
    steps = max(int(round(relax_tc / dt_over_tc)), 2)
    phi, kind, message, mx, fmax = phi0, "none", None, 0.0, 0.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # TimestepWarning: the large dt are the point here
        while phi < phi1 - 1e-9:
            target = min(phi + dphi, phi1)
            L = (vol / target) ** (1.0 / 3.0)
            try:
                sim.set_box(Box((0.0, 0.0, 0.0), (L,) * 3, (True,) * 3), scale_positions=True)
                for _ in range(steps):
                    sim.run(1)
                    st = sim.state
                    if not (
                        np.isfinite(st.positions).all()
                        and np.isfinite(st.velocities).all()
                        and np.isfinite(st.forces).all()
                    ):
                        raise UncaughtNonFinite(
                            f"non-finite state at step {sim.step} (phi {target:.3f}) not reported "
                            f"by the engine's guard; reproduce: {reproducer}"
                        )
                    mx = max(mx, float(sim.diagnostics().get("max_mc_ratio", 0.0)))
                fmax = max(fmax, float(np.abs(sim.state.forces).max()))
            except SimulationError as exc:
                kind, message = exc.kind, str(exc)
                break
            phi = target
    return {
        "phi_reached": round(phi, 6),
        "stop_kind": kind,
        "message": message,
        "max_mc_ratio": mx,
        "max_force": fmax,
        "steps": int(sim.step),
        "L_ratio": L0 / float(sim.box.lengths[0]),
    }


def stability_task(params: dict, packing: dict, cache_file: str, code: str | None = None) -> dict:
    """One cell of the stability map (a dask task; writes its cache file). ``params``:
    ``model`` (a :data:`MODELS` name), ``poisson``, ``dt_over_tc``, ``n``, ``seed``, ``phi0``,
    ``phi1``; ``packing``: :func:`make_packing`'s arrays."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    p = params
    repro = (
        'python -c "from mcdem.workflows.tradeoff.stability import reproduce; '
        f'reproduce({json.dumps({k: v for k, v in p.items() if k != "packing"})!r})"'
    )
    c0 = time.process_time()
    with parallel.num_threads(1):
        res = compress_periodic(
            MODELS[p["model"]][0],
            p["dt_over_tc"],
            p["poisson"],
            n=p["n"],
            phi0=p["phi0"],
            phi1=p["phi1"],
            seed=p["seed"],
            packing=packing,
            reproducer=repro,
        )
    out = {
        "kind": "stability",
        "params": params,
        "code": code,
        **res,
        "cpu_time_s": time.process_time() - c0,
    }
    if not math.isfinite(out["phi_reached"]):
        raise UncaughtNonFinite(f"phi_reached is not finite; reproduce: {repro}")
    write_json(Path(cache_file), out, indent=None)
    return out


def reproduce(params_json: str) -> dict:
    """Rerun one cell of the map from its parameters (the JSON of a cache file's ``params``)
    and print the result: the reproducer an :class:`UncaughtNonFinite` names."""
    p = json.loads(params_json)
    res = compress_periodic(
        MODELS[p["model"]][0],
        p["dt_over_tc"],
        p["poisson"],
        n=p["n"],
        phi0=p["phi0"],
        phi1=p["phi1"],
        seed=p["seed"],
    )
    print(res)
    return res
