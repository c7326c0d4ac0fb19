# Four agents whose desired positions make them cross through the middle of the workspace:
# agents 1 and 2 exchange sides along x, agents 3 and 4 along y, all at the same time.
# Collision avoidance must act: with the inter-agent barriers switched off
# (`formation simulate config/crossing.yaml --no-agent-barrier`, an ablation flag) agents 1 and 3
# collide 0.53 s in; with them on, the closest approach stays above 0.89 m.
#
# The starts are offset sideways by 0.3 m: a perfectly head-on swap is a saddle of the potential
# (a measure-zero set of initial conditions, Theorem 1's "almost all") and would deadlock.
# Format: see config/paper.yaml.
name: crossing
description: >
  Four agents exchange sides through the centre (1<->2 along x, 3<->4 along y); the
  inter-agent barriers are what keeps them apart.
workspace:
  radius: 10.0
obstacles: []
agent_defaults:
  radius: 0.4
  sensing_radius: 6.0
  mass: 5.0
  inertia: [1.0, 1.0, 1.0]
  k: 10.0                 # light damping: the slow part is the formation rotating in place
agents:
  - {id: 1, position: [-2.0, 0.3, 0.0]}
  - {id: 2, position: [2.0, -0.3, 0.0]}
  - {id: 3, position: [0.3, 2.0, 0.2]}
  - {id: 4, position: [-0.3, -2.0, -0.2]}
edges:
  - {i: 1, j: 2, p_des: [2.5, 0.0, 0.0]}     # 1 ends on the +x side of 2 (starts on the -x side)
  - {i: 3, j: 4, p_des: [0.0, -2.5, 0.0]}    # 3 ends on the -y side of 4 (starts on the +y side)
  - {i: 1, j: 3, p_des: [1.25, 1.25, 0.0]}   # ties the two pairs into one formation
controller:
  kappa: 1.0
simulation:
  t_final: 40.0
  control_period: 0.01
  physics_step: 0.001
  tolerance: 1.0e-3
  gravity: 9.81
