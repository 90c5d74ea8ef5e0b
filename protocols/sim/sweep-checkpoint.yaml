# The paper's checkpoint sweep (hyperparameter figure: 15k/20k/23k/25k of 25k training steps)
# as a protocol axis, played by SMALL SIM-TRAINED MODELS — labelled stand-ins, not pi0 or
# Evo-0 (see robustness-learned.yaml). The swept checkpoints are snapshots of ONE training
# run of `learned:vision-fused` (1500 optimiser steps) at the paper's proportions, 60/80/92/100 %
# (900/1200/1380/1500 steps; `evo0-eval sim train ... --save-at 900,1200,1380`, each sidecar
# says how); `learned:vision-2d` (RGB only) plays pi0. All re-perceive every 20 control steps
# (the learned policies' default replan_steps). Only the can task: the models were trained
# on oracle demos of its base condition (evo0_eval/data/checkpoints/*.json). Two cells: the
# base condition (where both models are near 100 %, so a sweep there can only read flat) and
# the robustness twin's 20 mm target shift as a cell with headroom, added after the base-only
# sweeps read 100 % at every value; the level was picked from a robustness-learned.yaml run
# (about 70 % for both models there), not from any sweep result.
schema_version: 1
name: evo0-sweep-checkpoint-sim
version: "2"
description: >-
  Checkpoint sweep (900..1500 of 1500 training steps) of the small sim-trained fused model
  (learned:vision-fused, evo0's stand-in) against the sim-trained RGB-only model
  (learned:vision-2d, pi0's stand-in) on the frontal-view can task (base and a 20 mm target shift); all pairwise
  comparisons and a ranking.
seed: 20250708
policies:
  baseline: pi0
  compare: [evo0]
sweeps:
  - policy: evo0
    checkpoint:
      - "learned:vision-fused@900"
      - "learned:vision-fused@1200"
      - "learned:vision-fused@1380"
      - "learned:vision-fused"
    labels: ["900", "1200", "1380", "1500"]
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
