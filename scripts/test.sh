#!/usr/bin/env bash
# Set up .venv and run every test: the lint/format checks (scripts/lint.sh), the C++ unit tests
# (ctest) and the Python suite (pytest).
# Extra arguments go to pytest, e.g. `scripts/test.sh -m validate` for the long validation.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export PATH="$PWD/.venv/bin:$PATH"
bash scripts/lint.sh
cmake -S . -B build/ctest -G Ninja -DCMAKE_BUILD_TYPE=Release -DMCDEM_PYTHON=OFF \
      -DBUILD_TESTING=ON -DPython_EXECUTABLE="$PWD/.venv/bin/python" >/dev/null
cmake --build build/ctest
(cd build/ctest && ctest --output-on-failure)
.venv/bin/python -m pytest "$@"
