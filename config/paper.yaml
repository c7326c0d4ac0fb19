# The simulation example of Section V of Verginis, Nikou and Dimarogonas, "Position and
# Orientation Based Formation Control of Multiple Rigid Bodies with Collision Avoidance and
# Connectivity Maintenance", with ONE correction (see `edges`, pair 2-4).
#
# This file is also the reference of the scenario format, by example: every key that exists is
# written out below with its unit. Read it with `formation check config/paper.yaml`.
#
# Conventions
#   * Units: metres, seconds, kilograms, radians (unless an angle string says "deg").
#   * The workspace W is the open ball of radius r_w centred at the origin (inertial frame {0});
#     z points up, gravity acts along -z.
#   * Orientation q = [phi, theta, psi] are Euler angles (roll, pitch, yaw) with
#     R = Rx(phi) * Ry(theta) * Rz(psi). theta = +-pi/2 is the representation singularity.
#   * An angle is either a number (radians) or a string: "pi/4", "-5pi/24", "3*pi/8",
#     "0.5 pi", "30 deg". Write the paper's multiples of pi as strings so they stay exact.
#   * Unknown keys are errors (a typo must not silently fall back to a default).

# Short name; used in summary.json and in reports. Required.
name: paper

# Free text shown by `formation check`. Optional.
description: >
  Section V of the paper: 4 spherical rigid bodies (r = 0.25 m, d = 5 m), two spherical
  obstacles, workspace radius 10 m, 30 s. Orientation offset q24 corrected to +pi/8 so that
  the desired formation is feasible (Definition 1).

# Spherical workspace W = B(0, r_w). Required.
workspace:
  radius: 10.0            # r_w [m]

# Static spherical obstacles B(p_o, r_o). Optional (default: none).
# Assumption 2 must hold: obstacles at least 2 max r_i + r_o + r_o' apart, and at least
# 2 max r_i away from the workspace boundary. Here: 3.46 m >= 2.0 m, and 2.69 m >= 0.5 m.
obstacles:
  - center: [-3.0, 3.0, 5.0]   # p_o1 [m]
    radius: 0.75               # r_o1 [m]
  - center: [-1.0, 1.0, 3.0]   # p_o2 [m]
    radius: 0.75               # r_o2 [m]

# Values every agent takes unless the agent sets its own (same key, same meaning).
# Optional block; radius and sensing_radius must be given here or on every agent, the others
# fall back to built-in defaults (mass 20 kg, inertia [2.0, 2.5, 3.0] kg m^2, k 60).
# The paper gives r_i and d_i only; mass, inertia and k are our choice. Theorem 1 knows only
# gravity of the dynamics; the default law's safety layer (controller.law: safe) also uses the
# agent's own mass (translation under a held force is exactly predictable from it) and its
# smallest principal moment (a bound on how fast it can pitch).
agent_defaults:
  radius: 0.25             # r_i, body radius [m] (paper)
  sensing_radius: 5.0      # d_i, sensing range [m] (paper); Assumption 1: d_i > max (r_i + r_j)
  mass: 20.0               # m_i [kg] (our choice)
  inertia: [2.0, 2.5, 3.0] # principal moments diag(Ixx, Iyy, Izz) in the body frame [kg m^2] (our choice)
  k: 60.0                  # velocity gain k_i of Theorem 1 [N s/m and N m s/rad] (our choice)
  # Actuator bounds, optional (absent: unbounded, as in the paper). The controller never
  # commands more, and the world clips (and counts) anything above them.
  # max_force: 800.0       # largest ||f_i|| [N]; must exceed m_i g (here 196.2 N), or the body cannot hover
  # max_torque: 200.0      # largest ||tau_i|| [N m]

# The agents. Required, at least 2. `id` is the paper's index i (unique, any u32).
# position = p_i(0) [m]; orientation = q_i(0) = [phi, theta, psi] [rad], default [0, 0, 0];
# |theta_i(0)| < pi/2 is required. The initial velocity is zero (Problem 1).
# Any key of agent_defaults (radius, sensing_radius, mass, inertia, k) may be set per agent.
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

# The formation graph: one entry per undirected pair {i, j}, with the desired displacement
#   p_des = p_i - p_j [m]   and   q_des = q_i - q_j = [phi, theta, psi] [rad] (default [0, 0, 0]).
# The reverse direction is implied (x_ji,des = -x_ij,des); listing a pair twice is an error.
# These edges ARE the initial neighbour sets N_i(0) of the paper's goal function gamma_i: they
# are not derived from the sensing radius. (In the paper's example agent 4 starts 3.3 m from
# agent 1, inside d = 5 m, yet N_1(0) = {2}.) Every edge must start inside sensing range,
# ||p_i(0) - p_j(0)|| < min(d_i, d_j), and its desired distance ||p_des|| must lie in
# (r_i + r_j, min(d_i, d_j)).
#
# Correction: the paper prints q24,des = [-pi/8, 0, 0]. Around the cycle 2-3-4 the roll offsets
# then sum to q23 + q34 + q42 = -pi/12 + 5pi/24 + pi/8 = pi/4 != 0, so no configuration makes
# every gamma_i zero (the formation is infeasible in the sense of Definition 1). With
# q24,des = +pi/8 the sum is -pi/12 + 5pi/24 - pi/8 = 0 and the formation is consistent.
# The positions are consistent as printed: p23 + p34 + p42 = [-2,-3,0] + [1,1,0] + [1,2,0] = 0.
# config/paper_as_printed.yaml keeps the printed value (and fails `formation check`).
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
    q_des: ["pi/8", 0, 0]          # printed as -pi/8; see the correction above
  - i: 3
    j: 4
    p_des: [1.0, 1.0, 0.0]
    q_des: ["5pi/24", 0, 0]

# Controller parameters shared by every agent. Optional block.
controller:
  kappa: 1.0               # exponent of varphi_i = gamma_i / (gamma_i^kappa + beta_i)^(1/kappa), > 0
                           # (default 2, chosen by the campaign; 1 here: the paper's figures and the
                           # independent reference values were made at 1)
  law: safe                # safe (default): Theorem 1 made for a held step, then the sampled-data
                           # safety layer; paper: Theorem 1 exactly as printed (docs/safety.md)
  safety:                  # the safety layer (law: safe); the values below are the defaults
    decay: 0.5             # share of a safety margin one control period may use up, in (0, 1)
    braking: 19.62         # braking deceleration [m/s^2] planned with when an agent has no max_force
                           # (with one: max_force / m - g)
    angular_braking: 20.0  # angular braking [rad/s^2] (times the smallest moment) without max_torque
    delay: 0.0             # latency bound [s] from a state to the wrench computed from it taking
                           # effect, beyond the hold (0 in lockstep; realtime over a network: the round trip)

# Simulation settings. Optional block; the values below are the defaults.
simulation:
  t_final: 30.0            # end time [s] (paper: t in [0, 30] s); should be a multiple of control_period
  control_period: 0.01     # u_i is computed every 10 ms and held (zero-order hold) [s] (our choice)
  physics_step: 0.001      # RK4 step of the rigid-body integrator; must divide control_period [s] (our choice)
  tolerance: 1.0e-3        # formation spec: every ||x_i - x_j - x_ij,des|| below this at t_final [m and rad]
  gravity: 9.81            # g along -z [m/s^2], >= 0; g_i = [0, 0, m_i g, 0, 0, 0]
