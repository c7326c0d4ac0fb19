//! Realtime: driven by the newest data, with a deadline. As soon as a complete set of states of
//! a newer tick k is in, the agent computes and sends its terms for k; it sends u_i(k) once the
//! terms of tick k from every other active agent that senses it are in, or half a control
//! period after the states arrived, whichever comes first, then with the newest terms not older
//! than `max_terms_age` ticks. When the whole pipeline fits in the period this gives the
//! lockstep numbers; when a message is late the agent still answers on time. Another agent's
//! terms that stop coming are left out (logged once); the world decides whether it is lost.

use super::{Abort, Action, Outbox, Timeouts};
use crate::agent::Agent;
use formation_core::control::GradientTerm;
use formation_core::AgentId;
use formation_msgs::formation_msgs::{AgentState as StateMsg, AgentStates, GradientTerms};
use log::info;
use ros_shell::GuidPrefix;
use std::collections::HashMap;
use std::time::{Duration, Instant};

/// A tick whose terms were sent and whose u is still owed.
struct Pending {
    tick: u64,
    states: Vec<StateMsg>,
    own: Vec<GradientTerm>,
    failed: bool,
    /// Whose terms belong to this tick's sum.
    senders: Vec<AgentId>,
    deadline: Instant,
}

/// The realtime protocol of one agent.
pub struct Realtime {
    timeouts: Timeouts,
    max_terms_age: u64,
    period: Duration,
    /// The newest state of each agent.
    latest: Vec<Option<StateMsg>>,
    last_state: Instant,
    /// The newest terms of each other agent from its controller, and when they came.
    other_terms: HashMap<AgentId, (GradientTerms, Instant)>,
    created: Instant,
    /// Whether a first complete set of states came.
    running: bool,
    pending: Option<Pending>,
    /// The newest tick whose terms went out.
    terms_tick: Option<u64>,
    /// The senders of the newest tick answered (whose terms stopping is worth a warning).
    last_senders: Vec<AgentId>,
    /// The world sent the states of a tick again (it waits for a u of tick 0).
    asked_again: Option<u64>,
    /// Ticks answered at the deadline without every sender's terms.
    pub late_u: u64,
    /// Terms messages older than `max_terms_age` left out.
    pub stale_terms: u64,
}

impl Realtime {
    /// Waiting for the first states; `period` is the control period.
    pub fn new(
        timeouts: Timeouts,
        max_terms_age: u64,
        period: Duration,
        n: usize,
        now: Instant,
    ) -> Realtime {
        Realtime {
            timeouts,
            max_terms_age,
            period,
            latest: vec![None; n],
            last_state: now,
            other_terms: HashMap::new(),
            created: now,
            running: false,
            pending: None,
            terms_tick: None,
            last_senders: Vec::new(),
            asked_again: None,
            late_u: 0,
            stale_terms: 0,
        }
    }

    /// A sample of `/world/states` written by `writer`, received at `now`.
    pub fn on_states(&mut self, a: &mut Agent, m: AgentStates, writer: GuidPrefix, now: Instant) {
        if !a.inbox.states(&a.ids, &m, writer) {
            return;
        }
        for (i, st) in m.states.into_iter().enumerate() {
            self.on_body(i, st, now);
        }
    }

    /// Body i's state (from `/world/states` or a per-body source, `crate::source`), received
    /// at `now`: kept if it is not older than the one held. The same tick again is the plant
    /// asking for a u it did not get (world_node and plants/mujoco_plant.py repeat tick 0
    /// until every agent answered it).
    pub fn on_body(&mut self, i: usize, st: StateMsg, now: Instant) {
        if self.latest[i].as_ref().map(|o| o.tick) == Some(st.tick) {
            self.asked_again = Some(st.tick);
        }
        if self.latest[i].as_ref().is_none_or(|o| st.tick >= o.tick) {
            self.latest[i] = Some(st);
            self.last_state = now;
        }
    }

    /// A sample of my `incoming_terms` written by `writer`, received at `now`: kept if it is
    /// from the controller the world names for its source (in its newest state) and newer.
    pub fn on_terms(&mut self, a: &mut Agent, m: GradientTerms, writer: GuidPrefix, now: Instant) {
        if !a.inbox.incoming(a.me, &a.others, &m) {
            return;
        }
        let j = a.s.index_of(m.source).unwrap_or(0);
        let controller = self.latest[j]
            .as_ref()
            .map(|s| s.controller)
            .unwrap_or_default();
        if !a.inbox.is_from_controller(&writer, &controller) {
            return;
        }
        if self
            .other_terms
            .get(&m.source)
            .is_none_or(|(old, _)| m.tick >= old.tick)
        {
            self.other_terms.insert(m.source, (m, now));
        }
    }

    /// Moves as far as the samples so far allow at time `now`, sending through `out`; returns
    /// when to look again.
    pub fn advance(
        &mut self,
        a: &mut Agent,
        now: Instant,
        out: &mut impl Outbox,
    ) -> Result<Instant, Abort> {
        // The world sends tick 0's states again until it has a u from everyone: mine may be
        // what was lost.
        if let Some(t) = self.asked_again.take() {
            if self.pending.is_none() && a.answered > 0 && a.last_tick == t {
                out.act(Action::UAgain { tick: t })?;
            }
        }
        if let Some(st) = self.complete() {
            self.start(a, st, now, out)?;
        }
        if let Some(p) = self.pending.take() {
            let all_in = p.senders.iter().all(|id| {
                self.other_terms
                    .get(id)
                    .is_some_and(|(m, _)| m.tick >= p.tick)
            });
            if all_in || now >= p.deadline {
                if !all_in {
                    self.late_u += 1;
                }
                self.answer(a, p, out)?;
            } else {
                self.pending = Some(p);
            }
        }
        let limit = if self.running {
            self.timeouts.tick
        } else {
            self.timeouts.startup
        } + Duration::from_secs(5);
        let silent = now.saturating_duration_since(self.last_state);
        if silent > limit && (self.running || now.saturating_duration_since(self.created) > limit) {
            return Err(Abort::Failed(format!(
                "the world is gone: no new state from /world for {:.1} s; this agent stops (its last u was for tick {})",
                limit.as_secs_f64(),
                a.last_tick
            )));
        }
        if self.running {
            for id in a.others.clone() {
                let overdue = self.last_senders.contains(&id)
                    && match self.other_terms.get(&id) {
                        Some((_, t)) => now.saturating_duration_since(*t) > self.timeouts.tick,
                        None => now.saturating_duration_since(self.created) > self.timeouts.startup,
                    };
                a.note_overdue(id, overdue, "realtime");
            }
        }
        Ok(match &self.pending {
            Some(p) => p.deadline,
            None => now + self.period.max(Duration::from_millis(1)),
        })
    }

    /// The states of one tick newer than the last one started, when every agent's is in.
    fn complete(&self) -> Option<Vec<StateMsg>> {
        if self.latest.iter().any(Option::is_none) {
            return None;
        }
        let st: Vec<StateMsg> = self.latest.iter().flatten().cloned().collect();
        let k = st[0].tick;
        let one_tick = st.iter().all(|m| m.tick == k);
        (one_tick && self.terms_tick.is_none_or(|t| k > t)).then_some(st)
    }

    /// Tick k's terms, computed and sent; a tick still owed is answered first.
    fn start(
        &mut self,
        a: &mut Agent,
        st: Vec<StateMsg>,
        now: Instant,
        out: &mut impl Outbox,
    ) -> Result<(), Abort> {
        let k = st[a.idx].tick;
        self.terms_tick = Some(k);
        self.running = true;
        if let Some(old) = self.pending.take() {
            // A newer tick came before the old one was answered: answer it now.
            self.late_u += 1;
            self.answer(a, old, out)?;
        }
        if !a.may_answer(&st[a.idx], self.timeouts.tick, now)? {
            return Ok(());
        }
        let started = a.start(k, &st);
        out.act(Action::Terms {
            tick: k,
            to: started.to,
            all: started.all,
            contacts: started.contacts,
        })?;
        self.last_senders.clone_from(&started.senders);
        self.pending = Some(Pending {
            tick: k,
            states: st,
            own: started.own,
            failed: started.failed,
            senders: started.senders,
            deadline: now + self.period / 2,
        });
        Ok(())
    }

    /// Sums my own terms and the newest terms of the senders (not older than `max_terms_age`
    /// ticks) and sends u_i for the pending tick.
    fn answer(&mut self, a: &mut Agent, p: Pending, out: &mut impl Outbox) -> Result<(), Abort> {
        let k = p.tick;
        let mut all = p.own;
        let (mut ages, mut used) = (0u64, 0u64);
        for id in &p.senders {
            let Some((m, _)) = self.other_terms.get(id) else {
                continue;
            };
            let age = k.saturating_sub(m.tick);
            if age <= self.max_terms_age {
                if let Some(t) = a.inbox.usable_terms(m, a.me) {
                    all.extend(t);
                    ages += age;
                    used += 1;
                }
            } else {
                self.stale_terms += 1;
            }
        }
        let others_age = if used > 0 {
            ages as f64 / used as f64
        } else {
            0.0
        };
        let states: Vec<Option<&StateMsg>> = p.states.iter().map(Some).collect();
        let u = a.command(k, &states, all, p.failed, others_age);
        out.act(Action::U { tick: k, u })
    }

    /// Logs what was late over the run.
    pub fn report(&self, a: &Agent) {
        if self.late_u > 0 || self.stale_terms > 0 {
            info!(
                "{}: realtime: {} ticks answered at the deadline without every agent's terms; {} gradient-term messages older than {} ticks left out",
                a.name, self.late_u, self.stale_terms, self.max_terms_age
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::testing::{agent, states, terms, ticks_of_u, OTHER, T, WORLD};

    const PERIOD: Duration = Duration::from_millis(10);

    fn fresh(now: Instant) -> (Agent, Realtime) {
        (agent(0), Realtime::new(T, 5, PERIOD, 3, now))
    }

    #[test]
    fn u_goes_as_soon_as_every_senders_terms_are_in() {
        let t0 = Instant::now();
        let (mut a, mut p) = fresh(t0);
        let mut out = Vec::new();
        p.on_states(&mut a, states(0), WORLD, t0);
        let wake = p.advance(&mut a, t0, &mut out).unwrap();
        assert!(
            matches!(out[..], [Action::Terms { tick: 0, .. }]),
            "{out:?}"
        );
        assert_eq!(wake, t0 + PERIOD / 2, "the deadline is half a period");
        for id in [2, 3] {
            p.on_terms(&mut a, terms(id, 1, 0), OTHER, t0);
        }
        p.advance(&mut a, t0 + Duration::from_millis(1), &mut out)
            .unwrap();
        assert_eq!(ticks_of_u(&out), vec![0]);
        assert_eq!(p.late_u, 0);
    }

    #[test]
    fn at_the_deadline_u_goes_with_what_came() {
        let t0 = Instant::now();
        let (mut a, mut p) = fresh(t0);
        let mut out = Vec::new();
        p.on_states(&mut a, states(0), WORLD, t0);
        p.advance(&mut a, t0, &mut out).unwrap();
        p.on_terms(&mut a, terms(2, 1, 0), OTHER, t0);
        p.advance(&mut a, t0 + Duration::from_millis(4), &mut out)
            .unwrap();
        assert!(ticks_of_u(&out).is_empty());
        p.advance(&mut a, t0 + PERIOD / 2, &mut out).unwrap();
        assert_eq!(ticks_of_u(&out), vec![0]);
        assert_eq!(p.late_u, 1);
    }

    #[test]
    fn terms_older_than_max_terms_age_are_left_out() {
        let t0 = Instant::now();
        let (mut a, mut p) = fresh(t0);
        let mut out = Vec::new();
        for id in [2, 3] {
            p.on_terms(&mut a, terms(id, 1, 0), OTHER, t0);
        }
        p.on_states(&mut a, states(6), WORLD, t0);
        p.advance(&mut a, t0, &mut out).unwrap();
        p.advance(&mut a, t0 + PERIOD, &mut out).unwrap();
        assert_eq!(ticks_of_u(&out), vec![6]);
        assert_eq!(
            p.stale_terms, 2,
            "terms of tick 0 are 6 > 5 ticks old at tick 6"
        );
    }

    #[test]
    fn a_newer_tick_answers_the_pending_one_first() {
        let t0 = Instant::now();
        let (mut a, mut p) = fresh(t0);
        let mut out = Vec::new();
        p.on_states(&mut a, states(0), WORLD, t0);
        p.advance(&mut a, t0, &mut out).unwrap();
        out.clear();
        p.on_states(&mut a, states(1), WORLD, t0);
        p.advance(&mut a, t0 + Duration::from_millis(1), &mut out)
            .unwrap();
        assert!(
            matches!(
                out[..],
                [Action::U { tick: 0, .. }, Action::Terms { tick: 1, .. }]
            ),
            "{out:?}"
        );
        assert_eq!(p.late_u, 1);
        // an old sample does not go back in time
        p.on_states(&mut a, states(0), WORLD, t0);
        out.clear();
        p.advance(&mut a, t0 + Duration::from_millis(2), &mut out)
            .unwrap();
        assert!(out.is_empty(), "{out:?}");
    }

    #[test]
    fn u_goes_again_when_the_world_repeats_tick_0() {
        let t0 = Instant::now();
        let (mut a, mut p) = fresh(t0);
        let mut out = Vec::new();
        p.on_states(&mut a, states(0), WORLD, t0);
        p.advance(&mut a, t0, &mut out).unwrap();
        p.advance(&mut a, t0 + PERIOD, &mut out).unwrap();
        assert_eq!(ticks_of_u(&out), vec![0]);
        out.clear();
        p.on_states(&mut a, states(0), WORLD, t0 + PERIOD);
        p.advance(&mut a, t0 + 2 * PERIOD, &mut out).unwrap();
        assert_eq!(out, vec![Action::UAgain { tick: 0 }]);
    }

    #[test]
    fn silence_from_the_world_ends_the_run() {
        let t0 = Instant::now();
        let (mut a, mut p) = fresh(t0);
        let mut out = Vec::new();
        p.on_states(&mut a, states(0), WORLD, t0);
        p.advance(&mut a, t0, &mut out).unwrap();
        assert!(p.advance(&mut a, t0 + T.tick, &mut out).is_ok());
        match p.advance(&mut a, t0 + T.tick + Duration::from_secs(6), &mut out) {
            Err(Abort::Failed(m)) => assert!(m.contains("the world is gone"), "{m}"),
            other => panic!("{other:?}"),
        }
    }
}
