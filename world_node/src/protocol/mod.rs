//! The world's tick protocols as state machines: wrench verdicts, lost agents and the time in,
//! [`Action`]s out, no I/O. `main.rs` moves samples from DDS into them (each judged by the
//! [`Roster`]) and carries their actions out; the unit tests drive them with hand-made verdicts
//! (docs/distributed.md describes the protocols).
//!
//! * [`lockstep::Lockstep`]: publish tick k, wait for every active agent's u of tick k, step.
//! * [`realtime::Realtime`]: step on the wall clock, holding the newest u of each agent.

pub mod lockstep;
pub mod realtime;

use crate::roster::{Offer, Roster};
use formation_core::{control, AgentId, World};
use log::{error, info};
use nalgebra::Vector6;
use ros_shell::node::ClockMode;
use ros_shell::stats::Phases;
use std::ops::RangeInclusive;
use std::time::Instant;

/// What the protocol asks the node to do.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Action {
    /// Publish the states of the world's current tick (and the tool topics).
    Publish,
    /// Send the last `/world/states` sample again (a lockstep tick, or the realtime start,
    /// that did not advance: an agent that lost it gets it, one that answered sends its u again).
    StatesAgain,
    /// Look in the DDS graph for a second process writing an active agent's wrench topic.
    ScanDuplicates,
}

/// Where a protocol's actions go: the DDS endpoints in the node, a list in the tests.
pub trait Outbox {
    fn act(&mut self, a: Action, s: &mut Session) -> Result<(), Abort>;
}

impl Outbox for Vec<Action> {
    fn act(&mut self, a: Action, _: &mut Session) -> Result<(), Abort> {
        self.push(a);
        Ok(())
    }
}

pub use ros_shell::process::Abort;

pub use ros_shell::node::Timeouts;

/// Where a protocol is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    /// Look at the wire again by then.
    Running { wake: Instant },
    /// Every tick was stepped.
    Done,
}

/// One run of the world: the bodies and who is in the loop.
pub struct Session {
    pub w: World,
    pub roster: Roster,
    pub ids: Vec<AgentId>,
    /// Wall time per phase of the tick loop (the `STATS` line).
    pub phases: Phases,
}

impl Session {
    pub fn new(w: World, roster: Roster) -> Session {
        Session {
            ids: w.scenario().agents.iter().map(|a| a.id).collect(),
            w,
            roster,
            phases: Phases::new(&["publish", "wait_u", "physics"]),
        }
    }

    /// Agent i is lost at the current tick: logged, reported in the summary, its body on the
    /// fail-safe wrench until it rejoins. Every agent lost ends the run.
    pub fn lose(&mut self, i: usize, why: String) -> Result<(), Abort> {
        let (k, t) = (self.w.tick(), self.w.time());
        if self.roster.lose(i, k, t, why.clone()) {
            error!(
                "/world: /agent_{} LOST at tick {k} (t = {t:.2} s): {why}; its body is held on the fail-safe wrench (gravity compensation and damping) while the others go on",
                self.ids[i]
            );
        }
        if self.roster.active_count() == 0 {
            return Err(Abort::Failed(format!(
                "every agent is lost (the last: /agent_{}: {why})",
                self.ids[i]
            )));
        }
        Ok(())
    }

    /// Agent i's controller is back in the loop.
    pub fn rejoin(&mut self, i: usize, why: &str) {
        let (k, t) = (self.w.tick(), self.w.time());
        if self.roster.rejoin(i, k, t, why.to_string()) {
            info!(
                "/world: /agent_{} rejoined at tick {k} (t = {t:.2} s): {why}",
                self.ids[i]
            );
        }
    }

    /// The fail-safe wrench for body i (gravity compensation and damping: it brakes and
    /// hovers), counted.
    pub fn fail_safe(&mut self, i: usize) -> Vector6<f64> {
        self.roster.count_fail_safe(i);
        control::fail_safe(self.w.scenario(), self.ids[i], &self.w.states()[i])
    }

    /// Steps the world with `u` (one per agent).
    fn step(&mut self, u: &[Vector6<f64>]) -> Result<(), Abort> {
        self.w
            .step(u)
            .map_err(|e| Abort::Failed(format!("/world: {e}")))
    }
}

/// The protocol of the run's clock mode.
pub enum Protocol {
    Lockstep(lockstep::Lockstep),
    Realtime(realtime::Realtime),
}

impl Protocol {
    /// The protocol of `mode`, from `now` (after the start-up handshake and the start delay).
    pub fn new(
        mode: ClockMode,
        timeouts: Timeouts,
        max_rate: f64,
        max_u_age: u64,
        s: &Session,
        now: Instant,
    ) -> Protocol {
        match mode {
            ClockMode::Lockstep => {
                Protocol::Lockstep(lockstep::Lockstep::new(timeouts, max_rate, s, now))
            }
            ClockMode::Realtime => {
                Protocol::Realtime(realtime::Realtime::new(timeouts, max_u_age, s, now))
            }
        }
    }

    /// Whether wrench samples are read now (lockstep: while it waits for the u of a tick).
    pub fn listening(&self) -> bool {
        match self {
            Protocol::Lockstep(p) => p.listening(),
            Protocol::Realtime(_) => true,
        }
    }

    /// Per agent, the ticks whose u is usable now (for [`Roster::offer`]).
    pub fn wants(&self, s: &Session) -> Vec<RangeInclusive<u64>> {
        match self {
            Protocol::Lockstep(_) => {
                let k = s.w.tick();
                vec![k..=k; s.ids.len()]
            }
            Protocol::Realtime(p) => p.wants(s),
        }
    }

    /// The roster's verdict on a wrench sample for agent i stamped `tick`, received at `now`.
    pub fn on_offer(&mut self, s: &mut Session, i: usize, offer: Offer, tick: u64, now: Instant) {
        match self {
            Protocol::Lockstep(p) => p.on_offer(i, offer),
            Protocol::Realtime(p) => p.on_offer(s, i, offer, tick, now),
        }
    }

    /// Agent i's process is gone (it reported FAILED, or left the DDS graph): lost at the next
    /// point where the protocol looks.
    pub fn on_gone(&mut self, i: usize, why: String) {
        match self {
            Protocol::Lockstep(p) => p.gone.push((i, why)),
            Protocol::Realtime(p) => p.gone.push((i, why)),
        }
    }

    /// Whether the run is still before its first step (realtime: waiting for everyone's first
    /// u), when an agent that fails aborts the run instead of being lost.
    pub fn before_first_step(&self) -> bool {
        match self {
            Protocol::Lockstep(_) => false,
            Protocol::Realtime(p) => p.starting(),
        }
    }

    /// Moves as far as the inputs allow at `now`.
    pub fn advance(
        &mut self,
        s: &mut Session,
        now: Instant,
        out: &mut impl Outbox,
    ) -> Result<Status, Abort> {
        match self {
            Protocol::Lockstep(p) => p.advance(s, now, out),
            Protocol::Realtime(p) => p.advance(s, now, out),
        }
    }

    /// `/world/states` samples sent again.
    pub fn states_resent(&self) -> u64 {
        match self {
            Protocol::Lockstep(p) => p.states_resent,
            Protocol::Realtime(p) => p.states_resent,
        }
    }

    /// Lockstep: the ticks from the middle one to the last, and their wall time [s].
    pub fn second_half(&self) -> Option<(u64, f64)> {
        match self {
            Protocol::Lockstep(p) => p.second_half,
            Protocol::Realtime(_) => None,
        }
    }
}

#[cfg(test)]
pub(crate) mod testing {
    //! A small run for the protocol tests.
    use super::{Session, Timeouts};
    use crate::roster::Roster;
    use formation_core::{generate, World};
    use nalgebra::Vector6;
    use ros_shell::GuidPrefix;
    use std::time::Duration;

    /// Timeouts that only the tests waiting for them meet.
    pub const T: Timeouts = Timeouts {
        startup: Duration::from_secs(60),
        tick: Duration::from_secs(10),
    };
    /// A wrench every agent may send.
    pub const U: Vector6<f64> = Vector6::new(0.0, 0.0, 98.1, 0.0, 0.0, 0.0);

    /// The ticks each body spent on the fail-safe wrench.
    pub fn fail_safe_ticks(s: &Session) -> Vec<u64> {
        s.roster
            .faults()
            .fail_safe_ticks
            .iter()
            .map(|c| c.ticks)
            .collect()
    }

    /// Agent i's process.
    pub fn process(i: usize) -> GuidPrefix {
        [i as u8 + 1; 12]
    }

    /// Three agents, 20 ticks, every controller pinned.
    pub fn session() -> Session {
        let mut s = generate::lattice(3, 1);
        s.t_final = 20.0 * s.control_period;
        let ids: Vec<u32> = s.agents.iter().map(|a| a.id).collect();
        let mut roster = Roster::new(&ids, 1e6);
        for i in 0..3 {
            roster.pin(i, process(i));
        }
        Session::new(World::new(&s), roster)
    }
}
