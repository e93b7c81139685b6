# yaml-language-server: $schema=../schema/scenario.schema.json
# Case 1 of the seed paper (section 4.1): constant bound, no observer (eqs. 55-57).
# k_q = k_c - X1 = 0.24 - 0.14 = 0.1 rad for both joints.
name: paper_case1
description: Seed paper case 1, time-invariant constraint |q| < 0.24 rad, no observer.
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
  k_c: 0.24                    # [rad], constant
  X1: [0.14, 0.14]             # [rad], X1 >= |x_d| (Assumption 4)
controller: {k1: 1.8, K2: 20.0}
observer: null                 # case 1 does not compensate the disturbance
disturbance:                   # f = M0 (0.3 sin t, 0.3 cos t) + C0 (0.3 cos 0.5t, 0.3 sin 0.5t)  (eq. 54)
  M0: {amplitude: 0.3, frequency: 1.0, phase: [0.0, 1.5707963267948966]}
  C0: {amplitude: 0.3, frequency: 0.5, phase: [1.5707963267948966, 0.0]}
