//! The ROS 2 parameters of `/agent_<id>` (`ros2 param get /agent_2 k`): the common ones of
//! `ros_shell::node::declare_common_params`, this agent's body and gain from the scenario, its
//! formation neighbours, and its timeouts.

use crate::protocol::Timeouts;
use crate::Args;
use anyhow::Result;
use formation_core::Scenario;
use ros_shell::node::{self as nd, timeout_param};
use ros_shell::params::{Param, ParamStore, Value};
use ros_shell::ros_args::RosArgs;

/// What the node runs with, read once from the parameters after the `--ros-args` overrides.
#[derive(Debug, Clone)]
pub struct Settings {
    pub timeouts: Timeouts,
    /// Realtime: other agents' terms older than this many ticks are left out.
    pub max_terms_age: u64,
    /// Realtime: a body's state older than this many ticks (relative to my own) makes me
    /// brake instead of computing from it.
    pub max_state_age: u64,
}

impl Settings {
    fn read(p: &ParamStore) -> Settings {
        Settings {
            timeouts: Timeouts::from_params(p),
            max_terms_age: p.i64("max_terms_age") as u64,
            max_state_age: p.i64("max_state_age") as u64,
        }
    }
}

/// The parameters of agent `args.id` (`idx` in `s.agents`), seeded from the scenario and the
/// flags, with the ROS arguments' overrides applied, and the settings they give.
pub fn agent_params(
    args: &Args,
    s: &Scenario,
    idx: usize,
    domain: u16,
    ros: &RosArgs,
) -> Result<(ParamStore, Settings)> {
    let a = &s.agents[idx];
    let fqn = ros.fully_qualified_name(&ros_shell::names::agent_node(a.id));
    let mut p = ParamStore::new(&fqn);
    nd::declare_common_params(&mut p, &args.node.scenario, s, args.node.clock, domain);
    let mut neighbors: Vec<i64> = s.edges_of(a.id).map(|(j, _)| j as i64).collect();
    neighbors.sort_unstable();
    neighbors.dedup();
    for (name, value, what) in [
        ("id", Value::Integer(a.id as i64), "This agent's id (--id)"),
        (
            "k",
            Value::Double(a.k),
            "Damping gain k_i of u_i = -k_i v_i + g_i - J^-T grad (agents[].k or agent_defaults.k)",
        ),
        ("mass", Value::Double(a.mass), "Mass m_i [kg]"),
        (
            "inertia",
            Value::DoubleArray(a.inertia.iter().copied().collect()),
            "Body-frame principal inertia diag(Ixx, Iyy, Izz) [kg m^2]",
        ),
        ("radius", Value::Double(a.radius), "Body radius r_i [m]"),
        (
            "sensing_radius",
            Value::Double(a.sensing_radius),
            "Sensing radius d_i [m]: the agents this one sees",
        ),
        (
            "neighbors",
            Value::IntegerArray(neighbors),
            "Formation neighbours (the ids this agent shares an edge with)",
        ),
    ] {
        p.declare(Param::scenario(name, value, what));
    }
    p.declare(timeout_param(
        "startup_timeout",
        args.node.startup_timeout,
        "Seconds to wait at start-up for every endpoint this agent needs (--startup-timeout)",
    ));
    p.declare(timeout_param(
        "tick_timeout",
        args.node.tick_timeout,
        "Seconds without another agent's awaited terms before it counts as lost (--tick-timeout)",
    ));
    for (name, ticks, what) in [
        (
            "max_terms_age",
            args.max_terms_age,
            "Realtime: other agents' terms older than this many ticks are left out (--max-terms-age)",
        ),
        (
            "max_state_age",
            args.max_state_age,
            "Realtime: a body's state more than this many ticks older than mine makes this agent brake (--max-state-age)",
        ),
    ] {
        p.declare(Param::startup(name, Value::Integer(ticks as i64), what).range(0.0, 1e9));
    }
    nd::apply_overrides(&mut p, ros)?;
    let settings = Settings::read(&p);
    Ok((p, settings))
}
