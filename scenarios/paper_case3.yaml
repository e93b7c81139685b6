# yaml-language-server: $schema=../schema/scenario.schema.json
# Case 3 of the seed paper (section 4.3): the bound set to 1e8 (effectively unconstrained);
# the improved barrier then behaves like V = e^2/2 and the same law still works.
name: paper_case3
description: Seed paper case 3, k_c = 1e8 (unconstrained), k1 = 8, K2 = 30, observer on.
robot: {urdf: ../urdf/two_link.urdf}
duration: 20.0
dt: 0.001
initial: {q: [-0.08, 0.05], dq: [0.0, 0.0]}
reference:
  offset: 0.0
  amplitude: [0.14, 0.14]
  frequency: 1.0
  phase: [0.0, 1.5707963267948966]
constraint:
  k_c: 1.0e8
  X1: [0.14, 0.14]
controller: {k1: 8.0, K2: 30.0}
observer: {kf: 20.0}
disturbance:
  M0: {amplitude: 0.3, frequency: 1.0, phase: [0.0, 1.5707963267948966]}
  C0: {amplitude: 0.3, frequency: 0.5, phase: [1.5707963267948966, 0.0]}
compare: {barriers: [improved_log, log]}
