"""Workflows: many scene runs organised into a result — the calibration of the multi-contact
models against the nonlocal reference (:mod:`.calibration`), the dense-shear campaign and its
analysis (:mod:`.campaign`), the engine-vs-reference verification (:mod:`.verification`) and
the one dask client factory (:mod:`.cluster`).

Layer rule: imports scenes, the engine API, the reference solvers and the leaves; never the
CLI.
"""
