//! The recorder of `world_node --record FILE.mcap` (what `formation launch --record` runs).
//!
//! The world is the natural recorder: it publishes every state, odometry and clock message and
//! receives every wrench and status; `world_node` hands each of those to [`WorldRecorder::put`]
//! (or [`WorldRecorder::wrench`]). The gradient terms travel between the agents only, so while
//! recording the world also subscribes to every `/agent_<j>/gradient_terms` (one more reliable
//! reader per topic; without `--record` nothing changes), and at start-up it waits until it has
//! discovered their writers. The world's tool topics (`/tf`, `/world/markers`, `/diagnostics`,
//! published by `world_node/src/viz.rs` at rates of their own) are tapped the way `ros2 bag
//! record` would: by readers in the world's own participant, which RustDDS matches locally.
//!
//! Every message is written with log time = its stamp (simulation time). Wrenches and terms
//! are recorded for the ticks the world steps (0 .. T-1): after the final state the agents may
//! still compute terms and a wrench for tick T while the world shuts down; those drive nothing
//! and are not recorded, so a lockstep recording holds exactly what `formation simulate
//! --record` writes, plus the status topics of the processes.

use crate::live::LiveSink;
use crate::{sim, McapSink, Options, Recorder, Sink, Stats};
use anyhow::Result;
use formation_core::{AgentId, Scenario};
use formation_msgs::builtin_interfaces::Time;
use formation_msgs::formation_msgs::GradientTerms;
use formation_msgs::geometry_msgs::WrenchStamped;
use formation_msgs::RosMessage;
use ros_shell::names::{self, agent_topic};
use ros_shell::node::ClockMode;
use ros_shell::{qos, Discovery, Shell, Sub, TickClock};
use std::cell::RefCell;
use std::path::Path;
use std::time::{Duration, Instant};

/// The per-agent topic names of a scenario, in `scenario.agents` order.
#[derive(Debug, Clone)]
pub struct Topics {
    pub ids: Vec<AgentId>,
    pub state: Vec<String>,
    pub odom: Vec<String>,
    pub wrench: Vec<String>,
    pub terms: Vec<String>,
}

impl Topics {
    pub fn new(s: &Scenario) -> Topics {
        let ids: Vec<AgentId> = s.agents.iter().map(|a| a.id).collect();
        let per = |leaf: &str| ids.iter().map(|&id| agent_topic(id, leaf)).collect();
        Topics {
            state: per(names::STATE),
            odom: per(names::ODOM),
            wrench: per(names::WRENCH),
            terms: per(names::GRADIENT_TERMS),
            ids,
        }
    }
}

/// Reorder window of the distributed recording, in control periods: a message may arrive this
/// many ticks after a later one and still be written in log-time order. The world does not
/// wait for the gradient terms, so a term sample the DDS layer has to repair (RustDDS sends
/// its fast heartbeats every 100 ms) arrives about 100 ticks late in a lockstep run at
/// 1000 ticks/s.
pub const REORDER_TICKS: u64 = 200;

/// History depth of the recorder's gradient-term readers: deep enough to hold every sample
/// that arrives while an earlier one is being repaired.
pub const TERMS_DEPTH: usize = 1024;

/// The QoS of the recorder's gradient-term readers: the control profile (reliable,
/// transient-local) with a deeper history.
pub fn terms_qos() -> ros_shell::ros2_client::QosProfile {
    let mut q = qos::control();
    q.history = ros_shell::ros2_client::qos::History::KeepLast { depth: TERMS_DEPTH };
    q
}

/// Where `world_node` sends the run's message stream: an MCAP file (`--record`), a live view
/// (`--live`), or both.
#[derive(Debug, Clone, Default)]
pub struct Outputs {
    /// The MCAP file.
    pub record: Option<std::path::PathBuf>,
    /// `HOST:PORT` of the live view ([`crate::live`]).
    pub live: Option<String>,
}

impl Outputs {
    /// Whether there is anything to record to.
    pub fn any(&self) -> bool {
        self.record.is_some() || self.live.is_some()
    }
}

/// `world_node`'s recorder: the MCAP file and/or the live view, the gradient-term
/// subscriptions (only with a file: the live view shows states, odometry, wrenches, the clock,
/// the statuses and the tool topics, and adds no DDS reader to the run). The world hands it
/// every message it builds (states, odometry, the tool topics: [`WorldRecorder::put`]), whether
/// or not it sends that message on DDS, so recording costs the run no extra DDS traffic.
///
/// Recording never stops the run: a write error is logged once, recording stops, and
/// [`WorldRecorder::finish`] returns the error.
pub struct WorldRecorder {
    rec: Recorder,
    terms_subs: Vec<Sub<GradientTerms>>,
    topics: Topics,
    clock: TickClock,
    ticks: u64,
    /// Per agent: gradient-term messages recorded.
    terms_recorded: RefCell<Vec<u64>>,
}

impl WorldRecorder {
    /// Creates the file and subscribes to every agent's gradient terms.
    pub fn open(path: &Path, s: &Scenario, mode: ClockMode, sh: &mut Shell) -> Result<Self> {
        let out = Outputs {
            record: Some(path.to_path_buf()),
            live: None,
        };
        Self::open_outputs(&out, s, mode, sh)
    }

    /// Opens the file and/or starts the live view of `out`; with a file, subscribes to every
    /// agent's gradient terms.
    pub fn open_outputs(
        out: &Outputs,
        s: &Scenario,
        mode: ClockMode,
        sh: &mut Shell,
    ) -> Result<Self> {
        let clock = TickClock::new(s.control_period)?;
        let mut sinks: Vec<Box<dyn Sink>> = Vec::new();
        if let Some(path) = &out.record {
            sinks.push(Box::new(McapSink::create(
                path,
                &Options {
                    reorder_window_ns: REORDER_TICKS * clock.period_ns,
                    ..Options::default()
                },
            )?));
        }
        if let Some(addr) = &out.live {
            let live = LiveSink::start(addr, "formation /world")?;
            log::info!(
                "/world: live view on ws://{} (Foxglove WebSocket protocol)",
                live.addr()
            );
            sinks.push(Box::new(live));
        }
        let rec = Recorder::new(sinks);
        sim::describe_run(&rec, s, "distributed", mode.as_str())?;
        // The names the world uses on the wire (`--ros-args` remappings applied).
        let mut topics = Topics::new(s);
        for v in [
            &mut topics.state,
            &mut topics.odom,
            &mut topics.wrench,
            &mut topics.terms,
        ] {
            v.iter_mut().for_each(|t| *t = sh.resolve(t));
        }
        let mut terms_subs = Vec::new();
        if out.record.is_some() {
            for t in &topics.terms {
                terms_subs.push(sh.subscription(t, terms_qos())?);
            }
        }
        log::info!("/world: recording every topic to {}", rec.describe());
        Ok(WorldRecorder {
            rec,
            terms_subs,
            clock,
            ticks: s.ticks(),
            terms_recorded: RefCell::new(vec![0; topics.ids.len()]),
            topics,
        })
    }

    /// Records a message the world publishes or receives.
    pub fn put<M: RosMessage>(&self, topic: &str, msg: &M, stamp: Time) {
        self.rec.put(topic, msg, stamp);
    }

    /// The world is at `stamp`: writes what the reorder window no longer holds back.
    pub fn advance(&self, stamp: Time) {
        let _ = self.rec.advance(stamp);
    }

    fn stepped(&self, stamp: Time) -> bool {
        self.clock.tick_of(stamp).is_some_and(|k| k < self.ticks)
    }

    /// A wrench the world received from agent number `i` (scenario order).
    pub fn wrench(&self, i: usize, m: &WrenchStamped) {
        if self.stepped(m.header.stamp) {
            self.put(&self.topics.wrench[i], m, m.header.stamp);
        }
    }

    /// Records every gradient-term message that has arrived (call after each wake-up).
    pub fn drain_terms(&self) {
        for (i, sub) in self.terms_subs.iter().enumerate() {
            let msgs = match sub.take_all() {
                Ok(m) => m,
                Err(e) => {
                    log::warn!("recording: {e:#}");
                    continue;
                }
            };
            for m in msgs {
                if m.tick < self.ticks && self.stepped(m.header.stamp) {
                    self.put(&self.topics.terms[i], &m, m.header.stamp);
                    self.terms_recorded.borrow_mut()[i] += 1;
                }
            }
        }
    }

    /// What the start-up handshake must also wait for: a writer of every terms topic (when
    /// recording them).
    pub fn missing(&self, d: &Discovery) -> Vec<String> {
        self.terms_subs
            .iter()
            .map(|sub| &sub.topic)
            .filter(|t| d.writer_count(t) < 1)
            .map(|t| format!("writer of {t} (recording)"))
            .collect()
    }

    /// At the end of the run, before the agents are told to stop: waits (at most `timeout`)
    /// until the terms of every stepped tick and the world's own final tool messages are in
    /// (lockstep), or briefly drains what is still in flight (realtime, where agents may skip
    /// ticks).
    pub fn complete_terms(&self, sh: &mut Shell, mode: ClockMode, timeout: Duration) {
        let deadline = Instant::now()
            + match mode {
                ClockMode::Lockstep => timeout,
                ClockMode::Realtime => timeout.min(Duration::from_millis(300)),
            };
        loop {
            self.drain_terms();
            // Without a file nothing subscribes to the terms.
            let complete = self.terms_subs.is_empty()
                || self
                    .terms_recorded
                    .borrow()
                    .iter()
                    .all(|&c| c >= self.ticks);
            if complete || Instant::now() >= deadline {
                break;
            }
            let _ = sh.wait(Duration::from_millis(20));
        }
        if mode == ClockMode::Lockstep && !self.terms_subs.is_empty() {
            let counts = self.terms_recorded.borrow();
            for (i, &c) in counts.iter().enumerate() {
                if c < self.ticks {
                    log::warn!(
                        "recording: {} gradient-term messages of {} for {} arrived",
                        c,
                        self.ticks,
                        self.topics.terms[i]
                    );
                }
            }
        }
    }

    /// Finishes the file.
    pub fn finish(self) -> Result<Stats> {
        let stats = self.rec.finish()?;
        log::info!("/world: recorded {stats}");
        Ok(stats)
    }
}
