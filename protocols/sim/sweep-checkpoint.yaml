# The paper's checkpoint sweep (hyperparameter figure: 15k/20k/23k/25k training steps) as a
# protocol axis. No learned checkpoints are on main yet, so each "checkpoint" is a scripted
# TEST DOUBLE whose along-the-ray depth error shrinks with the label (a stand-in for training
# progress, not a measurement of one); reports label them. With real checkpoints, list their
# URIs instead (e.g. torch:ckpt/evo0-15k.safetensors; the file stem then labels the variant).
schema_version: 1
name: evo0-sweep-checkpoint-sim
version: "1"
description: >-
  Checkpoint sweep of evo0 (15k..25k stand-ins) against the pi0 double on the frontal-view
  can task and the peg-in-hole task; all pairwise comparisons and a ranking.
seed: 20250708
policies:
  baseline: pi0
  compare: [evo0]
sweeps:
  - policy: evo0
    checkpoint:
      - "scripted:noisy?lateral_mm=1&depth_mm=12&seed=1"
      - "scripted:noisy?lateral_mm=1&depth_mm=6&seed=1"
      - "scripted:noisy?lateral_mm=1&depth_mm=3&seed=1"
      - "scripted:noisy?lateral_mm=1&depth_mm=1.5&seed=1"
    labels: [15k, 20k, 23k, 25k]
analysis: {comparisons: all-pairs}
blinding: true
failure_tags: [no_grasp, dropped, collision, misaligned, wrong_object, timeout]
tasks:
  - id: can_frontal
    title: Can pick-and-place (frontal view)
    instruction: put the can on the shelf
    trials: 20
    sim: {scene: can_frontal}
  - id: peg_in_hole
    title: Peg in hole
    instruction: insert the peg into the hole
    trials: 20
    sim: {scene: peg_in_hole, clearance_mm: 2, depth_mm: 20}
sim:
  embodiment: gripper
  policies:
    pi0: "scripted:noisy?lateral_mm=1&depth_mm=10&seed=1"
