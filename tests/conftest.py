"""Shared fixtures and settings of the test suite.

Markers: ``validate`` (long validation, opt-in: ``pytest -m validate``), ``lammps``
(cross-code checks, skipped without the optional PyPI ``lammps`` package).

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
from hypothesis import settings

from mcdem.io import datasets

ROOT = Path(__file__).resolve().parents[1]
#: a base URL no server answers: a download the suite did not arrange fails at once
NO_NETWORK_URL = "http://127.0.0.1:9/no-network-in-tests"

#: hypothesis under CI (CI=true): the same examples on every run (seeded from each test),
#: no example database; loaded here, before the test modules build their settings from it
settings.register_profile("ci", derandomize=True, database=None, deadline=None, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")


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


# --- the validation tier's record (tests/validation/record.py) ---------------------------
class _Validation:
    """What a validation test measured: ``validation.value(name, value, relation, tolerance)``
    (``relation`` ``"<="``, ``">="`` or ``"within"`` for |value| <= tolerance)."""

    def __init__(self, node):
        self._node = node

    def value(self, name: str, value, relation: str, tolerance) -> None:
        assert relation in ("<=", ">=", "within"), relation
        self._node.user_properties.append(
            (
                "validation",
                {
                    "name": name,
                    "value": float(value),
                    "relation": relation,
                    "tolerance": float(tolerance),
                },
            )
        )


@pytest.fixture
def validation(request) -> _Validation:
    return _Validation(request.node)


_VALIDATION_RESULTS: dict[str, dict] = {}


def pytest_runtest_logreport(report):
    if "validate" not in report.keywords:
        return
    from tests.validation.record import key_of

    if report.when == "call" or (report.when == "setup" and report.outcome != "passed"):
        res = _VALIDATION_RESULTS.setdefault(
            key_of(report.nodeid), {"outcome": "passed", "seconds": 0.0, "cases": {}}
        )
        case = report.nodeid.split("::", 1)[1]
        res["cases"][case] = {
            "outcome": report.outcome,
            "seconds": round(report.duration, 2),
            "values": [v for k, v in report.user_properties if k == "validation"],
        }
        res["seconds"] = round(res["seconds"] + report.duration, 2)
        if report.outcome != "passed":
            res["outcome"] = report.outcome


def pytest_sessionfinish(session, exitstatus):
    if os.environ.get("MCDEM_WRITE_VALIDATION_RECORD") and _VALIDATION_RESULTS:
        from tests.validation import record

        rec = record.write(_VALIDATION_RESULTS)
        print(f"\nvalidation record written: {record.RECORD} ({len(rec['tests'])} tests)")
