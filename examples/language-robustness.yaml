# Language robustness (not in the Evo-0 paper, whose Robustness section varies the scene only):
# the simplified frontal-view can task of protocols/robustness.yaml under a base condition and
# three instruction levels. The policy is told each cell's words as openpi's `prompt` (the
# router sets it; the robot's own prompt is replaced), the operator sees them, and the report
# measures each level's drop from the base cell like any disturbance (docs/checks.md).
schema_version: 1
name: evo0-language
version: "1"
description: >-
  Simplified real-world Task 4 (frontal base camera) with the instruction paraphrased,
  padded with distractor words, and given in Chinese; the base keeps the task's own words.
seed: 20250707
policies:
  baseline: pi0
  compare: [evo0]
blinding: true
failure_tags: [no_grasp, wrong_object, dropped, missed_target, collision, timeout]
tasks:
  - id: can_frontal
    title: Can pick-and-place (frontal view)
    instruction: put the can on the shelf
    trials: 10
    setup: Place the can on sticker {initial}; base camera frontal; shelf at its base position.
    # `evo0-eval check examples/language-robustness.yaml --rig ws://HOST:PORT` compares the
    # camera with this photo before trial 1; take it once with `--save-frame` (docs/checks.md).
    reference_photo: rig/can_frontal.png
conditions:
  - id: base
    title: Base
    setup: No disturbance.
  - id: language
    title: Instruction variation
    setup: The scene is the base's; only the words the policy is given change.
    levels:
      - {id: paraphrase, title: Paraphrase, instruction: place the tin on the shelf}
      - id: distractor_words
        title: Distractor words
        instruction: "{instruction}, and ignore the red bottle next to it"
      - {id: chinese, title: Chinese, instruction: 把罐子放到架子上}
