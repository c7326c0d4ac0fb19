//! What `/world` sends besides the protocol's own messages: every tick's states and tool
//! topics, its status, the `PROGRESS` lines, the end of the run, and the agents' safety reports
//! collected at the end.

use crate::protocol::{Abort, Session};
use crate::WorldNode;
use anyhow::Result;
use formation_core::safety_log::{Record, SafetyLog};
use formation_core::World;
use formation_msgs::formation_msgs::{AgentState as StateMsg, AgentStates, NodeStatus};
use formation_msgs::nav_msgs::Odometry;
use formation_msgs::rosgraph_msgs::Clock;
use log::warn;
use ros_shell::convert as cv;
use ros_shell::names::{self, agent_topic};
use ros_shell::{hex, Shell};
use std::time::{Duration, Instant};

/// Which of the world's per-tick tool topics some other process reads, from the DDS graph,
/// refreshed at most once a second (reading the graph copies every endpoint of every
/// participant). For the first second of the run every topic goes out: a tool whose readers the
/// world has not discovered yet still gets the first ticks, from the writers' history, once
/// matched (RustDDS serves a late reliable reader what its keep-last history holds).
#[derive(Default)]
pub(crate) struct Listeners {
    pub(crate) heard: Vec<bool>,
    at: Option<Instant>,
}

impl Listeners {
    /// Every topic counts as read until the first refresh, a second from now.
    pub(crate) fn start(&mut self, topics: usize) {
        self.heard = vec![true; topics];
        self.at = Some(Instant::now());
    }

    pub(crate) fn refresh(&mut self, sh: &Shell, topics: &[String]) {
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
    /// The agents' safety-layer records of the run: every agent's report from its controller
    /// process, waited for up to `timeout` (agents not in the loop at the end are not waited
    /// for; whoever did not report is listed as missing).
    pub(crate) fn collect_safety_reports(
        &mut self,
        session: &Session,
        timeout: Duration,
    ) -> SafetyLog {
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

    pub(crate) fn publish_status(&self, state: u8, tick: u64, message: impl Into<String>) {
        let mut m = cv::status_msg(&self.clock, "/world", 0, state, tick, message);
        if state == NodeStatus::STARTING || state == NodeStatus::RUNNING {
            m.clock = cv::clock_code(self.mode);
        }
        if let Some(rec) = &self.rec {
            rec.put(names::WORLD_STATUS, &m, m.header.stamp);
        }
        if let Err(e) = self.status_pub.publish(m) {
            warn!("{e:#}");
        }
    }

    /// Body i's `nav_msgs/Odometry` at the world's tick.
    fn odometry(&self, w: &World, i: usize) -> Odometry {
        let st = &w.states()[i];
        let x = [st.x[0], st.x[1], st.x[2], st.x[3], st.x[4], st.x[5]];
        let v = [st.v[0], st.v[1], st.v[2], st.v[3], st.v[4], st.v[5]];
        let stamp = self.clock.stamp(w.tick());
        ros_shell::odometry(stamp, &format!("agent_{}", self.ids[i]), &x, &v)
    }

    /// The stalled tick's odometry again, to whoever reads it (with the states, for the agents
    /// on `--state-source odometry`): built from the world, whose tick has not moved.
    pub(crate) fn publish_odometry_again(&self, w: &World) -> Result<(), Abort> {
        let n = self.ids.len();
        let heard = |i: usize| self.listeners.heard.get(n + i).copied().unwrap_or(false);
        for i in (0..n).filter(|&i| heard(i)) {
            self.odom_pubs[i].publish(self.odometry(w, i))?;
        }
        Ok(())
    }

    pub(crate) fn publish_tick(&mut self, session: &Session) -> Result<(), Abort> {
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
            header: ros_shell::header(stamp, formation_msgs::std_msgs::WORLD),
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
        for i in 0..n {
            if !heard[n + i] && rec.is_none() {
                continue;
            }
            let m = self.odometry(w, i);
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
        // The recorder gets the tool messages straight from `viz` (no DDS reader of our own).
        let tf = heard[2 * n + 1];
        self.viz.borrow_mut().publish(
            &self.sh.params,
            w,
            &self.clock,
            self.mode.as_str(),
            tf,
            rec,
        )?;
        Ok(())
    }

    pub(crate) fn progress(&mut self, w: &World, force: bool) {
        if !force && self.last_progress.elapsed() < Duration::from_secs(1) {
            return;
        }
        self.last_progress = Instant::now();
        eprintln!("{}", ros_shell::process::Progress::of(w, self.t0.elapsed()));
    }

    /// Announces the end and gives the agents a moment to read it (they exit on DONE/FAILED),
    /// so that the reliable status sample is delivered before this participant goes away.
    pub(crate) fn finish(&mut self, session: &Session, tick: u64, state: u8, message: String) {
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
