# yaml-language-server: $schema=../schema/scenario.schema.json
# The Panda scenario (scenarios/panda_tracking.yaml) with MuJoCo as the plant engine: the
# controller keeps Pinocchio's model of the arm as its nominal M0, C0, G0, while MuJoCo
# integrates the arm read from the same URDF with its own compiler, applying what the
# Pinocchio plant does not: the URDF's joint damping (0.003 N m s/rad per joint) and joint
# limits, plus the friction below (damping and frictionloss). MuJoCo has no formula
# disturbance: the observer estimates the engine's friction and damping. Needs the extra
# blf-pin[mujoco]; runs with --view and --record as any scenario.
name: panda_mujoco
description: Panda on the MuJoCo engine, friction, observer on, no formula disturbance.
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
plant:
  engine: mujoco               # default pinocchio
  friction: {viscous: 0.1, coulomb: 0.2}   # [N m s/rad], [N m]: MuJoCo's damping and frictionloss
