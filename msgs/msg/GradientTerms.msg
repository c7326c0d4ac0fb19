# Every gradient term computed by agent `source` at control tick `tick`, one per agent its
# potential depends on (itself included), sorted by target.
# Published on /agent_<source>/gradient_terms every tick, even when `terms` holds only the
# source's own term, so that receivers know when they have heard from every agent.
std_msgs/Header header
uint64 tick
uint32 source
GradientTerm[] terms
