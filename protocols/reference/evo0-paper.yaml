# Published results of the Evo-0 paper, as counts per cell with their trial numbers.
# Loaded (and checked) by evo0_eval/report/reference.py; shown by
# `evo0-eval reference show evo0-paper`; compared with a campaign by `report --reference`.
#
# Counts are recovered from the printed percentages and the trial numbers in the table
# headers (e.g. 66.67% of 15 = 10/15); the loader checks that every k/n reproduces the
# printed percent to within 0.05 percentage points. Table I prints 13.30% and 26.70% for
# 2/15 and 4/15 (13.33%, 26.67%): the paper rounded them to one decimal.
#
# Ring task (`centering`, Table I, Task 1): the paper publishes only the mean score as a
# percent of the maximum 5. 59.33% x 5 x 15 = 44.5 (and 68.67% x 5 x 15 = 51.5) is not an
# integer sum of 15 integer scores, so the published ring numbers cannot be exact integer
# scores (more likely a per-trial average of repeated scorings, or rounding). We store the
# published percent and the mean it implies, and no per-trial scores: no count test applies.
schema_version: 1
name: evo0-paper
title: "Evo-0: Vision-Language-Action Model with Implicit Spatial Understanding"
source:
  citation: >-
    Tao Lin, Gen Li, Yilei Zhong, Yanwen Zou, Yuxin Du, Jiting Liu, Encheng Gu, Bo Zhao.
    Evo-0: Vision-Language-Action Model with Implicit Spatial Understanding.
  url: https://mint-sjtu.github.io/Evo-0.io/
  locator: shared/seed/evo0-paper.tex
policies:
  pi0: "π0"
  evo0: "Evo-0 (Ours)"
  openvla_oft: "OpenVLA-OFT"

tables:
  - id: realworld
    title: Success rates for five real-world tasks
    protocol: evo0-realworld
    baseline: pi0
    source:
      locator: "Table I (tab:real_com), Sec. IV-C Real-World Experiments"
    entries:
      - task: centering
        metric: score
        score_max: 5
        results:
          pi0: {mean: 2.9665, percent: 59.33, n: 15}
          # the caption rounds this mean to "3.43 out of a maximum of 5"
          evo0: {mean: 3.4335, percent: 68.67, n: 15}
      - task: peg_in_hole
        results:
          pi0: {k: 3, n: 15, percent: 20.00}
          evo0: {k: 10, n: 15, percent: 66.67}
      - task: middle_bottle
        results:
          pi0: {k: 2, n: 15, percent: 13.30}
          evo0: {k: 4, n: 15, percent: 26.70}
      - task: can_shelf
        results:
          pi0: {k: 2, n: 10, percent: 20.00}
          evo0: {k: 6, n: 10, percent: 60.00}
      - task: transparent
        results:
          pi0: {k: 6, n: 20, percent: 30.00}
          evo0: {k: 13, n: 20, percent: 65.00}
    published_average:
      note: >-
        "Average (75)" column: the unweighted mean of the five task percents, mixing the
        ring-score percent with success rates. Descriptive only; never tested.
      percent: {pi0: 28.53, evo0: 57.41}

  - id: robustness
    title: Success rates for robustness experiments
    protocol: evo0-robustness
    baseline: pi0
    # Table II prints percents only: its trial counts are NOT published. Every cell is
    # read as k of an assumed n = 10 (all percents are multiples of 10); reports print
    # "assumed n" next to these values, and their tests rest on that assumption.
    assumed_n: true
    source:
      locator: "Table II (tab:disturbance_results), Sec. IV-D Robustness Experiments"
    entries:
      - {task: can_frontal, condition: base, level: base,
         results: {pi0: {k: 7, n: 10, percent: 70}, evo0: {k: 7, n: 10, percent: 70}}}
      # the distractor cell is staged: "Pick correct rate" then "Overall correct rate"
      - {task: can_frontal, condition: distractor, level: distractor, metric: picked_correct,
         results: {pi0: {k: 6, n: 10, percent: 60}, evo0: {k: 10, n: 10, percent: 100}}}
      - {task: can_frontal, condition: distractor, level: distractor, metric: placed,
         results: {pi0: {k: 2, n: 10, percent: 20}, evo0: {k: 7, n: 10, percent: 70}}}
      - {task: can_frontal, condition: background, level: blue_cloth,
         results: {pi0: {k: 6, n: 10, percent: 60}, evo0: {k: 7, n: 10, percent: 70}}}
      - {task: can_frontal, condition: position, level: back_10mm,
         results: {pi0: {k: 6, n: 10, percent: 60}, evo0: {k: 6, n: 10, percent: 60}}}
      - {task: can_frontal, condition: position, level: back_20mm,
         results: {pi0: {k: 2, n: 10, percent: 20}, evo0: {k: 3, n: 10, percent: 30}}}
      - {task: can_frontal, condition: position, level: back_30mm,
         results: {pi0: {k: 1, n: 10, percent: 10}, evo0: {k: 2, n: 10, percent: 20}}}
      - {task: can_frontal, condition: height, level: up_5mm,
         results: {pi0: {k: 7, n: 10, percent: 70}, evo0: {k: 7, n: 10, percent: 70}}}
      - {task: can_frontal, condition: height, level: up_10mm,
         results: {pi0: {k: 1, n: 10, percent: 10}, evo0: {k: 3, n: 10, percent: 30}}}
      - {task: can_frontal, condition: height, level: up_15mm,
         results: {pi0: {k: 0, n: 10, percent: 0}, evo0: {k: 1, n: 10, percent: 10}}}
      - {task: can_frontal, condition: camera, level: tilt_up_10deg,
         results: {pi0: {k: 4, n: 10, percent: 40}, evo0: {k: 6, n: 10, percent: 60}}}
      - {task: can_frontal, condition: camera, level: tilt_down_10deg,
         results: {pi0: {k: 3, n: 10, percent: 30}, evo0: {k: 4, n: 10, percent: 40}}}

  - id: rlbench
    title: RLBench simulation, five tasks, multi-task training
    protocol: null
    baseline: pi0
    source:
      locator: >-
        Sec. IV-A Simulation Experiments, text accompanying Fig. fig:Simulation_experiments
        ("we perform 20 rollouts for each task"; per-task percents for OpenVLA-OFT, π0, Evo-0)
    entries:
      - task: play_jenga
        results:
          pi0: {k: 11, n: 20, percent: 55}
          evo0: {k: 13, n: 20, percent: 65}
          openvla_oft: {k: 11, n: 20, percent: 55}
      - task: put_knife_on_chopping_board
        results:
          pi0: {k: 4, n: 20, percent: 20}
          evo0: {k: 7, n: 20, percent: 35}
          openvla_oft: {k: 3, n: 20, percent: 15}
      - task: take_umbrella_out_of_umbrella_stand
        results:
          pi0: {k: 12, n: 20, percent: 60}
          evo0: {k: 17, n: 20, percent: 85}
          openvla_oft: {k: 11, n: 20, percent: 55}
      - task: place_hanger_on_rack
        results:
          pi0: {k: 5, n: 20, percent: 25}
          evo0: {k: 9, n: 20, percent: 45}
          openvla_oft: {k: 0, n: 20, percent: 0}
      - task: move_hanger
        results:
          pi0: {k: 9, n: 20, percent: 45}
          evo0: {k: 10, n: 20, percent: 50}
          openvla_oft: {k: 0, n: 20, percent: 0}
    published_average:
      note: Average over the five tasks as stated in the text (equal trial numbers).
      percent: {pi0: 41, evo0: 56, openvla_oft: 25}
