//! Who sends gradient terms to whom. At every tick agent j sends each agent it senses (its
//! *audience*) the term `grad_{x_t} phi_j` addressed to it, and waits for the terms of every
//! agent that senses it (its *senders*); the distributed nodes keep a line (a DDS writer) open
//! to every agent near enough to be sensed soon (its *contacts*). The predicate is
//! [`control::sensed`] itself, so sender and receiver decide alike, bit for bit.

use crate::control::{self, Observation};
use crate::scenario::Scenario;
use crate::state::AgentState;

/// The agents (indices into `s.agents`) that agent `j`'s potential depends on at a tick, other
/// than itself: the ones it senses, and so the ones it sends terms to (an agent does not receive
/// what it cannot use). `obs` holds every agent's observation in `s.agents` order.
pub fn audience(s: &Scenario, j: usize, obs: &[Observation]) -> Vec<usize> {
    control::sensed(&s.agents[j], &obs[j].x, obs)
        .into_iter()
        .filter_map(|o| s.index_of(o.id))
        .collect()
}

/// The agents (indices) whose audience includes agent `me`: whose terms `me` waits for.
pub fn senders_to(s: &Scenario, me: usize, obs: &[Observation]) -> Vec<usize> {
    (0..s.agents.len())
        .filter(|&j| j != me && !control::sensed(&s.agents[j], &obs[j].x, &obs[me..=me]).is_empty())
        .collect()
}

/// How far beyond its sensing radius agent j keeps a line open to another agent (a writer on
/// that agent's `incoming_terms`), as a multiple of d_j. Opened ahead of need, discovery has
/// matched the line by the time the first term goes out on it; opened only to agents that are
/// near, a team of N does not announce N^2 endpoints at start-up (64 agents would announce
/// ~4400, past the 4096 samples a RustDDS SEDP reader holds while it repairs a gap: the
/// announcements lost there are never repaired, docs/distributed.md "Start-up at scale").
///
/// 1.2 rather than 1.5: every open line is an endpoint that 64 participants' discovery keeps
/// and matches, and more lines open during a run the farther they reach. The benchmark's
/// lattice of 64 holds 882 lines at start-up instead of 1492 and runs 43 ticks/s instead of
/// 30-33 (docs/benchmarks.md, "Fewer samples, fewer endpoints"). The 0.2 d_j margin is what
/// a line has to be matched in before its first term: 1 m at d = 5 m, 100 ms of discovery at
/// a closing speed of 10 m/s. A term sent before the match is lost and sent again (lockstep)
/// or missed for a tick (realtime), never used wrongly.
pub const CONTACT_FACTOR: f64 = 1.2;

/// The agents (indices, not j) within [`CONTACT_FACTOR`] x d_j of agent j: the ones it keeps a
/// line to. A superset of [`audience`].
pub fn contacts(s: &Scenario, j: usize, obs: &[Observation]) -> Vec<usize> {
    let r = CONTACT_FACTOR * s.agents[j].sensing_radius;
    let p = obs[j].x.fixed_rows::<3>(0);
    (0..s.agents.len())
        .filter(|&t| t != j && (obs[t].x.fixed_rows::<3>(0) - p).norm_squared() < r * r)
        .collect()
}

/// Every agent's observation at t = 0 (`s.agents` order), from the scenario.
pub fn initial_observations(s: &Scenario) -> Vec<Observation> {
    s.agents
        .iter()
        .map(|a| Observation {
            id: a.id,
            x: AgentState::at_rest(a.p0, a.q0).x,
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::generate;

    #[test]
    fn contacts_hold_the_audience_and_keep_a_big_team_from_announcing_n_squared_lines() {
        let s = generate::lattice(64, 1);
        let obs = initial_observations(&s);
        let mut lines = 0;
        for j in 0..s.agents.len() {
            let c = contacts(&s, j, &obs);
            assert!(!c.contains(&j));
            for t in audience(&s, j, &obs) {
                assert!(c.contains(&t), "agent {j} senses {t} without a line to it");
            }
            lines += c.len();
        }
        // 64 x 63 = 4032 lines if every agent had one to every other.
        assert!(lines < 64 * 63 / 2, "{lines} lines");
        // An agent far away gets no line, one within CONTACT_FACTOR x d_j does.
        let mut far = obs.clone();
        let d = s.agents[0].sensing_radius;
        far[1].x[0] = far[0].x[0] + (CONTACT_FACTOR - 0.01) * d;
        far[1].x[1] = far[0].x[1];
        far[1].x[2] = far[0].x[2];
        assert!(contacts(&s, 0, &far).contains(&1));
        far[1].x[0] = far[0].x[0] + (CONTACT_FACTOR + 0.01) * d;
        assert!(!contacts(&s, 0, &far).contains(&1));
    }

    /// j is a sender to i exactly when i is in j's audience.
    #[test]
    fn senders_and_audiences_agree() {
        let s = generate::lattice(27, 3);
        let obs = initial_observations(&s);
        for i in 0..s.agents.len() {
            for j in senders_to(&s, i, &obs) {
                assert!(audience(&s, j, &obs).contains(&i), "{j} -> {i}");
            }
            for t in audience(&s, i, &obs) {
                assert!(senders_to(&s, t, &obs).contains(&i), "{i} -> {t}");
            }
        }
    }
}
