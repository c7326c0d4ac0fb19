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
        let mut spacing = Duration::ZERO;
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
                Duration::from_millis(50)
            } else {
                Duration::from_millis(250)
            };
            if last_check.elapsed() < every.max(spacing) {
                self.sh.wait(Duration::from_millis(20))?;
                continue;
            }
            last_check = Instant::now();
            let missing = self.handshake_missing();
            spacing = check_spacing(last_check.elapsed(), self.ids.len());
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

    /// What this agent still waits for (empty: READY). Costs a copy of the GUID and topic
    /// name of every endpoint of the domain (see [`check_spacing`]).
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

/// The least time between two start-up checks of an agent in a team of `agents`, given
/// what the last one took (`cost`, wall time).
///
/// A check copies every endpoint of the domain, so it costs O(N), and N agents checking at
/// a fixed rate cost O(N^2) CPU: at 128 agents on two cores the checks every 250 ms were 40 %
/// of all CPU during a start-up that was discovery-bound. Spaced by N x cost x
/// [`CHECKS_SPACING`], all agents' checks together take about 1/`CHECKS_SPACING` of one core
/// (the cost includes time the check was preempted or waited for the database's lock, which
/// spaces them more on a busy machine), and never more than [`MAX_CHECK_SPACING`].
pub(crate) fn check_spacing(cost: Duration, agents: usize) -> Duration {
    cost.saturating_mul(u32::try_from(agents).unwrap_or(u32::MAX))
        .saturating_mul(CHECKS_SPACING)
        .min(MAX_CHECK_SPACING)
}

/// See [`check_spacing`]: the start-up checks of all agents take about a fifth of a core.
const CHECKS_SPACING: u32 = 5;

/// See [`check_spacing`]: an agent READY is seen at most this late. With 2 s, 64-agent
/// start-ups took 6.4-8.6 s (median 7.2 s) against 5.7-6.7 s (5.9 s) with 0.5 s, 5 pairs
/// alternating, while a third of the CPU was idle (the wall-time cost of a check on a busy
/// machine often reached the cap); 128 agents started 2 of 2 with either, READY medians
/// 28-30 s.
const MAX_CHECK_SPACING: Duration = Duration::from_millis(500);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn checks_are_spaced_by_team_size_and_cost() {
        let ms = Duration::from_millis;
        // 4 agents, a 0.1 ms check: 2 ms (the 50-250 ms floor of the loop rules)
        assert_eq!(check_spacing(Duration::from_micros(100), 4), ms(2));
        // 64 agents, a 1 ms check: every 320 ms
        assert_eq!(check_spacing(ms(1), 64), ms(320));
        // 128 agents, a 1.6 ms check: every ~1 s, but at most MAX_CHECK_SPACING apart
        assert_eq!(
            check_spacing(Duration::from_micros(1600), 128),
            MAX_CHECK_SPACING
        );
        // a check that waited 300 ms (a lock, a preemption) does not stop the checks
        assert_eq!(check_spacing(ms(300), 128), MAX_CHECK_SPACING);
        assert_eq!(check_spacing(Duration::MAX, usize::MAX), MAX_CHECK_SPACING);
    }
}
