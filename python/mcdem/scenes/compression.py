"""Loading protocols: the uniaxial (piston) compression of a packing in a rigid box.

The protocol is reusable code: the CLI (:mod:`mcdem.cli.compress`), the calibration and the
verification against the nonlocal reference all call :func:`uniaxial_compression` on a scene
built by :func:`compression_scene`. The time step of these scenes comes from
:func:`mcdem.engine.timestep.hertz_dt`.

Stress measure and solid fraction (shared with ``mcdem.reference``, so that DEM and
reference curves compare point by point)::

    phi   = sum_i (4/3) pi r_i^3 / (L_x L_y h),   h = z_piston - z_bottom
    sigma = F_z(piston) / (L_x L_y)   [Pa], compression positive
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..engine import Box, ContactModel, Material, Simulation
from ..errors import InputError, SimulationError
from ..io.files import package_version, to_jsonable, write_csv
from .resume import ResumableRun

__all__ = [
    "CompressionScene",
    "CompressionCurve",
    "CompressionSetup",
    "compression_scene",
    "uniaxial_compression",
    "piston_speed_limit",
    "check_piston_speed",
    "plot_compression",
]


@dataclass(frozen=True)
class CompressionSetup:
    """How a compression is run beyond the particles and the contact model.

    Attributes:
        dt: time step [s].
        speed: piston speed [m/s].
        gravity: (3,) [m/s^2].
        wall_material: the box walls' material (``None``: the particles').
        end_height: final piston height [m] (``None``: given by an end solid fraction).
        restitution, friction: of the contact model [-].
    """

    dt: float
    speed: float
    gravity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    wall_material: Material | None = None
    end_height: float | None = None
    restitution: float = 0.5
    friction: float = 0.0


def piston_speed_limit(dt: float, r_min: float, material: Material) -> float:
    """The fastest piston the bed can follow [m/s]: 2 % of the smallest radius per step and
    5 % of the wave speed sqrt(E/rho) (beyond, it is compressed faster than it responds)."""
    return min(0.02 * r_min / dt, 0.05 * math.sqrt(material.youngs_modulus / material.density))


def check_piston_speed(
    speed: float,
    dt: float,
    r_min: float,
    material: Material,
    *,
    force: bool = False,
    names: tuple[str, str] = ("speed", "force=True"),
) -> None:
    """InputError when ``speed`` exceeds :func:`piston_speed_limit` (unless ``force``). The
    message names the speed and the override by ``names`` (a command line passes its own
    options, e.g. ``("--speed", "--force")``)."""
    limit = piston_speed_limit(dt, r_min, material)
    if speed > limit and not force:
        raise InputError(
            f"{names[0]} {speed:g} m/s exceeds the stability estimate {limit:.3g} m/s "
            f"(dt = {dt:.3g} s, smallest radius {r_min:.3g} m); lower it or pass {names[1]}"
        )


def plot_compression(results, path: Path, reference=None) -> Path:
    """Stress against solid fraction of one or more :class:`CompressionCurve` (a stopped run
    ends with a cross naming the stop), optionally with a reference curve (phi, sigma)."""
    from .._plot import pyplot, save_figure

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 4.2))
    styles = ("-", "--", ":", "-.")
    for k, r in enumerate(results):  # distinct dashes: identical curves stay visible
        (line,) = ax.plot(r.phi, r.stress, styles[k % len(styles)], label=r.model, lw=1.8)
        if "failure" in r.info:
            ax.plot(
                r.phi[-1],
                r.stress[-1],
                "x",
                color=line.get_color(),
                ms=9,
                label=f"{r.model}: {r.info['failure']['kind']} stop",
            )
    if reference is not None:
        ax.plot(reference[0], reference[1], "k--", label="nonlocal reference")
    ax.set_xlabel(r"solid fraction $\phi$")
    ax.set_ylabel(r"piston stress $\sigma_{zz}$ [Pa]")
    ax.set_title(f"uniaxial compression, N = {results[0].info['n']}")
    ax.grid(alpha=0.3)
    ax.legend()
    return save_figure(fig, path)


@dataclass
class CompressionScene:
    """A packing between six walls: x-, x+, y-, y+, bottom (z = 0) and the piston (top)."""

    sim: Simulation
    area: float  # L_x L_y [m^2]
    bottom: int  # wall index of the bottom plate
    piston: int  # wall index of the piston
    particle_volume: float  # sum (4/3) pi r^3 [m^3]

    @property
    def height(self) -> float:
        return float(self.sim.wall_point(self.piston)[2] - self.sim.wall_point(self.bottom)[2])

    @property
    def phi(self) -> float:
        return self.particle_volume / (self.area * self.height)


def compression_scene(
    positions,
    radii,
    lengths_xy,
    piston_height: float,
    material: Material,
    model: ContactModel,
    dt: float,
    densities=None,
    gravity=(0.0, 0.0, 0.0),
    wall_material: Material | None = None,
    max_overlap_ratio: float = 0.6,
    force_dt: bool = False,
) -> CompressionScene:
    """Build the rigid (or ``wall_material``) box [0, L_x] x [0, L_y] x [0, piston_height]
    around a packing. Wall order: x-, x+, y-, y+, bottom, piston."""
    lx, ly = float(lengths_xy[0]), float(lengths_xy[1])
    if not (lx > 0 and ly > 0 and piston_height > 0):
        raise InputError("compression_scene: box lengths and piston height must be > 0")
    x = np.asarray(positions, float)
    r = np.asarray(radii, float)
    margin = float(np.max(r))
    box = Box(
        lower=(-margin, -margin, -margin), upper=(lx + margin, ly + margin, piston_height + margin)
    )
    sim = Simulation(
        box, model, dt, gravity=gravity, max_overlap_ratio=max_overlap_ratio, force_dt=force_dt
    )
    sim.add_wall((0, 0, 0), (1, 0, 0), material=wall_material)
    sim.add_wall((lx, 0, 0), (-1, 0, 0), material=wall_material)
    sim.add_wall((0, 0, 0), (0, 1, 0), material=wall_material)
    sim.add_wall((0, ly, 0), (0, -1, 0), material=wall_material)
    bottom = sim.add_wall((0, 0, 0), (0, 0, 1), material=wall_material)
    piston = sim.add_wall((0, 0, piston_height), (0, 0, -1), material=wall_material)
    sim.add_particles(x, r, material, densities=densities)
    vol = float(np.sum(4.0 / 3.0 * np.pi * r**3))
    return CompressionScene(sim, lx * ly, bottom, piston, vol)


@dataclass
class CompressionCurve:
    """The stress–phi curve of a compression (one row per sample)."""

    model: str
    phi: np.ndarray  # solid fraction [-]
    stress: np.ndarray  # piston stress F_z / A [Pa]
    stress_bottom: np.ndarray  # bottom-plate stress [Pa]
    pressure: np.ndarray  # mean stress tr(sigma)/3 over the box volume A h [Pa]
    height: np.ndarray  # piston height [m]
    coordination: np.ndarray  # particle–particle Z [-]
    max_overlap: np.ndarray  # max overlap / radius [-]
    max_correction: np.ndarray  # max multi-contact correction / radius [-]
    time: np.ndarray  # [s]
    info: dict = field(default_factory=dict)

    #: the curve's columns and their units
    COLUMNS = (
        ("phi", "-"),
        ("stress", "Pa"),
        ("stress_bottom", "Pa"),
        ("pressure", "Pa"),
        ("height", "m"),
        ("coordination", "-"),
        ("max_overlap", "-"),
        ("max_correction", "-"),
        ("time", "s"),
    )

    def to_csv(self, path: str | Path) -> None:
        """The curve as CSV (:func:`mcdem.io.write_csv`: names, a ``#`` units line, the run's
        info as a ``#`` JSON line, rows)."""
        write_csv(
            path,
            self.COLUMNS,
            zip(*[getattr(self, c) for c, _ in self.COLUMNS]),
            [
                f"mcdem compression, model={self.model}",
                "info: " + json.dumps(to_jsonable(self.info)),
            ],
        )

    def to_hdf5(self, path: str | Path, group: str | None = None) -> None:
        """The curve as the datasets of ``group`` (default: the model name), each with a
        ``units`` attribute; the run's info (protocol, and under ``physics`` the material,
        contact model, dt, box and walls: :meth:`mcdem.Simulation.provenance`) as the JSON
        attribute ``info``; the file's root attributes name the mcdem version and commit."""
        import h5py

        with h5py.File(path, "a") as f:
            phys = self.info.get("physics", {})
            f.attrs["mcdem_version"] = phys.get("mcdem_version") or package_version()
            f.attrs["git_commit"] = phys.get("git_commit") or ""
            f.attrs["content"] = "mcdem uniaxial compression: one group per model"
            g = f.require_group(group or self.model)
            for c, unit in self.COLUMNS:
                if c in g:
                    del g[c]
                g[c] = getattr(self, c)
                g[c].attrs["units"] = unit
            g.attrs["info"] = json.dumps(to_jsonable(self.info))

    def at_phi(self, phi_grid) -> np.ndarray:
        """Piston stress interpolated on a phi grid (NaN outside the sampled range)."""
        return np.interp(phi_grid, self.phi, self.stress, left=np.nan, right=np.nan)

    def summary(self) -> dict:
        return {
            "model": self.model,
            "n_samples": int(len(self.phi)),
            "phi_start": float(self.phi[0]),
            "phi_end": float(self.phi[-1]),
            "stress_end": float(self.stress[-1]),
            "coordination_end": float(self.coordination[-1]),
            "max_overlap_end": float(self.max_overlap[-1]),
            **self.info,
        }


def _sample(scene: CompressionScene) -> dict:
    sim = scene.sim
    fw = sim.wall_forces()
    vol = scene.area * scene.height
    obs = sim.observables(volume=vol)
    d = sim.diagnostics()
    return {
        "phi": scene.phi,
        "stress": fw[scene.piston][2] / scene.area,
        "stress_bottom": -fw[scene.bottom][2] / scene.area,
        "pressure": obs["pressure"],
        "height": scene.height,
        "coordination": obs["coordination"],
        "max_overlap": d["max_overlap_ratio"],
        "max_correction": d["max_mc_ratio"],
        "time": sim.time,
    }


def _legacy_progress(old: dict, plan: dict) -> dict | None:
    """A ``<checkpoint>.progress.json`` written before the one resume protocol (its plan
    under ``plan``, the step under ``sim_step``): the current format, if it is this plan's."""
    if to_jsonable(old.get("plan")) != to_jsonable(plan):
        return None
    return {k: v for k, v in old.items() if k not in ("plan", "sim_step")} | {
        "step": old["sim_step"]
    }


def uniaxial_compression(
    scene: CompressionScene,
    end_phi: float | None = None,
    end_height: float | None = None,
    speed: float = 0.002,
    samples: int = 60,
    hold_steps: int = 0,
    settle_steps: int = 0,
    progress: bool = False,
    model_name: str = "",
    checkpoint: str | Path | None = None,
    on_failure: str = "raise",
    resume: bool = False,
    max_increments: int | None = None,
    sample_heights=None,
    trajectory=None,
) -> CompressionCurve:
    """Move the piston down at ``speed`` [m/s] from its current height to ``end_height``
    (or the height of ``end_phi``), sampling ``samples`` points evenly in height. After each
    increment the piston is optionally held for ``hold_steps`` (relaxation; the sample is
    taken after the hold). ``settle_steps`` runs first with the piston at rest.

    Returns a :class:`CompressionCurve`. A :class:`~mcdem.SimulationError` (runaway,
    overlap guard) propagates (``on_failure="raise"``), or ends the curve at the last good
    sample with the diagnosis in ``info["failure"]`` (``on_failure="truncate"``); with
    ``checkpoint`` the last good state is on disk either way.

    Interruption and resume: with ``checkpoint`` the state is saved after every sample,
    together with ``<checkpoint>.progress.json`` (the plan and the curve so far). Calling
    again with ``resume=True`` and the same scene set-up and arguments continues from there,
    bit-identically. ``max_increments`` ends this call after that many increments (a
    batch-job time slice); the result then has ``info["complete"] = False``.

    ``sample_heights``: explicit piston heights of the samples (strictly decreasing, below
    the start height; the last one is the end height, ``end_phi``/``end_height``/``samples``
    are then not used). Each increment runs ``ceil(dh / (speed dt))`` steps at the speed
    that lands exactly on its height (the quasi-static protocol of the calibration: sample
    at the reference solver's load steps, after a ``hold_steps`` relaxation each).

    ``trajectory``: a :class:`mcdem.io.TrajectoryWriter` with ``every`` set: the first state
    and a frame every ``every`` steps (the run hook); on resume its file continues from the
    checkpoint (frames the interrupted run wrote after it are dropped).
    """
    if trajectory is not None and getattr(trajectory, "every", None) is None:
        raise InputError(
            "uniaxial_compression: the trajectory writer needs every=K (steps between frames)"
        )
    hook = {} if trajectory is None else {"every": trajectory.every, "callback": trajectory}
    if on_failure not in ("raise", "truncate"):
        raise InputError(f"on_failure must be 'raise' or 'truncate', got {on_failure!r}")
    sim = scene.sim
    h0 = scene.height
    if sample_heights is not None:
        hs = np.asarray(sample_heights, dtype=float).reshape(-1)
        if (
            hs.size == 0
            or not np.all(np.isfinite(hs))
            or np.any(np.diff(hs) >= 0)
            or not (0 < hs[-1])
            or not (hs[0] < h0)
        ):
            raise InputError(
                f"uniaxial_compression: sample_heights must be finite, strictly "
                f"decreasing, in (0, {h0:.6g}) m; got {hs.tolist()}"
            )
        end_height, samples = float(hs[-1]), int(hs.size)
    if end_height is None:
        if end_phi is None:
            raise InputError("uniaxial_compression: give end_phi or end_height")
        end_height = scene.particle_volume / (scene.area * end_phi)
    if not (0 < end_height < h0):
        raise InputError(
            f"uniaxial_compression: end height {end_height:.6g} m must be below "
            f"the start height {h0:.6g} m"
        )
    if not (speed > 0):
        raise InputError(f"uniaxial_compression: speed must be > 0, got {speed}")
    if samples < 1:
        raise InputError("uniaxial_compression: samples must be >= 1")
    t0 = time.perf_counter()
    stroke = h0 - end_height
    if sample_heights is None:
        total_steps = int(math.ceil(stroke / (speed * sim.dt)))
        per_sample = max(1, total_steps // samples)
        cum = None
    else:
        dh = -np.diff(np.concatenate([[h0], hs]))
        cum = np.cumsum(np.maximum(1, np.ceil(dh / (speed * sim.dt)).astype(np.int64)))
        total_steps = int(cum[-1])
    plan = {
        "h0": h0,
        "end_height": end_height,
        "speed": speed,
        "samples": samples,
        "hold_steps": int(hold_steps),
        "settle_steps": int(settle_steps),
        "dt": sim.dt,
        "n": sim.state.n,
        "total_steps": total_steps,
    }
    if sample_heights is not None:
        plan["sample_heights"] = hs.tolist()
    run = None
    if checkpoint is not None:
        run = ResumableRun(
            checkpoint,
            Path(str(checkpoint) + ".progress.json"),
            plan,
            mismatch="{checkpoint} belongs to a different compression "
            "(saved plan {saved}, requested {requested})",
            prefix="resume: ",
            legacy=lambda old: _legacy_progress(old, plan),
        )
    wall_before = 0.0
    continued = run.load() if resume and run is not None else None
    if continued is not None:
        sim, saved = continued
        scene.sim = sim
        rows, done, step0, wall_before = (
            saved["rows"],
            saved["done"],
            saved["step0"],
            saved["wall_time_s"],
        )
        if trajectory is not None:
            if saved.get("trajectory") is None:
                raise InputError(
                    f"resume: {checkpoint} was written by a run without a "
                    "trajectory; resume without one or start afresh"
                )
            trajectory.resume(saved["trajectory"])
    else:
        step0 = sim.step
        if trajectory is not None:
            trajectory.write(sim)
        if settle_steps:
            sim.run(int(settle_steps), **hook)
        rows = [_sample(scene)]
        done = 0
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(
            total=total_steps + samples * hold_steps,
            unit="step",
            desc=model_name or "compress",
            dynamic_ncols=True,
            initial=done,
        )
    z_bottom = sim.wall_point(scene.bottom)[2]
    failure = None
    increments = 0
    while done < total_steps:
        if max_increments is not None and increments >= max_increments:
            break
        increments += 1
        if cum is None:
            k = min(per_sample, total_steps - done)
            # exact end height: the last increment's speed is adjusted, never overshoots
            h_target = h0 - stroke * (done + k) / total_steps
        else:
            i = int(np.searchsorted(cum, done, side="right"))
            k, h_target = int(cum[i] - done), float(hs[i])
        v = (scene.height - h_target) / (k * sim.dt)
        sim.set_wall_velocity(scene.piston, (0.0, 0.0, -v))
        try:
            sim.run(k, **hook)
        except SimulationError as exc:
            if on_failure == "raise":
                raise
            failure = {
                "message": str(exc),
                "step": exc.step,
                "kind": exc.kind,
                "particles": list(exc.particles),
                "phi": rows[-1]["phi"],
            }
            break
        done += k
        sim.set_wall_velocity(scene.piston, (0.0, 0.0, 0.0))
        p = sim.wall_point(scene.piston)
        sim.set_wall_point(scene.piston, (p[0], p[1], z_bottom + h_target))
        if hold_steps:
            sim.run(int(hold_steps), **hook)
        rows.append(_sample(scene))
        if bar is not None:
            bar.update(k + hold_steps)
            bar.set_postfix(phi=f"{rows[-1]['phi']:.4f}", stress=f"{rows[-1]['stress']:.3g} Pa")
        if run is not None:
            run.save(
                sim,
                {
                    "done": done,
                    "rows": rows,
                    "step0": step0,
                    "wall_time_s": wall_before + time.perf_counter() - t0,
                    "trajectory": None if trajectory is None else trajectory.resume_state(),
                },
            )
    if bar is not None:
        bar.close()
    cols = {c: np.array([np.nan if r[c] is None else r[c] for r in rows], float) for c in rows[0]}
    info = {
        "n": sim.state.n,
        "dt": sim.dt,
        "speed": speed,
        "steps": int(sim.step - step0),
        "hold_steps": int(hold_steps),
        "wall_time_s": wall_before + time.perf_counter() - t0,
        "complete": done >= total_steps,
        "physics": sim.provenance(),
    }
    if failure is not None:
        info["failure"] = failure
    return CompressionCurve(model=model_name, info=info, **cols)
