# Life cycle of one node of the distributed run (/world/status, /agent_<id>/status).
uint8 STARTING=0
uint8 READY=1
uint8 RUNNING=2
uint8 DONE=3
uint8 FAILED=4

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
