# One tick where an agent's sampled-data safety layer changed its wrench, or an actuator bound
# clipped it (formation_core::safety). Carried in SafetyReport.
#
# lambda_force / lambda_torque   share of the nominal force / torque kept: 1 untouched, 0 full
#                                braking (u = lambda u_nominal + (1 - lambda) u_brake)
# force_limit, torque_limit      what limited it: 0 nothing, 1 agent (index = its id), 2 obstacle
#                                (index = its position in the scenario file), 3 workspace boundary,
#                                4 formation edge (index = the partner's id), 5 reach cap (speed
#                                limit), 6 pitch (Euler-angle singularity), 7 no nominal wrench
#                                (potential undefined or a non-finite input)
# certified                      false: a margin was already used up when the step began; the
#                                agent braked
# saturated                      the nominal wrench exceeded max_force or max_torque and was clipped
uint8 NONE=0
uint8 AGENT=1
uint8 OBSTACLE=2
uint8 BOUNDARY=3
uint8 EDGE=4
uint8 REACH=5
uint8 PITCH=6
uint8 UNDEFINED=7

uint64 tick
float64 lambda_force
float64 lambda_torque
uint8 force_limit
uint32 force_limit_index
uint8 torque_limit
uint32 torque_limit_index
bool certified
bool saturated
