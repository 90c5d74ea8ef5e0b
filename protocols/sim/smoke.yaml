# A few trials of every sim task and every disturbance: the suite's end-to-end run and a
# quick check of a fresh install. Policies are scripted TEST DOUBLES (see realworld.yaml).
include: [realworld.yaml, robustness.yaml]
name: evo0-sim-smoke
version: "1"
description: Two trials per cell of every sim task and every disturbance level.
seed: 7
failure_tags: [no_grasp, dropped, collision, misaligned, wrong_object, knocked_over, timeout]
tasks:
  - {id: centering, trials: 2}
  - {id: peg_in_hole, trials: 2}
  - {id: middle_bottle, trials: 2}
  - {id: can_shelf, trials: 2}
  - {id: transparent, trials: 2}
  - {id: can_frontal, trials: 2}
conditions:
  - {id: distractor, tasks: [can_frontal]}
  - {id: background, tasks: [can_frontal]}
  - {id: position, tasks: [can_frontal]}
  - {id: height, tasks: [can_frontal]}
  - {id: camera, tasks: [can_frontal]}
