"""The record of the validation tier (``pytest -m validate``, run by ``scripts/validate.sh``).

The long validation does not run in the default suite, so its last result is written into the
repository (``record.json`` beside this file): for every validation test when it last ran
(date, commit, machine; a run of some of them rewrites only their entries), its outcome, run
time, the values it measured with their tolerances (``validation.value(...)`` in the test) and
the digest of the files it covers (:data:`COVERS`: the code whose behaviour it checks, plus the
test's own file), so that a change of covered code since a test's last run shows as a digest
that differs (:func:`digest`).

Nothing here runs a simulation: it is the bookkeeping the ``conftest.py`` hooks call.
"""

from __future__ import annotations

import ast
import datetime as _dt
import hashlib
import json
import os
import platform
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
RECORD = Path(__file__).with_name("record.json")

_ENGINE = ["cpp/src/*.cpp", "cpp/include/mcdem/**/*.hpp", "cpp/bindings/*.cpp"]
_ENGINE_PY = ["python/mcdem/engine/*.py", "python/mcdem/__init__.py"]
_FEM = ["reference/compression.py", "reference/forms.py", "reference/mesh.py"]
_NONLOCAL = [
    "reference/nonlocal_solver/*.py",
    "reference/compress_packing.py",
    "reference/kernels.py",
    "reference/influence.py",
    "reference/sphere_kernel.py",
    "reference/geometry.py",
    "reference/data/sphere_kernel.npz",
]
_CALIBRATION = ["python/mcdem/workflows/calibration/*.py", "python/mcdem/data/calibration.json"]
_SCENES = [
    "python/mcdem/scenes/compression.py",
    "python/mcdem/scenes/packing.py",
    "python/mcdem/scenes/resume.py",  # the compression protocol resumes through it
]
_HYDROGEL = ["python/mcdem/scenes/hydrogel514.py", "python/mcdem/io/lammps.py"]

#: validation test (file::function) -> the files whose behaviour it checks (globs from the root)
COVERS: dict[str, list[str]] = {
    "tests/reference/test_lattice_fem.py::test_octant_cell_against_the_wedge": _FEM
    + ["reference/lattice_fem.py", "reference/lattice.py", "reference/data/lattice_sc.json"],
    "tests/reference/test_lattice_fem.py::test_uniaxial_table": _FEM
    + [
        "reference/lattice_fem.py",
        "reference/lattice.py",
        "reference/data/lattice_sc_uniaxial.json",
    ],
    "tests/reference/test_hyperelastic.py::test_finite_strain_table_recomputes": _FEM
    + [
        "reference/hyperelastic.py",
        "reference/lattice_fem.py",
        "reference/lattice.py",
        "reference/data/lattice_sc_finite.json",
    ],
    "tests/reference/test_fem_compression.py::test_hydrostatic_wedge_equals_octant": _FEM,
    "tests/reference/test_fem_compression.py::test_default_refinement_within_one_percent": _FEM,
    "tests/reference/test_nonlocal_solver.py::test_hydrogel514_compression_halfspace": _NONLOCAL
    + _HYDROGEL,
    "tests/workflows/test_verification.py::"
    "test_hydrogel514_mc_implicit_converges_to_reference": _ENGINE
    + _ENGINE_PY
    + _NONLOCAL
    + _SCENES
    + _HYDROGEL
    + ["python/mcdem/workflows/verification.py"],
    "tests/workflows/calibration/test_recovery.py::"
    "test_recovers_a_synthetic_reference_within_its_bootstrap_errors": _ENGINE
    + _ENGINE_PY
    + _CALIBRATION
    + _SCENES
    + _NONLOCAL,
    "tests/workflows/tradeoff/test_tradeoff.py::test_quick_atlas_on_the_measured_packing": (
        _ENGINE
        + _ENGINE_PY
        + _CALIBRATION
        + _SCENES
        + _NONLOCAL
        + _FEM
        + _HYDROGEL
        + ["python/mcdem/workflows/tradeoff/*.py", "python/mcdem/workflows/cluster.py"]
    ),
    "tests/workflows/test_dense_verification.py::"
    "test_hydrogel514_mc_patch_follows_the_patch_reference_to_phi_085": _ENGINE
    + _ENGINE_PY
    + _NONLOCAL
    + ["reference/patch_kernel.py", "python/mcdem/data/patch_kernel.npz"]
    + _SCENES
    + _HYDROGEL
    + ["python/mcdem/workflows/verification.py"],
    "tests/workflows/calibration/test_recovery.py::"
    "test_stored_fit_reproduces_its_nrmse_on_hydrogel514": (
        _ENGINE + _ENGINE_PY + _CALIBRATION + _SCENES + _NONLOCAL + _HYDROGEL
    ),
}


def key_of(nodeid: str) -> str:
    """``file::function`` of a pytest node id (parametrisation dropped)."""
    return nodeid.split("[", 1)[0]


def covered_files(key: str) -> list[Path]:
    """The files a validation test covers: its :data:`COVERS` globs and its own file."""
    files = {ROOT / key.split("::", 1)[0]}
    for pattern in COVERS.get(key, []):
        files.update(p for p in ROOT.glob(pattern) if p.is_file() and "__pycache__" not in p.parts)
    return sorted(files)


def digest(key: str) -> str:
    """SHA-256 over the covered files' paths and bytes: any edit of one changes it."""
    h = hashlib.sha256()
    for f in covered_files(key):
        h.update(f.relative_to(ROOT).as_posix().encode() + b"\0")
        h.update(hashlib.sha256(f.read_bytes()).digest())
    return h.hexdigest()


def validation_tests() -> list[str]:
    """Every ``file::function`` decorated with ``pytest.mark.validate`` under tests/ (read from
    the source, so a new validation test cannot hide from the record)."""
    found = []
    for f in sorted((ROOT / "tests").rglob("test_*.py")):
        tree = ast.parse(f.read_text(), str(f))
        for node in tree.body:
            if isinstance(node, ast.FunctionDef) and any(
                "mark.validate" in ast.unparse(d) for d in node.decorator_list
            ):
                found.append(f"{f.relative_to(ROOT).as_posix()}::{node.name}")
    return found


def _git(*args: str) -> str:
    try:
        return subprocess.run(
            ["git", *args], cwd=ROOT, capture_output=True, text=True, check=True
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def machine() -> dict:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "system": f"{platform.system()} {platform.release()}",
        "python": platform.python_version(),
    }


def write(results: dict[str, dict]) -> dict:
    """Merge ``results`` (key -> ``outcome``, ``seconds``, ``cases``) into ``record.json``:
    each entry run now gets the date, commit, machine and its digest; entries not run now are
    kept as they were (with the digest of their own run)."""
    status = _git("status", "--porcelain", "--untracked-files=no")
    now = {
        "date": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "commit": _git("rev-parse", "HEAD"),
        "working_tree": "clean" if not status else "modified (uncommitted changes)",
        "machine": machine(),
    }
    old = load()["tests"] if RECORD.is_file() else {}
    tests = {k: v for k, v in old.items() if k in COVERS}
    for key, res in results.items():
        tests[key] = {**now, **res, "covers": COVERS.get(key, []), "digest": digest(key)}
    record = {
        "command": "bash scripts/validate.sh",
        "updated": now["date"],
        "tests": dict(sorted(tests.items())),
    }
    RECORD.write_text(json.dumps(record, indent=2) + "\n")
    return record


def load() -> dict:
    return json.loads(RECORD.read_text())
