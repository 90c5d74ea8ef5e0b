# Evo-0 paper, Real-World Experiments (Table I): five tasks, pi0 baseline vs Evo-0.
# Object positions are marked by numbered stickers; each sticker is one initial condition,
# run once by every policy (paired design).
#
# What these trial counts can detect (`evo0-eval plan protocols/realworld.yaml --power`):
# with 15 trials per arm the report's two-sided Boschloo test at alpha 0.05 detects, at 80 %
# power, only a rise from 30 % to about 80 % (+50 points, exact enumeration); a 30 % -> 70 %
# difference has power 0.59. A "not resolved" cell here is not evidence of no difference.
schema_version: 1
name: evo0-realworld
version: "1"
description: >-
  Five real-world tasks from the Evo-0 paper (Table I). Task 1 is scored on a five-ring
  target (0 = not grasped); the others are binary task completion.
seed: 20250705
policies:
  baseline: pi0
  compare: [evo0]
blinding: true
failure_tags:
  - no_grasp
  - dropped
  - collision
  - misaligned
  - wrong_object
  - knocked_over
  - timeout
tasks:
  - id: centering
    title: Centering a cylinder on a target
    instruction: put the cylinder in the center of the target
    trials: 15
    score:
      kind: rings
      max: 5
      labels:
        5: centre lies in the innermost ring
        4: centre lies in ring 4
        3: centre lies in ring 3
        2: centre lies in ring 2
        1: centre lies in the outermost ring
        0: the robot failed to grasp the cylinder (or it ended off the target)
    setup: Place the cylinder on sticker {initial}; the target mat at its marked spot.
  - id: peg_in_hole
    title: Peg-in-hole insertion
    instruction: insert the peg into the hole
    trials: 15
    score: {kind: binary}
    setup: Place the peg on sticker {initial}; the three-hole board at its marked spot.
  - id: middle_bottle
    title: Middle bottle grasping
    instruction: pick up the middle bottle
    trials: 15
    score: {kind: binary}
    setup: >-
      Stand three bottles closely in a row at sticker {initial}. Success = the middle
      bottle lifted without knocking over its neighbours.
  - id: can_shelf
    title: Can pick-and-place
    instruction: put the can on the shelf
    trials: 10
    score: {kind: binary}
    setup: Place the can on sticker {initial}; set the shelf spot to position/height card {initial}.
  - id: transparent
    title: Transparent object pick-and-place
    instruction: put the glass bottle on the shelf
    trials: 20
    score: {kind: binary}
    setup: Place the transparent bottle on sticker {initial}; set the shelf spot to card {initial}.
