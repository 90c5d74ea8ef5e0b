# MuJoCo twin of protocols/robustness.yaml: the frontal-view can task and its disturbances,
# applied as data at reset. Amounts come from each level's magnitude (mm or deg), so the
# levels need no sim blocks of their own. Policies are bound to scripted TEST DOUBLES.
include: ../robustness.yaml
name: evo0-robustness-sim
version: "1"
description: >-
  Sim twin of the Evo-0 robustness study (Table II): distractor, tablecloth colour, target
  position and height, base camera tilt; scripted test doubles bound to pi0 and evo0.
sim:
  embodiment: gripper
  policies:
    pi0: "scripted:noisy?lateral_mm=1&depth_mm=10&seed=1"
    evo0: "scripted:noisy?lateral_mm=1&depth_mm=1.5&seed=1"
tasks:
  - id: can_frontal
    sim: {scene: can_frontal}
conditions:
  - id: base
    sim: {disturbance: none}
  - id: distractor
    sim: {disturbance: distractor, offset_mm: [75, 95]}
  - id: background
    sim: {disturbance: cloth, rgba: [0.12, 0.25, 0.65, 1.0]}
  - id: position
    sim: {disturbance: target_shift}
  - id: height
    sim: {disturbance: target_raise}
  - id: camera
    sim: {disturbance: camera_tilt}
