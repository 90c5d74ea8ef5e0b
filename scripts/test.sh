#!/usr/bin/env bash
# The test command: installs what it needs into .venv/, then runs the whole suite with .venv's
# interpreter (never whatever python3 is first on PATH). In CI (CI=true) a missing tool fails.
# Usage: bash scripts/test.sh [--fast] [pytest arguments...]
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install.sh
# runuser (tests/pg.py, as root) lives in /usr/sbin, which `su` without `-` or env -i lacks;
# tests/pg.py also looks there itself.
export VIRTUAL_ENV="$PWD/.venv" PATH="$PWD/.venv/bin:$PATH:/usr/sbin:/sbin"
export MUJOCO_GL=${MUJOCO_GL:-egl} HF_HUB_OFFLINE=1 TRANSFORMERS_OFFLINE=1
# One BLAS/OpenMP thread per test worker: the workers already fill the cores, and threaded
# BLAS inside each of them (small scipy fits, torch) only oversubscribes them.
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-1} OPENBLAS_NUM_THREADS=${OPENBLAS_NUM_THREADS:-1}
export MKL_NUM_THREADS=${MKL_NUM_THREADS:-1}
# --fast: the fast lane, every test not marked slow (unit and in-process tests). Either way
# the tests run on every core (pytest-xdist); EVO0_TEST_JOBS=N sets how many workers.
lane=()
if [ "${1:-}" = "--fast" ]; then shift; lane=(-m "not slow"); fi
jobs=${EVO0_TEST_JOBS:-auto}
set +e
.venv/bin/python -m pytest -rs --timeout 600 -n "$jobs" "${lane[@]}" "$@"
rc=$?
set -e
if [ "$rc" -eq 5 ]; then echo "pytest collected no tests"; exit 1; fi
exit "$rc"
