# Everything agent `id`'s safety layer did in a run, sent once on /agent_<id>/safety_report when
# it has answered its last tick (transient local, reliable); the world merges the reports into
# summary.json (`safety`) and safety.csv.
std_msgs/Header header
uint32 id
# The ticks this agent answered.
uint64 ticks
SafetyAction[] actions
