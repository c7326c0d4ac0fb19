//! `world_node` (ROS 2 node `/world`): owns the rigid bodies of every agent.
//!
//! Per control tick k it publishes every agent's exact state (`/agent_<i>/state`,
//! `formation_msgs/AgentState`), its odometry for tools (`/agent_<i>/odom`, `nav_msgs/Odometry`)
//! and `/clock` (`rosgraph_msgs/Clock`), receives every u_i (`/agent_<i>/wrench`,
//! `geometry_msgs/WrenchStamped` stamped with the tick's time), integrates one control period
//! with the spec monitor, and at the end writes `summary.json`, `summary.txt` and
//! `trajectory.csv` into `--out`.
//!
//! Clock modes: `lockstep` steps only when every u_i of tick k has arrived; `realtime` steps on
//! the wall clock, holding the last u_i of each agent. The protocol is in docs/distributed.md.
//!
//! Progress goes to stderr as `PROGRESS tick ticks t max_edge_error` lines (the launcher reads
//! them) besides the log.

use anyhow::{Context as _, Result};
use clap::Parser;
use formation_core::run::{Mode, RunMeta};
use formation_core::safety_log::{Record, SafetyLog};
use formation_core::summary::Summary;
use formation_core::{AgentId, Scenario, World};
use formation_msgs::formation_msgs::{
    AgentState as StateMsg, AgentStates, NodeStatus, SafetyReport,
};
use formation_msgs::geometry_msgs::WrenchStamped;
use formation_msgs::nav_msgs::Odometry;
use formation_msgs::rosgraph_msgs::Clock;
use log::{error, info, warn};
use protocol::{Abort, Action, Outbox, Protocol, Session, Status, Timeouts};
use ros_shell::convert as cv;
use ros_shell::names::{self, agent_topic};
use ros_shell::node::{self as nd, ClockMode, NodeArgs};
use ros_shell::params::ParamStore;
use ros_shell::process::{self, exit};
use ros_shell::ros_args::RosArgs;
use ros_shell::{hex, qos, GuidPrefix, Pub, Shell, Sub, TickClock};
use roster::{Offer, Roster};
use std::cell::RefCell;
use std::collections::HashMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};

mod params;
mod protocol;
mod roster;
mod viz;

#[derive(Parser, Debug)]
#[command(
    name = "world_node",
    about = "The world of the distributed formation run (ROS 2 node /world)"
)]
struct Args {
    #[command(flatten)]
    node: NodeArgs,
    /// Output folder for the run (summary.json, summary.txt, trajectory.csv, safety.csv,
    /// scenario.yaml; created if missing).
    #[arg(long)]
    out: PathBuf,
    /// Realtime: the newest u_i of an agent is held for at most this many ticks; an older one
    /// (the agent is late) is replaced by the fail-safe wrench (gravity compensation and
    /// damping) until a fresh one arrives.
    #[arg(long, default_value_t = 5)]
    max_u_age: u64,
    /// Record every topic of the run into this MCAP file (docs/recording.md).
    #[arg(long)]
    record: Option<PathBuf>,
}

fn main() {
    ros_shell::one_malloc_arena();
    ros_shell::init_logging();
    ros_shell::install_signal_handlers();
    // `--ros-args ...` (what `ros2 launch` adds) goes to ros_shell, the rest to clap.
    let (argv, ros) = nd::command_line();
    let args = Args::parse_from(argv);
    let run = ros
        .map_err(|e| anyhow::Error::new(BadInput(format!("{e:#}"))))
        .and_then(|ros| run(&args, ros));
    let code = match run {
        Ok(code) => code,
        Err(e) => {
            error!("{e:#}");
            if e.downcast_ref::<BadInput>().is_some() {
                exit::BAD_INPUT
            } else {
                exit::RUN_FAILED
            }
        }
    };
    std::process::exit(code);
}

#[derive(Debug)]
struct BadInput(String);
impl std::fmt::Display for BadInput {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}
impl std::error::Error for BadInput {}

/// The world's DDS endpoints, the tools' topics and the recorder.
struct WorldNode {
    s: Scenario,
    clock: TickClock,
    mode: ClockMode,
    ids: Vec<AgentId>,
    /// `/world/states`: every state of a tick in one message, for the agents.
    states_pub: Pub<AgentStates>,
    /// `/agent_<i>/state`: the same, one per agent, for tools.
    state_pubs: Vec<Pub<StateMsg>>,
    odom_pubs: Vec<Pub<Odometry>>,
    clock_pub: Pub<Clock>,
    status_pub: Pub<NodeStatus>,
    wrench_subs: Vec<Sub<WrenchStamped>>,
    status_subs: Vec<Sub<NodeStatus>>,
    /// Latest status of each agent.
    agent_status: Vec<Option<NodeStatus>>,
    /// The process that sent each agent's first READY: its controller at tick 0.
    ready_from: Vec<Option<GuidPrefix>>,
    /// Remote participant -> node name, learnt from who writes which topic.
    participants: HashMap<GuidPrefix, String>,
    /// `--record`: the MCAP recorder (and its gradient-term subscriptions).
    rec: Option<formation_record::node::WorldRecorder>,
    /// `/tf`, `/world/markers`, `/diagnostics`.
    viz: RefCell<viz::Viz>,
    /// The per-tick tool topics (`/agent_<i>/state` x N, `/agent_<i>/odom` x N, `/clock`,
    /// `/tf`) and whether each has a reader.
    tool_topics: Vec<String>,
    listeners: Listeners,
    /// Rejected wrenches logged so far (the log is rate-limited).
    warned_rejects: u64,
    /// The last `/world/states` sample, sent again while its tick does not advance (the agents
    /// read it best-effort, [`qos::best_effort`]).
    last_states: Option<AgentStates>,
    /// When the run's first tick went out, and the last `PROGRESS` line.
    t0: Instant,
    last_progress: Instant,
    /// `/safety_reports`: each agent's safety-layer record, read at the end of the run; created
    /// once the handshake is done (not in the start-up flood, docs/distributed.md).
    safety_sub: Option<Sub<SafetyReport>>,
    /// Last field: dropped after every publisher and subscription above.
    sh: Shell,
}

fn run(args: &Args, ros: RosArgs) -> Result<i32> {
    let bad = |e: anyhow::Error| BadInput(format!("{e:#}"));
    let s = args.node.load().map_err(bad)?;
    let clock = TickClock::new(s.control_period).map_err(bad)?;
    let domain = args.node.domain().map_err(bad)?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create output folder {}", args.out.display()))?;
    // Parameters: seeded from the scenario and the flags, then `--ros-args` overrides.
    let params = params::world_params(args, &s, domain, &ros).map_err(bad)?;
    let timeouts = Timeouts {
        startup: Duration::from_secs_f64(params.f64("startup_timeout")),
        tick: Duration::from_secs_f64(params.f64("tick_timeout")),
    };
    let max_u_age = params.i64("max_u_age") as u64;
    let max_rate = params.f64("max_rate");
    let start_delay = Duration::from_secs_f64(params.f64("start_delay"));
    let roster = Roster::new(
        &s.agents.iter().map(|a| a.id).collect::<Vec<_>>(),
        params.f64("max_wrench"),
    );
    let mut session = Session::new(World::new(&s), roster);
    let mut node = WorldNode::new(s, clock, args.node.clock, domain, ros, params)?;
    if let Some(path) = &args.record {
        let rec = formation_record::node::WorldRecorder::open(
            path,
            &node.s,
            args.node.clock,
            &mut node.sh,
        )?;
        node.rec = Some(rec);
    }
    info!(
        "/world: scenario {:?}, {} agents, {} ticks of {} s, clock {}, domain {}",
        node.s.name,
        node.ids.len(),
        node.s.ticks(),
        node.s.control_period,
        args.node.clock,
        domain
    );
    let mut proto = None;
    let result = node
        .handshake(&mut session, timeouts.startup)
        .and_then(|()| {
            node.safety_sub = Some(
                node.sh
                    .subscription(names::SAFETY_REPORTS, qos::control())?,
            );
            node.hold(&session, start_delay)?;
            let start = Instant::now();
            let p = proto.insert(Protocol::new(
                args.node.clock,
                timeouts,
                max_rate,
                max_u_age,
                &session,
                start,
            ));
            node.drive(&mut session, p)?;
            Ok(start.elapsed())
        });
    if let Some(Protocol::Realtime(p)) = &proto {
        p.report(&session);
    }
    let states_resent = proto.as_ref().map_or(0, Protocol::states_resent);
    match result {
        Ok(wall) => {
            let w = &session.w;
            if let Some(rec) = &node.rec {
                rec.complete_terms(&mut node.sh, args.node.clock, Duration::from_secs(2));
            }
            let ticks_per_s = w.tick() as f64 / wall.as_secs_f64();
            let safety = node.collect_safety_reports(&session, Duration::from_secs(3));
            let w = &session.w;
            let mut summary = Summary::of(
                w,
                RunMeta {
                    mode: Mode::Distributed,
                    clock: args.node.clock,
                    wall_s: wall.as_secs_f64(),
                    processes: node.ids.len() as u32 + 1,
                },
            );
            summary.faults = Some(session.roster.faults());
            summary.safety = Some(safety.summary(&node.s));
            let second_half = proto.as_ref().and_then(Protocol::second_half);
            ros_shell::stats::print_line(
                "/world",
                w.tick(),
                &session.phases,
                serde_json::json!({
                    "rejected_wrenches": session.roster.rejected_total(),
                    "states_resent": states_resent,
                    "lost": summary.faults.as_ref().map_or(0, |f| f.lost.len()),
                    "second_half_ticks": second_half.map(|h| h.0),
                    "second_half_s": second_half.map(|h| h.1),
                }),
            );
            process::write_run_folder(&args.out, &node.s, w, &safety, &summary)?;
            let table = summary.table();
            info!(
                "/world: done: {} ticks in {:.2} s ({:.0} ticks/s, {:.3} ms per tick); all specs held: {}",
                w.tick(),
                wall.as_secs_f64(),
                ticks_per_s,
                1e3 / ticks_per_s,
                summary.all_specs_held
            );
            if states_resent > 0 {
                info!(
                    "/world: /world/states sent again {} times (a tick that did not advance within {} ms or more: a sample lost on the way, or a slow agent)",
                    states_resent,
                    ros_shell::Resend::MIN.as_millis()
                );
            }
            {
                let v = node.viz.borrow();
                info!(
                    "/world: tools: {} /tf, {} /world/markers, {} /diagnostics messages; {:.3} s building and publishing them ({:.1} us per tick)",
                    v.counts[0],
                    v.counts[1],
                    v.counts[2],
                    v.spent.as_secs_f64(),
                    1e6 * v.spent.as_secs_f64() / (w.tick().max(1) as f64)
                );
            }
            println!("{table}");
            node.finish(
                &session,
                w.tick(),
                NodeStatus::DONE,
                format!("done; all_specs_held={}", summary.all_specs_held),
            );
            if let Some(rec) = node.rec.take() {
                rec.finish()?;
            }
            Ok(exit::OK)
        }
        Err(Abort::Interrupted(sig)) => {
            let msg = format!("/world stopped by signal {sig}");
            error!("{msg}");
            node.finish(&session, 0, NodeStatus::FAILED, msg);
            Ok(exit::INTERRUPTED)
        }
        Err(Abort::Failed(msg)) => {
            error!("{msg}");
            node.finish(&session, 0, NodeStatus::FAILED, msg);
            Ok(exit::RUN_FAILED)
        }
    }
}

/// Which of the world's per-tick tool topics some other process reads, from the DDS graph,
/// refreshed at most once a second (reading the graph copies every endpoint of every
/// participant). For the first second of the run every topic goes out: a tool whose readers the
/// world has not discovered yet still gets the first ticks, from the writers' history, once
/// matched (RustDDS serves a late reliable reader what its keep-last history holds).
#[derive(Default)]
struct Listeners {
    heard: Vec<bool>,
    at: Option<Instant>,
}

impl Listeners {
    /// Every topic counts as read until the first refresh, a second from now.
    fn start(&mut self, topics: usize) {
        self.heard = vec![true; topics];
        self.at = Some(Instant::now());
    }

    fn refresh(&mut self, sh: &Shell, topics: &[String]) {
        if self.heard.len() != topics.len() {
            self.start(topics.len());
        }
        if self
            .at
            .is_some_and(|t| t.elapsed() < Duration::from_secs(1))
        {
            return;
        }
        let d = sh.discovery();
        self.heard = topics.iter().map(|t| d.reader_count(t) > 0).collect();
        self.at = Some(Instant::now());
    }
}

impl WorldNode {
    fn new(
        s: Scenario,
        clock: TickClock,
        mode: ClockMode,
        domain: u16,
        ros: RosArgs,
        params: ParamStore,
    ) -> Result<WorldNode> {
        let ids: Vec<AgentId> = s.agents.iter().map(|a| a.id).collect();
        let mut sh = Shell::with_ros_args(names::WORLD_NODE, domain, ros, Some(params))?;
        let mut state_pubs = Vec::new();
        let mut odom_pubs = Vec::new();
        let mut wrench_subs = Vec::new();
        let mut status_subs = Vec::new();
        for &id in &ids {
            state_pubs.push(sh.publisher(&agent_topic(id, names::STATE), qos::control())?);
            odom_pubs.push(sh.publisher(&agent_topic(id, names::ODOM), qos::tools())?);
            // Best-effort reader of a reliable writer: no ACKNACK per u (qos::best_effort).
            wrench_subs.push(sh.subscription(&agent_topic(id, names::WRENCH), qos::best_effort())?);
            status_subs.push(sh.subscription(&agent_topic(id, names::STATUS), qos::control())?);
        }
        let states_pub = sh.publisher(names::WORLD_STATES, qos::control())?;
        let clock_pub = sh.publisher(names::CLOCK, qos::tools())?;
        let status_pub = sh.publisher(names::WORLD_STATUS, qos::control())?;
        let viz = RefCell::new(viz::Viz::new(&mut sh, &s)?);
        let n = ids.len();
        let tool_topics: Vec<String> = state_pubs
            .iter()
            .map(|p| p.topic.clone())
            .chain(odom_pubs.iter().map(|p| p.topic.clone()))
            .chain([sh.resolve(names::CLOCK), sh.resolve(names::TF)])
            .collect();
        Ok(WorldNode {
            s,
            clock,
            mode,
            ids,
            sh,
            states_pub,
            state_pubs,
            odom_pubs,
            clock_pub,
            status_pub,
            wrench_subs,
            status_subs,
            agent_status: vec![None; n],
            ready_from: vec![None; n],
            participants: HashMap::new(),
            rec: None,
            viz,
            tool_topics,
            listeners: Listeners::default(),
            warned_rejects: 0,
            last_states: None,
            t0: Instant::now(),
            last_progress: Instant::now(),
            safety_sub: None,
        })
    }

    /// The agents' safety-layer records of the run: every agent's report from its controller
    /// process, waited for up to `timeout` (agents not in the loop at the end are not waited
    /// for; whoever did not report is listed as missing).
    fn collect_safety_reports(&mut self, session: &Session, timeout: Duration) -> SafetyLog {
        let n = self.ids.len();
        let mut got: Vec<Option<Vec<Record>>> = vec![None; n];
        let deadline = Instant::now() + timeout;
        while let Some(sub) = &self.safety_sub {
            match sub.take_all_from() {
                Ok(reports) => {
                    for (m, writer) in reports {
                        let Some(i) = self.s.index_of(m.id) else {
                            warn!("/world: a safety report for unknown agent {} ignored", m.id);
                            continue;
                        };
                        if !session.roster.has_controller(i, &writer) {
                            warn!(
                                "/world: a safety report for /agent_{} from participant {}, not its controller: ignored",
                                m.id,
                                hex(&writer)
                            );
                            continue;
                        }
                        match cv::safety_records(&m) {
                            Ok(r) => got[i] = Some(r),
                            Err(e) => {
                                warn!("/world: the safety report of /agent_{} refused: {e}", m.id)
                            }
                        }
                    }
                }
                Err(e) => warn!("/world: reading safety reports: {e:#}"),
            }
            let waiting = (0..n).any(|i| got[i].is_none() && session.roster.is_active(i));
            if !waiting || Instant::now() >= deadline {
                break;
            }
            let _ = self.sh.wait(Duration::from_millis(20));
        }
        let mut log = SafetyLog::default();
        let mut lost = session
            .roster
            .faults()
            .lost
            .into_iter()
            .map(|e| e.id)
            .collect::<Vec<_>>();
        for (i, r) in got.into_iter().enumerate() {
            match r {
                Some(r) => log.merge(r),
                None => log.missing.push(self.ids[i]),
            }
        }
        // An agent that was lost and came back reports only what its last process did.
        log.missing.append(&mut lost);
        log.finish();
        if !log.missing.is_empty() {
            warn!(
                "/world: no complete safety report from {}: their counts in summary.json are what arrived",
                log.missing
                    .iter()
                    .map(|id| format!("/agent_{id}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
        log
    }

    fn publish_status(&self, state: u8, tick: u64, message: impl Into<String>) {
        let m = cv::status_msg(&self.clock, "/world", 0, state, tick, message);
        if let Some(rec) = &self.rec {
            rec.put(names::WORLD_STATUS, &m, m.header.stamp);
        }
        if let Err(e) = self.status_pub.publish(m) {
            warn!("{e:#}");
        }
    }

    fn check_stop(&self) -> Result<(), Abort> {
        if ros_shell::stop_requested() {
            return Err(Abort::Interrupted(ros_shell::stop_signal()));
        }
        Ok(())
    }

    /// Reads the agents' status topics; returns the agents that reported FAILED, with why.
    fn poll_agent_status(&mut self, session: &Session) -> Result<Vec<(usize, String)>, Abort> {
        let mut failed = Vec::new();
        for (i, sub) in self.status_subs.iter().enumerate() {
            for (m, writer) in sub.take_all_from()? {
                if let Some(rec) = &self.rec {
                    rec.put(&sub.topic, &m, m.header.stamp);
                }
                // A rejected duplicate says goodbye too: only the controller speaks for i.
                let c = session.roster.controller(i);
                if c != GuidPrefix::default() && c != writer {
                    continue;
                }
                if m.state == NodeStatus::FAILED {
                    failed.push((i, format!("{} reported FAILED: {}", m.node, m.message)));
                }
                if m.state == NodeStatus::READY {
                    self.ready_from[i].get_or_insert(writer);
                }
                self.agent_status[i] = Some(m);
            }
        }
        Ok(failed)
    }

    /// Before tick 0 an agent that fails aborts the run.
    fn poll_agent_status_or_abort(&mut self, session: &Session) -> Result<(), Abort> {
        match self.poll_agent_status(session)?.into_iter().next() {
            Some((_, msg)) => Err(Abort::Failed(msg)),
            None => Ok(()),
        }
    }

    /// Learns which remote participant is which agent (from the writers of its wrench topic);
    /// the process that said READY for an agent is its controller at tick 0.
    fn learn_participants(&mut self, session: &mut Session) {
        let d = self.sh.discovery();
        for (i, &id) in self.ids.iter().enumerate() {
            let writers = d.writer_participants(&self.sh.resolve(&agent_topic(id, names::WRENCH)));
            for p in &writers {
                self.participants.insert(*p, format!("/agent_{id}"));
            }
            match self.ready_from[i] {
                Some(p) => session.roster.pin(i, p),
                None => warn!(
                    "/world: no READY sender known for /agent_{id}; the first u decides which process is /agent_{id}"
                ),
            }
        }
    }

    /// Before tick 0, a remote agent the DDS layer lost aborts the run, naming it.
    fn check_lost(&mut self, what: &str) -> Result<(), Abort> {
        for lost in self.sh.lost_participants() {
            if let Some(name) = self.participants.get(&lost.participant) {
                return Err(Abort::Failed(format!(
                    "{name} left the DDS graph ({}) {what}",
                    lost.reason
                )));
            }
        }
        Ok(())
    }

    /// While running: the agents whose process reported FAILED or left the DDS graph, with why.
    fn gone_agents(&mut self, session: &Session) -> Result<Vec<(usize, String)>, Abort> {
        let mut gone: Vec<(usize, String)> = self.poll_agent_status(session)?;
        for lost in self.sh.lost_participants() {
            for i in 0..self.ids.len() {
                if session.roster.has_controller(i, &lost.participant) {
                    gone.push((
                        i,
                        format!("its process left the DDS graph ({})", lost.reason),
                    ));
                }
            }
        }
        Ok(gone)
    }

    /// Logs a rejected wrench (the first 20, then every 1000th).
    fn log_reject(&mut self, i: usize, offer: &Offer, k: u64) {
        let (unusable, r) = match offer {
            Offer::Unusable(r) => (true, r),
            Offer::Dropped(r) => (false, r),
            _ => return,
        };
        self.warned_rejects += 1;
        let n = self.warned_rejects;
        if n <= 20 || n.is_multiple_of(1000) {
            let what = if unusable {
                format!("unusable ({}): the body gets the fail-safe wrench", r.key())
            } else {
                format!("dropped ({})", r.key())
            };
            warn!(
                "/world: tick {k}: a wrench for /agent_{} {what} [{n} rejected so far]",
                self.ids[i]
            );
        }
    }

    /// Start-up: wait until every agent is READY (it has discovered every endpoint it needs)
    /// and this node has discovered every endpoint it needs.
    fn handshake(&mut self, session: &mut Session, timeout: Duration) -> Result<(), Abort> {
        self.publish_status(NodeStatus::STARTING, 0, cv::clock_status(self.mode));
        let t0 = Instant::now();
        let mut last_check = Instant::now() - Duration::from_secs(1);
        let mut last_report = Instant::now();
        let n = self.ids.len();
        loop {
            self.check_stop()?;
            self.sh.wait(Duration::from_millis(20))?;
            self.poll_agent_status_or_abort(session)?;
            // Reading the discovery database copies every endpoint of every participant: often
            // at first, then less (33 processes polling it every 50 ms slowed start-up).
            let every = if t0.elapsed() < Duration::from_secs(2) {
                50
            } else {
                250
            };
            if last_check.elapsed() < Duration::from_millis(every) {
                continue;
            }
            last_check = Instant::now();
            let missing = self.handshake_missing(n);
            if missing.is_empty() {
                self.learn_participants(session);
                self.sh.started();
                info!(
                    "/world: every agent is READY and discovered after {:.2} s",
                    t0.elapsed().as_secs_f64()
                );
                return Ok(());
            }
            if t0.elapsed() > timeout {
                return Err(Abort::Failed(format!(
                    "start-up timed out after {:.0} s: {}",
                    timeout.as_secs_f64(),
                    missing.join("; ")
                )));
            }
            if last_report.elapsed() > Duration::from_secs(5) {
                last_report = Instant::now();
                info!("/world: waiting for: {}", missing.join("; "));
            }
        }
    }

    /// `start_delay`: after the handshake, waits this long before tick 0 (time for tools such
    /// as `ros2 topic echo` to discover the run), still watching the agents.
    fn hold(&mut self, session: &Session, delay: Duration) -> Result<(), Abort> {
        if delay.is_zero() {
            return Ok(());
        }
        info!(
            "/world: start_delay: tick 0 in {:.1} s",
            delay.as_secs_f64()
        );
        let until = Instant::now() + delay;
        while Instant::now() < until {
            self.check_stop()?;
            self.poll_agent_status_or_abort(session)?;
            self.check_lost("before tick 0")?;
            self.sh
                .wait_until(until.min(Instant::now() + Duration::from_millis(50)))?;
        }
        Ok(())
    }

    /// What the handshake still waits for, by name.
    fn handshake_missing(&self, n: usize) -> Vec<String> {
        let d = self.sh.discovery();
        let mut missing = Vec::new();
        for (i, &id) in self.ids.iter().enumerate() {
            let name = format!("/agent_{id}");
            match &self.agent_status[i] {
                None => missing.push(format!("{name} (never heard from)")),
                Some(st) if st.state != NodeStatus::READY && st.state != NodeStatus::RUNNING => {
                    let detail = if st.message.is_empty() {
                        String::new()
                    } else {
                        format!(": {}", st.message)
                    };
                    missing.push(format!(
                        "{name} ({}{detail})",
                        NodeStatus::state_name(st.state)
                    ))
                }
                _ => {}
            }
            for leaf in [names::WRENCH, names::STATUS] {
                let t = self.sh.resolve(&agent_topic(id, leaf));
                if d.writer_count(&t) < 1 {
                    missing.push(format!("writer of {t}"));
                }
            }
        }
        let st = self.sh.resolve(names::WORLD_STATES);
        let c = d.reader_count(&st);
        if c < n {
            missing.push(format!("readers of {st}: {c} of {n}"));
        }
        if let Some(rec) = &self.rec {
            missing.extend(rec.missing(&d));
        }
        missing
    }

    fn publish_tick(&mut self, session: &Session) -> Result<(), Abort> {
        let w = &session.w;
        self.listeners.refresh(&self.sh, &self.tool_topics);
        let k = w.tick();
        let stamp = self.clock.stamp(k);
        let heard = &self.listeners.heard;
        let rec = self.rec.as_ref();
        if let Some(rec) = rec {
            rec.advance(stamp);
        }
        // The agents' input first, in one message; then the same states one per agent for
        // tools and the tool topics.
        let states: Vec<StateMsg> = self
            .ids
            .iter()
            .enumerate()
            .map(|(i, &id)| {
                cv::state_msg(
                    &self.clock,
                    k,
                    id,
                    &w.states()[i],
                    session.roster.is_active(i),
                    session.roster.controller(i),
                )
            })
            .collect();
        // The tool topics go out only while some process reads them (a check of the DDS graph
        // once a second): at 32 agents the 65 unread messages cost the world ~0.9 ms per tick.
        let n = self.ids.len();
        // A copy for the per-agent topics only when someone reads or records them.
        let per_agent = rec.is_some() || heard[..n].iter().any(|h| *h);
        let for_tools = per_agent.then(|| states.clone());
        let m = AgentStates {
            header: ros_shell::header(stamp, "world"),
            tick: k,
            states,
        };
        self.states_pub.publish(m.clone())?;
        self.last_states = Some(m);
        for (i, m) in for_tools.into_iter().flatten().enumerate() {
            if let Some(rec) = rec {
                rec.put(&self.state_pubs[i].topic, &m, stamp);
            }
            if heard[i] {
                self.state_pubs[i].publish(m)?;
            }
        }
        for (i, &id) in self.ids.iter().enumerate() {
            if !heard[n + i] && rec.is_none() {
                continue;
            }
            let st = &w.states()[i];
            let x = [st.x[0], st.x[1], st.x[2], st.x[3], st.x[4], st.x[5]];
            let v = [st.v[0], st.v[1], st.v[2], st.v[3], st.v[4], st.v[5]];
            let m = ros_shell::odometry(stamp, &format!("agent_{id}"), &x, &v);
            if let Some(rec) = rec {
                rec.put(&self.odom_pubs[i].topic, &m, stamp);
            }
            if heard[n + i] {
                self.odom_pubs[i].publish(m)?;
            }
        }
        if let Some(rec) = rec {
            rec.put(names::CLOCK, &Clock { clock: stamp }, stamp);
        }
        if heard[2 * n] {
            self.clock_pub.publish(Clock { clock: stamp })?;
        }
        // The recorder taps /tf with a reader of this participant, which the graph check
        // does not see: while recording /tf always goes out.
        let tf = heard[2 * n + 1] || rec.is_some();
        self.viz
            .borrow_mut()
            .publish(&self.sh.params, w, &self.clock, self.mode.as_str(), tf)?;
        Ok(())
    }

    fn progress(&mut self, w: &World, force: bool) {
        if !force && self.last_progress.elapsed() < Duration::from_secs(1) {
            return;
        }
        self.last_progress = Instant::now();
        let err = w.edge_errors().into_iter().fold(0.0, f64::max);
        let rate = w.tick() as f64 / self.t0.elapsed().as_secs_f64().max(1e-9);
        eprintln!(
            "PROGRESS {} {} {:.3} {:.3e} {:.0}",
            w.tick(),
            self.s.ticks(),
            w.time(),
            err,
            rate
        );
    }

    /// The run: wrench samples judged by the roster into the protocol, lost agents noticed, the
    /// protocol's actions out, until every tick is stepped.
    fn drive(&mut self, session: &mut Session, p: &mut Protocol) -> Result<(), Abort> {
        self.publish_status(NodeStatus::RUNNING, 0, cv::clock_status(self.mode));
        self.listeners.start(self.tool_topics.len());
        self.t0 = Instant::now();
        loop {
            self.check_stop()?;
            if p.listening() {
                self.take_wrenches(session, p)?;
            }
            if let Some(rec) = &self.rec {
                rec.drain_terms();
            }
            if p.before_first_step() {
                self.poll_agent_status_or_abort(session)?;
                self.check_lost("before the first tick")?;
            } else {
                for (i, why) in self.gone_agents(session)? {
                    p.on_gone(i, why);
                }
            }
            match p.advance(session, Instant::now(), self)? {
                Status::Done => {
                    self.progress(&session.w, true);
                    return Ok(());
                }
                Status::Running { wake } => {
                    self.sh.wait_until(wake)?;
                }
            }
        }
    }

    /// Reads every wrench topic and judges each sample with the roster against the ticks the
    /// protocol can use now; rejections are counted and logged, the verdicts go to the protocol.
    fn take_wrenches(&mut self, session: &mut Session, p: &mut Protocol) -> Result<(), Abort> {
        let k = session.w.tick();
        let want = p.wants(session);
        for (i, want) in want.into_iter().enumerate() {
            for (m, writer) in self.wrench_subs[i].take_all_from()? {
                let tick = self.clock.tick_of(m.header.stamp);
                let offer =
                    session
                        .roster
                        .offer(i, writer, tick, want.clone(), cv::wrench_of(&m), k);
                // The recording holds each u once: not the copies an agent sends again.
                if let Some(rec) = self.rec.as_ref().filter(|_| offer != Offer::Repeat) {
                    rec.wrench(i, &m);
                }
                self.log_reject(i, &offer, k);
                p.on_offer(session, i, offer, tick.unwrap_or(0), Instant::now());
            }
        }
        self.report_claims(session);
        Ok(())
    }

    /// Looks in the DDS graph for a second live process writing an active agent's wrench topic
    /// (a second agent_node with the same id that holds back, or a rogue that has not sent yet).
    fn scan_for_duplicates(&mut self, session: &mut Session) {
        let k = session.w.tick();
        let d = self.sh.discovery();
        for (i, &id) in self.ids.iter().enumerate() {
            if !session.roster.is_active(i) || session.roster.controller(i) == GuidPrefix::default()
            {
                continue;
            }
            for p in d.writer_participants(&self.sh.resolve(&agent_topic(id, names::WRENCH))) {
                if !self.sh.is_gone(&p) {
                    session.roster.note_other_writer(i, p, k);
                }
            }
        }
        self.report_claims(session);
    }

    /// Names each process the roster found claiming an agent beside its controller, once.
    fn report_claims(&mut self, session: &mut Session) {
        for (i, p) in session.roster.take_new_claims() {
            error!(
                "/world: two processes claim /agent_{}: participant {} writes its wrench topic beside its controller {}; only the controller's u is used (a second agent_node with the same id, a rogue publisher, or another run on ROS domain {})",
                self.ids[i],
                ros_shell::hex(&p),
                ros_shell::hex(&session.roster.controller(i)),
                self.sh.domain_id()
            );
        }
    }

    /// Announces the end and gives the agents a moment to read it (they exit on DONE/FAILED),
    /// so that the reliable status sample is delivered before this participant goes away.
    fn finish(&mut self, session: &Session, tick: u64, state: u8, message: String) {
        self.publish_status(state, tick, message);
        let deadline = Instant::now() + Duration::from_secs(3);
        while Instant::now() < deadline {
            let _ = self.sh.wait(Duration::from_millis(20));
            let _ = self.poll_agent_status(session);
            let d = self.sh.discovery();
            // Done when every agent has said goodbye or has left the graph.
            let all_gone = self.ids.iter().enumerate().all(|(i, &id)| {
                let ended = !session.roster.is_active(i)
                    || self.agent_status[i].as_ref().is_some_and(|s| {
                        s.state == NodeStatus::DONE || s.state == NodeStatus::FAILED
                    });
                ended || d.writer_count(&self.sh.resolve(&agent_topic(id, names::STATUS))) == 0
            });
            if all_gone {
                break;
            }
        }
    }
}

impl Outbox for WorldNode {
    fn act(&mut self, a: Action, session: &mut Session) -> Result<(), Abort> {
        match a {
            Action::Publish => {
                self.publish_tick(session)?;
                self.progress(&session.w, false);
            }
            Action::StatesAgain => {
                if let Some(m) = &self.last_states {
                    self.states_pub.publish(m.clone())?;
                }
            }
            Action::ScanDuplicates => self.scan_for_duplicates(session),
        }
        Ok(())
    }
}
