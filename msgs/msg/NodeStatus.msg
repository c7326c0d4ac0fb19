# Life cycle of one node of the distributed run (/world/status, /agent_<id>/status).
uint8 STARTING=0
uint8 READY=1
uint8 RUNNING=2
uint8 DONE=3
uint8 FAILED=4
# clock: the world's clock mode, in its STARTING and RUNNING statuses (an agent started with
# another --clock stops with an error); CLOCK_UNSET in every other status.
uint8 CLOCK_UNSET=0
uint8 CLOCK_LOCKSTEP=1
uint8 CLOCK_REALTIME=2

std_msgs/Header header
# Fully qualified node name, e.g. "/agent_3".
string node
# Agent id, 0 for the world.
uint32 id
uint8 state
# Last control tick handled.
uint64 tick
# Human-readable detail (what is missing, why it failed).
string message
uint8 clock
