# yaml-language-server: $schema=../schema/scenario.schema.json
# The paper's case 3 (section 4.3) with |tau| <= 15 N m: the unsaturated law asks 35.2 / 23.1
# N m at t = 0 (its figures' large initial torques). The plant gets clip(tau_cmd, -15, 15);
# the observer is fed that applied torque. `blf-pin compare --saturation none,clip,auxiliary`
# runs it without the limit, clipped, and clipped with the anti-windup compensation.
name: paper_case3_saturated
description: Seed paper case 3 with the torque clipped to 15 N m per joint.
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
actuators:
  effort: 15.0                 # [N m] per joint (or urdf, a list, a map joint -> N m)
  saturation: clip             # none: the law's torque is applied as asked
  compensation: none           # auxiliary: the anti-windup system of docs/saturation.md
compare: {barriers: [improved_log], saturation: [none, clip, auxiliary]}
