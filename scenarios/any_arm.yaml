# yaml-language-server: $schema=../schema/scenario.schema.json
# A scenario for any fixed-base arm: copy it and change `robot` only (an example-robot-data
# name: ur10, z1, xarm7, so101, panda with locked_joints: [panda_finger_joint1,
# panda_finger_joint2], ... or `urdf: PATH`). Nothing here names a joint: bounds come from the
# URDF limits, the reference swings about their centres, and K2 scales with each joint's
# effective inertia, so that the zero-order-hold loop stays stable on light wrists as well as
# heavy shoulders. On arms with very light distal joints (z1's gripper, so101) that K2 is
# below 1/2 there, and `check` warns that eq. 37's sufficient condition does not hold: at
# 1 ms a K2 above 1/2 on such a joint would make the sampled loop diverge instead.
name: any_arm
description: Any arm, bounds from its URDF limits, inertia-scaled gains, observer on.
robot: {example: ur5}
duration: 10.0
dt: 0.001
constraint:
  from_urdf: true              # |q - c| < k_c, c = (lower + upper)/2, k_c = (upper - lower)/2 - margin
  margin: 0.1                  # [rad]
  X1: 0.15                     # [rad]; k_q = k_c - X1
reference:                     # x_d = c + 0.15 sin(0.8 t + phase); the offset defaults to c
  amplitude: 0.15
  frequency: 0.8
  phase: 0.5
initial:
  dq: 0.0                      # q defaults to x_d(0)
controller:
  k1: 3.0
  K2: {scale_by_inertia: 150.0}  # K2_j = 150 / (M0(q0)^-1)_jj: dt M0^-1 K2 has 0.15 on its diagonal
observer: {kf: 20.0}
disturbance:
  M0: {amplitude: 0.2, frequency: 1.0}
