# The sim robustness study (robustness.yaml) with SMALL SIM-TRAINED MODELS bound to pi0 and
# evo0 — labelled stand-ins, not pi0 or Evo-0: `learned:vision-2d` (RGB only) plays pi0's
# role, `learned:vision-fused` (RGB + depth through the Evo-0 fuser) plays evo0's. Both were
# trained on oracle demos of the base condition only (see evo0_eval/data/checkpoints/*.json).
include: robustness.yaml
name: evo0-robustness-sim-learned
description: >-
  Sim twin of the Evo-0 robustness study (Table II) played by two small sim-trained
  perception policies (stand-ins labelled learned:vision-2d for pi0, learned:vision-fused
  for evo0), trained on the base condition only.
sim:
  image_size: [96, 96]
  policies:
    pi0: "learned:vision-2d"
    evo0: "learned:vision-fused"
