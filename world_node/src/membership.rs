//! Who is in the run: the start-up handshake, the agents' status topics, which remote process
//! is which agent, and the lost and duplicate processes noticed while the run goes on.

use crate::protocol::{Abort, Session};
use crate::WorldNode;
use anyhow::Result;
use formation_msgs::formation_msgs::NodeStatus;
use log::{error, info, warn};
use ros_shell::names::{self, agent_topic};
use ros_shell::GuidPrefix;
use std::time::{Duration, Instant};

impl WorldNode {
    /// Reads the agents' status topics; returns the agents that reported FAILED, with why.
    pub(crate) fn poll_agent_status(
        &mut self,
        session: &Session,
    ) -> Result<Vec<(usize, String)>, Abort> {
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
    pub(crate) fn poll_agent_status_or_abort(&mut self, session: &Session) -> Result<(), Abort> {
        match self.poll_agent_status(session)?.into_iter().next() {
            Some((_, msg)) => Err(Abort::Failed(msg)),
            None => Ok(()),
        }
    }

    /// Learns which remote participant is which agent (from the writers of its wrench topic);
    /// the process that said READY for an agent is its controller at tick 0.
    pub(crate) fn learn_participants(&mut self, session: &mut Session) {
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
    pub(crate) fn check_lost(&mut self, what: &str) -> Result<(), Abort> {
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
    pub(crate) fn gone_agents(&mut self, session: &Session) -> Result<Vec<(usize, String)>, Abort> {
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

    /// Start-up: wait until every agent is READY (it has discovered every endpoint it needs)
    /// and this node has discovered every endpoint it needs.
    pub(crate) fn handshake(
        &mut self,
        session: &mut Session,
        timeout: Duration,
    ) -> Result<(), Abort> {
        self.publish_status(NodeStatus::STARTING, 0, "");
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
    pub(crate) fn hold(&mut self, session: &Session, delay: Duration) -> Result<(), Abort> {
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
    pub(crate) fn handshake_missing(&self, n: usize) -> Vec<String> {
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

    /// Looks in the DDS graph for a second live process writing an active agent's wrench topic
    /// (a second agent_node with the same id that holds back, or a rogue that has not sent yet).
    pub(crate) fn scan_for_duplicates(&mut self, session: &mut Session) {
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
    pub(crate) fn report_claims(&mut self, session: &mut Session) {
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
}
