//! `agent_node --scenario FILE --id ID` (ROS 2 node `/agent_<id>`): one agent of the formation.
//!
//! It knows only the scenario (its own parameters, its edges, the static map) and what it
//! receives. Per control tick k it reads the states the world publishes (`/agent_<j>/state`),
//! applies its sensing model (inside `formation_core::control`), computes its gradient terms
//! `grad_{x_t} phi_me` and publishes them on `/agent_<id>/gradient_terms` (every tick, even
//! when it has only its own term), sums every term addressed to it (its own and those of
//! every other agent, from their `/agent_<j>/gradient_terms`) and publishes u_i on
//! `/agent_<id>/wrench` (`geometry_msgs/WrenchStamped`, stamped with the tick's time).
//!
//! `lockstep`: one tick at a time, each input of exactly tick k. `realtime`: on its own timer
//! (the control period), with the newest data. The protocol is in docs/distributed.md.

use anyhow::Result;
use clap::Parser;
use formation_core::control::{self, GradientTerm};
use formation_core::{AgentId, Scenario};
use formation_msgs::formation_msgs::{AgentState as StateMsg, GradientTerms, NodeStatus};
use formation_msgs::geometry_msgs::WrenchStamped;
use log::{error, info, warn};
use ros_shell::names::{self, agent_topic};
use ros_shell::node::{self as nd, exit, ClockMode};
use ros_shell::params::ParamStore;
use ros_shell::ros_args::RosArgs;
use ros_shell::{qos, Pub, Shell, Sub, TickClock};
use std::collections::{BTreeMap, HashMap};
use std::path::PathBuf;
use std::time::{Duration, Instant};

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
}

fn main() {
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
    terms_pub: Pub<GradientTerms>,
    wrench_pub: Pub<WrenchStamped>,
    status_pub: Pub<NodeStatus>,
    /// Every agent's state topic, in `s.agents` order.
    state_subs: Vec<Sub<StateMsg>>,
    /// Every other agent's gradient terms.
    terms_subs: Vec<(AgentId, Sub<GradientTerms>)>,
    world_status: Sub<NodeStatus>,
    /// Ticks at which the potential was undefined (fail-safe wrench).
    fail_safe_ticks: u64,
    last_tick: u64,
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
    info!(
        "{}: scenario {:?}, clock {}, domain {}",
        node.name, node.s.name, node.mode, domain
    );
    let result = node
        .handshake(startup_timeout)
        .and_then(|()| match node.mode {
            ClockMode::Lockstep => node.lockstep(tick_timeout, startup_timeout),
            ClockMode::Realtime => node.realtime(tick_timeout, startup_timeout, max_terms_age),
        });
    match result {
        Ok(End::Done) => {
            info!(
                "{}: done after tick {}; fail-safe wrench on {} ticks",
                node.name, node.last_tick, node.fail_safe_ticks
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
        Err(e) => Err(e),
    }
}

/// Lockstep phases of one tick.
enum Phase {
    /// Waiting for the states of the tick.
    States,
    /// Terms published; waiting for the other agents' terms.
    Terms {
        own: Vec<GradientTerm>,
        failed: bool,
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
        let mut state_subs = Vec::new();
        let mut terms_subs = Vec::new();
        for &id in &ids {
            state_subs.push(sh.subscription(&agent_topic(id, names::STATE), qos::control())?);
            if id != me {
                terms_subs.push((
                    id,
                    sh.subscription(&agent_topic(id, names::GRADIENT_TERMS), qos::control())?,
                ));
            }
        }
        let world_status = sh.subscription(names::WORLD_STATUS, qos::control())?;
        Ok(AgentNode {
            s,
            clock,
            mode,
            me,
            name: sh.fully_qualified_name(),
            idx,
            ids,
            sh,
            terms_pub,
            wrench_pub,
            status_pub,
            state_subs,
            terms_subs,
            world_status,
            fail_safe_ticks: 0,
            last_tick: 0,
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
    fn poll_world(&self) -> Result<Option<End>, Abort> {
        for m in self.world_status.take_all()? {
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
        let n = self.ids.len();
        let mut missing = Vec::new();
        let r = |t: String| self.sh.resolve(&t);
        for &id in &self.ids {
            let t = r(agent_topic(id, names::STATE));
            if d.writer_count(&t) < 1 {
                missing.push(format!("writer of {t}"));
            }
            if id != self.me {
                let t = r(agent_topic(id, names::GRADIENT_TERMS));
                if d.writer_count(&t) < 1 {
                    missing.push(format!("writer of {t}"));
                }
            }
        }
        let t = r(agent_topic(self.me, names::GRADIENT_TERMS));
        let c = d.reader_count(&t);
        if c < n - 1 {
            missing.push(format!("readers of {t}: {c} of {}", n - 1));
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

    /// This agent's terms for a full set of states (`states` in `s.agents` order).
    fn compute_terms(&mut self, tick: u64, states: &[StateMsg]) -> (Vec<GradientTerm>, bool) {
        let obs: Vec<_> = states.iter().map(nd::observation_of).collect();
        let own = nd::state_of(&states[self.idx]);
        let (terms, err) = control::agent_terms(&self.s, self.me, &own.x, &obs);
        if let Some(e) = &err {
            if self.fail_safe_ticks == 0 {
                warn!(
                    "{}: tick {tick}: potential undefined ({e}); fail-safe wrench",
                    self.name
                );
            }
            self.fail_safe_ticks += 1;
        }
        (terms, err.is_some())
    }

    fn compute_u(
        &self,
        own_state: &StateMsg,
        mut terms: Vec<GradientTerm>,
        failed: bool,
    ) -> nalgebra::Vector6<f64> {
        let own = nd::state_of(own_state);
        if failed {
            control::fail_safe(&self.s, self.me, &own)
        } else {
            terms.retain(|t| t.target == self.me);
            control::control_input(&self.s, self.me, &own, &terms)
        }
    }

    /// Lockstep: each tick, all states of tick k -> my terms -> everyone's terms of tick k -> u.
    fn lockstep(
        &mut self,
        tick_timeout: Duration,
        startup_timeout: Duration,
    ) -> Result<End, Abort> {
        let n = self.ids.len();
        let mut states: BTreeMap<u64, Vec<Option<StateMsg>>> = BTreeMap::new();
        let mut terms: BTreeMap<u64, HashMap<AgentId, GradientTerms>> = BTreeMap::new();
        let mut k: u64 = 0;
        let mut phase = Phase::States;
        let mut phase_start = Instant::now();
        loop {
            self.check_stop()?;
            for (i, sub) in self.state_subs.iter().enumerate() {
                for m in sub.take_all()? {
                    if m.tick >= k {
                        let tick = m.tick;
                        states.entry(tick).or_insert_with(|| vec![None; n])[i] = Some(m);
                    }
                }
            }
            for (_, sub) in &self.terms_subs {
                for m in sub.take_all()? {
                    if m.tick >= k {
                        terms.entry(m.tick).or_default().insert(m.source, m);
                    }
                }
            }
            if let Some(end) = self.poll_world()? {
                return Ok(end);
            }
            let mut progressed = true;
            while progressed {
                progressed = false;
                match &phase {
                    Phase::States => {
                        let complete = states
                            .get(&k)
                            .is_some_and(|v| v.iter().all(Option::is_some));
                        if complete {
                            let st: Vec<StateMsg> =
                                states[&k].iter().map(|m| m.clone().unwrap()).collect();
                            let (own, failed) = self.compute_terms(k, &st);
                            self.terms_pub
                                .publish(nd::terms_msg(&self.clock, k, self.me, &own))?;
                            phase = Phase::Terms { own, failed };
                            phase_start = Instant::now();
                            progressed = true;
                        }
                    }
                    Phase::Terms { own, failed } => {
                        let have = terms.get(&k).map_or(0, HashMap::len);
                        if have == n - 1 {
                            let mut all = own.clone();
                            for m in terms[&k].values() {
                                all.extend(nd::terms_for(m, self.me));
                            }
                            let own_state = states[&k][self.idx].clone().unwrap();
                            let u = self.compute_u(&own_state, all, *failed);
                            self.wrench_pub
                                .publish(nd::wrench_msg(&self.clock, k, &u))?;
                            self.last_tick = k;
                            states.retain(|&t, _| t > k);
                            terms.retain(|&t, _| t > k);
                            k += 1;
                            phase = Phase::States;
                            phase_start = Instant::now();
                            progressed = true;
                        }
                    }
                }
            }
            let waited = phase_start.elapsed();
            match &phase {
                Phase::States => {
                    // The world reports a lost agent itself after its own timeout; this only
                    // fires when the world is gone.
                    let limit = if k == 0 {
                        startup_timeout
                    } else {
                        tick_timeout
                    } + Duration::from_secs(5);
                    if waited > limit {
                        return Err(Abort::Failed(format!(
                            "lockstep tick {k}: no complete set of states from /world within {:.1} s",
                            limit.as_secs_f64()
                        )));
                    }
                }
                Phase::Terms { .. } => {
                    let limit = if k == 0 {
                        startup_timeout
                    } else {
                        tick_timeout
                    };
                    if waited > limit {
                        let have = terms.get(&k);
                        let missing: Vec<String> = self
                            .terms_subs
                            .iter()
                            .filter(|(id, _)| !have.is_some_and(|h| h.contains_key(id)))
                            .map(|(id, _)| format!("/agent_{id}"))
                            .collect();
                        return Err(Abort::Failed(format!(
                            "lockstep tick {k}: no gradient terms from {} within {:.1} s (process lost or stuck)",
                            missing.join(", "),
                            limit.as_secs_f64()
                        )));
                    }
                }
            }
            self.sh.wait(Duration::from_millis(100))?;
        }
    }

    /// Realtime: driven by the newest data, with a deadline. As soon as a complete set of
    /// states of a newer tick k is in, the agent computes and publishes its terms for k; it
    /// sends u_i(k) once the terms of tick k from every other agent are in, or half a control
    /// period after the states arrived, whichever comes first, then with the newest terms not
    /// older than `max_terms_age` ticks. When the whole pipeline fits in the period this gives
    /// the lockstep numbers; when a message is late the agent still answers on time.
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
        loop {
            self.check_stop()?;
            for (i, sub) in self.state_subs.iter().enumerate() {
                for m in sub.take_all()? {
                    if latest[i].as_ref().is_none_or(|old| m.tick >= old.tick) {
                        latest[i] = Some(m);
                        last_state = Instant::now();
                    }
                }
            }
            for (id, sub) in &self.terms_subs {
                for m in sub.take_all()? {
                    if other_terms
                        .get(id)
                        .is_none_or(|(old, _)| m.tick >= old.tick)
                    {
                        other_terms.insert(*id, (m, Instant::now()));
                    }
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
                    running = true;
                    if let Some(old) = pending.take() {
                        // a newer tick came before the old one was answered: answer it now
                        late_u += 1;
                        self.send_realtime_u(old, &other_terms, max_terms_age, &mut stale_terms)?;
                    }
                    let (own, failed) = self.compute_terms(k, &st);
                    self.terms_pub
                        .publish(nd::terms_msg(&self.clock, k, self.me, &own))?;
                    terms_tick = Some(k);
                    pending = Some(Pending {
                        tick: k,
                        states: st,
                        own,
                        failed,
                        deadline: Instant::now() + period / 2,
                    });
                }
            }
            if let Some(p) = pending.take() {
                let all_in = self
                    .terms_subs
                    .iter()
                    .all(|(id, _)| other_terms.get(id).is_some_and(|(m, _)| m.tick >= p.tick));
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
                    "realtime: no new state from /world for {:.1} s",
                    limit.as_secs_f64()
                )));
            }
            if running {
                for (id, _) in &self.terms_subs {
                    let stale = match other_terms.get(id) {
                        Some((_, t)) => t.elapsed() > tick_timeout,
                        None => started.elapsed() > startup_timeout,
                    };
                    if stale {
                        return Err(Abort::Failed(format!(
                            "realtime: no new gradient terms from /agent_{id} for {:.1} s (process lost or stuck)",
                            tick_timeout.as_secs_f64()
                        )));
                    }
                }
            }
            let wake = match &pending {
                Some(p) => p.deadline,
                None => Instant::now() + idle,
            };
            self.sh.wait_until(wake)?;
        }
    }

    /// Realtime: sums my own terms and the newest terms of the others addressed to me (not
    /// older than `max_terms_age` ticks) and publishes u_i for tick k.
    fn send_realtime_u(
        &mut self,
        p: Pending,
        other_terms: &HashMap<AgentId, (GradientTerms, Instant)>,
        max_terms_age: u64,
        stale_terms: &mut u64,
    ) -> Result<(), Abort> {
        let k = p.tick;
        let mut all = p.own;
        for (m, _) in other_terms.values() {
            if k.saturating_sub(m.tick) <= max_terms_age {
                all.extend(nd::terms_for(m, self.me));
            } else {
                *stale_terms += 1;
            }
        }
        let u = self.compute_u(&p.states[self.idx], all, p.failed);
        self.wrench_pub
            .publish(nd::wrench_msg(&self.clock, k, &u))?;
        self.last_tick = k;
        Ok(())
    }
}

/// Realtime: a tick whose terms were published and whose u is still owed.
struct Pending {
    tick: u64,
    states: Vec<StateMsg>,
    own: Vec<GradientTerm>,
    failed: bool,
    deadline: Instant,
}
