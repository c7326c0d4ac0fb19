//! What both node binaries share: scenario loading, the clock mode, conversions between the
//! core's types and the wire types, exit codes.

use anyhow::{anyhow, bail, Context as _, Result};
use formation_core::control::{GradientTerm, Observation};
use formation_core::{validate, AgentId, AgentState, Scenario};
use formation_msgs::formation_msgs as fm;
use formation_msgs::geometry_msgs::{Vector3, Wrench, WrenchStamped};
use nalgebra::Vector6;
use std::path::Path;

use crate::{header, TickClock};

/// Exit codes of the node binaries (the launcher maps them to its own).
pub mod exit {
    /// The run completed (whether the specs held is in `summary.json`).
    pub const OK: i32 = 0;
    /// The run failed: a peer was lost or timed out, a protocol error.
    pub const RUN_FAILED: i32 = 1;
    /// Bad input: arguments, scenario file.
    pub const BAD_INPUT: i32 = 2;
    /// Stopped by SIGINT/SIGTERM.
    pub const INTERRUPTED: i32 = 130;
}

/// How the world advances time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ClockMode {
    /// Each tick waits for every u_i of that tick (reproducible, as fast as possible).
    Lockstep,
    /// The world steps on the wall clock holding the last u_i; agents run their own timers.
    Realtime,
}

impl ClockMode {
    pub fn as_str(self) -> &'static str {
        match self {
            ClockMode::Lockstep => "lockstep",
            ClockMode::Realtime => "realtime",
        }
    }
}

impl std::str::FromStr for ClockMode {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "lockstep" => Ok(ClockMode::Lockstep),
            "realtime" => Ok(ClockMode::Realtime),
            _ => Err(format!("unknown clock mode {s:?} (lockstep | realtime)")),
        }
    }
}

impl std::fmt::Display for ClockMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Reads and validates a scenario file. An invalid scenario is an error unless
/// `allow_infeasible` (then its report is logged and it runs anyway).
pub fn load_scenario(path: &Path, allow_infeasible: bool) -> Result<Scenario> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read scenario file {}", path.display()))?;
    let origin = path.display().to_string();
    let (s, report) = validate::load(&text, &origin).map_err(|e| anyhow!("{e}"))?;
    if !report.is_ok() {
        if allow_infeasible {
            log::warn!("{origin} is invalid; running it anyway (--allow-infeasible):\n{report}");
        } else {
            bail!("{origin}: invalid scenario:\n{report}");
        }
    }
    Ok(s)
}

fn arr(v: &Vector6<f64>) -> [f64; 6] {
    [v[0], v[1], v[2], v[3], v[4], v[5]]
}

/// The wire form of agent `id`'s exact state at tick `tick`.
/// A `formation_msgs/AgentState`; `active` and `controller` as the world's roster has them
/// (see `msg/AgentState.msg`).
pub fn state_msg(
    clock: &TickClock,
    tick: u64,
    id: AgentId,
    st: &AgentState,
    active: bool,
    controller: crate::GuidPrefix,
) -> fm::AgentState {
    fm::AgentState {
        header: header(clock.stamp(tick), "world"),
        tick,
        id,
        x: arr(&st.x),
        v: arr(&st.v),
        active,
        controller,
    }
}

/// Every number of a state message is finite.
pub fn state_is_finite(m: &fm::AgentState) -> bool {
    m.x.iter().chain(&m.v).all(|v| v.is_finite())
}

/// The state carried by a message (bit for bit).
pub fn state_of(m: &fm::AgentState) -> AgentState {
    AgentState {
        x: Vector6::from_row_slice(&m.x),
        v: Vector6::from_row_slice(&m.v),
    }
}

/// The agents (indices into `s.agents`) that agent `j`'s potential depends on at a tick, other
/// than itself: the ones it senses. Agent j sends each of them their gradient terms on their
/// `/agent_<t>/incoming_terms`, and nobody else (an agent does not receive what it cannot
/// use). `obs` holds every agent's observation in `s.agents` order. The predicate is
/// `control::sensed` itself, so sender and receiver decide alike, bit for bit.
pub fn audience(s: &Scenario, j: usize, obs: &[Observation]) -> Vec<usize> {
    formation_core::control::sensed(&s.agents[j], &obs[j].x, obs)
        .into_iter()
        .filter_map(|o| s.index_of(o.id))
        .collect()
}

/// The agents (indices) whose audience includes agent `me`: whose terms `me` waits for.
pub fn senders_to(s: &Scenario, me: usize, obs: &[Observation]) -> Vec<usize> {
    (0..s.agents.len())
        .filter(|&j| {
            j != me
                && !formation_core::control::sensed(&s.agents[j], &obs[j].x, &obs[me..=me])
                    .is_empty()
        })
        .collect()
}

/// The observation an agent makes of a state message.
pub fn observation_of(m: &fm::AgentState) -> Observation {
    Observation {
        id: m.id,
        x: Vector6::from_row_slice(&m.x),
    }
}

/// The wire form of agent `source`'s gradient terms of tick `tick`.
pub fn terms_msg(
    clock: &TickClock,
    tick: u64,
    source: AgentId,
    terms: &[GradientTerm],
) -> fm::GradientTerms {
    fm::GradientTerms {
        header: header(clock.stamp(tick), "world"),
        tick,
        source,
        terms: terms
            .iter()
            .map(|t| fm::GradientTerm {
                target: t.target,
                grad: arr(&t.grad),
            })
            .collect(),
    }
}

/// The terms of a message addressed to `me`.
pub fn terms_for(m: &fm::GradientTerms, me: AgentId) -> impl Iterator<Item = GradientTerm> + '_ {
    m.terms
        .iter()
        .filter(move |t| t.target == me)
        .map(move |t| GradientTerm {
            source: m.source,
            target: t.target,
            grad: Vector6::from_row_slice(&t.grad),
        })
}

/// u_i of tick `tick` as `geometry_msgs/WrenchStamped` (inertial frame `world`; the stamp is
/// the tick's simulation time, which is how the world knows the tick).
pub fn wrench_msg(clock: &TickClock, tick: u64, u: &Vector6<f64>) -> WrenchStamped {
    WrenchStamped {
        header: header(clock.stamp(tick), "world"),
        wrench: Wrench {
            force: Vector3 {
                x: u[0],
                y: u[1],
                z: u[2],
            },
            torque: Vector3 {
                x: u[3],
                y: u[4],
                z: u[5],
            },
        },
    }
}

/// The wrench of a message as `[f; tau]`.
pub fn wrench_of(m: &WrenchStamped) -> Vector6<f64> {
    let (f, t) = (&m.wrench.force, &m.wrench.torque);
    Vector6::new(f.x, f.y, f.z, t.x, t.y, t.z)
}

/// A `formation_msgs/NodeStatus`.
pub fn status_msg(
    clock: &TickClock,
    node: &str,
    id: AgentId,
    state: u8,
    tick: u64,
    message: impl Into<String>,
) -> fm::NodeStatus {
    fm::NodeStatus {
        header: header(clock.stamp(tick), "world"),
        node: node.to_string(),
        id,
        state,
        tick,
        message: message.into(),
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
