# The paper's executed-horizon sweep (hyperparameter figure: 15/17/20/22/25 steps executed per
# action chunk) as a protocol axis, played by SMALL SIM-TRAINED MODELS — labelled stand-ins,
# not pi0 or Evo-0 (see robustness-learned.yaml): `learned:vision-2d` (RGB only) in pi0's
# slot, `learned:vision-fused` (RGB + depth through the Evo-0 fuser) swept in evo0's. Each
# variant re-perceives every `replan_steps` control steps (bound as the URI fragment,
# `learned:vision-fused#replan_steps=15`) and servos toward its latest predicted poses in
# between; pi0 keeps the default of 20. Only the can task: both models were trained on
# oracle demos of its base condition (evo0_eval/data/checkpoints/*.json). Two cells: the
# base condition (where both models are near 100 %, so a sweep there can only read flat) and
# the robustness twin's 20 mm target shift as a cell with headroom, added after the base-only
# sweeps read 100 % at every value; the level was picked from a robustness-learned.yaml run
# (about 70 % for both models there), not from any sweep result.
schema_version: 1
name: evo0-sweep-horizon-sim
version: "2"
description: >-
  Executed-horizon sweep (replan_steps 15..25) of the small sim-trained fused model
  (learned:vision-fused, evo0's stand-in) against the sim-trained RGB-only model
  (learned:vision-2d, pi0's stand-in) on the frontal-view can task (base and a 20 mm target shift); all pairwise
  comparisons and a ranking.
seed: 20250707
policies:
  baseline: pi0
  compare: [evo0]
sweeps:
  - policy: evo0
    parameter: replan_steps
    values: [15, 17, 20, 22, 25]
analysis: {comparisons: all-pairs}
blinding: true
failure_tags: [no_grasp, dropped, collision, misaligned, wrong_object, timeout]
tasks:
  - id: can_frontal
    title: Can pick-and-place (frontal view)
    instruction: put the can on the shelf
    trials: 50
    score: {kind: binary}
    sim: {scene: can_frontal}
conditions:
  - id: base
    title: Base
    sim: {disturbance: none}
  - id: position
    title: Target position variation (headroom cell)
    sim: {disturbance: target_shift}
    levels:
      - {id: back_20mm, title: 20 mm backward, magnitude: 20, unit: mm}
sim:
  embodiment: gripper
  image_size: [96, 96]
  policies:
    pi0: "learned:vision-2d"
    evo0: "learned:vision-fused"
