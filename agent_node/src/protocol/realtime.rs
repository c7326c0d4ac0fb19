//! Realtime: driven by the newest data, with a deadline. As soon as a complete set of states of
//! a newer tick k is in, the agent computes and sends its terms for k; it sends u_i(k) once the
//! terms of tick k from every other active agent that senses it are in, or half a control
//! period after the states arrived, whichever comes first, then with the newest terms not older
//! than `max_terms_age` ticks. When the whole pipeline fits in the period this gives the
//! lockstep numbers; when a message is late the agent still answers on time. Another agent's
//! terms that stop coming are left out (logged once); the world decides whether it is lost.
//!
//! With a per-body source the bodies' samples come one by one, and their stamps need not fall
//! on the same tick (motion capture, several plants). A tick k starts when every body's state
//! of k is in, or a quarter period after my own state of k came: then with each body's newest
//! state, if none is more than `max_state_age` ticks older than mine. If one is (that body
//! stopped publishing, or its samples are refused), I brake instead: the fail-safe wrench
//! from my own state, no terms, counted, until it is fresh again. Nothing is computed from a
//! position that old.

use super::{Abort, Action, Outbox, Timeouts};
use crate::agent::Agent;
use formation_core::control::GradientTerm;
use formation_core::AgentId;
use formation_msgs::formation_msgs::{AgentState as StateMsg, AgentStates, GradientTerms};
use log::info;
use ros_shell::GuidPrefix;
use std::collections::HashMap;
use std::time::{Duration, Instant};

/// What my newest state asks for.
enum Next {
    /// Start the tick from these states (every body's newest, in `s.agents` order).
    Start(Vec<StateMsg>),
    /// Brake: these bodies' states are too old.
    Brake(Vec<usize>),
}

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
    /// The newest state of each agent, and when it came.
    latest: Vec<Option<StateMsg>>,
    latest_at: Vec<Instant>,
    /// Ticks another body's state may lag mine before I brake.
    max_state_age: u64,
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
        max_state_age: u64,
        period: Duration,
        n: usize,
        now: Instant,
    ) -> Realtime {
        Realtime {
            timeouts,
            max_terms_age,
            period,
            latest: vec![None; n],
            latest_at: vec![now; n],
            max_state_age,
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
            if self.latest[i].as_ref().is_none_or(|o| st.tick > o.tick) {
                self.latest_at[i] = now;
            }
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
        match self.next_tick(a.idx, now) {
            Some(Next::Start(st)) => self.start(a, st, now, out)?,
            Some(Next::Brake(stale)) => self.brake(a, &stale, out)?,
            None => {}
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
        let mut wake = match &self.pending {
            Some(p) => p.deadline,
            None => now + self.period.max(Duration::from_millis(1)),
        };
        if self.waiting_for_others(a.idx) {
            // my state of a new tick is in, the others' not yet: look again when the quarter
            // period is up, whether or not anything else comes
            wake = wake.min(self.latest_at[a.idx] + self.period / 4);
        }
        Ok(wake)
    }

    /// What to do with my newest state, if it is of a tick newer than the last one started:
    /// start it when every body's state of that tick is in, or a quarter period after mine
    /// came with each body's newest if none is too old; brake if one is.
    fn next_tick(&self, me: usize, now: Instant) -> Option<Next> {
        let k = self.latest[me].as_ref()?.tick;
        if self.terms_tick.is_some_and(|t| k <= t) {
            return None;
        }
        let all_of_k = self
            .latest
            .iter()
            .all(|m| m.as_ref().is_some_and(|m| m.tick == k));
        if !all_of_k && now.saturating_duration_since(self.latest_at[me]) < self.period / 4 {
            return None; // the others' states of k may still be on their way
        }
        let stale: Vec<usize> = (0..self.latest.len())
            .filter(|&j| {
                self.latest[j]
                    .as_ref()
                    .is_none_or(|m| m.tick + self.max_state_age < k)
            })
            .collect();
        if !stale.is_empty() {
            return Some(Next::Brake(stale));
        }
        Some(Next::Start(self.latest.iter().flatten().cloned().collect()))
    }

    /// Whether my newest state is of a tick not started yet.
    fn waiting_for_others(&self, me: usize) -> bool {
        self.latest[me]
            .as_ref()
            .is_some_and(|m| self.terms_tick.is_none_or(|t| m.tick > t))
    }

    /// My newest tick with the fail-safe wrench, because the bodies `stale` are too old.
    fn brake(
        &mut self,
        a: &mut Agent,
        stale: &[usize],
        out: &mut impl Outbox,
    ) -> Result<(), Abort> {
        let Some(own) = self.latest[a.idx].clone() else {
            return Ok(());
        };
        self.terms_tick = Some(own.tick);
        self.running = true;
        if let Some(old) = self.pending.take() {
            self.late_u += 1;
            self.answer(a, old, out)?;
        }
        let u = a.brake(own.tick, &own, stale);
        out.act(Action::U { tick: own.tick, u })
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
        a.unstalled(k);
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
        (agent(0), Realtime::new(T, 5, 5, PERIOD, 3, now))
    }

    /// Body j's state of tick k alone (a per-body source).
    fn body(j: usize, k: u64) -> StateMsg {
        states(k).states[j].clone()
    }

    #[test]
    fn unsynchronised_bodies_start_a_quarter_period_after_my_state_with_the_newest_of_each() {
        let t0 = Instant::now();
        let (mut a, mut p) = fresh(t0);
        let mut out = Vec::new();
        p.on_body(1, body(1, 3), t0);
        p.on_body(2, body(2, 4), t0);
        p.on_body(0, body(0, 4), t0);
        let wake = p.advance(&mut a, t0, &mut out).unwrap();
        assert!(
            out.is_empty(),
            "body 1's state of tick 4 may still come: {out:?}"
        );
        assert_eq!(
            wake,
            t0 + PERIOD / 4,
            "it looks again when the quarter period is up"
        );
        p.advance(&mut a, t0 + PERIOD / 4, &mut out).unwrap();
        assert!(
            matches!(out[..], [Action::Terms { tick: 4, .. }]),
            "{out:?}"
        );
        assert_eq!(a.stalled_ticks, 0);
        // in step: at once
        out.clear();
        for j in 0..3 {
            p.on_body(j, body(j, 5), t0 + PERIOD);
        }
        p.advance(&mut a, t0 + PERIOD, &mut out).unwrap();
        assert!(
            out.iter()
                .any(|x| matches!(x, Action::Terms { tick: 5, .. })),
            "{out:?}"
        );
    }

    #[test]
    fn a_body_that_stops_publishing_makes_me_brake_until_it_is_back() {
        let t0 = Instant::now();
        let (mut a, mut p) = fresh(t0);
        let mut out = Vec::new();
        for j in 0..3 {
            p.on_body(j, body(j, 0), t0);
        }
        p.advance(&mut a, t0, &mut out).unwrap();
        // body 2 goes silent; mine and body 1 go on to tick 6 (6 > 0 + max_state_age 5)
        let t1 = t0 + 6 * PERIOD;
        p.on_body(0, body(0, 6), t1);
        p.on_body(1, body(1, 6), t1);
        out.clear();
        p.advance(&mut a, t1 + PERIOD / 4, &mut out).unwrap();
        let us: Vec<_> = out
            .iter()
            .filter_map(|x| match x {
                Action::U { tick: 6, u } => Some(*u),
                _ => None,
            })
            .collect();
        assert_eq!(us.len(), 1, "{out:?}");
        assert!(
            !out.iter()
                .any(|x| matches!(x, Action::Terms { tick: 6, .. })),
            "no terms from a stale position"
        );
        let own = formation_core::AgentState::at_rest(a.s.agents[0].p0, a.s.agents[0].q0);
        assert_eq!(us[0], formation_core::control::fail_safe(&a.s, a.me, &own));
        assert_eq!(a.stalled_ticks, 1);
        // within max_state_age it computes again
        let t2 = t1 + PERIOD;
        for j in 0..3 {
            p.on_body(j, body(j, 7), t2);
        }
        out.clear();
        p.advance(&mut a, t2, &mut out).unwrap();
        assert!(
            out.iter()
                .any(|x| matches!(x, Action::Terms { tick: 7, .. })),
            "{out:?}"
        );
        assert_eq!(a.stalled_ticks, 1);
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
