//! `agent_node --scenario FILE --id ID` (ROS 2 node `/agent_<id>`): one agent of the formation.
//!
//! It knows only the scenario (its own parameters, its edges, the static map) and what it
//! receives. Per control tick k it reads every agent's state from `/world/states`, applies its
//! sensing model (inside `formation_core::control`), computes its gradient terms
//! `grad_{x_t} phi_me`, sends each agent t it senses its term on `/agent_<t>/incoming_terms`
//! (even an empty one, so t knows it has this agent's answer) and all of them on
//! `/agent_<id>/gradient_terms` (for tools and the recorder), sums its own term and those on its
//! own `incoming_terms` from every active agent that senses it, and publishes u_i on
//! `/agent_<id>/wrench` (`geometry_msgs/WrenchStamped`, stamped with the tick's time).
//!
//! `lockstep`: one tick at a time, each input of exactly tick k. `realtime`: on its own timer
//! (the control period), with the newest data. The protocol is in docs/distributed.md.

use anyhow::Result;
use clap::Parser;
use formation_core::control::{self, Gradient, GradientTerm, Observation};
use formation_core::controller::Controller;
use formation_core::safety::{Limits, Neighbour};
use formation_core::safety_log::Record;
use formation_core::{AgentId, Scenario};
use formation_msgs::formation_msgs::{
    AgentState as StateMsg, AgentStates, GradientTerms, NodeStatus, SafetyReport,
};
use formation_msgs::geometry_msgs::WrenchStamped;
use inbox::Inbox;
use log::{debug, error, info, warn};
use ros_shell::names::{self, agent_topic};
use ros_shell::node::{self as nd, exit, ClockMode};
use ros_shell::params::ParamStore;
use ros_shell::ros_args::RosArgs;
use ros_shell::stats::Phases;
use ros_shell::{hex, qos, GuidPrefix, Pub, Shell, Sub, TickClock};
use std::collections::{BTreeMap, HashMap};
use std::path::PathBuf;
use std::time::{Duration, Instant};

mod inbox;
mod params;

#[derive(Parser, Debug)]
#[command(
    name = "agent_node",
    about = "One agent of the distributed formation run (ROS 2 node /agent_<id>)"
)]
struct Args {
    /// Scenario file (YAML); the same file the world runs.
    #[arg(long)]
    scenario: PathBuf,
    /// This agent's id in the scenario.
    #[arg(long)]
    id: AgentId,
    /// lockstep | realtime (must match the world's).
    #[arg(long, default_value = "lockstep")]
    clock: ClockMode,
    /// DDS domain (default: ROS_DOMAIN_ID, else 0).
    #[arg(long)]
    domain: Option<u16>,
    /// Seconds to wait at start-up for every endpoint this agent needs to be discovered.
    #[arg(long, default_value = "60", value_parser = nd::seconds)]
    startup_timeout: Duration,
    /// Seconds without the awaited gradient terms of another agent before it counts as lost.
    #[arg(long, default_value = "10", value_parser = nd::seconds)]
    tick_timeout: Duration,
    /// Realtime: another agent's gradient terms older than this many ticks (relative to the
    /// state this agent computes from) are left out of the sum.
    #[arg(long, default_value_t = 5)]
    max_terms_age: u64,
    /// Run a scenario that fails validation.
    #[arg(long)]
    allow_infeasible: bool,
    /// Testing only: corrupt one outgoing message, `KIND@TICK` with KIND one of nan-u, inf-u,
    /// huge-u (u_i times 1e12), nan-terms, or kill (SIGKILL itself when the states of TICK are
    /// in) (repeatable). Shows what the others do about it.
    #[arg(long, hide = true, value_parser = parse_fault)]
    inject_fault: Vec<Fault>,
}

/// A deliberately corrupted outgoing message (`--inject-fault`, for the fault tests).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Fault {
    NanU(u64),
    InfU(u64),
    HugeU(u64),
    NanTerms(u64),
    Kill(u64),
}

fn parse_fault(text: &str) -> Result<Fault, String> {
    let (kind, tick) = text
        .split_once('@')
        .ok_or_else(|| format!("{text:?}: expected KIND@TICK"))?;
    let tick: u64 = tick
        .parse()
        .map_err(|e| format!("{text:?}: tick {tick:?}: {e}"))?;
    Ok(match kind {
        "nan-u" => Fault::NanU(tick),
        "inf-u" => Fault::InfU(tick),
        "huge-u" => Fault::HugeU(tick),
        "nan-terms" => Fault::NanTerms(tick),
        "kill" => Fault::Kill(tick),
        _ => {
            return Err(format!(
                "{text:?}: unknown fault {kind:?} (nan-u, inf-u, huge-u, nan-terms, kill)"
            ))
        }
    })
}

fn main() {
    ros_shell::one_malloc_arena();
    ros_shell::init_logging();
    ros_shell::install_signal_handlers();
    // `--ros-args ...` (what `ros2 launch` adds) goes to ros_shell, the rest to clap.
    let (argv, ros) = nd::command_line();
    let args = Args::parse_from(argv);
    let run = ros
        .map_err(|e| Abort::BadInput(format!("{e:#}")))
        .and_then(|ros| run(&args, ros));
    let code = match run {
        Ok(code) => code,
        Err(Abort::BadInput(msg)) => {
            error!("{msg}");
            exit::BAD_INPUT
        }
        Err(Abort::Failed(msg)) => {
            error!("{msg}");
            exit::RUN_FAILED
        }
        Err(Abort::Interrupted(sig)) => {
            info!("agent_{}: stopped by signal {sig}", args.id);
            exit::INTERRUPTED
        }
    };
    std::process::exit(code);
}

enum Abort {
    BadInput(String),
    Failed(String),
    Interrupted(i32),
}

impl From<anyhow::Error> for Abort {
    fn from(e: anyhow::Error) -> Self {
        Abort::Failed(format!("{e:#}"))
    }
}

/// How a run loop ended without error.
enum End {
    /// The world announced DONE.
    Done,
    /// The world announced FAILED (it reports the reason itself).
    WorldFailed(String),
}

struct AgentNode {
    s: Scenario,
    clock: TickClock,
    mode: ClockMode,
    me: AgentId,
    name: String,
    /// My index in `s.agents`.
    idx: usize,
    ids: Vec<AgentId>,
    /// `/agent_<me>/gradient_terms`: every term of a tick in one message, for tools and the
    /// recorder (no agent reads it).
    terms_pub: Pub<GradientTerms>,
    /// Per agent (in `s.agents` order; None for me): `/agent_<t>/incoming_terms`, where the
    /// terms addressed to t go, if t is in my audience at that tick.
    to_pubs: Vec<Option<Pub<GradientTerms>>>,
    wrench_pub: Pub<WrenchStamped>,
    status_pub: Pub<NodeStatus>,
    /// `/world/states`: every agent's state of a tick, in `s.agents` order.
    states_sub: Sub<AgentStates>,
    /// `/agent_<me>/incoming_terms`: the terms addressed to me, one message per sender.
    incoming: Sub<GradientTerms>,
    /// Every other agent's id.
    others: Vec<AgentId>,
    world_status: Sub<NodeStatus>,
    /// Ticks at which the potential was undefined (fail-safe wrench).
    fail_safe_ticks: u64,
    last_tick: u64,
    /// What this agent accepts from the wire, and the count of what it refused.
    inbox: Inbox,
    /// `--inject-fault`.
    faults: Vec<Fault>,
    /// Since when the world names another process as this agent's controller.
    not_controller_since: Option<Instant>,
    /// Other agents whose terms are overdue (reported once each until they come back).
    overdue: std::collections::BTreeSet<AgentId>,
    /// Wall time per phase of the tick loop (the `STATS` line).
    phases: Phases,
    /// Terms messages sent again because their tick did not advance (lockstep).
    terms_resent: u64,
    /// My last u: sent again when the world sends the states of that tick again (a lockstep
    /// tick that stalls, or the realtime start).
    last_u: Option<WrenchStamped>,
    /// u messages sent again.
    u_resent: u64,
    /// How many agents keep a line to me from the start (the handshake waits for their
    /// writers; the others open theirs when they come near).
    lines_to_me: usize,
    /// Lines to other agents opened during the run (they came near, [`AgentNode::open_lines`]).
    lines_opened: u64,
    /// When my samples of a stalled lockstep tick go again (cycle: my terms sent -> the next
    /// tick's states).
    resend: nd::Resend,
    /// My controller: Theorem 1 and, with law `safe`, the sampled-data law and safety layer.
    controller: Controller,
    /// Every agent's safety-layer planning constants (what my layer needs of a neighbour).
    limits: Vec<Limits>,
    /// What my safety layer did, for the end-of-run report.
    safety: Vec<Record>,
    /// Ticks the layer could not certify (it braked).
    uncertified: u64,
    /// `/safety_reports`, created once the handshake is done (an endpoint created during the
    /// start-up flood of many participants risks RustDDS's deadlock; docs/distributed.md).
    safety_pub: Option<Pub<SafetyReport>>,
    report_sent: bool,
    /// Ticks I answered.
    answered: u64,
    /// Last field: dropped after every publisher and subscription above.
    sh: Shell,
}

fn run(args: &Args, ros: RosArgs) -> Result<i32, Abort> {
    let s = nd::load_scenario(&args.scenario, args.allow_infeasible)
        .map_err(|e| Abort::BadInput(format!("{e:#}")))?;
    let Some(idx) = s.index_of(args.id) else {
        let ids: Vec<String> = s.agents.iter().map(|a| a.id.to_string()).collect();
        return Err(Abort::BadInput(format!(
            "agent id {} is not in scenario {:?} (ids: {})",
            args.id,
            s.name,
            ids.join(", ")
        )));
    };
    let clock = TickClock::new(s.control_period).map_err(|e| Abort::BadInput(format!("{e:#}")))?;
    let domain = match args.domain {
        Some(d) => d,
        None => ros_shell::domain_id_from_env().map_err(|e| Abort::BadInput(format!("{e:#}")))?,
    };
    // Parameters: seeded from the scenario and the flags, then `--ros-args` overrides.
    let params = params::agent_params(args, &s, idx, domain, &ros)
        .map_err(|e| Abort::BadInput(format!("{e:#}")))?;
    let startup_timeout = Duration::from_secs_f64(params.f64("startup_timeout"));
    let tick_timeout = Duration::from_secs_f64(params.f64("tick_timeout"));
    let max_terms_age = params.i64("max_terms_age") as u64;
    let mut node = AgentNode::new(s, clock, args.clock, args.id, idx, domain, ros, params)?;
    node.faults = args.inject_fault.clone();
    info!(
        "{}: scenario {:?}, clock {}, domain {}",
        node.name, node.s.name, node.mode, domain
    );
    let result = node
        .handshake(startup_timeout)
        .and_then(|()| {
            node.safety_pub = Some(node.sh.publisher(names::SAFETY_REPORTS, qos::control())?);
            Ok(())
        })
        .and_then(|()| match node.mode {
            ClockMode::Lockstep => node.lockstep(tick_timeout, startup_timeout),
            ClockMode::Realtime => node.realtime(tick_timeout, startup_timeout, max_terms_age),
        });
    node.report_counters();
    match result {
        Ok(End::Done) => {
            node.send_safety_report();
            info!(
                "{}: done after tick {}; fail-safe wrench on {} ticks; {} terms and {} u messages sent again; {} lines opened during the run",
                node.name, node.last_tick, node.fail_safe_ticks, node.terms_resent, node.u_resent, node.lines_opened
            );
            node.publish_status(NodeStatus::DONE, node.last_tick, "done");
            node.linger();
            Ok(exit::OK)
        }
        Ok(End::WorldFailed(msg)) => {
            error!("{}: the world failed: {msg}", node.name);
            node.publish_status(
                NodeStatus::DONE,
                node.last_tick,
                "stopped: the world failed",
            );
            node.linger();
            Ok(exit::RUN_FAILED)
        }
        Err(Abort::Interrupted(sig)) => {
            node.publish_status(
                NodeStatus::FAILED,
                node.last_tick,
                format!("stopped by signal {sig}"),
            );
            node.linger();
            Err(Abort::Interrupted(sig))
        }
        Err(Abort::Failed(msg)) => {
            node.publish_status(NodeStatus::FAILED, node.last_tick, msg.clone());
            node.linger();
            Err(Abort::Failed(format!("{}: {msg}", node.name)))
        }
        Err(Abort::BadInput(msg)) => {
            node.publish_status(NodeStatus::FAILED, node.last_tick, msg.clone());
            node.linger();
            Err(Abort::BadInput(format!("{}: {msg}", node.name)))
        }
    }
}

/// My terms of the lockstep tick in progress, sent again while that tick does not advance:
/// `incoming_terms` is best-effort ([`qos::best_effort`]), and a lost sample would otherwise hold
/// the tick until `--tick-timeout`. A receiver that already has them drops the copy.
struct Outstanding {
    tick: u64,
    /// (index of the target in `s.agents`, the message).
    msgs: Vec<(usize, GradientTerms)>,
    first_sent: Instant,
    sent_at: Instant,
}

/// The terms samples of one lockstep tick: source -> every (writer, message) that came.
type Received = HashMap<AgentId, Vec<(GuidPrefix, GradientTerms)>>;

/// Lockstep phases of one tick.
enum Phase {
    /// Waiting for the states of the tick.
    States,
    /// Terms published; waiting for the other agents' terms.
    Terms {
        own: Vec<GradientTerm>,
        failed: bool,
        /// Whose terms belong to this tick's sum (they sense me, and are active).
        senders: Vec<AgentId>,
    },
}

impl AgentNode {
    #[allow(clippy::too_many_arguments)]
    fn new(
        s: Scenario,
        clock: TickClock,
        mode: ClockMode,
        me: AgentId,
        idx: usize,
        domain: u16,
        ros: RosArgs,
        params: ParamStore,
    ) -> Result<AgentNode> {
        let ids: Vec<AgentId> = s.agents.iter().map(|a| a.id).collect();
        let mut sh = Shell::with_ros_args(&names::agent_node(me), domain, ros, Some(params))?;
        let terms_pub = sh.publisher(&agent_topic(me, names::GRADIENT_TERMS), qos::control())?;
        let wrench_pub = sh.publisher(&agent_topic(me, names::WRENCH), qos::control())?;
        let status_pub = sh.publisher(&agent_topic(me, names::STATUS), qos::control())?;
        // Best-effort reader of a reliable writer: no ACKNACK per tick (qos::best_effort).
        let states_sub = sh.subscription(names::WORLD_STATES, qos::best_effort())?;
        // Lines to the agents near me now; the others' open when they come near.
        let obs0 = nd::initial_observations(&s);
        let lines_to_me = (0..ids.len())
            .filter(|&j| j != idx && nd::contacts(&s, j, &obs0).contains(&idx))
            .count();
        let mut to_pubs: Vec<Option<Pub<GradientTerms>>> = ids.iter().map(|_| None).collect();
        for t in nd::contacts(&s, idx, &obs0) {
            to_pubs[t] = Some(sh.publisher(
                &agent_topic(ids[t], names::INCOMING_TERMS),
                qos::best_effort(),
            )?);
        }
        let incoming =
            sh.subscription(&agent_topic(me, names::INCOMING_TERMS), qos::best_effort())?;
        let others: Vec<AgentId> = ids.iter().copied().filter(|&id| id != me).collect();
        let world_status = sh.subscription(names::WORLD_STATUS, qos::control())?;
        let controller = Controller::new(&s, &s.agents[idx]);
        let limits = s.agents.iter().map(|a| Limits::new(&s, a)).collect();
        Ok(AgentNode {
            controller,
            limits,
            safety: Vec::new(),
            uncertified: 0,
            safety_pub: None,
            report_sent: false,
            answered: 0,
            s,
            clock,
            mode,
            me,
            name: sh.fully_qualified_name(),
            idx,
            ids,
            sh,
            terms_pub,
            to_pubs,
            wrench_pub,
            status_pub,
            states_sub,
            incoming,
            others,
            world_status,
            fail_safe_ticks: 0,
            last_tick: 0,
            inbox: Inbox::default(),
            faults: Vec::new(),
            not_controller_since: None,
            overdue: Default::default(),
            phases: Phases::new(&["wait_states", "terms", "wait_terms", "u"]),
            terms_resent: 0,
            lines_to_me,
            lines_opened: 0,
            last_u: None,
            u_resent: 0,
            resend: nd::Resend::default(),
        })
    }

    fn publish_status(&self, state: u8, tick: u64, message: impl Into<String>) {
        let m = nd::status_msg(&self.clock, &self.name, self.me, state, tick, message);
        if let Err(e) = self.status_pub.publish(m) {
            warn!("{e:#}");
        }
    }

    /// Gives the reliable status sample a moment to reach the world before the participant
    /// goes away.
    fn linger(&mut self) {
        let deadline = Instant::now() + Duration::from_millis(300);
        while Instant::now() < deadline {
            let _ = self.sh.wait_until(deadline);
        }
    }

    fn check_stop(&self) -> Result<(), Abort> {
        if ros_shell::stop_requested() {
            return Err(Abort::Interrupted(ros_shell::stop_signal()));
        }
        Ok(())
    }

    /// The world's status: `Some(end)` when it announced the end of the run.
    fn poll_world(&mut self) -> Result<Option<End>, Abort> {
        for (m, writer) in self.world_status.take_all_from()? {
            if !self.inbox.world_status(writer) {
                continue; // not the world's process: a rogue cannot end the run
            }
            match m.state {
                NodeStatus::DONE => return Ok(Some(End::Done)),
                NodeStatus::FAILED => return Ok(Some(End::WorldFailed(m.message))),
                NodeStatus::STARTING | NodeStatus::RUNNING => {
                    if let Some(mode) = m.message.strip_prefix("clock=") {
                        if mode != self.mode.as_str() {
                            return Err(Abort::Failed(format!(
                                "the world runs clock {mode}, this agent was started with --clock {}",
                                self.mode
                            )));
                        }
                    }
                }
                _ => {}
            }
        }
        Ok(None)
    }

    /// Start-up: READY once every endpoint this agent needs is discovered.
    fn handshake(&mut self, timeout: Duration) -> Result<(), Abort> {
        self.publish_status(NodeStatus::STARTING, 0, "");
        let t0 = Instant::now();
        let mut last_report = Instant::now();
        let mut last_check = Instant::now() - Duration::from_secs(1);
        loop {
            self.check_stop()?;
            if let Some(end) = self.poll_world()? {
                return Err(Abort::Failed(match end {
                    End::Done => "the world ended the run before this agent was ready".into(),
                    End::WorldFailed(m) => {
                        format!("the world failed before this agent was ready: {m}")
                    }
                }));
            }
            // Reading the discovery database copies every endpoint of every participant: often
            // at first, then less.
            let every = if t0.elapsed() < Duration::from_secs(2) {
                50
            } else {
                250
            };
            if last_check.elapsed() < Duration::from_millis(every) {
                self.sh.wait(Duration::from_millis(20))?;
                continue;
            }
            last_check = Instant::now();
            let missing = self.handshake_missing();
            if missing.is_empty() {
                self.publish_status(NodeStatus::READY, 0, "");
                self.sh.started();
                info!(
                    "{}: READY after {:.2} s",
                    self.name,
                    t0.elapsed().as_secs_f64()
                );
                return Ok(());
            }
            if t0.elapsed() > timeout {
                return Err(Abort::Failed(format!(
                    "start-up timed out after {:.0} s, not discovered: {}",
                    timeout.as_secs_f64(),
                    missing.join("; ")
                )));
            }
            if last_report.elapsed() > Duration::from_secs(5) {
                last_report = Instant::now();
                info!("{}: waiting for: {}", self.name, missing.join("; "));
                self.publish_status(
                    NodeStatus::STARTING,
                    0,
                    format!("waiting for: {}", missing.join("; ")),
                );
            }
            self.sh.wait(Duration::from_millis(50))?;
        }
    }

    fn handshake_missing(&self) -> Vec<String> {
        let d = self.sh.discovery();
        let mut missing = Vec::new();
        let r = |t: String| self.sh.resolve(&t);
        let t = r(names::WORLD_STATES.to_string());
        if d.writer_count(&t) < 1 {
            missing.push(format!("writer of {t}"));
        }
        for &id in &self.others {
            let t = r(agent_topic(id, names::INCOMING_TERMS));
            if d.reader_count(&t) < 1 {
                missing.push(format!("reader of {t}"));
            }
        }
        let t = r(agent_topic(self.me, names::INCOMING_TERMS));
        let c = d.writer_count(&t);
        if c < self.lines_to_me {
            missing.push(format!("writers of {t}: {c} of {}", self.lines_to_me));
        }
        for leaf in [names::WRENCH, names::STATUS] {
            let t = r(agent_topic(self.me, leaf));
            if d.reader_count(&t) < 1 {
                missing.push(format!("reader of {t}"));
            }
        }
        let t = r(names::WORLD_STATUS.to_string());
        if d.writer_count(&t) < 1 {
            missing.push(format!("writer of {t}"));
        }
        missing
    }

    /// This agent's terms for a full set of states (`states` in `s.agents` order). A state
    /// with a non-finite number, or a potential that is undefined, gives the fail-safe wrench.
    fn compute_terms(
        &mut self,
        tick: u64,
        states: &[StateMsg],
        obs: &[Observation],
    ) -> (Vec<GradientTerm>, bool) {
        let err = if inbox::all_finite(states) {
            let own = nd::state_of(&states[self.idx]);
            let (terms, err) = control::agent_terms(&self.s, self.me, &own.x, obs);
            match err {
                None => return (terms, false),
                Some(e) => format!("potential undefined ({e})"),
            }
        } else {
            "a state with a NaN or infinite number".to_string()
        };
        if self.fail_safe_ticks == 0 {
            warn!("{}: tick {tick}: {err}; fail-safe wrench", self.name);
        }
        self.fail_safe_ticks += 1;
        (Vec::new(), true)
    }

    /// My wrench for tick k from the tick's states (`states[i]` of agent i, `None` where
    /// missing) and the terms addressed to me (mine first, any order; summed in ascending
    /// source id), through my controller: Theorem 1, then the safety layer (law `safe`) against
    /// the agents I sense. `others_age`: the mean age of the other agents' terms [ticks].
    /// What the layer did is kept for the end-of-run report.
    fn command(
        &mut self,
        k: u64,
        states: &[Option<&StateMsg>],
        mut terms: Vec<GradientTerm>,
        failed: bool,
        others_age: f64,
    ) -> nalgebra::Vector6<f64> {
        let Some(own_msg) = states[self.idx] else {
            return nalgebra::Vector6::zeros();
        };
        let own = nd::state_of(own_msg);
        let params = &self.s.agents[self.idx];
        let grad = (!failed && nd::state_is_finite(own_msg)).then(|| {
            terms.retain(|t| t.target == self.me);
            let own_term = terms
                .iter()
                .find(|t| t.source == self.me)
                .map_or(nalgebra::Vector6::zeros(), |t| t.grad);
            Gradient {
                total: control::total_gradient(self.me, &terms),
                own: own_term,
                others_age,
            }
        });
        // The agents I sense, by the sensing model itself (what my potential used).
        let obs: Vec<Observation> = states
            .iter()
            .flatten()
            .map(|m| nd::observation_of(m))
            .collect();
        let sensed: Vec<usize> = control::sensed(params, &own.x, &obs)
            .iter()
            .filter_map(|o| self.s.index_of(o.id))
            .collect();
        let neighbours: Vec<Neighbour<'_>> = sensed
            .iter()
            .filter_map(|&j| {
                states[j].map(|m| Neighbour {
                    params: &self.s.agents[j],
                    limits: self.limits[j],
                    state: nd::state_of(m),
                })
            })
            .collect();
        let outcome = self
            .controller
            .command(&self.s, params, &own, grad.as_ref(), &neighbours);
        if let Some(r) = Record::of(k, self.me, &outcome) {
            if !r.action.certified && self.uncertified == 0 {
                warn!(
                    "{}: tick {k}: the safety layer could not certify the step ({}); braking",
                    self.name,
                    r.action.force_binding.map_or("-".into(), |c| c.key())
                );
            }
            if !r.action.certified {
                self.uncertified += 1;
            }
            self.safety.push(r);
        }
        outcome.u
    }

    /// Sends my safety-layer records of the run to the world (once), when I have answered the
    /// last tick of the run or the run ended.
    fn send_safety_report(&mut self) {
        if self.report_sent {
            return;
        }
        self.report_sent = true;
        let m = nd::safety_report_msg(&self.clock, self.me, self.answered, &self.safety);
        let Some(publisher) = &self.safety_pub else {
            warn!(
                "{}: safety report not sent: no publisher (start-up did not finish)",
                self.name
            );
            return;
        };
        match publisher.publish(m) {
            Ok(()) => info!(
                "{}: safety report sent: {} ticks answered, the layer acted on {} of them",
                self.name,
                self.answered,
                self.safety.iter().filter(|r| r.acted()).count()
            ),
            Err(e) => warn!("{}: safety report not sent: {e:#}", self.name),
        }
    }

    /// Publishes my terms of tick k: to each agent of my audience (the ones I sense) its own
    /// on its `incoming_terms`, even when it is empty (so it knows it has my answer), and all
    /// of them on my `gradient_terms` for tools (`--inject-fault nan-terms@k` corrupts them).
    /// Returns what went to each target, to send again if needed.
    fn publish_terms(
        &mut self,
        k: u64,
        own: &[GradientTerm],
        obs: &[Observation],
    ) -> Result<Vec<(usize, GradientTerms)>, Abort> {
        if self.faults.contains(&Fault::Kill(k)) {
            warn!(
                "{}: tick {k}: --inject-fault kill: SIGKILL to myself",
                self.name
            );
            // SAFETY: plain syscalls on this process.
            unsafe {
                libc::kill(libc::getpid(), libc::SIGKILL);
            }
        }
        let corrupt = self.faults.contains(&Fault::NanTerms(k));
        if corrupt {
            warn!("{}: tick {k}: injecting NaN gradient terms", self.name);
        }
        self.open_lines(k, obs)?;
        let mut sent = Vec::new();
        for t in nd::audience(&self.s, self.idx, obs) {
            let target = self.ids[t];
            let mine: Vec<GradientTerm> =
                own.iter().filter(|x| x.target == target).copied().collect();
            let mut m = nd::terms_msg(&self.clock, k, self.me, &mine);
            if corrupt {
                m.terms.push(formation_msgs::formation_msgs::GradientTerm {
                    target,
                    grad: [f64::NAN; 6],
                });
            }
            sent.push((t, m));
        }
        self.send_terms(&sent)?;
        self.terms_pub
            .publish(nd::terms_msg(&self.clock, k, self.me, own))?;
        Ok(sent)
    }

    /// Opens a line (a writer on its `incoming_terms`) to every agent that has come near
    /// ([`nd::contacts`]) and has none yet. Discovery matches it within milliseconds, long
    /// before the agent is sensed; a term sent before the match is lost and sent again (the
    /// topic is best-effort, lockstep resends, realtime sends every tick).
    fn open_lines(&mut self, k: u64, obs: &[Observation]) -> Result<(), Abort> {
        for t in nd::contacts(&self.s, self.idx, obs) {
            if self.to_pubs[t].is_none() {
                let topic = agent_topic(self.ids[t], names::INCOMING_TERMS);
                self.to_pubs[t] = Some(self.sh.publisher(&topic, qos::best_effort())?);
                debug!("{}: tick {k}: line opened to {topic}", self.name);
                self.lines_opened += 1;
            }
        }
        Ok(())
    }

    /// Each (target index, message) on that target's `incoming_terms`.
    fn send_terms(&self, msgs: &[(usize, GradientTerms)]) -> Result<(), Abort> {
        for (t, m) in msgs {
            if let Some(p) = &self.to_pubs[*t] {
                p.publish(m.clone())?;
            }
        }
        Ok(())
    }

    /// Sends my terms of the tick in progress again once [`nd::Resend::after`] has passed
    /// since the last send. Returns how long until the next resend is due.
    fn resend_due(&mut self, o: &mut Outstanding) -> Result<Duration, Abort> {
        let after = self.resend.after();
        if o.sent_at.elapsed() >= after {
            self.send_terms(&o.msgs)?;
            self.terms_resent += o.msgs.len() as u64;
            o.sent_at = Instant::now();
        }
        Ok(after.saturating_sub(o.sent_at.elapsed()))
    }

    /// The agents (ids) whose terms addressed to me belong to tick k's sum: those that sense
    /// me and that the world lists active.
    fn senders(&self, st: &[StateMsg], obs: &[Observation]) -> Vec<AgentId> {
        nd::senders_to(&self.s, self.idx, obs)
            .into_iter()
            .filter(|&j| st[j].active)
            .map(|j| self.ids[j])
            .collect()
    }

    /// Publishes u_i of tick k (`--inject-fault nan-u@k` etc. corrupt it).
    fn publish_u(&mut self, k: u64, u: &nalgebra::Vector6<f64>) -> Result<(), Abort> {
        let mut u = *u;
        for f in &self.faults {
            let bad = match *f {
                Fault::NanU(t) if t == k => f64::NAN,
                Fault::InfU(t) if t == k => f64::INFINITY,
                Fault::HugeU(t) if t == k => u[0] * 1e12 + 1e12,
                _ => continue,
            };
            warn!("{}: tick {k}: injecting a corrupt u ({bad})", self.name);
            u[0] = bad;
        }
        let m = nd::wrench_msg(&self.clock, k, &u);
        self.wrench_pub.publish(m.clone())?;
        self.last_u = Some(m);
        self.last_tick = k;
        self.answered += 1;
        if k + 1 >= self.s.ticks() {
            self.send_safety_report();
        }
        Ok(())
    }

    /// The world sent the states of tick k again, a tick I have answered: my u may be what
    /// was lost, so it goes again.
    fn resend_u(&mut self, k: u64) -> Result<(), Abort> {
        if let Some(m) = self.last_u.as_ref().filter(|_| self.last_tick == k) {
            self.wrench_pub.publish(m.clone())?;
            self.u_resent += 1;
        }
        Ok(())
    }

    /// Whether this process may answer tick k: not when the world names another process as
    /// this agent's controller while it is active (two processes claim this id). That other
    /// process may be a killed one the world has not yet counted lost, so this one waits
    /// `tick_timeout` plus 2 s before it gives up with an error.
    fn may_answer(&mut self, st: &StateMsg, tick_timeout: Duration) -> Result<bool, Abort> {
        let c = st.controller;
        let other = st.active && c != GuidPrefix::default() && c != self.sh.own_prefix();
        if !other {
            if self.not_controller_since.take().is_some() {
                info!(
                    "{}: the world accepts this process now (tick {})",
                    self.name, st.tick
                );
            }
            return Ok(true);
        }
        let since = *self.not_controller_since.get_or_insert_with(|| {
            warn!(
                "{}: the world accepts u for agent {} from another process ({}); waiting up to {:.0} s for it to be counted lost",
                self.name,
                self.me,
                hex(&c),
                (tick_timeout + Duration::from_secs(2)).as_secs_f64()
            );
            Instant::now()
        });
        if since.elapsed() > tick_timeout + Duration::from_secs(2) {
            return Err(Abort::BadInput(format!(
                "two processes claim agent id {}: the world accepts participant {} and rejects this one ({}); is another agent_node --id {} running on ROS domain {}?",
                self.me,
                hex(&c),
                hex(&self.sh.own_prefix()),
                self.me,
                self.sh.domain_id()
            )));
        }
        Ok(false)
    }

    /// Reads `/world/states` through the inbox; `put(i, state)` for each agent of each
    /// accepted sample.
    fn read_states(&mut self, mut put: impl FnMut(usize, StateMsg)) -> Result<(), Abort> {
        for (m, writer) in self.states_sub.take_all_from()? {
            if self.inbox.states(&self.ids, &m, writer) {
                for (i, st) in m.states.into_iter().enumerate() {
                    put(i, st);
                }
            }
        }
        Ok(())
    }

    /// Reads my `incoming_terms` through the inbox.
    fn read_terms(
        &mut self,
        mut put: impl FnMut(AgentId, GuidPrefix, GradientTerms),
    ) -> Result<(), Abort> {
        for (m, writer) in self.incoming.take_all_from()? {
            if self.inbox.incoming(self.me, &self.others, &m) {
                put(m.source, writer, m);
            }
        }
        Ok(())
    }

    /// Logs once when an active agent's terms stop coming, and once when they come back.
    fn note_overdue(&mut self, id: AgentId, overdue: bool, what: &str) {
        if overdue && self.overdue.insert(id) {
            warn!("{}: {what}: going on without the terms of /agent_{id} (the world decides whether it is lost)", self.name);
        } else if !overdue && self.overdue.remove(&id) {
            info!("{}: the terms of /agent_{id} come again", self.name);
        }
    }

    /// End of run: what was refused, in the log and the `STATS` line.
    fn report_counters(&self) {
        let c = &self.inbox.counters;
        if c.total() > 0 {
            warn!(
                "{}: refused or degraded: {}",
                self.name,
                serde_json::to_string(c).unwrap_or_default()
            );
        }
        ros_shell::stats::print_line(
            &self.name,
            self.last_tick + 1,
            &self.phases,
            serde_json::json!({
                "inbox": c,
                "fail_safe_ticks": self.fail_safe_ticks,
                "terms_resent": self.terms_resent,
                "u_resent": self.u_resent,
                "lines_opened": self.lines_opened,
                "safety_acted": self.safety.iter().filter(|r| r.acted()).count(),
                "safety_uncertified": self.uncertified,
            }),
        );
    }

    /// Lockstep: each tick, all states of tick k -> my terms -> the terms of tick k of every
    /// agent the world counts active -> u. An agent whose terms do not come within
    /// `tick_timeout` is left out of that tick (the world then counts it lost and stops
    /// listing it as active); when the world has moved past a tick this agent still works on
    /// (it was counted lost), the agent joins the newest tick.
    fn lockstep(
        &mut self,
        tick_timeout: Duration,
        startup_timeout: Duration,
    ) -> Result<End, Abort> {
        let n = self.ids.len();
        let mut states: BTreeMap<u64, Vec<Option<StateMsg>>> = BTreeMap::new();
        let mut terms: BTreeMap<u64, Received> = BTreeMap::new();
        let mut k: u64 = 0;
        let mut started = false;
        let mut phase = Phase::States;
        let mut phase_start = Instant::now();
        let mut lap = Instant::now();
        let mut outstanding: Option<Outstanding> = None;
        loop {
            self.check_stop()?;
            let floor = k;
            let mut stale = 0;
            let mut asked_again = None;
            self.read_states(|i, m| {
                if m.tick >= floor {
                    let tick = m.tick;
                    states.entry(tick).or_insert_with(|| vec![None; n])[i] = Some(m);
                } else if m.tick + 1 == floor {
                    // The world sent the tick I answered last again: it still waits for a u.
                    asked_again = Some(m.tick);
                } else {
                    stale += 1;
                }
            })?;
            if let Some(t) = asked_again.filter(|_| matches!(phase, Phase::States)) {
                self.resend_u(t)?;
            }
            self.read_terms(|id, writer, m| {
                if m.tick >= floor {
                    terms
                        .entry(m.tick)
                        .or_default()
                        .entry(id)
                        .or_default()
                        .push((writer, m));
                } else if m.tick + 1 < floor {
                    // (Of the tick just answered: a copy its sender sent again, not stale.)
                    stale += 1;
                }
            })?;
            if started {
                self.inbox.counters.stale += stale;
            }
            if let Some(end) = self.poll_world()? {
                return Ok(end);
            }
            let newest_complete = states
                .iter()
                .rev()
                .find(|(_, v)| v.iter().all(Option::is_some))
                .map(|(t, _)| *t);
            let mut progressed = true;
            while progressed {
                progressed = false;
                match &phase {
                    Phase::States => {
                        let Some(kk) = newest_complete.filter(|t| *t >= k) else {
                            break;
                        };
                        k = kk;
                        if let Some(o) = outstanding.take_if(|o| o.tick < k) {
                            if o.sent_at == o.first_sent {
                                self.resend.note_cycle(o.first_sent.elapsed());
                            }
                        }
                        if !started {
                            // The wait for the first states is start-up, not a tick's cost.
                            lap = Instant::now();
                        }
                        started = true;
                        states.retain(|&t, _| t >= k);
                        terms.retain(|&t, _| t >= k);
                        self.phases.lap(0, &mut lap);
                        let Some((next, sent)) = self.start_tick(k, &states[&k], tick_timeout)?
                        else {
                            // Another process answers for this agent: not this one.
                            k += 1;
                            phase_start = Instant::now();
                            continue;
                        };
                        self.phases.lap(1, &mut lap);
                        outstanding = Some(sent);
                        phase = next;
                        phase_start = Instant::now();
                        progressed = true;
                    }
                    Phase::Terms {
                        own,
                        failed,
                        senders,
                    } => {
                        if newest_complete.is_some_and(|t| t > k) {
                            // The world stepped without my u (it counted me lost): join it.
                            self.inbox.counters.abandoned_ticks += 1;
                            phase = Phase::States;
                            progressed = true;
                            continue;
                        }
                        let st = &states[&k];
                        let limit = if k == 0 {
                            startup_timeout
                        } else {
                            tick_timeout
                        };
                        let (answers, missing) = self.answers(senders, st, terms.get(&k));
                        if !missing.is_empty() && phase_start.elapsed() <= limit {
                            break; // keep waiting
                        }
                        let got = terms.get(&k);
                        self.answer(k, st, got, own, *failed, &answers, &missing, &mut lap)?;
                        states.retain(|&t, _| t > k);
                        terms.retain(|&t, _| t > k);
                        k += 1;
                        phase = Phase::States;
                        phase_start = Instant::now();
                        progressed = true;
                    }
                }
            }
            if matches!(phase, Phase::States) {
                let limit = if started {
                    tick_timeout
                } else {
                    startup_timeout
                } + Duration::from_secs(5);
                if phase_start.elapsed() > limit {
                    return Err(Abort::Failed(format!(
                        "the world is gone: no complete set of states for tick {k} from /world within {:.1} s; this agent stops (its last u was for tick {})",
                        limit.as_secs_f64(),
                        self.last_tick
                    )));
                }
            }
            let mut wait = Duration::from_millis(100);
            if let Some(o) = outstanding.as_mut() {
                wait = wait.min(self.resend_due(o)?);
            }
            self.sh.wait(wait)?;
        }
    }

    /// Starts lockstep tick k from its complete states: my terms, computed and sent. Returns
    /// the phase that waits for the others' terms and what I sent (to send again if the tick
    /// stalls), or None when this process may not answer (see [`Self::may_answer`]).
    fn start_tick(
        &mut self,
        k: u64,
        states: &[Option<StateMsg>],
        tick_timeout: Duration,
    ) -> Result<Option<(Phase, Outstanding)>, Abort> {
        let st: Vec<StateMsg> = states
            .iter()
            .map(|m| m.clone().unwrap_or_default())
            .collect();
        if !self.may_answer(&st[self.idx], tick_timeout)? {
            return Ok(None);
        }
        // One set of observations for the terms, the audience and the senders.
        let obs: Vec<Observation> = st.iter().map(nd::observation_of).collect();
        let (own, failed) = self.compute_terms(k, &st, &obs);
        let msgs = self.publish_terms(k, &own, &obs)?;
        let now = Instant::now();
        let sent = Outstanding {
            tick: k,
            msgs,
            first_sent: now,
            sent_at: now,
        };
        let senders = self.senders(&st, &obs);
        let phase = Phase::Terms {
            own,
            failed,
            senders,
        };
        Ok(Some((phase, sent)))
    }

    /// The answer of every sender of a lockstep tick that came from its controller (as the
    /// tick's states name it), and the senders still missing.
    fn answers<'a>(
        &self,
        senders: &[AgentId],
        st: &[Option<StateMsg>],
        got: Option<&'a Received>,
    ) -> (Vec<&'a GradientTerms>, Vec<AgentId>) {
        let mut answers = Vec::new();
        let mut missing = Vec::new();
        for id in senders {
            let j = self.s.index_of(*id).unwrap_or(0);
            let c = st[j].as_ref().map(|m| m.controller).unwrap_or_default();
            let from_controller = got.and_then(|r| r.get(id)).and_then(|v| {
                v.iter()
                    .find(|(w, _)| c == GuidPrefix::default() || *w == c)
            });
            match from_controller {
                Some((_, m)) => answers.push(m),
                None => missing.push(*id),
            }
        }
        (answers, missing)
    }

    /// Answers lockstep tick k with the terms that came (the missing senders are reported and
    /// left out): my terms plus theirs -> u_i, published.
    #[allow(clippy::too_many_arguments)]
    fn answer(
        &mut self,
        k: u64,
        st: &[Option<StateMsg>],
        got: Option<&Received>,
        own: &[GradientTerm],
        failed: bool,
        answers: &[&GradientTerms],
        missing: &[AgentId],
        lap: &mut Instant,
    ) -> Result<(), Abort> {
        for id in self.others.clone() {
            self.note_overdue(id, missing.contains(&id), &format!("lockstep tick {k}"));
        }
        if !missing.is_empty() {
            self.inbox.counters.missing_terms += 1;
        }
        let mut all = own.to_vec();
        for m in answers {
            if let Some(t) = self.inbox.usable_terms(m, self.me) {
                all.extend(t);
            }
        }
        self.count_foreign_terms(got, st);
        self.phases.lap(2, lap);
        let states: Vec<Option<&StateMsg>> = st.iter().map(Option::as_ref).collect();
        let u = self.command(k, &states, all, failed, 0.0);
        self.publish_u(k, &u)?;
        self.phases.lap(3, lap);
        Ok(())
    }

    /// Counts the terms samples of a finished tick that came from a process other than the
    /// source's controller.
    fn count_foreign_terms(&mut self, got: Option<&Received>, st: &[Option<StateMsg>]) {
        for (id, v) in got.into_iter().flatten() {
            let j = self.s.index_of(*id).unwrap_or(0);
            let controller = st[j].as_ref().map(|m| m.controller).unwrap_or_default();
            for (w, _) in v {
                self.inbox.is_from_controller(w, &controller);
            }
        }
    }

    /// Realtime: driven by the newest data, with a deadline. As soon as a complete set of
    /// states of a newer tick k is in, the agent computes and publishes its terms for k; it
    /// sends u_i(k) once the terms of tick k from every other active agent are in, or half a
    /// control period after the states arrived, whichever comes first, then with the newest
    /// terms not older than `max_terms_age` ticks. When the whole pipeline fits in the period
    /// this gives the lockstep numbers; when a message is late the agent still answers on
    /// time. Another agent's terms that stop coming are left out (logged once); the world
    /// decides whether it is lost.
    fn realtime(
        &mut self,
        tick_timeout: Duration,
        startup_timeout: Duration,
        max_terms_age: u64,
    ) -> Result<End, Abort> {
        let n = self.ids.len();
        let mut latest: Vec<Option<StateMsg>> = vec![None; n];
        let mut last_state = Instant::now();
        let mut other_terms: HashMap<AgentId, (GradientTerms, Instant)> = HashMap::new();
        let period = Duration::from_nanos(self.clock.period_ns);
        let idle = period.max(Duration::from_millis(1));
        let mut late_u = 0u64;
        let mut stale_terms = 0u64;
        let started = Instant::now();
        let mut running = false;
        // The tick whose terms were published and whose u is still owed, with its deadline.
        let mut pending: Option<Pending> = None;
        let mut terms_tick: Option<u64> = None;
        // The senders of the newest tick answered (whose terms stopping is worth a warning).
        let mut last_senders: Vec<AgentId> = Vec::new();
        loop {
            self.check_stop()?;
            let mut fresh_state = false;
            let mut asked_again = None;
            self.read_states(|i, m| {
                if latest[i].as_ref().is_some_and(|old| m.tick == old.tick) {
                    asked_again = Some(m.tick);
                }
                if latest[i].as_ref().is_none_or(|old| m.tick >= old.tick) {
                    latest[i] = Some(m);
                    fresh_state = true;
                }
            })?;
            if fresh_state {
                last_state = Instant::now();
            }
            // The world sends tick 0's states again until it has a u from everyone: mine may
            // be what was lost.
            if let Some(t) = asked_again.filter(|_| pending.is_none()) {
                self.resend_u(t)?;
            }
            let mut got = Vec::new();
            self.read_terms(|id, writer, m| got.push((id, writer, m)))?;
            for (id, writer, m) in got {
                // Only the controller the world names for `id` (in its newest state).
                let j = self.s.index_of(id).unwrap_or(0);
                let controller = latest[j].as_ref().map(|s| s.controller).unwrap_or_default();
                if !self.inbox.is_from_controller(&writer, &controller) {
                    continue;
                }
                if other_terms
                    .get(&id)
                    .is_none_or(|(old, _)| m.tick >= old.tick)
                {
                    other_terms.insert(id, (m, Instant::now()));
                }
            }
            if let Some(end) = self.poll_world()? {
                if late_u > 0 || stale_terms > 0 {
                    info!(
                        "{}: realtime: {late_u} ticks answered at the deadline without every agent's terms; {stale_terms} gradient-term messages older than {max_terms_age} ticks left out",
                        self.name
                    );
                }
                return Ok(end);
            }
            // A complete set of states of one newer tick: publish my terms for it at once.
            let complete = latest.iter().all(Option::is_some)
                && latest
                    .iter()
                    .flatten()
                    .all(|m| Some(m.tick) == latest[self.idx].as_ref().map(|o| o.tick));
            if complete {
                let st: Vec<StateMsg> = latest.iter().flatten().cloned().collect();
                let k = st[self.idx].tick;
                if terms_tick.is_none_or(|t| k > t) {
                    terms_tick = Some(k);
                    running = true;
                    if let Some(old) = pending.take() {
                        // a newer tick came before the old one was answered: answer it now
                        late_u += 1;
                        self.send_realtime_u(old, &other_terms, max_terms_age, &mut stale_terms)?;
                    }
                    if self.may_answer(&st[self.idx], tick_timeout)? {
                        // One set of observations for the terms, the audience and the senders.
                        let obs: Vec<Observation> = st.iter().map(nd::observation_of).collect();
                        let (own, failed) = self.compute_terms(k, &st, &obs);
                        self.publish_terms(k, &own, &obs)?;
                        let senders = self.senders(&st, &obs);
                        last_senders.clone_from(&senders);
                        pending = Some(Pending {
                            tick: k,
                            states: st,
                            own,
                            failed,
                            senders,
                            deadline: Instant::now() + period / 2,
                        });
                    }
                }
            }
            if let Some(p) = pending.take() {
                let all_in = p
                    .senders
                    .iter()
                    .all(|id| other_terms.get(id).is_some_and(|(m, _)| m.tick >= p.tick));
                if all_in || Instant::now() >= p.deadline {
                    if !all_in {
                        late_u += 1;
                    }
                    self.send_realtime_u(p, &other_terms, max_terms_age, &mut stale_terms)?;
                } else {
                    pending = Some(p);
                }
            }
            let limit = if running {
                tick_timeout
            } else {
                startup_timeout
            } + Duration::from_secs(5);
            if last_state.elapsed() > limit && (running || started.elapsed() > limit) {
                return Err(Abort::Failed(format!(
                    "the world is gone: no new state from /world for {:.1} s; this agent stops (its last u was for tick {})",
                    limit.as_secs_f64(),
                    self.last_tick
                )));
            }
            if running {
                for id in self.others.clone() {
                    let overdue = last_senders.contains(&id)
                        && match other_terms.get(&id) {
                            Some((_, t)) => t.elapsed() > tick_timeout,
                            None => started.elapsed() > startup_timeout,
                        };
                    self.note_overdue(id, overdue, "realtime");
                }
            }
            let wake = match &pending {
                Some(p) => p.deadline,
                None => Instant::now() + idle,
            };
            self.sh.wait_until(wake)?;
        }
    }

    /// Realtime: sums my own terms and the newest terms of the other active agents addressed
    /// to me (not older than `max_terms_age` ticks) and publishes u_i for tick k.
    fn send_realtime_u(
        &mut self,
        p: Pending,
        other_terms: &HashMap<AgentId, (GradientTerms, Instant)>,
        max_terms_age: u64,
        stale_terms: &mut u64,
    ) -> Result<(), Abort> {
        let k = p.tick;
        let mut all = p.own;
        let (mut ages, mut used) = (0u64, 0u64);
        for id in &p.senders {
            let Some((m, _)) = other_terms.get(id) else {
                continue;
            };
            let age = k.saturating_sub(m.tick);
            if age <= max_terms_age {
                if let Some(t) = self.inbox.usable_terms(m, self.me) {
                    all.extend(t);
                    ages += age;
                    used += 1;
                }
            } else {
                *stale_terms += 1;
            }
        }
        let others_age = if used > 0 {
            ages as f64 / used as f64
        } else {
            0.0
        };
        let states: Vec<Option<&StateMsg>> = p.states.iter().map(Some).collect();
        let u = self.command(k, &states, all, p.failed, others_age);
        self.publish_u(k, &u)
    }
}

/// Realtime: a tick whose terms were published and whose u is still owed.
struct Pending {
    tick: u64,
    states: Vec<StateMsg>,
    own: Vec<GradientTerm>,
    failed: bool,
    /// Whose terms belong to this tick's sum.
    senders: Vec<AgentId>,
    deadline: Instant,
}
