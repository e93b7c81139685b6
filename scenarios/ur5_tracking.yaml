# yaml-language-server: $schema=../schema/scenario.schema.json
# Universal Robots UR5 (example-robot-data), 6 joints: tracking inside bounds derived from the
# URDF limits, |q - c| < (upper - lower)/2 - margin, about a hand-set centre, with the observer.
name: ur5_tracking
description: UR5, 6 joints, envelope from a hand-set centre, disturbance and observer.
robot: {example: ur5}
duration: 10.0
dt: 0.001
constraint:
  center: [0.0, -1.57, 1.57, -1.57, -1.57, 0.0]
  k_c: 0.5
  X1: 0.35
reference:
  amplitude: [0.35, 0.3, 0.3, 0.35, 0.35, 0.35]
  frequency: [0.5, 0.6, 0.7, 0.8, 0.9, 1.0]
initial:
  q: [0.05, -1.6, 1.6, -1.5, -1.6, 0.05]
controller:
  k1: 3.0
  K2: [200.0, 500.0, 170.0, 45.0, 45.0, 3.0]
observer: {kf: 20.0}
disturbance:
  M0: {amplitude: 0.5, frequency: 1.5}
  C0: {amplitude: 0.2, frequency: 0.5}
