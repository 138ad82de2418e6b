"""A tiny calibration (32-sphere jittered fcc block, 2 nu values, 3 phi points), run once
per session in-process and shared by the calibration tests."""

from __future__ import annotations

import pytest

pytest.importorskip("mcdem.reference")

TINY = dict(
    packings=("fcc:2,2,2",),
    replicas=4,
    poisson=(0.3, 0.5),
    n_phi=3,
    speed=0.004,
    settle_steps=1000,
    kernel="halfspace",
)


@pytest.fixture(scope="session")
def tiny_kw() -> dict:
    return dict(TINY)


@pytest.fixture(scope="session")
def tiny(tmp_path_factory):
    from mcdem.workflows.calibration import CalibrationSpec, run_calibration

    out = tmp_path_factory.mktemp("calib_tiny")
    spec = CalibrationSpec.quick(**TINY)
    result = run_calibration(spec, out, scheduler="inline", progress=False, plots=False)
    return spec, out, result
