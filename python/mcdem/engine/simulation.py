"""The Simulation: particles, walls, box and contact model, stepped in C++.

C++ owns the time loop (:meth:`Simulation.run` releases the GIL); Python describes the
experiment (protocols, observers, I/O).
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np

from .. import _core
from .._arrays import as_float_array, as_vec3
from ..errors import InputError, TimestepWarning
from ..io.files import package_version, source_commit
from .box import Box
from .checkpoint import read_checkpoint, write_checkpoint
from .contact import ContactModel, MCKernel
from .materials import Material
from .patch_kernel import patch_table
from .state import State

__all__ = ["Simulation", "coordination_without_rattlers"]


class Simulation:
    """A DEM simulation of spheres.

    Args:
        box: the :class:`Box`.
        model: the :class:`ContactModel`.
        dt: time step [s]. Checked against a stability estimate when particles are added
            (see :meth:`stable_dt`); ``force_dt=True`` skips that check.
        gravity: (3,) gravitational acceleration [m/s^2].
        skin: neighbour-list skin [m]; ``None`` = 10% of the largest diameter.
        max_overlap_ratio: guard: a contact overlap above this fraction of the smaller radius
            stops the run with :class:`SimulationError`.
        background_damping: viscous drag rate eta [1/s] (F = -m eta v'); 0 for physics runs.
        spatial_sort: let the engine keep its working copy of the particles sorted in space
            (re-sorted at every neighbour rebuild; see :attr:`spatial_sort`). Default on.

    The step order (velocity Verlet; see ``cpp/include/mcdem/simulation.hpp``): kick, drift,
    walls move / Lees–Edwards offset advances, wrap, neighbour refresh, multi-contact
    aggregation (if on), pair forces, deterministic per-particle gather, kick, guards.
    """

    def __init__(
        self,
        box: Box,
        model: ContactModel,
        dt: float,
        gravity=(0.0, 0.0, 0.0),
        skin: float | None = None,
        max_overlap_ratio: float = 0.5,
        background_damping: float = 0.0,
        force_dt: bool = False,
        spatial_sort: bool = True,
        lost: str = "error",
    ):
        if not isinstance(box, Box):
            raise InputError(f"box must be a mcdem.Box, got {type(box).__name__}")
        if not isinstance(model, ContactModel):
            raise InputError(f"model must be a mcdem.ContactModel, got {type(model).__name__}")
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise InputError(f"dt must be finite and > 0, got {dt!r}")
        if not (max_overlap_ratio > 0):
            raise InputError(f"max_overlap_ratio must be > 0, got {max_overlap_ratio}")
        self.box = box
        self.model = model
        self._force_dt = bool(force_dt)
        cm, mc = model._to_core()
        self._core = _core.Simulation(box._to_core(), cm, mc, float(dt))
        self._core.gravity = list(as_vec3("gravity", gravity))
        self._core.max_overlap_ratio = float(max_overlap_ratio)
        self._core.background_damping = float(background_damping)
        self._core.spatial_sort = bool(spatial_sort)
        self.lost = lost
        self._skin = skin
        if skin is not None:
            self._core.skin = float(skin)
        self._materials: list[Material] = []
        self._wall_materials: list[Material | None] = []
        self.state = State(self)

    # ---- set-up -----------------------------------------------------------------------
    def _material_index(self, material: Material) -> int:
        if not isinstance(material, Material):
            raise InputError(f"material must be a mcdem.Material, got {type(material).__name__}")
        for k, m in enumerate(self._materials):
            if m == material:
                return k
        self._materials.append(material)
        k = self._core.add_material(_to_core_material(material))
        self._push_patch_kernels(self.model, [k])
        return k

    def _push_patch_kernels(self, model: ContactModel, materials=None) -> None:
        """Hand the engine the sphere_patch kernel table of each material (it depends on nu),
        when ``model`` uses that kernel."""
        mc = model.multicontact
        if mc is None or mc.kernel is not MCKernel.SPHERE_PATCH:
            return
        for k in range(len(self._materials)) if materials is None else materials:
            t = patch_table(self._materials[k].poisson_ratio)
            self._core.set_patch_kernel(k, t.coupling, t.self_reg, t.c_log, t.dtheta, t.dalpha)

    def add_particles(
        self,
        positions,
        radii,
        material: Material,
        velocities=None,
        angular_velocities=None,
        densities=None,
        ids=None,
    ) -> None:
        """Add N spheres of one material.

        Args:
            positions: (N, 3) [m]. radii: (N,) [m], > 0.
            material: their :class:`Material` (its density unless ``densities`` is given).
            velocities, angular_velocities: (N, 3) [m/s], [rad/s]; default 0.
            densities: (N,) [kg/m^3] per-particle densities (e.g. buoyancy-reduced).
            ids: (N,) integer ids (default: running index).
        """
        r_in = np.asarray(radii)
        n = r_in.shape[0] if r_in.ndim == 1 else -1
        r = as_float_array("radii", radii, (None,))
        n = r.shape[0]
        x = as_float_array("positions", positions, (n, 3))
        bad = np.flatnonzero(~(r > 0))
        if bad.size:
            raise InputError(f"radii: particle {bad[0]} has non-positive radius {r[bad[0]]}")
        v = None if velocities is None else as_float_array("velocities", velocities, (n, 3))
        w = (
            None
            if angular_velocities is None
            else as_float_array("angular_velocities", angular_velocities, (n, 3))
        )
        rho = None if densities is None else as_float_array("densities", densities, (n,))
        if rho is not None:
            bad = np.flatnonzero(~(rho > 0))
            if bad.size:
                raise InputError(
                    f"densities: particle {bad[0]} has non-positive density {rho[bad[0]]}"
                )
        elif not material.density > 0:
            raise InputError("material.density must be > 0 for particles")
        id_arr = None
        if ids is not None:
            id_arr = np.ascontiguousarray(np.asarray(ids), dtype=np.int64)
            if id_arr.shape != (n,):
                raise InputError(f"ids: expected shape ({n},), got {id_arr.shape}")
        n0 = self._core.n_particles
        lo, hi = np.asarray(self.box.lower, float), np.asarray(self.box.upper, float)
        for a in range(3):
            if self.box.periodic[a]:
                continue
            out = np.flatnonzero((x[:, a] < lo[a] - r) | (x[:, a] > hi[a] + r))
            if out.size:
                k = out[0]
                raise InputError(
                    f"particle {n0 + k} lies outside the box: its {'xyz'[a]} = {x[k, a]:.6g} m "
                    f"is more than its radius {r[k]:.3g} m outside [{lo[a]:.6g}, {hi[a]:.6g}] "
                    f"on the open {'xyz'[a]} axis ({out.size} particle(s) outside)"
                )
        for k in range(self._core.n_walls):
            p = np.asarray(self._core.wall_point(k))
            nrm = np.asarray(self._core.wall_normal(k))
            h = (x - p) @ nrm
            bad = np.flatnonzero(h < 0)
            if bad.size:
                raise InputError(
                    f"particle {n0 + bad[0]} lies behind wall {k} (its centre is "
                    f"{-h[bad[0]]:.3g} m past the plane: overlap > radius)"
                )
        mi = self._material_index(material)
        if not self._force_dt:
            self._check_dt(r, material, rho)
        self._core.add_particles(x, r, v, w, rho, mi, id_arr)
        if self._skin is None:
            self._core.skin = 0.2 * float(np.max(self.state.radii))

    def add_wall(
        self, point, normal, velocity=(0.0, 0.0, 0.0), material: Material | None = None
    ) -> int:
        """Add a planar wall: the solid is the half-space behind ``point`` opposite to
        ``normal`` (which points into the domain). ``velocity`` [m/s] moves it (platen).
        ``material=None`` is rigid. Returns the wall index (creation order)."""
        p = as_vec3("wall point", point)
        nrm = as_vec3("wall normal", normal)
        v = as_vec3("wall velocity", velocity)
        if not np.any(nrm != 0.0):  # not norm() == 0: |n|^2 underflows for tiny normals
            raise InputError(f"wall {self._core.n_walls}: normal must be non-zero")
        mi = -1 if material is None else self._material_index(material)
        w = self._core.add_wall(list(p), list(nrm), list(v), mi)
        self._wall_materials.append(material)
        return w

    @property
    def lost(self) -> str:
        """``"error"`` or ``"remove"``: what a run does with a particle whose centre lies
        farther than its radius outside the box on an open axis (checked at every step).
        ``"error"`` raises :class:`~mcdem.SimulationError` with ``kind == "lost"``,
        ``particles`` its first two user indices and a message naming the face, the step and
        the others; ``"remove"`` removes it at that step, as :meth:`remove_particles` does,
        and logs it in :meth:`lost_particles`."""
        return self._core.lost_policy.name

    @lost.setter
    def lost(self, policy: str) -> None:
        if policy not in ("error", "remove"):
            raise InputError(f'lost must be "error" or "remove", got {policy!r}')
        self._core.lost_policy = getattr(_core.LostPolicy, policy)

    def remove_particles(self, indices) -> None:
        """Remove particles by user index. The others keep their order (indices above a
        removed one shift down: ids do not change), their state and contact history; the
        removed ids are logged in :meth:`lost_particles` with the current step."""
        idx = np.asarray(indices)
        if idx.size and not np.issubdtype(idx.dtype, np.integer):
            raise InputError(f"remove_particles: indices must be integers, got {idx.dtype}")
        idx = idx.astype(np.int64).ravel()
        bad = np.flatnonzero((idx < 0) | (idx >= self.state.n))
        if bad.size:
            raise InputError(
                f"remove_particles: particle index {idx[bad[0]]} out of range [0, {self.state.n})"
            )
        self._core.remove_particles([int(k) for k in idx])

    def lost_particles(self) -> dict[str, np.ndarray]:
        """The particles removed so far (by ``lost="remove"`` or :meth:`remove_particles`):
        ``ids`` and ``steps`` (the step each was removed at), in removal order."""
        return {"ids": self._core.lost_ids(), "steps": self._core.lost_steps()}

    def set_wall_velocity(self, wall: int, velocity) -> None:
        self._core.set_wall_velocity(int(wall), list(as_vec3("wall velocity", velocity)))

    def set_wall_point(self, wall: int, point) -> None:
        self._core.set_wall_point(int(wall), list(as_vec3("wall point", point)))

    def wall_point(self, wall: int) -> np.ndarray:
        return np.asarray(self._core.wall_point(int(wall)))

    @property
    def n_walls(self) -> int:
        return self._core.n_walls

    def stable_dt(self, radii=None, material: Material | None = None, densities=None) -> float:
        """Stability estimate of the time step [s].

        Hertz: half the Rayleigh time of the smallest particle (the usual DEM criterion is
        0.1–0.3 t_R; dt above t_R/2 cannot resolve the contact at all). Hooke: t_c / 5 with
        t_c = pi sqrt(m*/k) of the lightest particle pair (Verlet is unstable at 0.64 t_c).
        At run time the guard :class:`TimestepWarning` checks the actual contacts.
        """
        r = np.asarray(self.state.radii if radii is None else radii)
        mat = material or (self._materials[0] if self._materials else None)
        if mat is None or r.size == 0:
            return math.inf
        rho = np.asarray(densities) if densities is not None else np.full(r.shape, mat.density)
        return self.model.normal.stable_dt(r, rho, mat)

    def _check_dt(self, r, material, rho) -> None:
        limit = self.stable_dt(r, material, rho)
        if self.dt > limit:
            raise InputError(
                f"dt = {self.dt:.3g} s exceeds the stability estimate {limit:.3g} s "
                "(see Simulation.stable_dt); pass force_dt=True to run anyway"
            )

    # ---- properties --------------------------------------------------------------------
    @property
    def dt(self) -> float:
        return self._core.dt

    @dt.setter
    def dt(self, value: float) -> None:
        self._core.dt = float(value)

    @property
    def time(self) -> float:
        return self._core.time

    @property
    def step(self) -> int:
        return self._core.step

    @property
    def gravity(self) -> np.ndarray:
        return np.asarray(self._core.gravity)

    @property
    def skin(self) -> float:
        return self._core.skin

    @property
    def spatial_sort(self) -> bool:
        """Whether the engine re-sorts its working copy of the particles along a Morton curve
        of the neighbour cells at every neighbour rebuild, so that particles close in space
        are close in memory (the force loops then hit the cache: 1.32x faster at 20,000
        particles handed in random order, 2.36x at 200,000; benchmarks/README.md, "Internal
        spatial sort").

        The user's order holds at the API whatever the engine does inside: ``state`` arrays,
        :meth:`contacts`, wall forces, :meth:`diagnostics`, errors, checkpoints and dumps
        refer to particles in the order they were added. The physics is the same: a
        reversed pair's kernel is exactly antisymmetric, only the order in which each
        particle sums its contact forces changes (rounding), so a run with and without sorting
        agree statistically, not bit for bit. Results stay bit-identical for any thread
        count, run chunking and across checkpoints either way. ``False`` works in the user's
        order (from the next rebuild on) and gives exactly the results of an engine that
        never sorts. Setting it marks the neighbour list for a rebuild."""
        return self._core.spatial_sort

    @spatial_sort.setter
    def spatial_sort(self, on: bool) -> None:
        self._core.spatial_sort = bool(on)

    @property
    def background_damping(self) -> float:
        return self._core.background_damping

    @background_damping.setter
    def background_damping(self, eta: float) -> None:
        self._core.background_damping = float(eta)

    @property
    def shear_offset(self) -> float:
        """Current Lees–Edwards image offset [m]."""
        return self._core.box.shear_offset

    def set_box(self, box: Box, scale_positions: bool = False) -> None:
        """Replace the box; ``scale_positions`` maps positions affinely (compression)."""
        if not isinstance(box, Box):
            raise InputError("box must be a mcdem.Box")
        if scale_positions and self.state.n:
            old_lo, old_len = np.asarray(self.box.lower), self.box.lengths
            x = (self.state.positions - old_lo) / old_len * box.lengths + np.asarray(box.lower)
            self._core.set_box(box._to_core(self.shear_offset))
            self.state.set_positions(x)
        else:
            self._core.set_box(box._to_core(self.shear_offset))
        self.box = box

    def set_model(self, model: ContactModel) -> None:
        """Swap the contact model (history of kept contacts survives)."""
        cm, mc = model._to_core()
        self._core.set_model(cm, mc)
        self._push_patch_kernels(model)
        self.model = model

    # ---- running -----------------------------------------------------------------------
    def run(
        self,
        n_steps: int,
        progress: bool = False,
        checkpoint: str | Path | None = None,
        checkpoint_every: int | None = None,
        chunk: int | None = None,
        every: int | None = None,
        callback=None,
    ) -> None:
        """Advance ``n_steps`` velocity-Verlet steps (in C++, GIL released).

        Args:
            progress: show a tqdm bar (steps, rate, ETA).
            checkpoint: path of an HDF5 checkpoint written every ``checkpoint_every`` steps
                and at the end (atomically: a failed run leaves the last good checkpoint
                intact).
            chunk: steps per C++ call (default: the checkpoint interval, or n_steps/100
                with a bar); results do not depend on it.
            every, callback: call ``callback(sim)`` (a callable or a sequence of them) each
                time the step counter ``sim.step`` reaches a multiple of ``every`` — the hook
                of trajectory writers (:class:`mcdem.io.TrajectoryWriter`), samplers and user
                protocols (a callback may move walls, change velocities or stop the run by
                raising). A callback object with a ``start(sim)`` method has it called
                before the first step (a trajectory writer writes its first frame there,
                the initial state).

        Raises:
            SimulationError: on a non-finite state, an overlap past ``max_overlap_ratio``,
                a multi-contact runaway or (``lost="error"``) a particle that left the box;
                the message names the particles and the step.

        Warns:
            TimestepWarning: when the stiffest contact gets fewer than ~20 steps per
                oscillation period (dt sqrt(S/m*) > 0.3), naming the pair.
        """
        n_steps = int(n_steps)
        if n_steps < 0:
            raise InputError(f"n_steps must be >= 0, got {n_steps}")
        callbacks = (
            []
            if callback is None
            else (list(callback) if isinstance(callback, (list, tuple)) else [callback])
        )
        if any(not callable(f) for f in callbacks):
            raise InputError(
                f"callback must be callable (or a sequence of callables), got {callback!r}"
            )
        if callbacks and every is None:
            every = getattr(callbacks[0], "every", None)
        if callbacks and every is None:
            raise InputError("run(callback=...) needs every=K (steps between calls)")
        if every is not None:
            if isinstance(every, bool) or int(every) != every or every < 1:
                raise InputError(f"every must be an integer >= 1, got {every!r}")
            every = int(every)
            if not callbacks:
                raise InputError("run(every=...) needs a callback")
        if checkpoint is not None and checkpoint_every is None:
            checkpoint_every = max(1, n_steps // 10)
        if chunk is None:
            chunk = checkpoint_every or (max(1, n_steps // 100) if progress else n_steps)
        chunk = max(1, int(chunk))
        bar = None
        if progress:
            from tqdm.auto import tqdm

            bar = tqdm(total=n_steps, unit="step", dynamic_ncols=True, leave=False)
        done = 0
        for f in callbacks:
            if callable(getattr(f, "start", None)):
                f.start(self)
        try:
            while done < n_steps:
                k = min(chunk - done % chunk, n_steps - done)
                if checkpoint is not None:
                    k = min(k, checkpoint_every - done % checkpoint_every)
                if every is not None:
                    k = min(k, every - self.step % every)
                self._core.run(k)
                done += k
                self._check_timestep()
                if bar is not None:
                    bar.update(k)
                if every is not None and self.step % every == 0:
                    for f in callbacks:
                        f(self)
                if checkpoint is not None and (done % checkpoint_every == 0 or done == n_steps):
                    self.save(checkpoint)
        finally:
            if bar is not None:
                bar.close()

    _warned_dt = False

    def _check_timestep(self) -> None:
        d = self._core.diagnostics()
        if d["max_omega_dt"] > 0.3 and not self._warned_dt:
            a, b = d["stiff_pair"]
            ids = self.state.ids
            other = f"particle {b} (id {ids[b]})" if b >= 0 else f"wall {-b - 1}"
            warnings.warn(
                f"time step resolves the stiffest contact (particle {a} (id {ids[a]}) with "
                f"{other}) with only {2 * math.pi / d['max_omega_dt']:.1f} steps per period "
                f"(dt sqrt(S/m*) = {d['max_omega_dt']:.3g} > 0.3); reduce dt below "
                f"{self.dt * 0.3 / d['max_omega_dt']:.3g} s",
                TimestepWarning,
                stacklevel=3,
            )
            self._warned_dt = True

    def _ensure_forces(self) -> None:
        # Observables read the contact forces of the last evaluation; before the first step
        # (or after positions were edited) there is none, and the elastic energy, stress and
        # contacts would silently describe no (or a stale) contact set. Evaluating here is
        # exactly what the next step would do first, so trajectories are unchanged.
        if not self._core.forces_valid:
            self._core.evaluate_forces()

    def evaluate_forces(self) -> None:
        """Evaluate forces at the current state (history is not advanced)."""
        self._core.evaluate_forces()

    # ---- observables -------------------------------------------------------------------
    def diagnostics(self) -> dict:
        """Largest overlap, stiffest contact, multi-contact statistics of the last step; the
        neighbour list (``n_pairs``, ``n_builds``), the OpenMP team of the gather
        (``threads``) and, while :attr:`stage_timing` is on, ``stage_seconds`` and
        ``stage_calls``: accumulated wall time [s] and call count per stage of the step."""
        return self._core.diagnostics()

    @property
    def stage_timing(self) -> bool:
        """Per-stage wall-clock timers of the step (off by default; when off they cost one
        branch per stage and step). Setting it (on or off) resets the timers; the sums
        appear in :meth:`diagnostics` as ``stage_seconds`` / ``stage_calls``, keyed by stage:
        ``kick_drift``, ``sort`` (spatial re-sort at a rebuild), ``neighbors`` (list build +
        history transfer), ``mc_geometry``, ``mc_aggregate`` (multi-contact only),
        ``pairs``, ``gather``, ``kick``, ``sync`` (the user-order state copied into and out
        of the engine's sorted working copy at each call of :meth:`run`)."""
        return self._core.stage_timing

    @stage_timing.setter
    def stage_timing(self, on: bool) -> None:
        self._core.stage_timing = bool(on)

    @property
    def energy_tracking(self) -> bool:
        """The energy ledger (off by default). Setting it on starts a fresh ledger at the
        current state (forces are evaluated first when stale); while on, every step adds the
        work of each force (one extra pass over contacts and particles: +40 % on a pairwise
        Hertz–Mindlin step, +29 % on a patch multi-contact step, N 2,000 at phi 0.85 on one
        thread, ``benchmarks/energy_ledger_bench.py``); off drops it. The ledger is part of
        the checkpoint. Read it with :meth:`energy_balance`."""
        return self._core.energy_tracking

    @energy_tracking.setter
    def energy_tracking(self, on: bool) -> None:
        self._core.energy_tracking = bool(on)

    def energy_balance(self) -> dict:
        """Where the energy went since :attr:`energy_tracking` was turned on [J].

        The works (trapezoid integrals of the rates on each step's synchronous state;
        derivation and references in ``cpp/include/mcdem/energy.hpp``), peculiar velocities
        v' relative to the Lees–Edwards stream:

        * ``shear_work`` = ``shear_contact_work`` + ``shear_kinetic_work``: what the
          Lees–Edwards boundary puts in, the integral of -shear_rate V P_xy (full pressure
          tensor, compression positive);
        * ``wall_work`` (moving walls on the particles), ``gravity_work``, ``drag_work``
          (background damping, <= 0);
        * contact works on the contact points' relative motion: ``normal_elastic_work``,
          ``normal_damping_work`` (<= 0), ``tangential_work``;

        the changes ``delta_kinetic`` (K'), ``delta_rotational``, ``delta_normal_energy``
        (U_n), ``delta_tangential_energy`` (U_t) since the start and their sum
        ``delta_energy``, and what they mean:

        * ``input`` = shear + wall + gravity work;
        * ``dissipation`` = -(normal damping + drag) - (tangential work + delta U_t): the
          restitution damping, the drag, Coulomb slip and tangential damping;
        * ``mc_work`` = normal elastic work + delta U_n: zero (to O(dt^2)) for a conservative
          normal law (Hertz, Hooke); for a multi-contact model the work its correction does
          (a lagged, cycling or switching closure heats the flow when it is > 0);
        * ``residual`` = delta K' + delta K_rot - (sum of all works): the ledger's own check
          (velocity Verlet's end term O(dt^2 F^2 / m) and round-off), so that
          ``input + mc_work = dissipation + delta K' + delta K_rot + delta U_n + delta U_t
          + residual``;
        * ``imbalance`` = (dissipation + all deltas - input) / input = (mc_work + residual)
          / input: the share of the dissipated and stored energy that no boundary put in (the
          closure's heating; ~0 for Hertz and Hooke; NaN without input);
        * ``time``, ``steps``: the span covered.

        Editing the state from outside (positions, velocities, radii, removing particles)
        changes energies without work; the balance then does not close across the edit.

        Raises:
            InputError: when :attr:`energy_tracking` is off.
        """
        led = self._core.energy_ledger()
        if led is None:
            raise InputError("energy_balance: energy tracking is off (sim.energy_tracking = True)")
        self._ensure_forces()
        o = self._core.observables()
        s0 = led.pop("start")
        out = dict(led)
        out["shear_work"] = led["shear_contact_work"] + led["shear_kinetic_work"]
        for k in ("kinetic", "rotational", "normal", "tangential"):
            key = "kinetic_energy" if k == "kinetic" else f"{k}_energy"
            name = f"delta_{k}" if k in ("kinetic", "rotational") else f"delta_{k}_energy"
            out[name] = o[key] - s0[key]
        # every work term of the ledger (the binding's names end in "_work")
        works = sum(v for k, v in led.items() if k.endswith("_work"))
        out["input"] = out["shear_work"] + led["wall_work"] + led["gravity_work"]
        out["dissipation"] = -(led["normal_damping_work"] + led["drag_work"]) - (
            led["tangential_work"] + out["delta_tangential_energy"]
        )
        out["mc_work"] = led["normal_elastic_work"] + out["delta_normal_energy"]
        out["residual"] = out["delta_kinetic"] + out["delta_rotational"] - works
        out["delta_energy"] = (
            out["delta_kinetic"]
            + out["delta_rotational"]
            + out["delta_normal_energy"]
            + out["delta_tangential_energy"]
        )
        gap = out["dissipation"] + out["delta_energy"] - out["input"]
        out["imbalance"] = gap / out["input"] if out["input"] != 0 else float("nan")
        out["time"] = self.time - led["start_time"]
        out["steps"] = self.step - int(led["start_step"])
        del out["start_time"], out["start_step"]
        return out

    def wall_forces(self) -> np.ndarray:
        """(n_walls, 3) force of the particles on each wall [N], creation order."""
        return self._core.wall_forces()

    def contacts(self) -> dict[str, np.ndarray]:
        """Active contacts (copies), one row per contact: ``kind`` (C,) ``"pair"`` or
        ``"wall"``; ``i`` the particle; ``j`` the other particle of a pair (for a wall w the
        older encoding ``-(w+1)``, kept for existing code); ``wall`` the wall's own index
        (-1 for a pair); ``force`` on i (C, 3) [N], ``branch`` (C, 3) [m] (x_i - x_j, or
        centre minus contact point for a wall), ``normal`` (C, 3), ``overlap`` (C,) [m],
        ``correction`` (C,) [m]."""
        self._ensure_forces()
        c = self._core.contacts()
        is_wall = c["j"] < 0
        c["kind"] = np.where(is_wall, "wall", "pair")
        c["wall"] = np.where(is_wall, -c["j"] - 1, -1)
        return c

    def observables(
        self, volume: float | None = None, rattler_min_contacts: int | None = None
    ) -> dict:
        """Observables of the current state.

        Args:
            volume: V for the stress [m^3]; default :meth:`enclosed_volume` (the box
                volume when there are no axis-aligned walls), at the walls' current
                positions.
            rattler_min_contacts: particles with fewer contacts (walls included) are removed
                iteratively as rattlers for ``coordination_no_rattlers``; default 4 (d+1)
                without friction, 2 with friction.

        Returns a dict: ``stress`` (3, 3) [Pa] = contact + kinetic (compression positive),
        ``stress_contact``, ``stress_kinetic``, ``pressure`` and ``kinetic_pressure`` [Pa]
        (trace/3), ``coordination`` (2 N_pp / N), ``coordination_with_walls``,
        ``coordination_no_rattlers``, ``rattler_fraction``, ``n_contacts``,
        ``n_wall_contacts``, ``kinetic_energy``, ``rotational_energy``, ``elastic_energy``
        (normal + tangential springs), ``gravity_energy``, ``total_energy`` [J],
        ``max_overlap_ratio``, ``volume``.
        """
        self._ensure_forces()
        o = self._core.observables()
        n = max(1, self.state.n)
        vol = self.enclosed_volume() if volume is None else float(volume)
        if not vol > 0:
            raise InputError(f"observables: volume must be > 0, got {vol!r}")
        sc = np.asarray(o["virial_contact"]) / vol
        sk = np.asarray(o["virial_kinetic"]) / vol
        c = self._core.contacts()
        zmin = (
            rattler_min_contacts
            if rattler_min_contacts is not None
            else (2 if self.model.has_friction else 4)
        )
        z_nr, f_r = coordination_without_rattlers(c["i"], c["j"], self.state.n, zmin)
        elastic = o["normal_energy"] + o["tangential_energy"]
        return {
            "stress": sc + sk,
            "stress_contact": sc,
            "stress_kinetic": sk,
            "pressure": float(np.trace(sc + sk) / 3.0),
            "kinetic_pressure": float(np.trace(sk) / 3.0),
            "coordination": 2.0 * o["n_pair_contacts"] / n,
            "coordination_with_walls": (2.0 * o["n_pair_contacts"] + o["n_wall_contacts"]) / n,
            "coordination_no_rattlers": z_nr,
            "rattler_fraction": f_r,
            "n_contacts": int(o["n_pair_contacts"]),
            "n_wall_contacts": int(o["n_wall_contacts"]),
            "kinetic_energy": o["kinetic_energy"],
            "rotational_energy": o["rotational_energy"],
            "elastic_energy": elastic,
            "normal_energy": o["normal_energy"],
            "tangential_energy": o["tangential_energy"],
            "gravity_energy": o["gravity_energy"],
            "total_energy": o["kinetic_energy"]
            + o["rotational_energy"]
            + elastic
            + o["gravity_energy"],
            "max_overlap_ratio": o["max_overlap_ratio"],
            "volume": vol,
        }

    def kinetic_energy(self) -> float:
        """Translational kinetic energy ``sum m |v'|^2 / 2`` [J], v' relative to the
        Lees–Edwards stream: the cheap test of a settling loop (:meth:`observables` also
        builds the contact table)."""
        return float(self._core.observables()["kinetic_energy"])

    def enclosed_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) [m] of the region the periodic axes and the walls enclose now: per
        axis, a periodic axis spans the box; an open one runs from the innermost wall facing
        +axis (else the box's lower face) to the innermost wall facing -axis (else the upper
        face), so a moving piston moves it. Walls not normal to an axis do not bound it."""
        lo = np.array(self.box.lower, float)
        hi = np.array(self.box.upper, float)
        for w in range(self._core.n_walls):
            nrm = np.asarray(self._core.wall_normal(w))
            a = int(np.argmax(np.abs(nrm)))
            if self.box.periodic[a] or abs(nrm[a]) < 1.0 - 1e-12:
                continue
            p = float(self._core.wall_point(w)[a])
            if nrm[a] > 0:
                lo[a] = max(lo[a], p)
            else:
                hi[a] = min(hi[a], p)
        return lo, hi

    def enclosed_volume(self) -> float:
        """The volume of :meth:`enclosed_bounds` [m^3], the default stress volume of
        :meth:`observables` (the box volume when no wall is normal to an open axis); for a
        container of other walls pass ``volume=`` to :meth:`observables`."""
        lo, hi = self.enclosed_bounds()
        ext = hi - lo
        if np.any(ext <= 0):
            a = int(np.argmin(ext))
            raise InputError(
                f"the walls along {'xyz'[a]} enclose no volume (lower {lo[a]:.6g} m, upper "
                f"{hi[a]:.6g} m)"
            )
        return float(np.prod(ext))

    def provenance(self) -> dict:
        """What made this simulation's results, as a JSON-able dict to write beside them:
        ``mcdem_version``, ``git_commit`` (of the source checkout, or None), ``box``,
        ``model`` (normal law, restitution, friction, the multi-contact options with gamma,
        MPR and its action), ``materials`` (E [Pa], nu, density [kg/m^3]; index 0.. in order
        of first use), ``walls`` (point, normal, velocity [m/s], material index or None =
        rigid), ``dt`` [s], ``gravity`` [m/s^2], ``n_particles``, ``step``,
        ``max_overlap_ratio``, ``lost``, ``skin`` [m], ``background_damping`` [1/s]."""
        return {
            "mcdem_version": package_version(),
            "git_commit": source_commit(),
            "box": self.box.to_dict(),
            "model": self.model.to_dict(),
            "materials": [
                {
                    "youngs_modulus": m.youngs_modulus,
                    "poisson_ratio": m.poisson_ratio,
                    "density": m.density,
                }
                for m in self._materials
            ],
            "walls": [
                {
                    "point": list(self._core.wall_point(w)),
                    "normal": list(self._core.wall_normal(w)),
                    "velocity": list(self._core.wall_velocity(w)),
                    "material": None
                    if self._wall_materials[w] is None
                    else self._materials.index(self._wall_materials[w]),
                }
                for w in range(self._core.n_walls)
            ],
            "dt": self.dt,
            "gravity": [float(g) for g in self.gravity],
            "n_particles": int(self.state.n),
            "step": int(self.step),
            "max_overlap_ratio": float(self._core.max_overlap_ratio),
            "lost": self.lost,
            "skin": float(self.skin),
            "background_damping": float(self.background_damping),
        }

    # ---- checkpoints -------------------------------------------------------------------
    def save(self, path: str | Path) -> None:
        """Write an HDF5 checkpoint (state, walls, materials, model, contact history and the
        neighbour list; format: :mod:`mcdem.engine.checkpoint`) from which :meth:`load`
        continues bit-identically. The file is written to a temporary name and renamed, so
        an interrupted save never destroys the previous checkpoint. The folder must exist
        (:class:`~mcdem.InputError` otherwise)."""
        write_checkpoint(self, path)

    @classmethod
    def load(cls, path: str | Path) -> Simulation:
        """Restore a simulation written by :meth:`save` (:class:`~mcdem.InputError` naming
        the file if it is missing, truncated, corrupted or not a checkpoint)."""
        return read_checkpoint(cls, path)


def coordination_without_rattlers(i: np.ndarray, j: np.ndarray, n: int, min_contacts: int):
    """Mean coordination of the non-rattler particles: particles with fewer than
    ``min_contacts`` contacts (walls count) are removed repeatedly until none is left.
    Returns (Z over non-rattlers counting only particle–particle contacts between them,
    rattler fraction)."""
    i = np.asarray(i)
    j = np.asarray(j)
    if n == 0:
        return 0.0, 0.0
    alive = np.ones(n, dtype=bool)
    pp = j >= 0
    pi, pj = i[pp], j[pp]
    wi = i[~pp]
    while True:
        keep = alive[pi] & alive[pj]
        z = np.bincount(pi[keep], minlength=n) + np.bincount(pj[keep], minlength=n)
        z = z + np.bincount(wi[alive[wi]], minlength=n)
        drop = alive & (z < min_contacts)
        if not drop.any():
            break
        alive &= ~drop
    n_alive = int(alive.sum())
    if n_alive == 0:
        return 0.0, 1.0
    keep = alive[pi] & alive[pj]
    return 2.0 * int(keep.sum()) / n_alive, 1.0 - n_alive / n


def _to_core_material(m: Material) -> _core.Material:
    c = _core.Material()
    c.youngs_modulus = m.youngs_modulus
    c.poisson_ratio = m.poisson_ratio
    c.density = m.density
    return c
