//! The ROS 2 parameters of `/world` (`ros2 param list /world`): the common ones of
//! `ros_shell::node::declare_common_params`, the scenario's physics, the node's timeouts,
//! and the visualisation rates (`viz`), which may change while it runs.

use crate::protocol::Timeouts;
use crate::{viz, Args};
use anyhow::Result;
use formation_core::Scenario;
use ros_shell::node::{self as nd, timeout_param};
use ros_shell::params::{Param, ParamStore, Value};
use ros_shell::ros_args::RosArgs;
use std::time::Duration;

/// What the node runs with, read once from the parameters after the `--ros-args` overrides
/// (the flags seed the parameters, so a flag and an override reach the node the same way).
#[derive(Debug, Clone)]
pub struct Settings {
    pub timeouts: Timeouts,
    /// Realtime: ticks a u_i is held before the fail-safe wrench replaces it.
    pub max_u_age: u64,
    /// Lockstep: at most this many ticks per second of wall time (0: unbounded).
    pub max_rate: f64,
    /// Wait after every agent is ready before tick 0.
    pub start_delay: Duration,
    /// Actuator bound [N, N m] of a wrench the world accepts.
    pub max_wrench: f64,
}

impl Settings {
    fn read(p: &ParamStore) -> Settings {
        Settings {
            timeouts: Timeouts::from_params(p),
            max_u_age: p.i64("max_u_age") as u64,
            max_rate: p.f64("max_rate"),
            start_delay: Duration::from_secs_f64(p.f64("start_delay")),
            max_wrench: p.f64("max_wrench"),
        }
    }
}

/// The parameters of the world node, seeded from the scenario and the flags, with the ROS
/// arguments' overrides applied, and the settings they give.
pub fn world_params(
    args: &Args,
    s: &Scenario,
    domain: u16,
    ros: &RosArgs,
) -> Result<(ParamStore, Settings)> {
    let fqn = ros.fully_qualified_name(ros_shell::names::WORLD_NODE);
    let mut p = ParamStore::new(&fqn);
    nd::declare_common_params(&mut p, &args.node.scenario, s, args.node.clock, domain);
    let agents: Vec<i64> = s.agents.iter().map(|a| a.id as i64).collect();
    for (name, value, what) in [
        (
            "agents",
            Value::IntegerArray(agents),
            "Ids of the agents the world simulates",
        ),
        (
            "physics_step",
            Value::Double(s.physics_step),
            "RK4 step of the rigid-body dynamics [s] (simulation.physics_step)",
        ),
        (
            "t_final",
            Value::Double(s.t_final),
            "Length of the run in simulation time [s] (simulation.t_final)",
        ),
        (
            "tolerance",
            Value::Double(s.tolerance),
            "Final edge error below which the formation counts as reached (simulation.tolerance)",
        ),
        (
            "workspace_radius",
            Value::Double(s.workspace_radius),
            "Radius of the spherical workspace [m] (workspace.radius)",
        ),
    ] {
        p.declare(Param::scenario(name, value, what));
    }
    p.declare(timeout_param(
        "startup_timeout",
        args.node.startup_timeout,
        "Seconds to wait at start-up for every agent (--startup-timeout)",
    ));
    p.declare(timeout_param(
        "tick_timeout",
        args.node.tick_timeout,
        "Seconds without an awaited u_i before an agent counts as lost (--tick-timeout)",
    ));
    p.declare(
        Param::startup(
            "max_u_age",
            Value::Integer(args.max_u_age as i64),
            "Realtime: ticks a u_i is held before the fail-safe wrench replaces it (--max-u-age)",
        )
        .range(0.0, 1e9),
    );
    p.declare(
        Param::startup(
            "start_delay",
            Value::Double(0.0),
            "Seconds to wait after every agent is ready before tick 0, e.g. for `ros2 topic echo` \
             or a recorder to discover the run first (a lockstep run is over in seconds)",
        )
        .range(0.0, 3600.0),
    );
    p.declare(
        Param::startup(
            "max_rate",
            Value::Double(0.0),
            "Lockstep: at most this many ticks per second of wall time (0: as fast as the \
             processes go), so that slow tools attached to a run (an rclpy subscriber with a \
             keep-last-10 queue) see every tick",
        )
        .range(0.0, 1e9),
    );
    p.declare(
        Param::startup(
            "max_wrench",
            Value::Double(crate::roster::DEFAULT_MAX_WRENCH),
            "Actuator bound [N, N m]: a u_i with any force or torque component above it in \
             magnitude (or NaN, or infinite) is rejected and counted, never integrated \
             (docs/faults.md)",
        )
        .range(1e-9, 1e300),
    );
    viz::declare_params(&mut p, 1.0 / s.control_period);
    nd::apply_overrides(&mut p, ros)?;
    let settings = Settings::read(&p);
    Ok((p, settings))
}
