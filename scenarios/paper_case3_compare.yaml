# yaml-language-server: $schema=../schema/scenario.schema.json
# The comparison of the seed paper's section 4.3: case 3 (k_q = 1e8, "unconstrained") under
# the improved barrier (the paper's, eqs. 21 and 33) and the traditional time-varying log
# barrier of its ref. [43], V = 1/2 log(k^2 / (k^2 - e^2)), with the same gains.
#
#     blf-pin compare scenarios/paper_case3_compare.yaml
#
# At k_q = 1e8 the traditional barrier degenerates: its V1 and phi = e/(k^2 - e^2) are ~0,
# so it is no longer a Lyapunov function of e1 (the paper's remark); it still tracks, because
# alpha = x_d' - k1 e1 is the same for both and phi is negligible against K2 e2.
name: paper_case3_compare
description: Seed paper case 3 (k_q = 1e8, k1 = 8, K2 = 30, kf = 20) under improved_log and log.
robot: {urdf: ../urdf/two_link.urdf}
duration: 20.0                 # [s] (the paper does not state it)
dt: 0.001                      # [s]
initial: {q: [-0.08, 0.05], dq: [0.0, 0.0]}
reference:                     # x_d = (0.14 sin t, 0.14 cos t)  (eq. 53)
  offset: 0.0
  amplitude: [0.14, 0.14]
  frequency: 1.0               # [rad/s]
  phase: [0.0, 1.5707963267948966]
constraint:
  k_c: 1.0e8                   # [rad]; k_q = k_c - X1 = 1e8 (to rounding)
  X1: [0.14, 0.14]
controller: {barrier: improved_log, k1: 8.0, K2: 30.0}
observer: {kf: 20.0}
disturbance:                   # eq. 54
  M0: {amplitude: 0.3, frequency: 1.0, phase: [0.0, 1.5707963267948966]}
  C0: {amplitude: 0.3, frequency: 0.5, phase: [1.5707963267948966, 0.0]}
compare: {barriers: [improved_log, log]}
