"""The shear run: pre-shear, steady-state detection, sampling; checkpointed and resumable
(protocol: :mod:`mcdem.scenes.shear`)."""

from __future__ import annotations

import dataclasses
import json
import math
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ...analysis.order import simulation_bond_order
from ...analysis.stats import block_mean
from ...errors import InputError, SimulationError
from ...io.files import to_jsonable, write_json
from ..resume import ResumableRun
from .params import ShearParams
from .preparation import build_simulation, load_packing
from .series import (
    PHASES,
    SERIES,
    energy_summary,
    read_series,
    sample_observables,
    summarize,
    write_series,
)

__all__ = ["run_shear", "steady_state_reached"]


def steady_state_reached(p_window_a, p_window_b, rtol: float) -> tuple[bool, dict]:
    """The steady-state criterion on two successive pressure windows (module docstring)."""
    ma, ea = block_mean(p_window_a)
    mb, eb = block_mean(p_window_b)
    diff = abs(mb - ma)
    tol = 2.0 * math.sqrt(ea**2 + eb**2)
    ok = bool(diff <= tol and diff <= rtol * max(abs(ma), abs(mb), 1e-300))
    return ok, {"mean_a": ma, "err_a": ea, "mean_b": mb, "err_b": eb}


def _end_of_sample(params: ShearParams, prog, series: dict, e: float, step: float) -> None:
    """The sample's end (``e``): done, or with ``params.max_sample_strain`` > ``sample_strain``
    and halves that disagree (:func:`steady_state_reached`), moved on by ``window_strain``
    (the samples before the new start become transient) until the limit."""
    if params.max_sample_strain <= params.sample_strain:
        prog.phase = "done"
        return
    st, ph = np.asarray(series["strain"]), np.asarray(series["phase"])
    x = np.asarray(series["p"], float)
    inside = ph == PHASES["sample"]
    half = prog.sample_start + 0.5 * params.sample_strain + 1e-12
    ok, info = steady_state_reached(
        x[inside & (st <= half)], x[inside & (st > half)], params.steady_rtol
    )
    info.update(strain=e, sample_start=prog.sample_start, ok=ok)
    prog.drift.append(info)
    if ok or e - prog.sampling_began >= params.max_sample_strain - 0.5 * step:
        prog.steady = ok
        prog.phase = "done"
        return
    prog.sample_start += params.window_strain
    for i in np.flatnonzero(inside & (st <= prog.sample_start + 1e-12)):
        series["phase"][i] = PHASES["transient"]


@dataclass
class _Progress:
    phase: str = "preshear"
    sample_start: float = math.nan
    steady: bool = False
    windows: list = field(default_factory=list)
    wall_time: float = 0.0
    trajectory: dict | None = None  # TrajectoryWriter.resume_state() at the checkpoint
    order_start: dict | None = None  # bond order when sampling began (analysis.order)
    sampling_began: float = math.nan  # strain where the first sample began
    drift: list = field(default_factory=list)  # the halves tests of an extended sample

    @classmethod
    def from_json(cls, d: dict) -> _Progress:
        """Read back ``progress.json`` (``null`` is the not-yet-known NaN of a float field;
        the dict fields keep their ``None``)."""
        floats = {f.name for f in dataclasses.fields(cls) if f.type in ("float", float)}
        return cls(**{k: (math.nan if v is None and k in floats else v) for k, v in d.items()})


_PROGRESS_FIELDS = tuple(f.name for f in dataclasses.fields(_Progress))


def _legacy_progress(out: Path, old: dict, params: ShearParams) -> dict | None:
    """A ``progress.json`` written before the one resume protocol (the parameters in
    ``params.json`` beside it, no step recorded): the current format, if it is this run's."""
    try:
        saved = ShearParams.from_dict(json.loads((out / "params.json").read_text()))
    except (OSError, json.JSONDecodeError, TypeError):
        return None
    return {**old, "step": None} if saved.key() == params.key() else None


def run_shear(
    params: ShearParams,
    out_dir: str | Path | None = None,
    progress: bool = False,
    checkpoint_strain: float = 0.25,
    packing_dir: str | Path | None = None,
    log=None,
    trajectory=None,
) -> dict:
    """Run (or resume) one shear run and return its summary dict.

    With ``out_dir``: ``checkpoint.h5`` (:meth:`Simulation.save`), ``series.h5`` (the time
    series, consistent with the checkpoint), ``progress.json`` (the state file of
    :class:`mcdem.scenes.resume.ResumableRun`: the parameters' key, the step, the phase),
    ``params.json`` (the parameters, for people) and, at the end, ``summary.json`` are
    written there; a second call with the same directory resumes from
    the checkpoint (or returns the summary of a finished run). Parameters must match.

    ``trajectory``: a :class:`mcdem.io.TrajectoryWriter` with ``every`` set; it gets the first
    state and then a frame every ``every`` steps (the run hook). On resume its file continues
    from the checkpoint (frames written after it by the interrupted run are dropped).
    """
    if trajectory is not None and getattr(trajectory, "every", None) is None:
        raise InputError("run_shear: the trajectory writer needs every=K (steps between frames)")
    t_start = time.perf_counter()
    out = Path(out_dir) if out_dir is not None else None
    run = saved = None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        run = ResumableRun(
            out / "checkpoint.h5",
            out / "progress.json",
            {"key": params.key()},
            mismatch="{dir}: holds a run with other parameters (saved {saved}, requested "
            "{requested}); use another --out directory",
            legacy=lambda old: _legacy_progress(out, old, params),
        )
        saved = run.saved(need_checkpoint=False)  # refuses a run of other parameters first
        if (out / "summary.json").exists():
            return json.loads((out / "summary.json").read_text())
        write_json(out / "params.json", params.to_dict())  # for people: what this run is
    g = params.shear_rate_star
    prog = _Progress()
    series: dict = {k: [] for k in SERIES}
    resumed = False
    t_pack = 0.0
    continued = run.load(saved) if saved is not None else None
    if continued is not None:
        sim, state = continued
        try:
            prog = _Progress.from_json({k: state[k] for k in _PROGRESS_FIELDS if k in state})
            series = read_series(out / "series.h5", sim.time * g)
        except (OSError, json.JSONDecodeError, KeyError, TypeError, ValueError) as exc:
            raise InputError(
                f"{out}: the run's progress.json or series.h5 is damaged "
                f"({type(exc).__name__}: {exc}); remove the directory to restart "
                "the run"
            ) from None
        resumed = True
        if trajectory is not None:
            if prog.trajectory is None:
                raise InputError(
                    f"{out}: the interrupted run wrote no trajectory; resume it "
                    "without one, or remove the directory"
                )
            trajectory.resume(prog.trajectory)
    else:
        t0 = time.perf_counter()
        x, r, length = load_packing(
            params, Path(packing_dir) if packing_dir else out, progress=progress
        )
        t_pack = time.perf_counter() - t0
        sim = build_simulation(params, x, r, length)
        sim.evaluate_forces()
        if trajectory is not None:
            trajectory.write(sim)
    checkpoint_step = sim.step if continued is not None else None
    wall_before = prog.wall_time
    hook = {} if trajectory is None else {"every": trajectory.every, "callback": trajectory}
    dt = sim.dt
    steps_per_sample = max(1, round(1.0 / (params.samples_per_strain * g * dt)))
    ckpt_every = max(1, round(checkpoint_strain * params.samples_per_strain))
    strain_per_sample = steps_per_sample * dt * g
    n_atoms = sim.state.n

    def strain() -> float:
        return sim.time * g

    def save() -> None:
        nonlocal checkpoint_step
        if out is None:
            return
        prog.wall_time = wall_before + (time.perf_counter() - t_start)
        if trajectory is not None:
            prog.trajectory = trajectory.resume_state()
        write_series(out / "series.h5", series, series_attrs())
        run.save(sim, dataclasses.asdict(prog))
        checkpoint_step = sim.step

    def series_attrs() -> dict:
        return {
            "key": params.key(),
            "params": json.dumps(params.to_dict()),
            "physics": json.dumps(to_jsonable(sim.provenance())),
        }

    # the least strain the run takes (pre-shear, two steady windows, sampling); the bar's total
    # grows if the transient takes longer
    planned = params.pre_strain + 2 * params.window_strain + params.sample_strain
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(
            total=round(planned, 6),
            initial=round(min(strain(), planned), 6),
            unit="strain",
            unit_scale=False,
            dynamic_ncols=True,
            bar_format="{l_bar}{bar}| {n:.3f}/{total:.3f} strain "
            "[{elapsed}<{remaining}, {rate_fmt}] {postfix}",
        )
    n_since_ckpt = 0
    t_steps = 0.0
    steps_done = 0
    failure = None
    try:
        while prog.phase != "done":
            if prog.phase == "sample" and prog.order_start is None:
                prog.order_start = simulation_bond_order(sim)
            if params.energy and prog.phase == "sample" and not sim.energy_tracking:
                sim.energy_tracking = True  # the ledger covers the sampling phase
            t0 = time.perf_counter()
            try:
                sim.run(steps_per_sample, **hook)
            except SimulationError as exc:  # e.g. a standard-MC runaway: a result, recorded
                failure = {
                    "kind": exc.kind,
                    "message": str(exc),
                    "step": int(exc.step),
                    "strain": float(exc.step * dt * g),
                    "phase": prog.phase,
                    "particles": [int(k) for k in list(exc.particles)[:10]],
                }
                break
            t_steps += time.perf_counter() - t0
            steps_done += steps_per_sample
            smp = sample_observables(sim, g)
            e = strain()
            series["strain"].append(e)
            series["time"].append(sim.time)
            series["phase"].append(PHASES[prog.phase])
            for k, v in smp.items():
                series[k].append(float(v))
            if bar is not None:
                if bar.n + strain_per_sample > bar.total:
                    bar.total = round(
                        bar.n
                        + strain_per_sample
                        + (params.sample_strain if prog.phase != "sample" else 0.0),
                        6,
                    )
                    bar.refresh()
                bar.update(strain_per_sample)
                bar.set_postfix_str(f"{prog.phase} p*={smp['p']:.3g} Z={smp['Z']:.2f}")
            # phase transitions
            if prog.phase == "preshear" and e >= params.pre_strain - 0.5 * strain_per_sample:
                prog.phase = "transient"
            elif prog.phase == "transient":
                st = np.asarray(series["strain"])
                ph = np.asarray(series["phase"])
                trans = ph == PHASES["transient"]
                t_start_e = st[trans][0] - strain_per_sample if trans.any() else e
                done_tr = e - t_start_e
                w = params.window_strain
                if done_tr >= 2 * w - 0.5 * strain_per_sample:
                    a = np.asarray(series["p"])[(st > e - 2 * w + 1e-12) & (st <= e - w + 1e-12)]
                    b = np.asarray(series["p"])[st > e - w + 1e-12]
                    ok, info = steady_state_reached(a, b, params.steady_rtol)
                    info["strain"] = e
                    if len(prog.windows) == 0 or prog.windows[-1]["strain"] <= e - w + 1e-9:
                        prog.windows.append(info)
                        if ok or done_tr >= params.max_transient_strain - 0.5 * strain_per_sample:
                            prog.steady = ok
                            prog.phase = "sample"
                            prog.sample_start = prog.sampling_began = e
                            if bar is not None:
                                bar.total = round(e + params.sample_strain, 6)
                                bar.refresh()
                if (
                    params.max_transient_strain < 2 * w
                    and prog.phase == "transient"
                    and done_tr >= params.max_transient_strain - 0.5 * strain_per_sample
                ):
                    prog.phase, prog.sample_start, prog.steady = "sample", e, False
                    prog.sampling_began = e
            elif (
                prog.phase == "sample"
                and e >= prog.sample_start + params.sample_strain - 0.5 * strain_per_sample
            ):
                _end_of_sample(params, prog, series, e, strain_per_sample)
            n_since_ckpt += 1
            if n_since_ckpt >= ckpt_every and prog.phase != "done":
                save()
                n_since_ckpt = 0
            if log is not None:
                log(e, prog.phase, smp)
    finally:
        if bar is not None:
            bar.close()
    prog.wall_time = wall_before + (time.perf_counter() - t_start)
    rate = n_atoms * steps_done / t_steps if t_steps > 0 else math.nan
    extra = {
        "n": n_atoms,
        "box_length": float(sim.box.lengths[0]),
        "dt": dt,
        "steps_per_unit_strain": 1.0 / (g * dt),
        "total_strain": strain(),
        "steps": int(sim.step),
        "wall_time_s": prog.wall_time,
        "packing_time_s": t_pack,
        "atom_steps_per_s": rate,
        "wall_per_unit_strain_s": n_atoms / rate / (g * dt) if rate == rate else math.nan,
        "resumed": resumed,
        "stiffness_scale": "k = E d (Hertz)"
        if params.model != "hooke"
        else "k = spring constant (Hooke)",
        "tau_sign": "tau = -(sigma_xy + sigma_yx)/2, sigma compression positive",
        "status": "done" if failure is None else "stopped",
        "failure": failure,
    }
    if failure is None and prog.phase == "done":
        extra["order_start"] = prog.order_start
        extra["order"] = simulation_bond_order(sim)
    if params.energy and sim.energy_tracking:
        extra["energy"] = energy_summary(sim.energy_balance(), sim.box.volume, g)
    summary = summarize(params, series, prog, extra)
    if failure is not None:
        warnings.warn(
            f"shear run {params.key()} stopped at strain {failure['strain']:.3g} "
            f"({failure['kind']}): {failure['message']}",
            RuntimeWarning,
            stacklevel=2,
        )
    elif not summary["steady"]:
        where = (
            f"its sample's halves still disagreed after {params.max_sample_strain} of "
            "sampled strain"
            if prog.drift
            else f"it did not reach a steady state within {params.max_transient_strain} of "
            "transient strain"
        )
        warnings.warn(
            f"shear run {params.key()} (phi = {params.phi}, rate* = "
            f"{params.shear_rate_star:g}, {params.model}): {where}; its averages "
            "are flagged steady = False",
            RuntimeWarning,
            stacklevel=2,
        )
    if out is not None:
        # the series and the state of the end; the checkpoint stays the last good one
        write_series(out / "series.h5", series, series_attrs())
        run.write_state(checkpoint_step, dataclasses.asdict(prog))
        write_json(out / "summary.json", summary)
    return to_jsonable(summary)
