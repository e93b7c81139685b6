# Gains of paper case 2: k1 (the position loop, eq. 21) against K2 (the velocity loop,
# eq. 25), everything else as in the paper. 12 runs of 20 s.
#   blf-pin sweep sweeps/case2_gains.yaml
version: 1
name: case2_gains
description: Paper case 2 under a grid of k1 and K2 (observer, disturbance and bound as in the paper).
scenario: ../scenarios/paper_case2.yaml      # the base; every run is it with overrides
vary:                                        # dotted scenario keys
  controller.k1: {grid: [1.0, 1.8, 3.0, 5.0]}
  controller.K2: {grid: [10, 20, 30]}        # grid axes: the cartesian product
metric: rms_e1_after_transient               # the heatmap's colour
transient: 5.0                               # [s], start of the rms window
