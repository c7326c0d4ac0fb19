//! The agent's tick protocols as state machines: samples in (states, gradient terms, the
//! time), [`Action`]s out, no I/O. `main.rs` moves samples from DDS into them and carries their
//! actions out; the unit tests here drive them with hand-made samples (docs/distributed.md
//! describes the protocols).
//!
//! * [`lockstep::Lockstep`]: one tick at a time, each input of exactly tick k.
//! * [`realtime::Realtime`]: on the newest data, with a deadline of half a control period.

pub mod lockstep;
pub mod realtime;

use crate::agent::Agent;
use formation_msgs::formation_msgs::{AgentState as StateMsg, AgentStates, GradientTerms};
use nalgebra::Vector6;
use ros_shell::node::ClockMode;
use ros_shell::GuidPrefix;
use std::time::{Duration, Instant};

/// What the protocol asks the node to send.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    /// My terms of tick `tick`: first open a line to each of `contacts` that has none, then
    /// each of `to` on its target's `incoming_terms` and `all` on my `gradient_terms`.
    Terms {
        tick: u64,
        to: Vec<(usize, GradientTerms)>,
        all: GradientTerms,
        contacts: Vec<usize>,
    },
    /// The terms of tick `tick` again (a lockstep tick that did not advance).
    TermsAgain {
        tick: u64,
        to: Vec<(usize, GradientTerms)>,
    },
    /// u_i of tick `tick`.
    U { tick: u64, u: Vector6<f64> },
    /// My last u (of tick `tick`) again: the world sent that tick's states again.
    UAgain { tick: u64 },
}

/// The protocol of the run's clock mode.
pub enum Protocol {
    Lockstep(lockstep::Lockstep),
    Realtime(realtime::Realtime),
}

impl Protocol {
    /// The protocol of `mode`, starting at `now` (after the start-up handshake).
    pub fn new(
        mode: ClockMode,
        timeouts: Timeouts,
        max_terms_age: u64,
        max_state_age: u64,
        a: &Agent,
        now: Instant,
    ) -> Protocol {
        match mode {
            ClockMode::Lockstep => Protocol::Lockstep(lockstep::Lockstep::new(timeouts, now)),
            ClockMode::Realtime => Protocol::Realtime(realtime::Realtime::new(
                timeouts,
                max_terms_age,
                max_state_age,
                Duration::from_nanos(a.clock.period_ns),
                a.ids.len(),
                now,
            )),
        }
    }

    /// A sample of `/world/states` written by `writer`, received at `now`.
    pub fn on_states(&mut self, a: &mut Agent, m: AgentStates, writer: GuidPrefix, now: Instant) {
        match self {
            Protocol::Lockstep(p) => p.on_states(a, m, writer),
            Protocol::Realtime(p) => p.on_states(a, m, writer, now),
        }
    }

    /// Body i's state from a per-body source (`crate::source`), received at `now`; realtime
    /// only (`main` refuses a per-body source in lockstep).
    pub fn on_body(&mut self, i: usize, st: StateMsg, now: Instant) {
        match self {
            Protocol::Lockstep(_) => debug_assert!(false, "a per-body source in lockstep"),
            Protocol::Realtime(p) => p.on_body(i, st, now),
        }
    }

    /// A sample of my `incoming_terms` written by `writer`, received at `now`.
    pub fn on_terms(&mut self, a: &mut Agent, m: GradientTerms, writer: GuidPrefix, now: Instant) {
        match self {
            Protocol::Lockstep(p) => p.on_terms(a, m, writer),
            Protocol::Realtime(p) => p.on_terms(a, m, writer, now),
        }
    }

    /// Moves as far as the samples allow at `now`; returns when to look at the wire again.
    pub fn advance(
        &mut self,
        a: &mut Agent,
        now: Instant,
        out: &mut impl Outbox,
    ) -> Result<Instant, Abort> {
        match self {
            Protocol::Lockstep(p) => Ok(now + p.advance(a, now, out)?),
            Protocol::Realtime(p) => p.advance(a, now, out),
        }
    }

    /// Terms messages sent again (lockstep).
    pub fn terms_resent(&self) -> u64 {
        match self {
            Protocol::Lockstep(p) => p.terms_resent,
            Protocol::Realtime(_) => 0,
        }
    }

    /// Logs what went late over the run (realtime).
    pub fn report(&self, a: &Agent) {
        if let Protocol::Realtime(p) = self {
            p.report(a);
        }
    }
}

/// Where a protocol's actions go: the DDS endpoints in the node, a list in the tests.
pub trait Outbox {
    fn act(&mut self, a: Action) -> Result<(), Abort>;
}

impl Outbox for Vec<Action> {
    fn act(&mut self, a: Action) -> Result<(), Abort> {
        self.push(a);
        Ok(())
    }
}

pub use ros_shell::process::Abort;

pub use ros_shell::node::Timeouts;

#[cfg(test)]
pub(crate) mod testing {
    //! Hand-made samples for the protocol tests.
    use super::{Action, Timeouts};
    use crate::agent::Agent;
    use formation_core::{generate, Scenario};
    use formation_msgs::formation_msgs::{AgentState as StateMsg, AgentStates, GradientTerms};
    use ros_shell::convert as cv;
    use ros_shell::{GuidPrefix, TickClock};
    use std::time::Duration;

    /// The world's process.
    pub const WORLD: GuidPrefix = [9; 12];
    /// This agent's process.
    pub const ME: GuidPrefix = [1; 12];
    /// Another agent's process.
    pub const OTHER: GuidPrefix = [7; 12];
    /// Timeouts that only the tests waiting for them meet.
    pub const T: Timeouts = Timeouts {
        startup: Duration::from_secs(60),
        tick: Duration::from_secs(10),
    };

    /// The ticks of the u's among `out`.
    pub fn ticks_of_u(out: &[Action]) -> Vec<u64> {
        out.iter()
            .filter_map(|x| match x {
                Action::U { tick, .. } => Some(*tick),
                _ => None,
            })
            .collect()
    }

    /// Three agents in a row, each sensing the next (a lattice of 3).
    pub fn scenario() -> Scenario {
        generate::lattice(3, 1)
    }

    /// Agent `idx` of [`scenario`].
    pub fn agent(idx: usize) -> Agent {
        let s = scenario();
        let clock = TickClock::new(s.control_period).expect("period");
        Agent::new(s, clock, idx, format!("/agent_{}", idx + 1), ME, 0)
    }

    /// The states of tick k, everyone at rest at the initial poses, everyone active.
    pub fn states(k: u64) -> AgentStates {
        let s = scenario();
        let clock = TickClock::new(s.control_period).expect("period");
        let states: Vec<StateMsg> = s
            .agents
            .iter()
            .map(|p| {
                let st = formation_core::AgentState::at_rest(p.p0, p.q0);
                cv::state_msg(&clock, k, p.id, &st, true, GuidPrefix::default())
            })
            .collect();
        AgentStates {
            tick: k,
            states,
            ..Default::default()
        }
    }

    /// Agent `source`'s (zero) term of tick k for agent `target`.
    pub fn terms(source: u32, target: u32, k: u64) -> GradientTerms {
        let clock = TickClock::new(scenario().control_period).expect("period");
        let t = formation_core::control::GradientTerm {
            source,
            target,
            grad: nalgebra::Vector6::zeros(),
        };
        cv::terms_msg(&clock, k, source, &[t])
    }
}
