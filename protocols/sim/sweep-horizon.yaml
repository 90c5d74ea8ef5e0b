# The paper's executed-horizon sweep (hyperparameter figure: 15/17/20/22/25 steps executed per
# action chunk) as a protocol axis. No learned policy is on main yet, so the swept policy is a
# scripted TEST DOUBLE (`scripted:noisy`, which executes `replan_steps` steps open-loop, reading
# the state once per chunk); reports label it. Rebind with --policy evo0=ws://HOST:PORT: each
# variant then gets `#replan_steps=N` in its URI fragment.
schema_version: 1
name: evo0-sweep-horizon-sim
version: "1"
description: >-
  Executed-horizon sweep of evo0 (replan_steps 15..25) against the pi0 double, on the
  frontal-view can task and the peg-in-hole task; all pairwise comparisons and a ranking.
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
    evo0: "scripted:noisy?lateral_mm=1&depth_mm=1.5&seed=1"
