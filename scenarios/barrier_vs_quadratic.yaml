# yaml-language-server: $schema=../schema/scenario.schema.json
# What a barrier is for: the paper's arm and time-varying bound (case 2), an unmodelled load
# torque of (2.5, 1.0) N m on top of the paper's disturbance, and no observer to remove it.
# With the same k1 and K2, the unconstrained backstepping law (quadratic, V = e^2/2) lets e1
# settle near d / (k1 K2) ~ 0.07 rad on joint 1 and crosses the bound k_q1 = 0.1 + 0.05 cos t
# as it narrows (first at t ~ 2.3 s); the barriers (improved_log, log, tan) keep |e1| < k_q.
#
#     blf-pin compare scenarios/barrier_vs_quadratic.yaml
name: barrier_vs_quadratic
description: Case-2 bound, observer off, unmodelled load torque; quadratic breaches, the barriers hold.
robot: {urdf: ../urdf/two_link.urdf}
duration: 10.0                 # [s]: the bound narrows most at t = pi and 3 pi
dt: 0.001                      # [s]
initial: {q: [-0.08, 0.05], dq: [0.0, 0.0]}
reference:
  offset: 0.0
  amplitude: [0.14, 0.14]
  frequency: 1.0               # [rad/s]
  phase: [0.0, 1.5707963267948966]
constraint:                    # k_q = k_c - X1 = (0.1 + 0.05 cos t, 0.1 + 0.05 sin t) [rad]
  k_c: {offset: 0.24, amplitude: 0.05, frequency: 1.0, phase: [1.5707963267948966, 0.0]}
  X1: [0.14, 0.14]
controller: {barrier: improved_log, k1: 1.8, K2: 20.0}
observer: null                 # off: the load torque is left to the feedback (and the barrier)
disturbance:
  M0: {amplitude: 0.3, frequency: 1.0, phase: [0.0, 1.5707963267948966]}
  C0: {amplitude: 0.3, frequency: 0.5, phase: [1.5707963267948966, 0.0]}
  torque: {offset: [2.5, 1.0]} # [N m], constant, unknown to the controller
compare: {barriers: [improved_log, log, tan, quadratic]}
