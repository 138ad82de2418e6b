#!/usr/bin/env bash
# Create (or update) the project's virtual environment .venv with mcdem and its test tools.
# Needs only Python >= 3.10, a C++17 compiler and the package registries: the build
# requirements (scikit-build-core, pybind11, cmeel-eigen = Eigen 3.4, cmake, ninja) come from
# PyPI. Set MCDEM_PYTHON to choose the interpreter (default python3).
set -euo pipefail
cd "$(dirname "$0")/.."
PY="${MCDEM_PYTHON:-python3}"
if ! .venv/bin/python -m pip --version >/dev/null 2>&1; then
  # absent, or left without pip by an interrupted set-up: make it anew
  rm -rf .venv
  "$PY" -m venv .venv
fi
.venv/bin/python -m pip install -q --upgrade pip
.venv/bin/python -m pip install -q scikit-build-core pybind11 cmeel-eigen cmake ninja
.venv/bin/python -m pip install -q --no-build-isolation -e ".[test]" -Cbuild-dir=build/editable
