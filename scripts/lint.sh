#!/usr/bin/env bash
# The lint and format checks (part of scripts/test.sh): ruff's rule set and formatter on the
# Python tree (pyproject.toml [tool.ruff]), clang-format (.clang-format) on the C++ in cpp/.
# The tools are pinned in the `lint` extra and installed by scripts/setup.sh.
# To fix what it reports: .venv/bin/ruff check --fix . && .venv/bin/ruff format . &&
#   find cpp \( -name '*.hpp' -o -name '*.cpp' -o -name '*.h' \) | xargs .venv/bin/clang-format -i
set -euo pipefail
cd "$(dirname "$0")/.."
BIN="${MCDEM_VENV:-$PWD/.venv}/bin"
"$BIN/ruff" check --no-cache .
"$BIN/ruff" format --check --no-cache .
find cpp \( -name '*.hpp' -o -name '*.cpp' -o -name '*.h' \) -print0 \
  | xargs -0 "$BIN/clang-format" --dry-run -Werror
echo "lint: ruff check, ruff format --check and clang-format --dry-run -Werror clean"
