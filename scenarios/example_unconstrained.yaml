# yaml-language-server: $schema=../schema/scenario.schema.json
# A commented example of the scenario format (version 1), using .inf for "no constraint".
#
# Every per-joint value below may be a scalar (every joint), a list in model order, or a
# map joint name -> value, e.g. {joint1: 0.1, joint2: -0.2}.
version: 1
name: example_unconstrained
description: The paper's arm, joint 1 unconstrained (.inf), joint 2 inside a constant bound.
robot:
  urdf: ../urdf/two_link.urdf  # relative to this file; or `example: panda` (example-robot-data)
  # package_dirs: [../meshes]  # folders that resolve package:// mesh URIs
  # gravity: [0.0, 0.0, -9.81] # [m/s^2]
duration: 10.0                 # [s]
dt: 0.001                      # [s], fixed step of the controller (zero-order hold) and RK4 plant
initial:
  q: {joint1: 0.1, joint2: 0.0}  # [rad]; defaults to x_d(0)
  dq: 0.0                        # [rad/s]
reference:                     # x_d = offset + amplitude sin(frequency t + phase)
  offset: 0.0                  # [rad]; defaults to the constraint centre
  amplitude: [0.3, 0.1]        # [rad]
  frequency: [0.8, 1.5]        # [rad/s]
  phase: 0.0                   # [rad]
constraint:                    # |q - center| < k_c(t); the error bound is k_q = k_c - X1
  k_c: [.inf, 0.25]            # [rad]; .inf = unconstrained (k_q = inf, the barrier is e^2/2)
  # X1 defaults to max |x_d - center| over the run
  # center: 0.0                # [rad]
controller:
  barrier: improved_log        # improved_log (the paper's), log, tan, quadratic
  k1: 2.0                      # [1/s]
  K2: 15.0                     # eq. 37 needs K2 > 1/2; or {scale_by_inertia: w}: K2_j = w / (M0(q0)^-1)_jj
                               # (w [1/s]; keeps dt M0^-1 K2 well below the zero-order-hold limit 2)
observer:                      # omit or null for none
  type: nonlinear              # nonlinear: the paper's eq. 30 (default); momentum: generalised-momentum
                               # observer, exact when M0(q) varies (eq. 30 is biased by M0' q' then)
  kf: 15.0                     # [1/s], eq. 37 needs kf > 1/2
disturbance:                   # f = M0(q) a(t) + C0(q, dq) b(t) + torque(t); each part optional
  torque: {offset: [0.5, -0.2], amplitude: 0.3, frequency: 2.0}  # [N m]
