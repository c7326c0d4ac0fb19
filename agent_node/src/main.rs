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

use agent::Agent;
use clap::Parser;
use formation_core::exchange;
use formation_core::AgentId;
use formation_msgs::formation_msgs::{
    AgentStates, GradientTerm as TermMsg, GradientTerms, NodeStatus, SafetyReport,
};
use formation_msgs::geometry_msgs::{PoseStamped, WrenchStamped};
use formation_msgs::nav_msgs::Odometry;
use log::{debug, error, info, warn};
use protocol::{Abort, Action, Outbox, Protocol};
use ros_shell::convert as cv;
use ros_shell::names::{self, agent_topic};
use ros_shell::node::{self as nd, ClockMode, NodeArgs};
use ros_shell::process::exit;
use ros_shell::ros_args::RosArgs;
use ros_shell::{qos, Pub, Shell, Sub, TickClock};
use source::StateSource;
use std::time::{Duration, Instant};

mod agent;
mod inbox;
mod params;
mod protocol;
mod source;
mod startup;

#[derive(Parser, Debug)]
#[command(
    name = "agent_node",
    about = "One agent of the distributed formation run (ROS 2 node /agent_<id>)"
)]
struct Args {
    #[command(flatten)]
    node: NodeArgs,
    /// This agent's id in the scenario.
    #[arg(long)]
    id: AgentId,
    /// Realtime: another agent's gradient terms older than this many ticks (relative to the
    /// state this agent computes from) are left out of the sum.
    #[arg(long, default_value_t = 5)]
    max_terms_age: u64,
    /// Realtime: when another body's newest state is more than this many ticks older than
    /// this agent's own (that body stopped publishing, or its samples are refused), the agent
    /// brakes (the fail-safe wrench: gravity compensation and damping) instead of computing
    /// from it, until it is fresh again.
    #[arg(long, default_value_t = 5)]
    max_state_age: u64,
    /// Where the bodies' states come from: `world` (`/world/states`), `odometry`
    /// (`nav_msgs/Odometry` per body on `/agent_<j>/odom`) or `pose` (`geometry_msgs/PoseStamped`
    /// per body on `/agent_<j>/pose`, velocities estimated); the last two realtime only
    /// (docs/distributed.md, "State sources").
    #[arg(long, value_enum, default_value = "world")]
    state_source: StateSource,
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
        Err(abort) => {
            match &abort {
                Abort::BadInput(msg) | Abort::Failed(msg) => error!("{msg}"),
                Abort::Interrupted(sig) => info!("agent_{}: stopped by signal {sig}", args.id),
            }
            abort.exit_code()
        }
    };
    std::process::exit(code);
}

/// How a run loop ended without error.
enum End {
    /// The world announced DONE.
    Done,
    /// The world announced FAILED (it reports the reason itself).
    WorldFailed(String),
}

/// The agent's DDS endpoints, and what goes out on them ([`Outbox`]).
struct Wire {
    clock: TickClock,
    mode: ClockMode,
    me: AgentId,
    ids: Vec<AgentId>,
    name: String,
    /// `/agent_<me>/gradient_terms`: every term of a tick in one message, for tools and the
    /// recorder (no agent reads it).
    terms_pub: Pub<GradientTerms>,
    /// Per agent (in `s.agents` order; None for me): `/agent_<t>/incoming_terms`, where the
    /// terms addressed to t go, once a line to t is open.
    to_pubs: Vec<Option<Pub<GradientTerms>>>,
    wrench_pub: Pub<WrenchStamped>,
    status_pub: Pub<NodeStatus>,
    /// `/world/states`: every agent's state of a tick, in `s.agents` order (read and dropped
    /// with a per-body source: the world's handshake counts its readers).
    states_sub: Sub<AgentStates>,
    /// `--state-source`, and with a per-body source its subscriptions and observers.
    source: StateSource,
    odom_subs: Vec<Sub<Odometry>>,
    pose_subs: Vec<Sub<PoseStamped>>,
    bodies: Option<source::Bodies>,
    /// `/agent_<me>/incoming_terms`: the terms addressed to me, one message per sender.
    incoming: Sub<GradientTerms>,
    world_status: Sub<NodeStatus>,
    /// `/safety_reports`, created once the handshake is done (an endpoint created during the
    /// start-up flood of many participants risks RustDDS's deadlock; docs/distributed.md).
    safety_pub: Option<Pub<SafetyReport>>,
    report_sent: bool,
    /// `--inject-fault`.
    faults: Vec<Fault>,
    /// My last u, sent again when the world sends the states of that tick again.
    last_u: Option<WrenchStamped>,
    /// u messages sent again.
    u_resent: u64,
    /// How many agents keep a line to me from the start (the handshake waits for their
    /// writers; the others open theirs when they come near).
    lines_to_me: usize,
    /// Lines to other agents opened during the run (they came near).
    lines_opened: u64,
    /// Last field: dropped after every publisher and subscription above.
    sh: Shell,
}

fn run(args: &Args, ros: RosArgs) -> Result<i32, Abort> {
    let bad = |e: anyhow::Error| Abort::BadInput(format!("{e:#}"));
    let s = args.node.load().map_err(bad)?;
    let Some(idx) = s.index_of(args.id) else {
        let ids: Vec<String> = s.agents.iter().map(|a| a.id.to_string()).collect();
        return Err(Abort::BadInput(format!(
            "agent id {} is not in scenario {:?} (ids: {})",
            args.id,
            s.name,
            ids.join(", ")
        )));
    };
    let clock = TickClock::new(s.control_period).map_err(bad)?;
    let domain = args.node.domain().map_err(bad)?;
    // Parameters: seeded from the scenario and the flags, then `--ros-args` overrides.
    let (params, set) = params::agent_params(args, &s, idx, domain, &ros).map_err(bad)?;
    let sh = Shell::with_ros_args(&names::agent_node(args.id), domain, ros, Some(params))?;
    if args.state_source != StateSource::World && args.node.clock != ClockMode::Realtime {
        return Err(Abort::BadInput(format!(
            "--state-source {:?} runs realtime only (a per-body source has no lockstep tick): \
             add --clock realtime",
            args.state_source
        )));
    }
    let mut wire = Wire::new(sh, &s, clock, args.node.clock, idx)?;
    wire.use_source(args.state_source, &s, idx)?;
    wire.faults = args.inject_fault.clone();
    let mut a = Agent::new(
        s,
        clock,
        idx,
        wire.name.clone(),
        wire.sh.own_prefix(),
        domain,
    );
    info!(
        "{}: scenario {:?}, clock {}, domain {}",
        wire.name, a.s.name, wire.mode, domain
    );
    let mut proto = None;
    let result = wire.handshake(&mut a, set.timeouts.startup).and_then(|()| {
        wire.safety_pub = Some(
            wire.sh
                .publisher(names::SAFETY_REPORTS, qos::control_writer())?,
        );
        let p = proto.insert(Protocol::new(
            wire.mode,
            set.timeouts,
            set.max_terms_age,
            set.max_state_age,
            &a,
            Instant::now(),
        ));
        wire.drive(&mut a, p)
    });
    wire.report_counters(&a, proto.as_ref());
    let (state, status, outcome) = match result {
        Ok(End::Done) => {
            wire.send_safety_report(&a);
            info!(
                "{}: done after tick {}; fail-safe wrench on {} ticks; {} terms and {} u messages sent again; {} lines opened during the run",
                wire.name,
                a.last_tick,
                a.fail_safe_ticks,
                proto.as_ref().map_or(0, Protocol::terms_resent),
                wire.u_resent,
                wire.lines_opened
            );
            (NodeStatus::DONE, "done".to_string(), Ok(exit::OK))
        }
        Ok(End::WorldFailed(msg)) => {
            error!("{}: the world failed: {msg}", wire.name);
            (
                NodeStatus::DONE,
                "stopped: the world failed".to_string(),
                Ok(exit::RUN_FAILED),
            )
        }
        Err(Abort::Interrupted(sig)) => (
            NodeStatus::FAILED,
            format!("stopped by signal {sig}"),
            Err(Abort::Interrupted(sig)),
        ),
        Err(Abort::Failed(msg)) => (
            NodeStatus::FAILED,
            msg.clone(),
            Err(Abort::Failed(format!("{}: {msg}", wire.name))),
        ),
        Err(Abort::BadInput(msg)) => (
            NodeStatus::FAILED,
            msg.clone(),
            Err(Abort::BadInput(format!("{}: {msg}", wire.name))),
        ),
    };
    wire.publish_status(state, a.last_tick, status);
    wire.linger();
    outcome
}

/// Every new sample of each body's subscription (`subs[j]` is body j's), through its observer,
/// into the protocol.
fn feed<M>(
    subs: &[Sub<M>],
    sample_of: fn(&M) -> formation_core::observe::Sample,
    bodies: &mut source::Bodies,
    p: &mut Protocol,
) -> Result<(), Abort>
where
    M: formation_msgs::RosMessage,
{
    for (j, sub) in subs.iter().enumerate() {
        for m in sub.take_all()? {
            if let Some(st) = bodies.observe(j, &sample_of(&m)) {
                p.on_body(j, st, Instant::now());
            }
        }
    }
    Ok(())
}

fn check_stop() -> Result<(), Abort> {
    if ros_shell::stop_requested() {
        return Err(Abort::Interrupted(ros_shell::stop_signal()));
    }
    Ok(())
}

impl Wire {
    /// The endpoints of agent `s.agents[idx]`: lines to the agents near it now; the others'
    /// open when they come near.
    fn new(
        mut sh: Shell,
        s: &formation_core::Scenario,
        clock: TickClock,
        mode: ClockMode,
        idx: usize,
    ) -> anyhow::Result<Wire> {
        let ids: Vec<AgentId> = s.agents.iter().map(|a| a.id).collect();
        let me = ids[idx];
        let terms_pub = sh.publisher(
            &agent_topic(me, names::GRADIENT_TERMS),
            qos::control_writer(),
        )?;
        let wrench_pub = sh.publisher(&agent_topic(me, names::WRENCH), qos::control_writer())?;
        let status_pub = sh.publisher(&agent_topic(me, names::STATUS), qos::control_writer())?;
        // Best-effort reader of a reliable writer: no ACKNACK per tick (qos::best_effort).
        let states_sub = sh.subscription(names::WORLD_STATES, qos::best_effort())?;
        let obs0 = exchange::initial_observations(s);
        let lines_to_me = (0..ids.len())
            .filter(|&j| j != idx && exchange::contacts(s, j, &obs0).contains(&idx))
            .count();
        let mut to_pubs: Vec<Option<Pub<GradientTerms>>> = ids.iter().map(|_| None).collect();
        for t in exchange::contacts(s, idx, &obs0) {
            to_pubs[t] = Some(sh.publisher(
                &agent_topic(ids[t], names::INCOMING_TERMS),
                qos::best_effort(),
            )?);
        }
        let incoming =
            sh.subscription(&agent_topic(me, names::INCOMING_TERMS), qos::best_effort())?;
        let world_status = sh.subscription(names::WORLD_STATUS, qos::control())?;
        Ok(Wire {
            clock,
            mode,
            me,
            ids,
            name: sh.fully_qualified_name(),
            terms_pub,
            to_pubs,
            wrench_pub,
            status_pub,
            states_sub,
            source: StateSource::World,
            odom_subs: Vec::new(),
            pose_subs: Vec::new(),
            bodies: None,
            incoming,
            world_status,
            safety_pub: None,
            report_sent: false,
            faults: Vec::new(),
            last_u: None,
            u_resent: 0,
            lines_to_me,
            lines_opened: 0,
            sh,
        })
    }

    /// With a per-body source: its subscriptions and observers.
    fn use_source(
        &mut self,
        source: StateSource,
        s: &formation_core::Scenario,
        idx: usize,
    ) -> anyhow::Result<()> {
        self.source = source;
        let Some(leaf) = source.leaf() else {
            return Ok(());
        };
        for &id in &self.ids.clone() {
            let t = agent_topic(id, leaf);
            if source == StateSource::Pose {
                self.pose_subs
                    .push(self.sh.subscription(&t, qos::best_effort())?);
            } else {
                self.odom_subs
                    .push(self.sh.subscription(&t, qos::best_effort())?);
            }
        }
        self.bodies = Some(source::Bodies::for_source(source, s, idx, self.clock));
        Ok(())
    }

    /// Every body's new samples into the protocol (a per-body source).
    fn take_bodies(&mut self, p: &mut Protocol) -> Result<(), Abort> {
        let Some(bodies) = self.bodies.as_mut() else {
            return Ok(());
        };
        feed(&self.odom_subs, cv::sample_of_odometry, bodies, p)?;
        feed(&self.pose_subs, cv::sample_of_pose_stamped, bodies, p)
    }

    /// The run: samples from DDS into the protocol, its actions out, until the world ends it
    /// (or, with a per-body source, until this agent answered the run's last tick).
    fn drive(&mut self, a: &mut Agent, p: &mut Protocol) -> Result<End, Abort> {
        loop {
            check_stop()?;
            for (m, writer) in self.states_sub.take_all_from()? {
                if self.source == StateSource::World {
                    p.on_states(a, m, writer, Instant::now());
                }
            }
            self.take_bodies(p)?;
            for (m, writer) in self.incoming.take_all_from()? {
                p.on_terms(a, m, writer, Instant::now());
            }
            if let Some(end) = self.poll_world(a)? {
                p.report(a);
                return Ok(end);
            }
            let wake = p.advance(a, Instant::now(), self)?;
            if a.answered > 0 && a.last_tick + 1 >= a.s.ticks() {
                self.send_safety_report(a);
                if self.source != StateSource::World {
                    p.report(a);
                    return Ok(End::Done);
                }
            }
            self.sh.wait_until(wake)?;
        }
    }

    fn publish_status(&self, state: u8, tick: u64, message: impl Into<String>) {
        let m = cv::status_msg(&self.clock, &self.name, self.me, state, tick, message);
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

    /// The world's status: `Some(end)` when it announced the end of the run.
    fn poll_world(&mut self, a: &mut Agent) -> Result<Option<End>, Abort> {
        for (m, writer) in self.world_status.take_all_from()? {
            if !a.inbox.world_status(writer) {
                continue; // not the world's process: a rogue cannot end the run
            }
            match m.state {
                NodeStatus::DONE => return Ok(Some(End::Done)),
                NodeStatus::FAILED => return Ok(Some(End::WorldFailed(m.message))),
                NodeStatus::STARTING | NodeStatus::RUNNING => match cv::clock_of_status(&m) {
                    Ok(Some(mode)) if mode != self.mode => {
                        return Err(Abort::Failed(format!(
                            "the world runs clock {mode}, this agent was started with --clock {}",
                            self.mode
                        )));
                    }
                    Ok(_) => {}
                    Err(code) => {
                        return Err(Abort::Failed(format!(
                            "the world announces clock code {code}, which this agent does not \
                             know (1 lockstep, 2 realtime): is it another version?"
                        )));
                    }
                },
                _ => {}
            }
        }
        Ok(None)
    }

    /// Sends my safety-layer records of the run to the world (once), when I have answered the
    /// last tick of the run or the run ended.
    fn send_safety_report(&mut self, a: &Agent) {
        if self.report_sent {
            return;
        }
        self.report_sent = true;
        let m = cv::safety_report_msg(&self.clock, self.me, a.answered, &a.safety);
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
                a.answered,
                a.safety.iter().filter(|r| r.acted()).count()
            ),
            Err(e) => warn!("{}: safety report not sent: {e:#}", self.name),
        }
    }

    /// End of run: what was refused, in the log and the `STATS` line.
    fn report_counters(&self, a: &Agent, p: Option<&Protocol>) {
        let c = &a.inbox.counters;
        if c.total() > 0 {
            warn!(
                "{}: refused or degraded: {}",
                self.name,
                serde_json::to_string(c).unwrap_or_default()
            );
        }
        ros_shell::stats::print_line(
            &self.name,
            a.last_tick + 1,
            &a.phases,
            serde_json::json!({
                "inbox": c,
                "fail_safe_ticks": a.fail_safe_ticks,
                "stalled_ticks": a.stalled_ticks,
                "terms_resent": p.map_or(0, Protocol::terms_resent),
                "u_resent": self.u_resent,
                "lines_opened": self.lines_opened,
                "source_refused": self.bodies.as_ref().map_or(0, source::Bodies::refused_total),
                "safety_acted": a.safety.iter().filter(|r| r.acted()).count(),
                "safety_uncertified": a.uncertified,
            }),
        );
    }

    /// Opens a line (a writer on its `incoming_terms`) to every agent in `contacts` that has
    /// none yet. Discovery matches it within milliseconds, long before the agent is sensed; a
    /// term sent before the match is lost and sent again (the topic is best-effort, lockstep
    /// resends, realtime sends every tick).
    fn open_lines(&mut self, k: u64, contacts: &[usize]) -> Result<(), Abort> {
        for &t in contacts {
            if self.to_pubs[t].is_none() {
                let topic = agent_topic(self.ids[t], names::INCOMING_TERMS);
                self.to_pubs[t] = Some(self.sh.publisher(&topic, qos::best_effort())?);
                debug!("{}: tick {k}: line opened to {topic}", self.name);
                self.lines_opened += 1;
            }
        }
        Ok(())
    }

    /// Each (target index, message) on that target's `incoming_terms`
    /// (`--inject-fault nan-terms@k` corrupts them).
    fn send_terms(&self, k: u64, msgs: Vec<(usize, GradientTerms)>) -> Result<(), Abort> {
        let corrupt = self.faults.contains(&Fault::NanTerms(k));
        for (t, mut m) in msgs {
            if corrupt {
                m.terms.push(TermMsg {
                    target: self.ids[t],
                    grad: [f64::NAN; 6],
                });
            }
            if let Some(p) = &self.to_pubs[t] {
                p.publish(m)?;
            }
        }
        Ok(())
    }

    /// Publishes u_i of tick k (`--inject-fault nan-u@k` etc. corrupt it).
    fn publish_u(&mut self, k: u64, mut u: nalgebra::Vector6<f64>) -> Result<(), Abort> {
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
        let m = cv::wrench_msg(&self.clock, k, &u);
        self.wrench_pub.publish(m.clone())?;
        if let Some(b) = self.bodies.as_mut() {
            b.hold(&u); // what my own body gets from now on (a pose source's model)
        }
        self.last_u = Some(m);
        Ok(())
    }
}

impl Outbox for Wire {
    fn act(&mut self, action: Action) -> Result<(), Abort> {
        match action {
            Action::Terms {
                tick,
                to,
                all,
                contacts,
            } => {
                if self.faults.contains(&Fault::Kill(tick)) {
                    warn!(
                        "{}: tick {tick}: --inject-fault kill: SIGKILL to myself",
                        self.name
                    );
                    // SAFETY: plain syscalls on this process.
                    unsafe {
                        libc::kill(libc::getpid(), libc::SIGKILL);
                    }
                }
                if self.faults.contains(&Fault::NanTerms(tick)) {
                    warn!("{}: tick {tick}: injecting NaN gradient terms", self.name);
                }
                self.open_lines(tick, &contacts)?;
                self.send_terms(tick, to)?;
                self.terms_pub.publish(all)?;
            }
            Action::TermsAgain { tick, to } => self.send_terms(tick, to)?,
            Action::U { tick, u } => self.publish_u(tick, u)?,
            Action::UAgain { tick } => {
                let again = self
                    .last_u
                    .as_ref()
                    .filter(|m| self.clock.tick_of(m.header.stamp) == Some(tick));
                if let Some(m) = again {
                    self.wrench_pub.publish(m.clone())?;
                    self.u_resent += 1;
                }
            }
        }
        Ok(())
    }
}
