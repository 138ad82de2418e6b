"""The campaign spec: a TOML file whose ``[matrix]`` lists give the runs as a Cartesian
product over ``[base]`` (format: :mod:`mcdem.workflows.campaign`), and its cost estimate."""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from pathlib import Path

from ...errors import InputError
from ...scenes.shear import ShearParams, shear_timestep

__all__ = ["CampaignSpec", "load_spec", "estimate_cost", "MATRIX_KEYS", "FULL_N"]

MATRIX_KEYS = ("phi", "shear_rate_star", "model", "friction", "poisson")
FULL_N = 20000


@dataclass
class CampaignSpec:
    name: str
    base: dict
    matrix: dict
    cluster: dict = field(default_factory=dict)
    source: str = ""

    def runs(self) -> list[ShearParams]:
        keys = list(self.matrix)
        out = []
        for combo in itertools.product(*(self.matrix[k] for k in keys)):
            out.append(ShearParams.from_dict({**self.base, **dict(zip(keys, combo))}))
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
    raise InputError(f"campaign spec {path!r} not found (a path, or 'default' / 'full' / "
                     "'tiny' for the packaged specs)")


def load_spec(path: str | Path) -> CampaignSpec:
    """Read and check a campaign spec (TOML)."""
    import tomllib

    p = _resolve_spec_path(path)
    with open(p, "rb") as f:
        d = tomllib.load(f)
    unknown = set(d) - {"campaign", "base", "matrix", "cluster"}
    if unknown:
        raise InputError(f"{p}: unknown tables {sorted(unknown)}")
    matrix = d.get("matrix", {})
    for k, v in matrix.items():
        if not isinstance(v, list) or not v:
            raise InputError(f"{p}: matrix.{k} must be a non-empty list")
    spec = CampaignSpec(name=d.get("campaign", {}).get("name", p.stem), base=d.get("base", {}),
                        matrix=matrix, cluster=d.get("cluster", {}), source=p.read_text())
    spec.runs()  # validates every combination (ShearParams checks)
    return spec


def estimate_cost(spec: CampaignSpec, atom_steps_per_s: float, n_workers: int = 2) -> dict:
    """Estimated worker time of a spec: sum over runs of N * (expected strain) /
    (gamma_dot* dt) / ``atom_steps_per_s`` (a measured single-thread rate); the expected
    strain is pre + 2 windows + sample (the minimum; a run that is slow to become steady
    costs up to pre + max_transient + sample)."""
    total = worst = 0.0
    for p in spec.runs():
        steps = 1.0 / (p.shear_rate_star * shear_timestep(p))
        total += p.n * steps * (p.pre_strain + 2 * p.window_strain + p.sample_strain)
        worst += p.n * steps * (p.pre_strain + max(p.max_transient_strain, 2 * p.window_strain)
                                + p.sample_strain)
    return {"runs": len(spec.runs()), "atom_steps": total,
            "worker_hours": total / atom_steps_per_s / 3600.0,
            "wall_hours": total / atom_steps_per_s / 3600.0 / n_workers,
            "wall_hours_worst": worst / atom_steps_per_s / 3600.0 / n_workers}
