# Three agents in a row whose formation brings the two outer ones together: agents 1 and 3 start
# 8 m apart, beyond the 1.2 x their sensing radius (6 m) at which agents open a line, and end 4 m
# apart, inside the sensing radius (5 m).
# Distributed, each agent writes its gradient terms only to the agents near it
# (docs/distributed.md, "Lines"): agents 1 and 3 open their lines to each other during the run,
# and sense each other from t ~ 11 s on. tests/tests/distributed.rs checks that the run is
# still bit-identical to `formation simulate`.
# Format: see config/paper.yaml.
name: approach
description: >
  Three agents in a row; the outer two start out of each other's reach and meet during the run
  (a line opened mid-run).
workspace:
  radius: 20.0
obstacles: []
agent_defaults:
  radius: 0.25
  sensing_radius: 5.0
  mass: 20.0
  inertia: [2.0, 2.5, 3.0]
  k: 60.0
agents:
  - id: 1
    position: [-4.0, 0.0, 5.0]
  - id: 2
    position: [0.0, 0.0, 5.0]
  - id: 3
    position: [4.0, 0.0, 5.0]
edges:
  - i: 1
    j: 2
    p_des: [-2.0, 0.0, 0.0]
    q_des: [0, 0, 0]
  - i: 2
    j: 3
    p_des: [-2.0, 0.0, 0.0]
    q_des: [0, 0, 0]
controller:
  kappa: 1.0
simulation:
  t_final: 40.0
  control_period: 0.01
  physics_step: 0.001
  tolerance: 1.0e-3
  gravity: 9.81
