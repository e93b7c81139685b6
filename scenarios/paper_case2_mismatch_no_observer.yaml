# yaml-language-server: $schema=../schema/scenario.schema.json
# Paper case 2 on an arm that is not the controller's model: the controller keeps the
# nominal 2-link arm (robot:) while the simulated arm has link 2 30 % heavier (mass and
# inertia), a 0.5 kg payload at the tip of link 2 and joint friction. No formula disturbance:
# the f the observer faces is only the model mismatch, logged as the lumped
# f = M0(q) q'' + C0 q' + G0 - tau (nominal model, the plant's true q'').
# The same as scenarios/paper_case2_mismatch.yaml without the observer.
name: paper_case2_mismatch_no_observer
description: Seed paper case 2 on a heavier arm with a payload and friction, observer off.
robot: {urdf: ../urdf/two_link.urdf}   # the controller's nominal model M0, C0, G0
duration: 20.0                 # [s]
dt: 0.001                      # [s]
initial: {q: [-0.08, 0.05], dq: [0.0, 0.0]}
reference:                     # x_d = offset + amplitude sin(frequency t + phase)
  offset: 0.0
  amplitude: [0.14, 0.14]
  frequency: 1.0               # [rad/s]
  phase: [0.0, 1.5707963267948966]
constraint:
  k_c: {offset: 0.24, amplitude: 0.05, frequency: 1.0, phase: [1.5707963267948966, 0.0]}
  X1: [0.14, 0.14]             # k_q = k_c - X1
controller: {k1: 1.8, K2: 20.0}
observer: null                 # no observer: what it buys, compared with paper_case2_mismatch.yaml
plant:                         # the simulated arm (default: the robot itself)
  scale: {mass: {link2: 1.3}}  # link 2: mass and inertia x 1.3
  payload: {link: link2, mass: 0.5, com: [0.31, 0.0, 0.0]}   # [kg], [m] in link 2's frame
  friction: {viscous: [0.2, 0.1], coulomb: [0.3, 0.1]}       # [N m s/rad], [N m]; tanh Coulomb
