#!/usr/bin/env bash
# The long validation tier (pytest -m validate: FEM mesh convergence, the wedge vs the octant,
# the engine and the half-space reference on the measured packing, the calibration's recovery
# of known parameters and the stored fit's NRMSE), and its record: tests/validation/record.json
# (date, commit, machine, each test's values and tolerances, digests of the code it covers),
# to be committed with the code it validated. About an hour on 2 cores. Needs the measured
# packing (mcdem data fetch hydrogel514). Extra arguments go to pytest.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
MCDEM_WRITE_VALIDATION_RECORD=1 MCDEM_TEST_REQUIRE_DATA=1 \
  .venv/bin/python -m pytest -m validate -p no:cacheprovider "$@"
