//! What an agent accepts from the wire, and the count of what it refused.
//!
//! States are accepted only from the world's process (the participant that wrote the first
//! `/world/status` or, failing that, the first `/world/states`), one per agent in the
//! scenario's order. Gradient terms come on the agent's own `/agent_<me>/incoming_terms`, from
//! another agent of the scenario, every term addressed to it. A state
//! with a NaN or infinite number is kept but poisons its tick: the agent cannot evaluate its
//! potential, so it sends the fail-safe wrench and no terms. Gradient terms are accepted only
//! from the process the world names as the source agent's `controller` in that tick's state
//! (any process while it names none), with the source id of their topic; terms with a
//! non-finite number are refused, and count as that agent's (empty) answer for the tick.
//! Everything refused is counted and reported at the end of the run (docs/faults.md).
//!
//! Pure bookkeeping: no I/O, unit-tested below.

use formation_core::control::GradientTerm;
use formation_core::AgentId;
use formation_msgs::formation_msgs::{AgentState as StateMsg, AgentStates, GradientTerms};
use ros_shell::GuidPrefix;
use serde::Serialize;

/// Messages refused or ticks degraded, by kind.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Counters {
    /// State samples from a process other than the world's.
    pub foreign_states: u64,
    /// State samples with a NaN or infinite number (their tick ran on the fail-safe wrench).
    pub non_finite_states: u64,
    /// States not one per agent in order; terms from an unknown source or not addressed to me.
    pub unknown_id: u64,
    /// Samples of a tick older than the one this agent answered last (copies of that one,
    /// sent again, do not count).
    pub stale: u64,
    /// Gradient terms from a process other than the source agent's controller.
    pub foreign_terms: u64,
    /// Gradient terms with a NaN or infinite number.
    pub non_finite_terms: u64,
    /// Ticks answered without some active agent's terms (they did not come in time).
    pub missing_terms: u64,
    /// Ticks left unanswered because the world had already moved on.
    pub abandoned_ticks: u64,
}

impl Counters {
    /// Total of the refusals and degraded ticks.
    pub fn total(&self) -> u64 {
        self.foreign_states
            + self.non_finite_states
            + self.unknown_id
            + self.stale
            + self.foreign_terms
            + self.non_finite_terms
            + self.missing_terms
            + self.abandoned_ticks
    }
}

/// The agent's filter on incoming samples.
#[derive(Debug, Default)]
pub struct Inbox {
    /// The world's process, once known.
    pub world: Option<GuidPrefix>,
    pub counters: Counters,
}

impl Inbox {
    /// A `/world/status` sample: only the world's process speaks for the world.
    pub fn world_status(&mut self, writer: GuidPrefix) -> bool {
        *self.world.get_or_insert(writer) == writer
    }

    /// A sample of `/world/states`: from the world, one state per agent of the scenario in its
    /// order (`ids`), every state of the sample's tick.
    pub fn states(&mut self, ids: &[AgentId], m: &AgentStates, writer: GuidPrefix) -> bool {
        if *self.world.get_or_insert(writer) != writer {
            self.counters.foreign_states += 1;
            return false;
        }
        let fits = m.states.len() == ids.len()
            && m.states
                .iter()
                .zip(ids)
                .all(|(s, id)| s.id == *id && s.tick == m.tick);
        if !fits {
            self.counters.unknown_id += 1;
            return false;
        }
        if !all_finite(&m.states) {
            self.counters.non_finite_states += 1;
        }
        true
    }

    /// A sample of my `/agent_<me>/incoming_terms`: from another agent of the scenario
    /// (`others`), every term addressed to me.
    pub fn incoming(&mut self, me: AgentId, others: &[AgentId], m: &GradientTerms) -> bool {
        if !others.contains(&m.source) || m.terms.iter().any(|t| t.target != me) {
            self.counters.unknown_id += 1;
            return false;
        }
        true
    }

    /// Whether a terms sample written by `writer` is the source agent's answer, given the
    /// controller the world names for it (all zero: none named yet).
    pub fn is_from_controller(&mut self, writer: &GuidPrefix, controller: &GuidPrefix) -> bool {
        let ok = *controller == GuidPrefix::default() || writer == controller;
        if !ok {
            self.counters.foreign_terms += 1;
        }
        ok
    }

    /// The terms of a sample addressed to `me`; `None` (counted) when a number is not finite.
    pub fn usable_terms(&mut self, m: &GradientTerms, me: AgentId) -> Option<Vec<GradientTerm>> {
        if m.terms
            .iter()
            .any(|t| t.grad.iter().any(|g| !g.is_finite()))
        {
            self.counters.non_finite_terms += 1;
            return None;
        }
        Some(ros_shell::convert::terms_for(m, me).collect())
    }
}

/// Whether every number of every state is finite.
pub fn all_finite(states: &[StateMsg]) -> bool {
    states.iter().all(ros_shell::convert::state_is_finite)
}

#[cfg(test)]
mod tests {
    use super::*;
    use formation_msgs::formation_msgs::GradientTerm as TermMsg;

    const W: GuidPrefix = [9; 12];
    const R: GuidPrefix = [6; 12];

    fn state(id: AgentId, x0: f64) -> StateMsg {
        StateMsg {
            id,
            x: [x0, 0.0, 0.0, 0.0, 0.0, 0.0],
            ..Default::default()
        }
    }

    fn states(list: &[(AgentId, f64)]) -> AgentStates {
        AgentStates {
            states: list.iter().map(|&(id, x0)| state(id, x0)).collect(),
            ..Default::default()
        }
    }

    #[test]
    fn states_only_from_the_world_one_per_agent_in_order() {
        let mut b = Inbox::default();
        let ids = [1, 2];
        assert!(b.world_status(W));
        assert!(!b.world_status(R));
        assert!(b.states(&ids, &states(&[(1, 0.0), (2, 0.0)]), W));
        assert!(!b.states(&ids, &states(&[(1, 0.0), (2, 0.0)]), R));
        assert!(!b.states(&ids, &states(&[(2, 0.0), (1, 0.0)]), W));
        assert!(!b.states(&ids, &states(&[(1, 0.0)]), W));
        let mut mixed = states(&[(1, 0.0), (2, 0.0)]);
        mixed.states[1].tick = 5;
        assert!(!b.states(&ids, &mixed, W));
        // kept, but counted: the tick runs on the fail-safe wrench
        assert!(b.states(&ids, &states(&[(1, f64::NAN), (2, 0.0)]), W));
        assert!(!all_finite(&[state(1, 0.0), state(2, f64::INFINITY)]));
        let c = &b.counters;
        assert_eq!(
            (c.foreign_states, c.unknown_id, c.non_finite_states),
            (1, 3, 1)
        );
    }

    #[test]
    fn the_first_states_pin_the_world_when_no_status_came() {
        let mut b = Inbox::default();
        assert!(b.states(&[1], &states(&[(1, 0.0)]), W));
        assert!(!b.world_status(R));
    }

    #[test]
    fn terms_checks() {
        let mut b = Inbox::default();
        let m = GradientTerms {
            source: 3,
            terms: vec![
                TermMsg {
                    target: 1,
                    grad: [1.0; 6],
                },
                TermMsg {
                    target: 2,
                    grad: [2.0; 6],
                },
            ],
            ..Default::default()
        };
        // on agent 2's incoming_terms: a term for agent 1 does not belong there
        assert!(!b.incoming(2, &[1, 3], &m));
        let mut to2 = m.clone();
        to2.terms.remove(0);
        assert!(b.incoming(2, &[1, 3], &to2));
        // a source that is not another agent of the scenario
        assert!(!b.incoming(2, &[1, 4], &to2));
        assert!(b.is_from_controller(&R, &GuidPrefix::default()));
        assert!(b.is_from_controller(&R, &R));
        assert!(!b.is_from_controller(&R, &W));
        let mine = b.usable_terms(&m, 2).unwrap();
        assert_eq!(mine.len(), 1);
        assert_eq!((mine[0].source, mine[0].target), (3, 2));
        let mut bad = m.clone();
        bad.terms[0].grad[4] = f64::NAN;
        assert!(b.usable_terms(&bad, 2).is_none());
        let c = &b.counters;
        assert_eq!(
            (c.unknown_id, c.foreign_terms, c.non_finite_terms),
            (2, 1, 1)
        );
        assert_eq!(c.total(), 4);
    }
}
