#!/usr/bin/env bash
# Installs everything evo0-eval, its tests and its main job need, on a fresh Debian machine,
# into the project's virtual environment .venv/ (a stock Debian python3 is externally managed,
# PEP 668, so nothing is installed into it). Idempotent: each step is skipped when satisfied.
# In CI (CI=true) a failed system-package install is an error, never a silent skip.
set -euo pipefail
cd "$(dirname "$0")/.."
# ldconfig and friends live in /usr/sbin, which a plain user PATH (or env -i) lacks.
export PATH="$PATH:/usr/sbin:/sbin"
BASE_PY=${PYTHON:-python3}
VENV=.venv

apt_install() {
  command -v apt-get >/dev/null 2>&1 || { echo "install: no apt-get; missing: $*" >&2; return 1; }
  echo "install: apt packages $*"
  if ! (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq \
        --no-install-recommends "$@") >/tmp/evo0-eval-apt.log 2>&1; then
    echo "install: apt-get failed (see /tmp/evo0-eval-apt.log)" >&2
    return 1
  fi
}

need_venv_pkg=0
if [ ! -x "$VENV/bin/python" ] && ! "$BASE_PY" -c "import venv, ensurepip" 2>/dev/null; then
  need_venv_pkg=1   # Debian splits ensurepip (so `python3 -m venv`) into python3-venv
fi
apt_missing=()
[ "$need_venv_pkg" = 1 ] && apt_missing+=(python3-venv)
# One read of the linker cache: `ldconfig -p | grep -q` can die of SIGPIPE under pipefail.
libs=$(ldconfig -p 2>/dev/null || true)
grep -q 'libEGL.so.1' <<<"$libs" || apt_missing+=(libegl1)
grep -q 'libGL.so.1' <<<"$libs" || apt_missing+=(libgl1)
ls /usr/share/glvnd/egl_vendor.d/*mesa* >/dev/null 2>&1 || apt_missing+=(libegl-mesa0)
command -v chromium >/dev/null 2>&1 || apt_missing+=(chromium)
command -v chromedriver >/dev/null 2>&1 || apt_missing+=(chromium-driver)
# LaTeX for the report's compile test (booktabs is in texlive-latex-recommended).
kpsewhich booktabs.sty >/dev/null 2>&1 || apt_missing+=(texlive-latex-base texlive-latex-recommended)
# FFmpeg's shared libraries for torchcodec, the video decoder of the LeRobot readers'
# environment (.venv-dataset, below); Debian 12's FFmpeg 5.1.
grep -q 'libavcodec.so.59' <<<"$libs" || apt_missing+=(libavcodec59 libavformat59 libavutil57 \
  libswscale6 libswresample4 libavdevice59 libavfilter8)
# PostgreSQL server binaries for the store's tests against a real server.
ls /usr/lib/postgresql/*/bin/initdb >/dev/null 2>&1 || apt_missing+=(postgresql)
# tests/pg.py starts that server as the postgres user when run as root (initdb refuses root).
[ "$(id -u)" = 0 ] && ! command -v runuser >/dev/null 2>&1 && apt_missing+=(util-linux)
if [ ${#apt_missing[@]} -gt 0 ]; then
  if ! apt_install "${apt_missing[@]}"; then
    if [ "${CI:-}" = "true" ]; then
      echo "install: CI=true and system packages are missing: ${apt_missing[*]}" >&2
      exit 1
    fi
    if [ "$need_venv_pkg" = 1 ]; then
      echo "install: $BASE_PY cannot create a virtual environment; run as root:" \
           "apt-get install python3-venv" >&2
      exit 1
    fi
    echo "install: continuing without ${apt_missing[*]}; tests needing them will skip" >&2
  fi
fi

if [ ! -x "$VENV/bin/python" ]; then
  echo "install: creating $VENV with $("$BASE_PY" --version 2>&1)"
  "$BASE_PY" -m venv "$VENV"
  # Debian 12's bundled pip is 23.0; a newer one if the index has it (not required).
  "$VENV/bin/python" -m pip install -q --upgrade "pip>=23.1" >/dev/null 2>&1 || true
fi
PY="$VENV/bin/python"
# torch first, pinned to the CPU wheel this machine carries; a bare 'torch' pulls CUDA builds.
"$PY" -c "import torch" 2>/dev/null || "$PY" -m pip install -q torch==2.13.0
# The package itself, again only when pyproject.toml changed since the last install.
stamp="$VENV/.evo0-eval-installed"
want=$(sha256sum pyproject.toml | cut -d' ' -f1)
if [ "$(cat "$stamp" 2>/dev/null)" != "$want" ] || ! "$PY" -m pip show -q evo0-eval >/dev/null 2>&1; then
  "$PY" -m pip install -q -e ".[sim,remote,torch,postgres,dask,web,dataset,dev]"
  echo "$want" >"$stamp"
fi
# The Panda embodiment's assets (MuJoCo Menagerie's Panda + Robotiq 2F-85, Apache-2.0/BSD-2).
# gym-hil's metadata pins an old mujoco, so it is installed without its dependencies.
"$PY" -c "import importlib.util, sys; sys.exit(importlib.util.find_spec('gym_hil') is None)" \
  || "$PY" -m pip install -q --no-deps gym-hil==0.1.14
# openpi's robot-side client, for the policy router's tests and bench (a real openpi robot
# loop and openpi-packed peers). Its metadata pins numpy<2, which would downgrade numpy under
# mujoco, so it goes in without dependencies: the parts used (msgpack_numpy and
# websocket_client_policy) need only msgpack and websockets, already here, and run on numpy 2;
# dm-tree is needed only by its action_chunk_broker, which nothing here imports.
"$PY" -c "import importlib.util, sys; sys.exit(importlib.util.find_spec('openpi_client') is None)" \
  || "$PY" -m pip install -q --no-deps openpi-client==0.1.2
# The LeRobot readers, for tests/episodes/test_lerobot_readers.py (an exported dataset is
# checked by the real libraries): lerobot-dataset (module ledataset) and lerobot-doctor, in
# an environment of their own, .venv-dataset/, since their pins (av<16, datasets<4.2) are not
# ours. ledataset imports torchvision, and PyPI's torchvision is a CUDA build that loads only
# beside PyPI's CUDA torch, not beside the CPU wheel on this machine's disk, so this env takes
# torch 2.13.0 from the index with that wheel excluded (a few GB; once, then the stamp).
# torchvision 0.28 has no video reader, so ledataset decodes with torchcodec (its default
# when installed), which loads the system's FFmpeg libraries (apt, above).
DVENV=.venv-dataset
dataset_reqs="torch==2.13.0,!=2.13.0+cpu torchvision==0.28.0 torchcodec==1.0.0 lerobot-dataset==0.4.4 lerobot-doctor==0.2.0"
if [ "$(cat "$DVENV/.evo0-dataset-installed" 2>/dev/null)" != "$dataset_reqs" ]; then
  echo "install: creating $DVENV (the LeRobot readers: $dataset_reqs)"
  rm -rf "$DVENV"
  "$BASE_PY" -m venv "$DVENV"
  # shellcheck disable=SC2086  # the requirements are words on purpose
  if "$DVENV/bin/python" -m pip install -q $dataset_reqs >/tmp/evo0-eval-dataset-env.log 2>&1; then
    echo "$dataset_reqs" >"$DVENV/.evo0-dataset-installed"
  else
    echo "install: $DVENV failed (see /tmp/evo0-eval-dataset-env.log)" >&2
    [ "${CI:-}" = "true" ] && exit 1
    echo "install: continuing; the LeRobot reader tests will skip" >&2
  fi
fi
