# MuJoCo twin of protocols/realworld.yaml: the same tasks, trials and scores (so the real
# and sim tables line up cell for cell), plus sim: blocks naming each task's scene.
# The two policies are bound to scripted TEST DOUBLES, not to the real models: a
# "2D-only-like" double with a large along-the-ray depth error stands in for pi0, a
# "geometry-aware-like" one with a small depth error for Evo-0. Reports label them.
# Bind real models with --policy pi0=ws://HOST:PORT (the command line wins).
include: ../realworld.yaml
name: evo0-realworld-sim
version: "1"
description: >-
  Sim twin of the Evo-0 real-world tasks (Table I) on a floating parallel-jaw gripper,
  with scripted test doubles bound to pi0 and evo0 unless --policy says otherwise.
sim:
  embodiment: gripper
  policies:
    pi0: "scripted:noisy?lateral_mm=1&depth_mm=10&seed=1"
    evo0: "scripted:noisy?lateral_mm=1&depth_mm=1.5&seed=1"
tasks:
  - id: centering
    sim: {scene: centering, rings_mm: [12, 24, 36, 48, 60]}
  - id: peg_in_hole
    sim: {scene: peg_in_hole, clearance_mm: 2, depth_mm: 20}
  - id: middle_bottle
    sim: {scene: middle_bottle, spacing_mm: 95}
  - id: can_shelf
    sim: {scene: can_shelf, shelf_height_mm: [60, 160]}
  - id: transparent
    sim: {scene: transparent, alpha: 0.25, shelf_height_mm: [60, 160]}
