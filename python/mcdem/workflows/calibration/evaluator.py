"""The evaluator: submits reference and DEM evaluations (one cached task per DEM replica;
an evaluation with replicas is their ensemble mean) and builds their parameter records."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ...io.files import stable_hash
from .spec import CalibrationSpec
from .tasks import code_hash, code_kind, dem_task, reference_task

__all__ = ["Evaluator", "ref_params", "dem_params"]


class Evaluator:
    """Submits reference and DEM evaluations to dask (or runs them inline), each cached in
    ``cache_dir`` under the stable hash of its parameters; counts what was computed.

    ``packings``: the packing dicts of :func:`~mcdem.workflows.calibration.spec.load_packing`
    (or any dicts with a ``sha`` and arrays); an evaluation's ``params["packing"]`` (a
    packing's ``sha``) selects its packing, which is the task's second argument.

    ``tasks``: more kinds of evaluation, ``{kind: function}`` beside ``reference`` and ``dem``
    (another workflow's tasks; each is called as ``fn(params, [packing,] *args, cache_file,
    code)`` and writes its cache file); ``code_of(params)`` then gives the code hash stored
    with a result (default: :func:`code_hash` of :func:`code_kind`)."""

    def __init__(
        self,
        cache_dir: Path,
        packings: list[dict],
        client=None,
        bar=None,
        recompute_stale: bool = False,
        tasks: dict | None = None,
        code_of=None,
    ):
        self.tasks = {"reference": reference_task, "dem": dem_task, **(tasks or {})}
        self.code_of = code_of or (lambda params: code_hash(code_kind(params)))
        self.cache_dir = Path(cache_dir)
        self.recompute_stale = recompute_stale
        self.stale = 0
        self.client = client
        self.bar = bar
        self.computed = 0
        self.cached = 0
        self._pk_futures: dict = {}
        self._pk_payload = {
            pk["sha"]: {
                k: (v.tolist() if isinstance(v, np.ndarray) else v)
                for k, v in pk.items()
                if k not in ("phi", "name")
            }
            for pk in packings
        }

    def _file(self, params: dict) -> Path:
        return self.cache_dir / params["kind"] / f"{stable_hash(params)}.json"

    def _packing_arg(self, sha: str):
        # A task, not client.scatter: scattered data dies with the workers holding it (the
        # scheduler then cancels every task that needs it and the calibration aborts),
        # whereas a task's result is recomputed from its lineage when a worker is lost.
        if self.client is None:
            return self._pk_payload[sha]
        if sha not in self._pk_futures:
            self._pk_futures[sha] = self.client.submit(
                _packing_payload, self._pk_payload[sha], key=f"packing-{sha}"
            )
        return self._pk_futures[sha]

    def lookup(self, params: dict):
        f = self._file(params)
        if f.exists():
            try:
                return json.loads(f.read_text())
            except json.JSONDecodeError:  # a torn write of a killed run: recompute
                f.unlink()
        return None

    @staticmethod
    def expand(params: dict) -> list[dict]:
        """The cached tasks of one evaluation: a DEM evaluation with ``replicas`` > 1 is one
        task per replica (replica 0 is the unperturbed run), anything else is itself. With
        ``replica_offset`` = o > 0 the members are replicas o, o + 1, ... (all perturbed: a
        second, independent ensemble of the same setting, even with one replica)."""
        n, off = int(params.get("replicas", 1)), int(params.get("replica_offset", 0))
        if params["kind"] == "dem" and (n > 1 or off):
            base = {
                k: v
                for k, v in params.items()
                if k not in ("replicas", "replica_jitter", "replica_offset")
            }
            return [
                base
                if off + k == 0
                else {**base, "replica": off + k, "replica_jitter": params["replica_jitter"]}
                for k in range(n)
            ]
        return [params]

    def pending(self, params: dict) -> int:
        """How many tasks of an evaluation :meth:`submit` would compute (not cached, or
        cached by other code with ``recompute_stale``)."""
        n = 0
        for q in self.expand(params):
            hit = self.lookup(q)
            n += hit is None or (self.recompute_stale and hit.get("code") != self.code_of(q))
        return n

    def submit(self, params: dict, *args):
        """A future-like object with ``.result()`` (a cached result when there is one).
        A DEM evaluation with ``replicas`` > 1 fans out into one cached task per replica
        (:meth:`expand`) and its result is the ensemble mean."""
        tasks = self.expand(params)
        if len(tasks) > 1:
            return _Ensemble([self._submit_one(q, *args) for q in tasks])
        return self._submit_one(tasks[0], *args)

    def _submit_one(self, params: dict, *args):
        hit = self.lookup(params)
        code = self.code_of(params)
        if hit is not None and hit.get("code") != code:
            if self.recompute_stale:
                hit = None
            else:
                self.stale += 1
        if hit is not None:
            self.cached += 1
            if self.bar is not None:
                self.bar.update(1)
            return _Done(hit)
        self.computed += 1
        fn = self.tasks[params["kind"]]
        f = str(self._file(params))
        sha = params.get("packing")
        if self.client is None:
            pk = () if sha is None else (self._pk_payload[sha],)
            out = fn(params, *pk, *args, f, code)
            if self.bar is not None:
                self.bar.update(1)
            return _Done(out)
        pk = () if sha is None else (self._packing_arg(sha),)
        fut = self.client.submit(fn, params, *pk, *args, f, code, pure=False)
        if self.bar is not None:
            fut.add_done_callback(lambda _f: self.bar.update(1))
        return fut


def _packing_payload(payload: dict) -> dict:
    return payload


class _Done:
    def __init__(self, value):
        self.value = value

    def result(self):
        return self.value


def _nanmax(values):
    v = [float(x) for x in values if x is not None and math.isfinite(float(x))]
    return max(v) if v else float("nan")


class _Ensemble:
    """The mean of several DEM replicas: ``stress`` is the per-point mean over the
    replicas that reached the point, ``stress_replicas`` the members (NaN where one stopped),
    ``stress_sem`` the standard error of the mean; a failure of any member is reported."""

    def __init__(self, members):
        self.members = members

    def result(self):
        rs = [m.result() for m in self.members]
        S = np.array([r["stress"] for r in rs], float)
        n = np.sum(np.isfinite(S), axis=0)
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = np.where(n > 0, np.nansum(S, axis=0) / np.maximum(n, 1), np.nan)
            sem = np.where(n > 1, np.nanstd(S, axis=0, ddof=1) / np.sqrt(np.maximum(n, 1)), np.nan)
        fails = [r.get("failure") for r in rs if r.get("failure")]
        return {
            "kind": "dem",
            "params": rs[0]["params"],
            "stress": mean.tolist(),
            "stress_replicas": S.tolist(),
            "stress_sem": sem.tolist(),
            "replicas": len(rs),
            "failure": fails[0] if fails else None,
            "failures": len(fails),
            "max_correction": _nanmax(r.get("max_correction") for r in rs),
            "max_overlap": _nanmax(r.get("max_overlap") for r in rs),
            "wall_time_s": sum(r.get("wall_time_s", 0.0) for r in rs),
            "cpu_time_s": sum(r.get("cpu_time_s", float("nan")) for r in rs),
            "cpu_times_s": [r.get("cpu_time_s") for r in rs],
        }


def ref_params(spec: CalibrationSpec, nu: float, sha: str, heights) -> dict:
    return {
        "kind": "reference",
        "packing": sha,
        "heights": [float(h) for h in heights],
        "youngs_modulus": spec.youngs_modulus,
        "poisson": float(nu),
        "kernel": spec.kernel,
        "contact_points": spec.contact_points,
    }


def dem_params(
    spec: CalibrationSpec,
    nu: float,
    sha: str,
    heights,
    dt: float,
    model: str,
    gamma=None,
    mpr=None,
    e_scale=1.0,
) -> dict:
    return {
        "kind": "dem",
        "packing": sha,
        "heights": [float(h) for h in heights],
        "model": model,
        "gamma": None if gamma is None else float(gamma),
        "mpr": None if mpr is None else float(mpr),
        "e_scale": float(e_scale),
        "youngs_modulus": spec.youngs_modulus,
        "poisson": float(nu),
        "density": spec.density,
        "dt": float(dt),
        "speed": spec.speed,
        "samples_per_step": spec.samples_per_step,
        "settle_steps": spec.settle_steps,
        "restitution": spec.restitution,
        "mode": spec.mode if model != "hertz" else None,
        **({"hold_steps": int(spec.hold_steps)} if spec.hold_steps else {}),
        **(
            {"replicas": int(spec.replicas), "replica_jitter": float(spec.replica_jitter)}
            if spec.replicas > 1
            else {}
        ),
    }
