# Exact state of one rigid body at control tick `tick`, for the controllers.
# Published by /world on /agent_<id>/state. Every float is the simulator's own f64, so a
# lockstep distributed run reproduces the in-process simulator bit for bit
# (no quaternion round trip: the Euler angles are the unwrapped state).
#
# header.stamp    = simulation time of the tick (tick * control_period), frame_id "world"
# x = [px, py, pz, phi, theta, psi]   position [m] and Euler angles, R = Rx(phi) Ry(theta) Rz(psi) [rad]
# v = [vx, vy, vz, wx, wy, wz]        linear velocity [m/s] and angular velocity in the inertial frame [rad/s]
# active          true while this agent's controller is in the loop; false once the world counts
#                 it lost (no u_i in time) and holds the body on the fail-safe wrench, until a
#                 valid u_i arrives again (docs/faults.md)
# controller      DDS GUID prefix of the one process whose u_i and gradient terms for this agent
#                 are accepted (all zero: none yet); samples from any other process are dropped
std_msgs/Header header
uint64 tick
uint32 id
float64[6] x
float64[6] v
bool active
uint8[12] controller
