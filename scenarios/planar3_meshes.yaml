# yaml-language-server: $schema=../schema/scenario.schema.json
# A user's own URDF with meshes: a 3-link planar arm whose visuals are STL files found through
# package:// URIs (package_dirs is relative to this file). Bounds come from the URDF limits:
# |q - c| < (upper - lower)/2 - margin about c = (lower + upper)/2, here c = 0, k_c = 2.0 rad.
name: planar3_meshes
description: 3-link planar arm from a URDF file with package:// meshes, bounds from the URDF limits.
robot:
  urdf: ../urdf/planar3.urdf
  package_dirs: [../urdf/packages]
duration: 8.0
dt: 0.001
constraint:
  from_urdf: true
  margin: 0.5              # [rad]
  X1: [1.2, 1.0, 0.8]      # k_q = k_c - X1 = (0.8, 1.0, 1.2) rad; the reference stays within X1
reference:
  amplitude: [0.6, 0.5, 0.4]
  frequency: [1.0, 1.3, 1.7]
  phase: [0.0, 0.5, 1.0]
initial: {q: [0.3, 0.5, 0.6]}
controller: {k1: 2.5, K2: [20.0, 4.0, 0.8]}   # dt M0^-1 K2 stays below 1.2 over the workspace (limit 2)
observer: {kf: 20.0}
disturbance:
  torque: {offset: [1.0, -0.5, 0.1], amplitude: 0.3, frequency: 3.0}
