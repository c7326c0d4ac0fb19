# A heterogeneous team: five bodies with different radii (0.2 to 0.5 m), sensing radii
# (4 to 7 m), masses (8 to 40 kg), inertias and gains, with roll, pitch and yaw offsets in the
# formation and two obstacles. The formation graph has the cycle 1-2-3-4 (consistent: the
# offsets sum to zero around it) and a pendant agent 5.
#
# Gains: the gradient forces of Theorem 1 do not scale with an agent's mass, so light agents
# accelerate hardest. With k about 2 m (k/m ~ 2 1/s) the first version of this file collided
# (agents 2-3 at t = 0.2 s) at 100 Hz and was safe at 500 Hz; with k/m ~ 4-5 1/s, as below, it is
# safe at 100 Hz (closest approach 0.35 m). See README "Choices the paper leaves open".
# Format: see config/paper.yaml.
name: heterogeneous
description: >
  Five different bodies (radii, sensing radii, masses, inertias, gains) reach a formation with
  roll, pitch and yaw offsets among two obstacles.
workspace:
  radius: 10.0
obstacles:
  - {center: [0.0, 0.0, 2.0], radius: 0.6}
  - {center: [3.0, -2.0, 0.0], radius: 0.9}
agent_defaults:
  radius: 0.3
  sensing_radius: 5.0
  mass: 10.0
  inertia: [1.0, 1.0, 1.0]
  k: 50.0
agents:
  - {id: 1, position: [-2.0, 0.0, 0.0], radius: 0.5, sensing_radius: 6.0, mass: 40.0, inertia: [6.0, 7.0, 8.0], k: 150.0}
  - {id: 2, position: [0.0, 2.0, 0.5], radius: 0.2, sensing_radius: 4.0, mass: 8.0, inertia: [1.0, 1.0, 1.2], k: 40.0, orientation: [0.0, 0.3, 0.0]}
  - {id: 3, position: [1.5, 0.5, -0.5], radius: 0.35, sensing_radius: 7.0, mass: 15.0, inertia: [2.0, 2.0, 3.0], k: 60.0}
  - {id: 4, position: [-0.5, -2.0, 1.0], radius: 0.25, sensing_radius: 4.5, mass: 12.0, orientation: ["-pi/12", 0.0, "pi/3"]}
  - {id: 5, position: [-3.0, 2.5, 1.5], radius: 0.4, mass: 25.0, inertia: [3.0, 3.0, 3.0], k: 100.0}
edges:
  - {i: 1, j: 2, p_des: [-1.5, 0.0, -1.0], q_des: [0, "-pi/6", 0]}
  - {i: 2, j: 3, p_des: [0.0, 2.0, 0.5], q_des: ["pi/8", 0, 0]}
  - {i: 3, j: 4, p_des: [1.5, -1.0, 0.0], q_des: [0, 0, "-pi/4"]}
  - {i: 1, j: 4, p_des: [0.0, 1.0, -0.5], q_des: ["pi/8", "-pi/6", "-pi/4"]}
  - {i: 5, j: 1, p_des: [0.0, 2.5, 1.0], q_des: [0, "pi/12", 0]}
controller:
  kappa: 1.0
simulation:
  t_final: 40.0
  control_period: 0.01
  physics_step: 0.001
  tolerance: 1.0e-3
  gravity: 9.81
