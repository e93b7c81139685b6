# Paper case 2 from random initial states and constant torque offsets, under the improved
# barrier and under the quadratic (unconstrained backstepping) law: the same 1,000 draws for
# both. Draws with |e1(0)| >= k_q(0) are infeasible rows, not failures.
#   blf-pin sweep sweeps/case2_monte_carlo.yaml
version: 1
name: case2_monte_carlo
description: Paper case 2, 1,000 random initial states and torque offsets, improved_log against quadratic.
scenario: ../scenarios/paper_case2.yaml
samples: 1000                                # random draws (with grid axes: per grid point)
seed: 7
vary:
  initial.q: {uniform: {low: [-0.1, -0.05], high: [0.1, 0.09]}}     # [rad], one draw per joint
  disturbance.torque.offset: {normal: {mean: 0.0, std: 0.5}}         # [N m], one draw for both joints
  controller.barrier: {grid: [improved_log, quadratic]}
metric: max_e1_over_kq
