#!/usr/bin/env bash
# The lint contracts, as CI runs them: ruff (lint), ruff format --check, import-linter's
# layer contracts and mypy (its settings are [tool.mypy] in pyproject.toml). Every tool
# runs from .venv/ (scripts/install.sh puts them there with the dev extra); each runs even
# when an earlier one failed, so one pass shows every finding, and the exit status is 1 if
# any failed.
set -uo pipefail
cd "$(dirname "$0")/.."
BIN=.venv/bin
status=0
run() {
  echo "lint: $*"
  "$@" || status=1
}
run "$BIN/ruff" check .
run "$BIN/ruff" format --check .
run "$BIN/lint-imports"
run "$BIN/mypy"
if [ "$status" -ne 0 ]; then echo "lint: FAILED"; else echo "lint: all clean"; fi
exit "$status"
