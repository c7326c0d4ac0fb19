# The exact state of every agent at control tick `tick`, in the scenario's agent order: the one
# message the agents' controllers read each tick (one sample to N readers instead of N samples
# to N readers). Published by /world on /world/states; the same states also go out one per
# agent on /agent_<id>/state for tools.
std_msgs/Header header
uint64 tick
AgentState[] states
