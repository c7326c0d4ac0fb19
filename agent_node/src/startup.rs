//! Start-up: the agent says READY once it has discovered every endpoint it needs, and tells
//! what it still waits for while it does not.

use crate::agent::Agent;
use crate::protocol::Abort;
use crate::{check_stop, End, StateSource, Wire};
use formation_msgs::formation_msgs::NodeStatus;
use log::info;
use ros_shell::names::{self, agent_topic};
use std::time::{Duration, Instant};

impl Wire {
    /// Start-up: READY once every endpoint this agent needs is discovered.
    pub(crate) fn handshake(&mut self, a: &mut Agent, timeout: Duration) -> Result<(), Abort> {
        self.publish_status(NodeStatus::STARTING, 0, "");
        let t0 = Instant::now();
        let mut last_report = Instant::now();
        let mut last_check = Instant::now() - Duration::from_secs(1);
        loop {
            check_stop()?;
            if let Some(end) = self.poll_world(a)? {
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

    pub(crate) fn handshake_missing(&self) -> Vec<String> {
        let d = self.sh.discovery();
        let mut missing = Vec::new();
        let r = |t: String| self.sh.resolve(&t);
        match self.source.leaf() {
            None => {
                let t = r(names::WORLD_STATES.to_string());
                if d.writer_count(&t) < 1 {
                    missing.push(format!("writer of {t}"));
                }
            }
            Some(leaf) => {
                for &id in &self.ids {
                    let t = r(agent_topic(id, leaf));
                    if d.writer_count(&t) < 1 {
                        missing.push(format!("writer of {t}"));
                    }
                }
            }
        }
        for &id in self.ids.iter().filter(|&&id| id != self.me) {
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
            // only world_node reads the status topics
            let needed = leaf == names::WRENCH || self.source == StateSource::World;
            if needed && d.reader_count(&t) < 1 {
                missing.push(format!("reader of {t}"));
            }
        }
        // A plant other than world_node has no /world/status; the agent then ends the run on
        // its last tick.
        let t = r(names::WORLD_STATUS.to_string());
        if self.source == StateSource::World && d.writer_count(&t) < 1 {
            missing.push(format!("writer of {t}"));
        }
        missing
    }
}
