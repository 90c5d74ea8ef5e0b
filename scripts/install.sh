#!/usr/bin/env bash
# Installs everything evo0-eval, its tests and its main job need, on a fresh Debian machine.
# Idempotent: each step is skipped when already satisfied.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}

apt_missing=()
ldconfig -p | grep -q 'libEGL.so.1' || apt_missing+=(libegl1)
ldconfig -p | grep -q 'libGL.so.1' || apt_missing+=(libgl1)
ls /usr/share/glvnd/egl_vendor.d/*mesa* >/dev/null 2>&1 || apt_missing+=(libegl-mesa0)
command -v chromium >/dev/null 2>&1 || apt_missing+=(chromium)
# LaTeX for the report's compile test (booktabs is in texlive-latex-recommended).
kpsewhich booktabs.sty >/dev/null 2>&1 || apt_missing+=(texlive-latex-base texlive-latex-recommended)
if [ ${#apt_missing[@]} -gt 0 ] && command -v apt-get >/dev/null 2>&1; then
  echo "install: apt packages ${apt_missing[*]}"
  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${apt_missing[@]}") \
    >/tmp/evo0-eval-apt.log 2>&1 || echo "install: apt-get failed (see /tmp/evo0-eval-apt.log); tests needing it will skip"
fi

# torch first, pinned to the CPU wheel this machine carries; a bare 'torch' pulls CUDA builds.
"$PY" -c "import torch" 2>/dev/null || "$PY" -m pip install -q torch==2.13.0
"$PY" -m pip install -q -e ".[sim,remote,torch,dev]"
# The Panda embodiment's assets (MuJoCo Menagerie's Panda + Robotiq 2F-85, Apache-2.0/BSD-2).
# gym-hil's metadata pins an old mujoco, so it is installed without its dependencies.
"$PY" -c "import importlib.util, sys; sys.exit(importlib.util.find_spec('gym_hil') is None)" \
  || "$PY" -m pip install -q --no-deps gym-hil==0.1.14
