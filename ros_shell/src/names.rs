//! Node and topic names. Every topic name is absolute (`/agent_1/state`, `/clock`), so a
//! node's namespace (`--ros-args -r __ns:=NS`) moves its node name only, as for any
//! absolute name in ROS 2; `-r FROM:=TO` remaps any topic (see [`crate::Shell::resolve`]).

/// Namespace of agent `id`: `/agent_<id>`.
pub fn agent_ns(id: u32) -> String {
    format!("/agent_{id}")
}
/// Base name of agent `id`'s node (in the root namespace): `agent_<id>`, so its fully
/// qualified name is `/agent_<id>`.
pub fn agent_node(id: u32) -> String {
    format!("agent_{id}")
}
/// `/agent_<id>/<leaf>`
pub fn agent_topic(id: u32, leaf: &str) -> String {
    format!("/agent_{id}/{leaf}")
}
pub const WORLD_NODE: &str = "world";
pub const WORLD_STATUS: &str = "/world/status";
/// Every agent's state of a tick in one message: what the agents' controllers read.
pub const WORLD_STATES: &str = "/world/states";
/// `visualization_msgs/MarkerArray` of the world (workspace, obstacles, bodies, edges).
pub const MARKERS: &str = "/world/markers";
pub const CLOCK: &str = "/clock";
pub const TF: &str = "/tf";
pub const DIAGNOSTICS: &str = "/diagnostics";
pub const STATE: &str = "state";
pub const ODOM: &str = "odom";
/// `geometry_msgs/PoseStamped` of a body (a pose alone, as motion capture gives it).
pub const POSE: &str = "pose";
pub const WRENCH: &str = "wrench";
pub const GRADIENT_TERMS: &str = "gradient_terms";
/// `/agent_<i>/incoming_terms`: the gradient terms addressed to agent i, one message per
/// sender that senses it (the agents' control path; `gradient_terms` is for tools).
pub const INCOMING_TERMS: &str = "incoming_terms";
pub const STATUS: &str = "status";
/// `formation_msgs/SafetyReport`: each agent's safety-layer record of the run, sent once
/// at its end (every agent writes it, the world reads it).
pub const SAFETY_REPORTS: &str = "/safety_reports";
/// The DDS topic name of a ROS topic (`/a/b` -> `rt/a/b`).
pub fn dds_topic(ros_topic: &str) -> String {
    format!("rt/{}", ros_topic.trim_start_matches('/'))
}
