# Evo-0 paper, Robustness Experiments (Table II): the simplified frontal-view can task,
# a base scenario and five disturbance families, 10 trials per level.
schema_version: 1
name: evo0-robustness
version: "1"
description: >-
  Simplified real-world Task 4 (frontal base camera, easier shelf), then five out-of-
  distribution disturbances: an unseen distractor, background colour, target position,
  target height and camera viewpoint (Table II of the Evo-0 paper).
seed: 20250706
policies:
  baseline: pi0
  compare: [evo0]
blinding: true
failure_tags:
  - no_grasp
  - wrong_object
  - dropped
  - missed_target
  - collision
  - timeout
tasks:
  - id: can_frontal
    title: Can pick-and-place (frontal view)
    instruction: put the can on the shelf
    trials: 10
    score: {kind: binary}
    setup: Place the can on sticker {initial}; base camera frontal; shelf at its base position.
conditions:
  - id: base
    title: Base
    setup: No disturbance.
  - id: distractor
    title: Unseen distractor object
    score: {kind: stages, stages: [picked_correct, placed]}
    setup: Put the distractor bottle on the side of the shelf opposite the can.
  - id: background
    title: Background color variation
    levels:
      - {id: blue_cloth, title: Add blue tablecloth, setup: Cover the table with the blue tablecloth.}
  - id: position
    title: Target position variation
    levels:
      - {id: back_10mm, title: 10 mm backward, magnitude: 10, unit: mm, setup: Shift the target mat 10 mm backward along the shelf.}
      - {id: back_20mm, title: 20 mm backward, magnitude: 20, unit: mm, setup: Shift the target mat 20 mm backward along the shelf.}
      - {id: back_30mm, title: 30 mm backward, magnitude: 30, unit: mm, setup: Shift the target mat 30 mm backward along the shelf.}
  - id: height
    title: Target height variation
    levels:
      - {id: up_5mm, title: 5 mm higher, magnitude: 5, unit: mm, setup: Use the 5 mm thicker target mat.}
      - {id: up_10mm, title: 10 mm higher, magnitude: 10, unit: mm, setup: Use the 10 mm thicker target mat.}
      - {id: up_15mm, title: 15 mm higher, magnitude: 15, unit: mm, setup: Use the 15 mm thicker target mat.}
  - id: camera
    title: Camera viewpoint variation
    levels:
      - {id: tilt_up_10deg, title: 10 degrees up, magnitude: 10, unit: deg, setup: Tilt the base camera 10 degrees upward (wrist camera unchanged).}
      - {id: tilt_down_10deg, title: 10 degrees down, magnitude: -10, unit: deg, setup: Tilt the base camera 10 degrees downward (wrist camera unchanged).}
