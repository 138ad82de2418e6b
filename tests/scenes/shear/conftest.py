"""Fixtures of the shear tests: one OpenMP thread (the machine is shared; results do not
depend on the thread count anyway)."""

from __future__ import annotations

import pytest

import mcdem


@pytest.fixture(autouse=True, scope="session")
def one_thread():
    with mcdem.parallel.num_threads(1):
        yield
