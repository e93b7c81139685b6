# yaml-language-server: $schema=../schema/scenario.schema.json
# Case 2 of the seed paper (section 4.2): time-varying bound and the disturbance observer.
# |q| < k_c(t) = (0.24 + 0.05 cos t, 0.24 + 0.05 sin t), k_q = k_c - X1.
name: paper_case2
description: Seed paper case 2, time-varying constraint, observer on.
robot: {urdf: ../urdf/two_link.urdf}
duration: 20.0                 # [s]
dt: 0.001                      # [s]
initial: {q: [-0.08, 0.05], dq: [0.0, 0.0]}
reference:                     # x_d = offset + amplitude sin(frequency t + phase)
  offset: 0.0
  amplitude: [0.14, 0.14]
  frequency: 1.0               # [rad/s]
  phase: [0.0, 1.5707963267948966]
constraint:
  k_c: {offset: 0.24, amplitude: 0.05, frequency: 1.0, phase: [1.5707963267948966, 0.0]}
  X1: [0.14, 0.14]             # k_q = k_c - X1
controller: {k1: 1.8, K2: 20.0}
observer: {kf: 20.0}           # omit (or null) for none
disturbance:                   # f = M0(q) a(t) + C0(q, dq) b(t)
  M0: {amplitude: 0.3, frequency: 1.0, phase: [0.0, 1.5707963267948966]}
  C0: {amplitude: 0.3, frequency: 0.5, phase: [1.5707963267948966, 0.0]}
