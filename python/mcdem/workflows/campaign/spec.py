"""The campaign spec: a TOML file whose ``[matrix]`` lists give the runs as a Cartesian
product over ``[base]`` (format: :mod:`mcdem.workflows.campaign`), and its cost estimate.

A spec may hold several blocks (``[[matrix]]``, an array of tables): the runs are the union
of their products (duplicates once), so a study can give each phi range its own shear rates.
Runs of the calibrated advanced model (``model = "amc_cal"``) get gamma, MPR and E_fit/E of
the stored calibration at their nu (:meth:`mcdem.scenes.shear.ShearParams.calibrated`), which
are part of their keys.
"""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass, field
from pathlib import Path

from ...engine import parallel
from ...errors import InputError
from ...scenes.shear import (
    ShearParams,
    build_simulation,
    load_packing,
    shear_timestep,
)

__all__ = [
    "CampaignSpec",
    "load_spec",
    "estimate_cost",
    "measure_throughput",
    "FULL_N",
]

FULL_N = 20000


@dataclass
class CampaignSpec:
    name: str
    base: dict
    matrix: dict | list
    cluster: dict = field(default_factory=dict)
    source: str = ""

    @property
    def blocks(self) -> list[dict]:
        return self.matrix if isinstance(self.matrix, list) else [self.matrix]

    def runs(self) -> list[ShearParams]:
        out, seen = [], set()
        for b, block in enumerate(self.blocks):
            keys = list(block)
            for combo in itertools.product(*(block[k] for k in keys)):
                d = {**self.base, **dict(zip(keys, combo))}
                try:
                    p = ShearParams.resolve(**d)
                except (TypeError, ValueError, InputError) as exc:
                    raise InputError(
                        f"matrix block {b}, run {dict(zip(keys, combo))}: {exc}"
                    ) from None
                if p.key() not in seen:
                    seen.add(p.key())
                    out.append(p)
        return out


def _resolve_spec_path(path: str | Path) -> Path:
    p = Path(path)
    if p.exists():
        return p
    from importlib import resources

    name = str(path)
    for cand in (name, f"shear_{name}.toml", f"{name}.toml"):
        res = resources.files("mcdem") / "data" / cand
        if res.is_file():
            return Path(str(res))
    raise InputError(
        f"campaign spec {path!r} not found (a path, or a packaged spec: "
        f"{' | '.join(packaged_specs())})"
    )


def packaged_specs() -> list[str]:
    """Names of the packaged campaign specs (``mcdem/data/shear_<name>.toml``)."""
    from importlib import resources

    return sorted(
        f.name[len("shear_") : -len(".toml")]
        for f in (resources.files("mcdem") / "data").iterdir()
        if f.name.startswith("shear_") and f.name.endswith(".toml")
    )


def load_spec(path: str | Path) -> CampaignSpec:
    """Read and check a campaign spec (TOML)."""
    import tomllib

    p = _resolve_spec_path(path)
    try:
        with open(p, "rb") as f:
            d = tomllib.load(f)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{p}: TOML syntax error: {exc}") from None
    except OSError as exc:
        raise InputError(f"{p}: cannot read the spec: {exc}") from None
    unknown = set(d) - {"campaign", "base", "matrix", "cluster"}
    if unknown:
        raise InputError(f"{p}: unknown tables {sorted(unknown)} (campaign, base, matrix, cluster)")
    matrix = d.get("matrix", {})
    blocks = matrix if isinstance(matrix, list) else [matrix]
    if not blocks or not all(isinstance(b, dict) and b for b in blocks):
        raise InputError(f"{p}: [matrix] (or [[matrix]] blocks) must list the run parameters")
    for b, block in enumerate(blocks):
        where = "matrix" if isinstance(matrix, dict) else f"matrix[{b}]"
        for k, v in block.items():
            if not isinstance(v, list) or not v:
                raise InputError(f"{p}: {where}.{k} must be a non-empty list, got {v!r}")
    if not isinstance(d.get("base", {}), dict):
        raise InputError(f"{p}: [base] must be a table")
    spec = CampaignSpec(
        name=d.get("campaign", {}).get("name", p.stem),
        base=d.get("base", {}),
        matrix=matrix,
        cluster=d.get("cluster", {}),
        source=p.read_text(),
    )
    try:
        spec.runs()  # validates every combination (ShearParams checks)
    except InputError as exc:
        raise InputError(f"{p}: {exc}") from None
    return spec


def measure_throughput(models, cache_dir: Path | None = None, n: int = 2000) -> dict:
    """Single-thread atom-steps/s of a short sheared run per model (and Hertz): ``n``
    spheres (the spec's N: the per-particle cost depends on N through the caches), phi = 0.70,
    nu = 0.5, mu = 0.3, gamma_dot* = 1e-3, warm-up then timed steps (100 and 400 at N = 2,000,
    fewer at larger N, at least 20 and 50); the packing cached in ``cache_dir`` (default
    ``~/.cache/mcdem``). The rates :func:`estimate_cost` takes."""
    cache = Path(cache_dir) if cache_dir is not None else Path.home() / ".cache" / "mcdem"
    warm, timed = max(20, 200_000 // n), max(50, 800_000 // n)
    rates = {}
    for model in sorted(set(models) | {"hertz"}):
        kw = dict(phi=0.70, shear_rate_star=1e-3, n=int(n), poisson=0.5, model=model)
        p = ShearParams.resolve(**kw)
        with parallel.num_threads(1):
            x, r, L = load_packing(p, cache)
            sim = build_simulation(p, x, r, L)
            sim.run(warm)
            t = time.perf_counter()
            sim.run(timed)
            rates[model] = n * timed / (time.perf_counter() - t)
    return rates


def estimate_cost(spec: CampaignSpec, atom_steps_per_s, n_workers: int = 2) -> dict:
    """Estimated worker time of a spec: sum over runs of N * (expected strain) /
    (gamma_dot* dt) / rate, with ``atom_steps_per_s`` a measured single-thread rate (a
    number, or a dict per model; models absent from the dict use its ``"hertz"`` rate); the
    expected strain is pre + 2 windows + sample (the minimum; a run that is slow to become
    steady costs up to pre + max_transient + the longest sample)."""
    rates = atom_steps_per_s if isinstance(atom_steps_per_s, dict) else {"hertz": atom_steps_per_s}
    total = worst = seconds = worst_s = 0.0
    per_run = []
    for p in spec.runs():
        rate = rates.get(p.model, rates["hertz"])
        steps = 1.0 / (p.shear_rate_star * shear_timestep(p))
        a = p.n * steps * (p.pre_strain + 2 * p.window_strain + p.sample_strain)
        b = (
            p.n
            * steps
            * (
                p.pre_strain
                + max(p.max_transient_strain, 2 * p.window_strain)
                + max(p.sample_strain, p.max_sample_strain)
            )
        )
        total += a
        worst += b
        seconds += a / rate
        worst_s += b / rate
        per_run.append(b / rate)
    per_run.sort()
    return {
        "runs": len(spec.runs()),
        "atom_steps": total,
        "worker_hours": seconds / 3600.0,
        "wall_hours": seconds / 3600.0 / n_workers,
        "wall_hours_worst": worst_s / 3600.0 / n_workers,
        # one run on one worker with its longest transient: what a batch job's wall clock
        # should allow (a run cut short resumes from its checkpoint)
        "run_hours_median": per_run[len(per_run) // 2] / 3600.0 if per_run else 0.0,
        "run_hours_longest": per_run[-1] / 3600.0 if per_run else 0.0,
        "rates": rates,
    }
