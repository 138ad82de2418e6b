"""Shared fixtures and options of the test suite.

Markers: ``validate`` (long validation, opt-in: ``pytest -m validate``), ``lammps``
(cross-code checks, skipped without the optional PyPI ``lammps`` package).
Option ``--regenerate`` rewrites regression reference files on purpose.
"""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"
HYDROGEL = SHARED / "data" / "hydrogel514" / "input.data"


def pytest_addoption(parser):
    parser.addoption(
        "--regenerate", action="store_true", default=False, help="rewrite regression reference data"
    )


@pytest.fixture
def regenerate(request) -> bool:
    return bool(request.config.getoption("--regenerate"))


@pytest.fixture
def hydrogel_path() -> Path:
    if not HYDROGEL.exists():
        pytest.skip("../shared/data/hydrogel514 is not available")
    return HYDROGEL


@pytest.fixture(autouse=True)
def _one_engine_thread():
    """Tests run the engine on one thread: the machine running the suite is small and
    shared, and OpenMP barriers on an oversubscribed machine cost far more than they save on
    systems of tens of particles. Results do not depend on the thread count; the
    determinism tests set 1 and 2 threads explicitly inside this."""
    import mcdem

    with mcdem.parallel.num_threads(1):
        yield
