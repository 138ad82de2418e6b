"""Physics tests run on one engine thread: the machine running the suite is small and shared,
and OpenMP barriers on an oversubscribed machine cost far more than they save on systems of
tens of particles. Results do not depend on the thread count (see test_determinism.py)."""

import pytest

import mcdem


@pytest.fixture(autouse=True)
def _one_thread():
    with mcdem.parallel.num_threads(1):
        yield
