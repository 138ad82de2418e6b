#!/usr/bin/env bash
# Incremental editable rebuild of the compiled module into .venv (serialised by a lock so that
# several developers in one tree never run two builds at once).
set -euo pipefail
cd "$(dirname "$0")/.."
exec flock /tmp/mcdem-build.lock .venv/bin/pip install --no-build-isolation --no-deps -q -e . -Cbuild-dir=build/editable
