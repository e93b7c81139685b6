# yaml-language-server: $schema=../schema/scenario.schema.json
# Franka Panda (example-robot-data), 7 joints, fingers locked: each joint tracks a sinusoid
# about the "ready" posture inside a time-varying envelope, against a disturbance, with the
# eq. 30 observer on. K2 scales with the joint's inertia: the wrist (lambda_min(M0) ~ 0.0065
# kg m^2) would diverge under the zero-order hold with K2 = 20 at 1 ms (dt K2 / lambda > 2).
name: panda_tracking
description: Panda, 7 joints, time-varying envelopes about the ready posture, disturbance and observer.
robot:
  example: panda
  locked_joints: [panda_finger_joint1, panda_finger_joint2]
duration: 10.0
dt: 0.001
constraint:
  # |q - center| < k_c(t) = 0.45 + 0.08 sin(0.5 t); k_q = k_c - X1 = 0.15 + 0.08 sin(0.5 t)
  center: {panda_joint1: 0.0, panda_joint2: -0.785, panda_joint3: 0.0, panda_joint4: -2.356,
           panda_joint5: 0.0, panda_joint6: 1.571, panda_joint7: 0.785}
  k_c: {offset: 0.45, amplitude: 0.08, frequency: 0.5}
  X1: 0.3
reference:                      # x_d = center + 0.3 sin(w t + phase), offset defaults to the centre
  amplitude: 0.3
  frequency: [0.6, 0.5, 0.7, 0.5, 0.9, 0.8, 1.0]
  phase: [0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0]
initial:                        # x_d(0) + (0.08, 0.02, 0.05, -0.05, 0.1, -0.08, 0.1); k_q(0) = 0.15
  q: [0.08, -0.621, 0.302, -2.107, 0.373, 1.671, 0.927]
controller:
  k1: 3.0
  K2: {panda_joint1: 100.0, panda_joint2: 300.0, panda_joint3: 200.0, panda_joint4: 200.0,
       panda_joint5: 8.0, panda_joint6: 10.0, panda_joint7: 2.5}
observer: {kf: 20.0}
disturbance:
  M0: {amplitude: 0.3, frequency: 1.0}                # [rad/s^2] through M0(q)
  torque: {offset: [1.0, -2.0, 0.5, 1.0, 0.2, -0.2, 0.1], amplitude: 0.5, frequency: 2.0}  # [N m]
