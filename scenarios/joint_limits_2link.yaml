# yaml-language-server: $schema=../schema/scenario.schema.json
# Asymmetric joint limits on the paper's arm (DESIGN.md section 6): lower < q < upper instead
# of |q| < k_c with X1 (Assumption 4). The barrier takes k_b = upper - x_d where e1 > 0 and
# k_a = x_d - lower where e1 <= 0; x_d comes within 0.1 rad of both limits of joint 1 and
# q(0) starts at 0.8 / 0.875 of the way to the upper limits.
name: joint_limits_2link
description: Paper's arm with asymmetric limits [-0.2, 1.0] and [-0.6, 0.3] rad, observer on, constant load.
robot: {urdf: ../urdf/two_link.urdf}
duration: 20.0
dt: 0.001
initial: {q: [0.9, 0.25], dq: [0.0, 0.0]}
reference:
  offset: [0.5, -0.1]
  amplitude: [0.4, 0.3]
  frequency: [1.0, 2.0]
constraint:
  lower: [-0.2, -0.6]          # q > lower(t) [rad]: any signal (-.inf: no lower limit)
  upper: [1.0, 0.3]            # q < upper(t) [rad]
controller: {k1: 1.8, K2: 20.0}
observer: {kf: 20.0}
disturbance:
  M0: {amplitude: 0.3, frequency: 1.0, phase: [0.0, 1.5707963267948966]}
  C0: {amplitude: 0.3, frequency: 0.5, phase: [1.5707963267948966, 0.0]}
  torque: [1.5, -0.8]          # a constant load [N m]
