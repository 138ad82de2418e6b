"""Shared fixtures and options of the test suite.

Markers: ``validate`` (long validation, opt-in: ``pytest -m validate``), ``lammps``
(cross-code checks, skipped without the optional PyPI ``lammps`` package).
Option ``--regenerate`` rewrites regression reference files on purpose.

Data: the suite never touches the internet. Tests that need the measured packing take the
``hydrogel_path`` fixture: the local copy (the data cache or ``shared/data`` beside the
checkout, :func:`mcdem.io.datasets.locate`), else they skip with a reason naming
``mcdem data fetch``; with ``MCDEM_TEST_REQUIRE_DATA=1`` (set by ``.ci/run``, where the data
is present) they fail instead, so that CI cannot pass by skipping them. Any other download the
suite would attempt goes to a closed loopback port (``MCDEM_DATA_BASE_URL``) and fails at once.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from mcdem.io import datasets

ROOT = Path(__file__).resolve().parents[1]
#: a base URL no server answers: a download the suite did not arrange fails at once
NO_NETWORK_URL = "http://127.0.0.1:9/no-network-in-tests"


def pytest_configure(config):
    os.environ["MCDEM_DATA_BASE_URL"] = NO_NETWORK_URL


def require_dataset(name: str) -> Path:
    """The local copy of dataset ``name``, else skip (fail under ``MCDEM_TEST_REQUIRE_DATA``)."""
    found = datasets.locate(name)
    if found is None:
        why = (
            f"dataset {name!r} is not on this machine (no network in tests): "
            f"`mcdem data fetch {name}` downloads it"
        )
        if os.environ.get("MCDEM_TEST_REQUIRE_DATA"):
            pytest.fail(why + "; MCDEM_TEST_REQUIRE_DATA is set, so this test must run")
        pytest.skip(why)
    return found


def pytest_addoption(parser):
    parser.addoption(
        "--regenerate", action="store_true", default=False, help="rewrite regression reference data"
    )


@pytest.fixture
def regenerate(request) -> bool:
    return bool(request.config.getoption("--regenerate"))


@pytest.fixture
def hydrogel_path() -> Path:
    """The measured 514-sphere packing's data file (skips without it, see the module doc)."""
    return require_dataset("hydrogel514")


@pytest.fixture(autouse=True)
def _one_engine_thread():
    """Tests run the engine on one thread: the machine running the suite is small and
    shared, and OpenMP barriers on an oversubscribed machine cost far more than they save on
    systems of tens of particles. Results do not depend on the thread count; the
    determinism tests set 1 and 2 threads explicitly inside this."""
    import mcdem

    with mcdem.parallel.num_threads(1):
        yield
