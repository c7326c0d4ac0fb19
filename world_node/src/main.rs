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
//! Progress goes to stderr as `PROGRESS tick ticks t max_edge_error ticks_per_s` lines
//! (`ros_shell::process::Progress`; the launcher reads them) besides the log.

use anyhow::{Context as _, Result};
use clap::Parser;
use formation_core::run::{Mode, RunMeta};
use formation_core::summary::Summary;
use formation_core::{AgentId, Scenario, World};
use formation_msgs::formation_msgs::{
    AgentState as StateMsg, AgentStates, NodeStatus, SafetyReport,
};
use formation_msgs::geometry_msgs::WrenchStamped;
use formation_msgs::nav_msgs::Odometry;
use formation_msgs::rosgraph_msgs::Clock;
use log::{error, info, warn};
use protocol::{Abort, Action, Outbox, Protocol, Session, Status};
use publish::Listeners;
use ros_shell::convert as cv;
use ros_shell::names::{self, agent_topic};
use ros_shell::node::{self as nd, ClockMode, NodeArgs};
use ros_shell::params::ParamStore;
use ros_shell::process::{self, exit};
use ros_shell::ros_args::RosArgs;
use ros_shell::{qos, GuidPrefix, Pub, Shell, Sub, TickClock};
use roster::{Offer, Roster};
use std::cell::RefCell;
use std::collections::HashMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};

mod membership;
mod params;
mod protocol;
mod publish;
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
    /// Serve the run live on the Foxglove WebSocket protocol at HOST:PORT (docs/live.md).
    #[arg(long, value_name = "HOST:PORT")]
    live: Option<String>,
    /// With `--live`, lockstep: the real-time factor the run is held to (simulated time <=
    /// X * wall time), so that a viewer can follow it; 0 = as fast as possible.
    #[arg(long, value_name = "X", default_value_t = formation_record::live::DEFAULT_RATE)]
    live_rate: f64,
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
    let (params, mut set) = params::world_params(args, &s, domain, &ros).map_err(bad)?;
    if args.live.is_some() && args.node.clock == ClockMode::Lockstep {
        // `--live-rate X`: at most X / control_period ticks per second (the lockstep pacing
        // of `max_rate`; the slower of the two wins).
        let x = formation_record::live::check_rate(args.live_rate).map_err(|e| bad(e.into()))?;
        if x > 0.0 {
            let live = x / s.control_period;
            set.max_rate = if set.max_rate > 0.0 {
                set.max_rate.min(live)
            } else {
                live
            };
        }
    }
    let roster = Roster::new(
        &s.agents.iter().map(|a| a.id).collect::<Vec<_>>(),
        set.max_wrench,
    );
    let mut session = Session::new(World::new(&s), roster);
    let mut node = WorldNode::new(s, clock, args.node.clock, domain, ros, params)?;
    let outputs = formation_record::node::Outputs {
        record: args.record.clone(),
        live: args.live.clone(),
    };
    if outputs.any() {
        let rec = formation_record::node::WorldRecorder::open_outputs(
            &outputs,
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
        .handshake(&mut session, set.timeouts.startup)
        .and_then(|()| {
            node.safety_sub = Some(
                node.sh
                    .subscription(names::SAFETY_REPORTS, qos::control())?,
            );
            node.hold(&session, set.start_delay)?;
            let start = Instant::now();
            let p = proto.insert(Protocol::new(
                args.node.clock,
                set.timeouts,
                set.max_rate,
                set.max_u_age,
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
        Err(abort) => {
            let code = abort.exit_code();
            let msg = match abort {
                Abort::Interrupted(sig) => format!("/world stopped by signal {sig}"),
                Abort::Failed(m) | Abort::BadInput(m) => m,
            };
            error!("{msg}");
            node.finish(&session, 0, NodeStatus::FAILED, msg);
            Ok(code)
        }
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
            state_pubs.push(sh.publisher(&agent_topic(id, names::STATE), qos::state_writer())?);
            odom_pubs.push(sh.publisher(&agent_topic(id, names::ODOM), qos::tools())?);
            // Best-effort reader of a reliable writer: no ACKNACK per u (qos::best_effort).
            wrench_subs.push(sh.subscription(&agent_topic(id, names::WRENCH), qos::best_effort())?);
            status_subs.push(sh.subscription(&agent_topic(id, names::STATUS), qos::control())?);
        }
        let states_pub = sh.publisher(names::WORLD_STATES, qos::control_writer())?;
        let clock_pub = sh.publisher(names::CLOCK, qos::tools())?;
        let status_pub = sh.publisher(names::WORLD_STATUS, qos::control_writer())?;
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

    fn check_stop(&self) -> Result<(), Abort> {
        if ros_shell::stop_requested() {
            return Err(Abort::Interrupted(ros_shell::stop_signal()));
        }
        Ok(())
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

    /// The run: wrench samples judged by the roster into the protocol, lost agents noticed, the
    /// protocol's actions out, until every tick is stepped.
    fn drive(&mut self, session: &mut Session, p: &mut Protocol) -> Result<(), Abort> {
        self.publish_status(NodeStatus::RUNNING, 0, "");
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
                // Agents on a per-body source (`agent_node --state-source odometry`) read the
                // bodies' odometry instead: its samples of the stalled tick go again too.
                self.publish_odometry_again(&session.w)?;
            }
            Action::ScanDuplicates => self.scan_for_duplicates(session),
        }
        Ok(())
    }
}
