#!/usr/bin/env bash
# The main job: a short sim campaign of both shipped sim protocols (scripted TEST DOUBLES bound
# to pi0 and evo0: their numbers are not Evo-0 or pi0 results) on the default SQLite DB
# (trials.db), then the report in HTML, Markdown and JSON with plots, under reports/.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install.sh
export VIRTUAL_ENV="$PWD/.venv" PATH="$PWD/.venv/bin:$PATH"
EVO=.venv/bin/evo0-eval   # the project environment's entry point, whatever python3 is on PATH
export MUJOCO_GL=${MUJOCO_GL:-egl}
WORKERS=${WORKERS:-2}
# The paper's two protocols in full (150 + 220 trials), image-free doubles: under a minute.
for proto in protocols/sim/realworld.yaml protocols/sim/robustness.yaml; do
  "$EVO" run "$proto" --backend sim --workers "$WORKERS" --new
done
# The robustness twin played by the two small SIM-TRAINED models (learned:vision-2d in pi0's
# slot, learned:vision-fused in evo0's; stand-ins, not pi0 or Evo-0): 220 trials, ~1.5 min.
"$EVO" run protocols/sim/robustness-learned.yaml --backend sim --workers "$WORKERS" --new
# Two trials of every task and disturbance, with a video of every failure linked from the report.
"$EVO" run protocols/sim/smoke.yaml --backend sim --workers "$WORKERS" --video failures --new
for fmt in html md json; do
  "$EVO" report --format "$fmt" --out reports/
done
"$EVO" report
echo "Report written to reports/ (open the .html file in a browser)."
echo "To use evo0-eval yourself: source .venv/bin/activate (or run .venv/bin/evo0-eval)."
