//! What the two node binaries share on their command line: the common arguments, the common
//! parameters, the timeouts, and the split of `--ros-args` from the rest.

use anyhow::{anyhow, Result};
use formation_core::Scenario;
use std::path::{Path, PathBuf};
use std::time::Duration;

pub use formation_core::run::ClockMode;

/// Where an agent takes the bodies' states from (`agent_node --state-source`, `formation
/// launch --state-source`; docs/plants.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum StateSource {
    /// `/world/states` from `world_node`.
    World,
    /// `nav_msgs/Odometry` per body on `/agent_<j>/odom`.
    Odometry,
    /// `geometry_msgs/PoseStamped` per body on `/agent_<j>/pose` (velocities estimated).
    Pose,
}

impl StateSource {
    /// The topic leaf of body j's samples, for a per-body source.
    pub fn leaf(self) -> Option<&'static str> {
        match self {
            StateSource::World => None,
            StateSource::Odometry => Some(crate::names::ODOM),
            StateSource::Pose => Some(crate::names::POSE),
        }
    }

    /// The name on the command line.
    pub fn as_str(self) -> &'static str {
        match self {
            StateSource::World => "world",
            StateSource::Odometry => "odometry",
            StateSource::Pose => "pose",
        }
    }
}

/// The arguments every node takes (`agent_node` and `world_node` flatten them into theirs).
#[derive(clap::Args, Debug, Clone)]
pub struct NodeArgs {
    /// Scenario file (YAML); every process of a run reads the same file.
    #[arg(long)]
    pub scenario: PathBuf,
    /// lockstep | realtime (the agents' must match the world's).
    #[arg(long, default_value = "lockstep")]
    pub clock: ClockMode,
    /// DDS domain (default: ROS_DOMAIN_ID, else 0).
    #[arg(long)]
    pub domain: Option<u16>,
    /// Seconds to wait at start-up for every peer this node needs to be discovered (and, for
    /// the world, READY).
    #[arg(long, default_value = "60", value_parser = seconds)]
    pub startup_timeout: Duration,
    /// Seconds without an awaited answer of a peer before it counts as lost (the world: a u_i,
    /// lockstep, or any new u_i, realtime; an agent: another agent's gradient terms).
    #[arg(long, default_value = "10", value_parser = seconds)]
    pub tick_timeout: Duration,
    /// Run a scenario that fails validation.
    #[arg(long)]
    pub allow_infeasible: bool,
}

impl NodeArgs {
    /// The scenario of `--scenario`; an invalid one only with `--allow-infeasible` (logged).
    pub fn load(&self) -> Result<Scenario> {
        let (s, report) = crate::process::load_scenario(&self.scenario, self.allow_infeasible)?;
        if !report.is_ok() {
            log::warn!(
                "{} is invalid; running it anyway (--allow-infeasible):\n{report}",
                self.scenario.display()
            );
        }
        Ok(s)
    }

    /// The DDS domain: `--domain`, else `ROS_DOMAIN_ID`, else 0.
    pub fn domain(&self) -> Result<u16> {
        match self.domain {
            Some(d) => Ok(d),
            None => crate::domain_id_from_env(),
        }
    }
}

/// A duration argument in seconds.
pub fn seconds(s: &str) -> Result<std::time::Duration, String> {
    let v: f64 = s
        .parse()
        .map_err(|_| format!("{s:?} is not a number of seconds"))?;
    if !(v > 0.0 && v.is_finite()) {
        return Err(format!("{s:?} must be a positive number of seconds"));
    }
    Ok(std::time::Duration::from_secs_f64(v))
}

/// The parameters every node has: `use_sim_time`, what it runs (`scenario`, `scenario_name`,
/// `clock`, `domain_id`) and the scenario's timing and controller constants. The timeouts
/// are node-specific (see each node).
pub fn declare_common_params(
    store: &mut crate::params::ParamStore,
    scenario_path: &Path,
    s: &Scenario,
    clock: ClockMode,
    domain: u16,
) {
    use crate::params::{use_sim_time, Param, Value};
    store.declare(use_sim_time());
    store.declare(Param::scenario(
        "scenario",
        Value::String(scenario_path.display().to_string()),
        "The scenario file this node runs (--scenario)",
    ));
    store.declare(Param::scenario(
        "scenario_name",
        Value::String(s.name.clone()),
        "The scenario's name",
    ));
    store.declare(Param::scenario(
        "clock",
        Value::String(clock.as_str().into()),
        "Clock mode of the run (--clock): lockstep | realtime",
    ));
    store.declare(Param::scenario(
        "domain_id",
        Value::Integer(domain.into()),
        "DDS domain of the run (--domain or ROS_DOMAIN_ID)",
    ));
    store.declare(Param::scenario(
        "control_period",
        Value::Double(s.control_period),
        "Control period [s] (simulation.control_period)",
    ));
    store.declare(Param::scenario(
        "control_rate",
        Value::Double(1.0 / s.control_period),
        "Control rate [Hz] = 1 / control_period",
    ));
    store.declare(Param::scenario(
        "kappa",
        Value::Double(s.kappa),
        "Exponent kappa of the navigation function (controller.kappa)",
    ));
    store.declare(Param::scenario(
        "gravity",
        Value::Double(s.gravity),
        "Gravity [m/s^2] (simulation.gravity)",
    ));
    store.declare(Param::scenario(
        "law",
        Value::String(s.law.as_str().into()),
        "Control law: safe (Theorem 1 with the safety layer) or paper (as printed) (controller.law)",
    ));
    store.declare(Param::scenario(
        "safety_decay",
        Value::Double(s.safety.decay),
        "Safety layer: share of a margin one period may use up (controller.safety.decay)",
    ));
    store.declare(Param::scenario(
        "safety_delay",
        Value::Double(s.safety.delay),
        "Safety layer: latency bound [s] (controller.safety.delay)",
    ));
}

/// How long a node's tick protocol waits (`--startup-timeout`, `--tick-timeout`, or their
/// parameters).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Timeouts {
    /// The world: for every agent's first u; an agent: for every endpoint and the first tick.
    pub startup: Duration,
    /// The world: for an agent's u of a tick (lockstep) or without a new u (realtime); an
    /// agent: for another agent's terms of a tick.
    pub tick: Duration,
}

impl Timeouts {
    /// From the `startup_timeout` and `tick_timeout` parameters ([`timeout_param`]).
    pub fn from_params(p: &crate::params::ParamStore) -> Timeouts {
        Timeouts {
            startup: Duration::from_secs_f64(p.f64("startup_timeout")),
            tick: Duration::from_secs_f64(p.f64("tick_timeout")),
        }
    }
}

/// A timeout parameter [s] seeded from its flag.
pub fn timeout_param(name: &str, value: std::time::Duration, what: &str) -> crate::params::Param {
    crate::params::Param::startup(
        name,
        crate::params::Value::Double(value.as_secs_f64()),
        what,
    )
    .range(0.001, 86_400.0)
}

/// The ROS arguments of this process (`--ros-args ...` of `std::env::args`), and the
/// arguments for clap.
pub fn command_line() -> (Vec<std::ffi::OsString>, Result<crate::ros_args::RosArgs>) {
    let (app, ros) = crate::ros_args::split(std::env::args_os());
    (app, crate::ros_args::RosArgs::parse(&ros))
}

/// Applies the ROS arguments' parameter overrides for node `fqn` (logging the ignored ones).
pub fn apply_overrides(
    store: &mut crate::params::ParamStore,
    ros: &crate::ros_args::RosArgs,
) -> Result<()> {
    let fqn = store.node().to_string();
    let overrides = ros.overrides(&fqn)?;
    let ignored = store
        .apply_overrides(&overrides)
        .map_err(|e| anyhow!("{e}"))?;
    for i in ignored {
        log::warn!("{i}");
    }
    for o in &overrides {
        if let Some(v) = store.get(&o.name) {
            log::info!("{fqn}: parameter {} = {v} ({})", o.name, o.source);
        }
    }
    Ok(())
}
