# yaml-language-server: $schema=../schema/scenario.schema.json
# Franka Panda with its own URDF joint limits (asymmetric form, `limits: urdf`): lower + margin
# < q < upper - margin. Joints 1, 2, 6 and 7 track references that come within 0.08-0.1 rad
# of a URDF limit (e.g. joint 6 in [0.1, 0.8] against [-0.0175, 3.7525]); q(0) starts up to
# 0.08 rad towards the nearer limit. The paper's symmetric form would need |x_d - c| <= X1
# and throw most of that range away.
name: panda_limits
description: Panda tracking references near its URDF joint limits, limits from the URDF (asymmetric).
robot:
  example: panda
  locked_joints: [panda_finger_joint1, panda_finger_joint2]
duration: 10.0
dt: 0.001
constraint:
  limits: urdf                 # lower/upper = the URDF limits +/- margin
  margin: 0.02                 # [rad]
reference:
  offset: [2.5, 1.2, 0.0, -2.356, 0.0, 0.45, 2.5]
  amplitude: [0.3, 0.45, 0.3, 0.3, 0.3, 0.35, 0.3]
  frequency: [0.6, 0.5, 0.7, 0.5, 0.9, 0.8, 1.0]
  phase: [0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0]
initial:
  q: [2.58, 1.4957, 0.3324, -2.1368, 0.3528, 0.5795, 2.6223]
controller:
  k1: 3.0
  K2: {panda_joint1: 100.0, panda_joint2: 300.0, panda_joint3: 200.0, panda_joint4: 200.0,
       panda_joint5: 8.0, panda_joint6: 10.0, panda_joint7: 2.5}
observer: {kf: 20.0}
disturbance:
  M0: {amplitude: 0.3, frequency: 1.0}
  torque: {offset: [1.0, -2.0, 0.5, 1.0, 0.2, -0.2, 0.1], amplitude: 0.5, frequency: 2.0}
actuators:
  effort: urdf                 # the URDF's effort limits (87 / 12 N m)
  saturation: clip
