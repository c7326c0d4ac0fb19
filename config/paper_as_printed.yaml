# Section V of Verginis, Nikou and Dimarogonas EXACTLY as printed, including the orientation
# offset q24,des = [-pi/8, 0, 0]. It is kept to show that validation catches the printed
# inconsistency: around the cycle 2-3-4 the roll offsets sum to
#   q23 + q34 + q42 = -pi/12 + 5pi/24 + pi/8 = pi/4 != 0,
# so no configuration makes every gamma_i zero and the formation is not feasible
# (Definition 1). `formation check` must reject this file, naming the cycle 2-3-4 and the
# roll residual pi/4. Use config/paper.yaml (q24,des = +pi/8) to run the example.
#
# See config/paper.yaml for the documentation of every key. Parameters the paper does not give
# (mass, inertia, k, kappa, control period, physics step, tolerance, gravity) are the same
# choices as there.

name: paper_as_printed
description: >
  Section V of the paper as printed (q24,des = -pi/8): inconsistent around the cycle 2-3-4.

workspace:
  radius: 10.0             # r_w [m]

obstacles:
  - center: [-3.0, 3.0, 5.0]   # p_o1 [m]
    radius: 0.75               # r_o1 [m]
  - center: [-1.0, 1.0, 3.0]   # p_o2 [m]
    radius: 0.75               # r_o2 [m]

agent_defaults:
  radius: 0.25             # r_i [m] (paper)
  sensing_radius: 5.0      # d_i [m] (paper)
  mass: 20.0               # [kg] (our choice)
  inertia: [2.0, 2.5, 3.0] # diag(Ixx, Iyy, Izz) [kg m^2] (our choice)
  k: 60.0                  # velocity gain (our choice)

agents:
  - id: 1
    position: [-3.0, 0.0, 5.0]
    orientation: [0, 0, 0]
  - id: 2
    position: [-1.0, 4.0, 4.0]
    orientation: [0, 0, 0]
  - id: 3
    position: [-3.0, 4.0, 2.0]
    orientation: [0, 0, 0]
  - id: 4
    position: [-4.0, 3.0, 6.0]
    orientation: [0, 0, 0]

# x_ij,des = x_i - x_j; the formation graph is this edge list: 1-2, 2-3, 2-4, 3-4.
edges:
  - i: 1
    j: 2
    p_des: [-1.0, -1.0, -2.0]
    q_des: ["-pi/4", 0, "-pi/4"]
  - i: 2
    j: 3
    p_des: [-2.0, -3.0, 0.0]
    q_des: ["-pi/12", 0, 0]
  - i: 2
    j: 4
    p_des: [-1.0, -2.0, 0.0]
    q_des: ["-pi/8", 0, 0]         # as printed: inconsistent around 2-3-4
  - i: 3
    j: 4
    p_des: [1.0, 1.0, 0.0]
    q_des: ["5pi/24", 0, 0]

controller:
  kappa: 1.0

simulation:
  t_final: 30.0            # [s]
  control_period: 0.01     # [s]
  physics_step: 0.001      # [s]
  tolerance: 1.0e-3        # [m and rad]
  gravity: 9.81            # [m/s^2]
