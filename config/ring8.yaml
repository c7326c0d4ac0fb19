# Eight agents in a loose ring in the x-y plane reshape into a ring of radius 2 m in the x-z
# plane, each turned by pi/8 in yaw from its neighbour, among four spherical obstacles placed
# inside every agent's sensing range (so the obstacle barriers are active from t = 0).
# The formation graph is a chain 1-2-...-8 (a spanning tree: always consistent).
# Format: see config/paper.yaml.
name: ring8
description: >
  Eight agents reshape from a horizontal ring into a vertical ring with yaw offsets, among four
  obstacles; a chain formation graph.
workspace:
  radius: 12.0
obstacles:
  - {center: [4.6, 0.5, 0.0], radius: 1.0}
  - {center: [-2.0, 4.2, 1.0], radius: 0.8}
  - {center: [-2.5, -4.0, -1.0], radius: 0.8}
  - {center: [0.5, 0.0, 4.0], radius: 0.7}
agent_defaults:
  radius: 0.3
  sensing_radius: 5.0
  mass: 5.0
  # Rotational inertia matters for the sampled loop: with [0.5, 0.6, 0.7] the attitude loop
  # rings at 100 Hz when beta gets small (the potential's stiffness grows like 1/beta).
  inertia: [1.0, 1.2, 1.4]
  k: 10.0
agents:
  - {id: 1, position: [2.352, 0.477, 0.300]}
  - {id: 2, position: [1.602, 2.417, -0.300]}
  - {id: 3, position: [-0.477, 2.352, 0.300], orientation: [0.2, 0.1, 0.0]}
  - {id: 4, position: [-2.417, 1.602, -0.300]}
  - {id: 5, position: [-2.352, -0.477, 0.300]}
  - {id: 6, position: [-1.602, -2.417, -0.300]}
  - {id: 7, position: [0.477, -2.352, 0.300]}
  - {id: 8, position: [2.417, -1.602, -0.300], orientation: [0.0, 0.0, "pi/6"]}
# Ring of radius 2 m in the x-z plane: consecutive agents 45 degrees apart.
edges:
  - {i: 1, j: 2, p_des: [0.586, 0.0, -1.414], q_des: [0, 0, "-pi/8"]}
  - {i: 2, j: 3, p_des: [1.414, 0.0, -0.586], q_des: [0, 0, "-pi/8"]}
  - {i: 3, j: 4, p_des: [1.414, 0.0, 0.586], q_des: [0, 0, "-pi/8"]}
  - {i: 4, j: 5, p_des: [0.586, 0.0, 1.414], q_des: [0, 0, "-pi/8"]}
  - {i: 5, j: 6, p_des: [-0.586, 0.0, 1.414], q_des: [0, 0, "-pi/8"]}
  - {i: 6, j: 7, p_des: [-1.414, 0.0, 0.586], q_des: [0, 0, "-pi/8"]}
  - {i: 7, j: 8, p_des: [-1.414, 0.0, -0.586], q_des: [0, 0, "-pi/8"]}
controller:
  kappa: 1.0
simulation:
  t_final: 40.0
  control_period: 0.01
  physics_step: 0.001
  tolerance: 1.0e-3
  gravity: 9.81
