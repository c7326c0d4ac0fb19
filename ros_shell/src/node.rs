//! What both node binaries share: scenario loading, the clock mode, conversions between the
//! core's types and the wire types, exit codes.

use anyhow::{anyhow, bail, Context as _, Result};
use formation_core::control::{GradientTerm, Observation};
use formation_core::safety::{Action, Constraint};
use formation_core::safety_log::Record;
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

pub use formation_core::run::ClockMode;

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

/// When a lockstep node sends a tick's samples again while that tick does not advance (the
/// best-effort topics, [`crate::qos::best_effort`]): four mean cycles, so that a busy
/// machine's ordinary waits do not double the traffic, within [`Resend::MIN`]..=[`Resend::MAX`].
#[derive(Debug, Clone, Default)]
pub struct Resend {
    /// Running mean of a lockstep cycle [s] (0: none measured yet).
    cycle_s: f64,
}

impl Resend {
    /// The shortest wait.
    pub const MIN: std::time::Duration = std::time::Duration::from_millis(10);
    /// The wait before the first tick's samples go again (no cycle measured yet; its wait
    /// includes the start of the others).
    pub const FIRST: std::time::Duration = std::time::Duration::from_millis(100);
    /// The longest wait: over a lossy link the reliable topics' repairs make cycles of a
    /// second and more, and four of those would let a lost sample hold its tick for seconds
    /// (past `--tick-timeout`).
    pub const MAX: std::time::Duration = std::time::Duration::from_millis(250);

    /// Folds one measured cycle into the running mean. Only cycles that needed no resend
    /// count: a resend's wait would otherwise lengthen the next one, and over a lossy link
    /// every wait would grow to [`Resend::MAX`].
    pub fn note_cycle(&mut self, cycle: std::time::Duration) {
        let c = cycle.as_secs_f64();
        self.cycle_s = if self.cycle_s == 0.0 {
            c
        } else {
            0.9 * self.cycle_s + 0.1 * c
        };
    }

    /// How long a tick's samples may go unanswered before they go again.
    pub fn after(&self) -> std::time::Duration {
        if self.cycle_s == 0.0 {
            return Self::FIRST;
        }
        std::time::Duration::from_secs_f64(4.0 * self.cycle_s).clamp(Self::MIN, Self::MAX)
    }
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

/// Agent `id`'s safety-layer records of a run as a `formation_msgs/SafetyReport` (`ticks`: how
/// many ticks it answered).
pub fn safety_report_msg(
    clock: &TickClock,
    id: AgentId,
    ticks: u64,
    records: &[Record],
) -> fm::SafetyReport {
    let code = |c: Option<Constraint>| c.map_or((0, 0), Constraint::code);
    fm::SafetyReport {
        header: header(clock.stamp(ticks), "world"),
        id,
        ticks,
        actions: records
            .iter()
            .map(|r| {
                let a = &r.action;
                let (fk, fi) = code(a.force_binding);
                let (tk, ti) = code(a.torque_binding);
                fm::SafetyAction {
                    tick: r.tick,
                    lambda_force: a.lambda_force,
                    lambda_torque: a.lambda_torque,
                    force_limit: fk,
                    force_limit_index: fi,
                    torque_limit: tk,
                    torque_limit_index: ti,
                    certified: a.certified,
                    saturated: a.saturated,
                }
            })
            .collect(),
    }
}

/// The records of a `SafetyReport`, or what is wrong with it (an unknown constraint code, a
/// blend factor that is not a number in [0, 1]).
pub fn safety_records(m: &fm::SafetyReport) -> Result<Vec<Record>, String> {
    let limit = |kind: u8, index: u32, tick: u64| match kind {
        0 => Ok(None),
        k => Constraint::from_code(k, index)
            .map(Some)
            .ok_or_else(|| format!("tick {tick}: unknown constraint code {k}")),
    };
    m.actions
        .iter()
        .map(|a| {
            for (name, v) in [
                ("lambda_force", a.lambda_force),
                ("lambda_torque", a.lambda_torque),
            ] {
                if !(0.0..=1.0).contains(&v) {
                    return Err(format!("tick {}: {name} = {v}, not in [0, 1]", a.tick));
                }
            }
            Ok(Record {
                tick: a.tick,
                id: m.id,
                action: Action {
                    lambda_force: a.lambda_force,
                    lambda_torque: a.lambda_torque,
                    force_binding: limit(a.force_limit, a.force_limit_index, a.tick)?,
                    torque_binding: limit(a.torque_limit, a.torque_limit_index, a.tick)?,
                    certified: a.certified,
                    saturated: a.saturated,
                },
            })
        })
        .collect()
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

/// The status message with which the world announces its clock mode (STARTING and RUNNING);
/// an agent started with another `--clock` stops with an error ([`clock_of_status`]).
pub fn clock_status(mode: ClockMode) -> String {
    format!("clock={mode}")
}

/// The clock mode a world status announces ([`clock_status`]), as written.
pub fn clock_of_status(m: &fm::NodeStatus) -> Option<&str> {
    m.message.strip_prefix("clock=")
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resend_waits_four_mean_cycles_within_its_bounds() {
        use std::time::Duration;
        let mut r = Resend::default();
        assert_eq!(r.after(), Resend::FIRST);
        r.note_cycle(Duration::from_millis(5));
        assert_eq!(r.after(), Duration::from_millis(20));
        r.note_cycle(Duration::from_millis(15)); // mean 6 ms
        assert!((r.after().as_secs_f64() - 0.024).abs() < 1e-9);
        r.note_cycle(Duration::from_secs(100));
        assert_eq!(r.after(), Resend::MAX);
        let mut fast = Resend::default();
        fast.note_cycle(Duration::from_micros(100));
        assert_eq!(fast.after(), Resend::MIN);
    }

    /// Every constraint crosses the wire and back unchanged, the codes are those of
    /// `msg/SafetyAction.msg`, and a report with an unknown code or a bad blend is refused.
    #[test]
    fn safety_reports_round_trip_and_refuse_nonsense() {
        let all = [
            None,
            Some(Constraint::Agent(7)),
            Some(Constraint::Obstacle(2)),
            Some(Constraint::Boundary),
            Some(Constraint::Edge(3)),
            Some(Constraint::Reach),
            Some(Constraint::Pitch),
            Some(Constraint::Undefined),
        ];
        let records: Vec<Record> = all
            .iter()
            .enumerate()
            .map(|(k, c)| Record {
                tick: k as u64,
                id: 4,
                action: Action {
                    lambda_force: 0.25,
                    lambda_torque: 1.0,
                    force_binding: *c,
                    torque_binding: all[(k + 1) % all.len()],
                    certified: k != 3,
                    saturated: k == 5,
                },
            })
            .collect();
        let clock = TickClock::new(0.01).unwrap();
        let m = safety_report_msg(&clock, 4, 100, &records);
        assert_eq!(safety_records(&m), Ok(records));
        let text = include_str!("../../msgs/msg/SafetyAction.msg");
        for (name, c) in [
            ("AGENT", Constraint::Agent(0)),
            ("OBSTACLE", Constraint::Obstacle(0)),
            ("BOUNDARY", Constraint::Boundary),
            ("EDGE", Constraint::Edge(0)),
            ("REACH", Constraint::Reach),
            ("PITCH", Constraint::Pitch),
            ("UNDEFINED", Constraint::Undefined),
        ] {
            assert!(
                text.contains(&format!("uint8 {name}={}", c.code().0)),
                "{name} is not {} in SafetyAction.msg",
                c.code().0
            );
        }
        let mut bad = m.clone();
        bad.actions[1].force_limit = 99;
        assert!(safety_records(&bad)
            .unwrap_err()
            .contains("unknown constraint code 99"));
        let mut bad = m;
        bad.actions[0].lambda_torque = f64::NAN;
        assert!(safety_records(&bad).unwrap_err().contains("lambda_torque"));
    }
}
