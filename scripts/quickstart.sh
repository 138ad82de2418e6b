#!/usr/bin/env bash
# Set up .venv and run the main job: uniaxial compression of 514 soft spheres (mcdem compress).
# Extra arguments go to `mcdem compress` (see `mcdem compress --help`).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
exec .venv/bin/mcdem compress "$@"
