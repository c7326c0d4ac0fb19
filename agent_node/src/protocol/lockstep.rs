//! Lockstep: each tick, all states of tick k -> my terms -> the terms of tick k of every agent
//! the world counts active -> u. An agent whose terms do not come within the tick timeout is
//! left out of that tick (the world then counts it lost and stops listing it as active); when
//! the world has moved past a tick this agent still works on (it was counted lost), the agent
//! joins the newest tick. My terms go again while a tick does not advance, my u when the world
//! sends the states of the tick I answered again (both topics are best-effort).

use super::{Abort, Action, Outbox, Timeouts};
use crate::agent::Agent;
use formation_core::control::GradientTerm;
use formation_core::AgentId;
use formation_msgs::formation_msgs::{AgentState as StateMsg, AgentStates, GradientTerms};
use ros_shell::GuidPrefix;
use ros_shell::Resend;
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

/// The longest wait between two looks at the wire.
const IDLE: Duration = Duration::from_millis(100);

/// My terms of the tick in progress, sent again while that tick does not advance: a receiver
/// that already has them drops the copy.
struct Outstanding {
    tick: u64,
    /// (index of the target in `s.agents`, the message).
    to: Vec<(usize, GradientTerms)>,
    first_sent: Instant,
    sent_at: Instant,
}

/// The terms samples of one tick, as they came: (source, writer, message). A list, not a map:
/// a tick has one sample per sender (a dozen in a 64-agent lattice) plus the copies sent again
/// while it stalls and any from another process, and a map per tick cost an allocation per
/// sender. A look for every sender's answer scans it once per sender.
type Received = Vec<(AgentId, GuidPrefix, GradientTerms)>;

/// Where the tick in progress is.
enum Phase {
    /// Waiting for the states of the tick.
    States,
    /// Terms published; waiting for the other agents' terms.
    Terms {
        own: Vec<GradientTerm>,
        failed: bool,
        /// Whose terms belong to this tick's sum (they sense me, and are active).
        senders: Vec<AgentId>,
    },
}

/// The lockstep protocol of one agent.
pub struct Lockstep {
    timeouts: Timeouts,
    /// The tick in progress.
    k: u64,
    /// Whether a first complete set of states came.
    started: bool,
    phase: Phase,
    phase_start: Instant,
    /// Start of the current phase-timing lap.
    lap: Instant,
    /// The states of each tick held, in scenario order. A tick's states come whole, in one
    /// sample: [`Inbox::states`](crate::inbox::Inbox::states) accepts only a sample with one
    /// state per agent, all of its tick. So every tick held is complete.
    states: BTreeMap<u64, Vec<StateMsg>>,
    terms: BTreeMap<u64, Received>,
    outstanding: Option<Outstanding>,
    resend: Resend,
    /// Samples of ticks before the last one answered, since the last [`Lockstep::advance`].
    stale: u64,
    /// The world sent the states of the tick I answered last again.
    asked_again: Option<u64>,
    /// Terms messages sent again.
    pub terms_resent: u64,
}

impl Lockstep {
    /// Waiting for the states of tick 0.
    pub fn new(timeouts: Timeouts, now: Instant) -> Lockstep {
        Lockstep {
            timeouts,
            k: 0,
            started: false,
            phase: Phase::States,
            phase_start: now,
            lap: now,
            states: BTreeMap::new(),
            terms: BTreeMap::new(),
            outstanding: None,
            resend: Resend::default(),
            stale: 0,
            asked_again: None,
            terms_resent: 0,
        }
    }

    /// A sample of `/world/states` written by `writer`.
    pub fn on_states(&mut self, a: &mut Agent, m: AgentStates, writer: GuidPrefix) {
        if !a.inbox.states(&a.ids, &m, writer) {
            return;
        }
        if m.tick >= self.k {
            // A copy sent again replaces the first.
            self.states.insert(m.tick, m.states);
        } else if m.tick + 1 == self.k {
            // The world sent the tick I answered last again: it still waits for a u.
            self.asked_again = Some(m.tick);
        } else {
            self.stale += 1;
        }
    }

    /// A sample of my `incoming_terms` written by `writer`.
    pub fn on_terms(&mut self, a: &mut Agent, m: GradientTerms, writer: GuidPrefix) {
        if !a.inbox.incoming(a.me, &a.others, &m) {
            return;
        }
        if m.tick >= self.k {
            self.terms
                .entry(m.tick)
                .or_default()
                .push((m.source, writer, m));
        } else if m.tick + 1 < self.k {
            // (Of the tick just answered: a copy its sender sent again, not stale.)
            self.stale += 1;
        }
    }

    /// Moves as far as the samples so far allow at time `now`, sending through `out`; returns
    /// how long to wait for more.
    pub fn advance(
        &mut self,
        a: &mut Agent,
        now: Instant,
        out: &mut impl Outbox,
    ) -> Result<Duration, Abort> {
        if let Some(t) = self.asked_again.take() {
            if matches!(self.phase, Phase::States) && a.answered > 0 && a.last_tick == t {
                out.act(Action::UAgain { tick: t })?;
            }
        }
        if self.started {
            a.inbox.counters.stale += self.stale;
        }
        self.stale = 0;
        // Every tick held is complete (`states`).
        let newest_complete = self.states.keys().next_back().copied();
        loop {
            let progressed = match &self.phase {
                Phase::States => match newest_complete.filter(|t| *t >= self.k) {
                    Some(k) => self.start(a, k, now, out)?,
                    None => false,
                },
                Phase::Terms { .. } => self.finish(a, newest_complete, now, out)?,
            };
            if !progressed {
                break;
            }
        }
        if matches!(self.phase, Phase::States) {
            let limit = if self.started {
                self.timeouts.tick
            } else {
                self.timeouts.startup
            } + Duration::from_secs(5);
            if now.saturating_duration_since(self.phase_start) > limit {
                return Err(Abort::Failed(format!(
                    "the world is gone: no complete set of states for tick {} from /world within {:.1} s; this agent stops (its last u was for tick {})",
                    self.k,
                    limit.as_secs_f64(),
                    a.last_tick
                )));
            }
        }
        let mut wait = IDLE;
        if let Some(o) = self.outstanding.as_mut() {
            let after = self.resend.after();
            if now.saturating_duration_since(o.sent_at) >= after {
                self.terms_resent += o.to.len() as u64;
                o.sent_at = now;
                out.act(Action::TermsAgain {
                    tick: o.tick,
                    to: o.to.clone(),
                })?;
            }
            wait = wait.min(after.saturating_sub(now.saturating_duration_since(o.sent_at)));
        }
        Ok(wait)
    }

    /// Starts tick k from its complete states: my terms, computed and sent. False when another
    /// process answers for this agent ([`Agent::may_answer`]): this one waits for the next tick.
    fn start(
        &mut self,
        a: &mut Agent,
        k: u64,
        now: Instant,
        out: &mut impl Outbox,
    ) -> Result<bool, Abort> {
        self.k = k;
        if let Some(o) = self.outstanding.take_if(|o| o.tick < k) {
            self.resend
                .note_cycle(now.saturating_duration_since(o.first_sent));
        }
        if !self.started {
            // The wait for the first states is start-up, not a tick's cost.
            self.lap = Instant::now();
        }
        self.started = true;
        self.states.retain(|&t, _| t >= k);
        self.terms.retain(|&t, _| t >= k);
        a.phases.lap(0, &mut self.lap);
        let st = &self.states[&k];
        if !a.may_answer(&st[a.idx], self.timeouts.tick, now)? {
            self.k += 1;
            self.phase_start = now;
            return Ok(false);
        }
        let started = a.start(k, st);
        self.outstanding = Some(Outstanding {
            tick: k,
            to: started.to.clone(),
            first_sent: now,
            sent_at: now,
        });
        out.act(Action::Terms {
            tick: k,
            to: started.to,
            all: started.all,
            contacts: started.contacts,
        })?;
        a.phases.lap(1, &mut self.lap);
        self.phase = Phase::Terms {
            own: started.own,
            failed: started.failed,
            senders: started.senders,
        };
        self.phase_start = now;
        Ok(true)
    }

    /// In phase Terms: answers tick k once every sender's terms are in or the timeout passed,
    /// or gives the tick up when the world has moved on. Whether it did either.
    fn finish(
        &mut self,
        a: &mut Agent,
        newest_complete: Option<u64>,
        now: Instant,
        out: &mut impl Outbox,
    ) -> Result<bool, Abort> {
        let k = self.k;
        if newest_complete.is_some_and(|t| t > k) {
            // The world stepped without my u (it counted me lost): join it.
            a.inbox.counters.abandoned_ticks += 1;
            self.phase = Phase::States;
            return Ok(true);
        }
        let Phase::Terms {
            own,
            failed,
            senders,
        } = &self.phase
        else {
            return Ok(false);
        };
        let limit = if k == 0 {
            self.timeouts.startup
        } else {
            self.timeouts.tick
        };
        let st = &self.states[&k];
        let got = self.terms.get(&k);
        // This runs for every sample that comes while the tick waits: look before collecting.
        if now.saturating_duration_since(self.phase_start) <= limit
            && !all_answered(a, senders, st, got)
        {
            return Ok(false); // keep waiting
        }
        let (answers, missing) = answers(a, senders, st, got);
        // Nothing to report unless some terms are missing now or were before (this runs every
        // tick: formatting the message for each other agent was 3 % of a 64-agent node's time).
        if !missing.is_empty() || a.any_overdue() {
            let what = format!("lockstep tick {k}");
            for id in a.others.clone() {
                a.note_overdue(id, missing.contains(&id), &what);
            }
        }
        if !missing.is_empty() {
            a.inbox.counters.missing_terms += 1;
        }
        let mut all = own.clone();
        for m in answers {
            if let Some(t) = a.inbox.usable_terms(m, a.me) {
                all.extend(t);
            }
        }
        count_foreign_terms(a, got, st);
        let failed = *failed;
        a.phases.lap(2, &mut self.lap);
        let states: Vec<Option<&StateMsg>> = st.iter().map(Some).collect();
        let u = a.command(k, &states, all, failed, 0.0);
        out.act(Action::U { tick: k, u })?;
        a.phases.lap(3, &mut self.lap);
        self.states.retain(|&t, _| t > k);
        self.terms.retain(|&t, _| t > k);
        self.k += 1;
        self.phase = Phase::States;
        self.phase_start = now;
        Ok(true)
    }
}

/// The answer of every sender of a tick that came from its controller (as the tick's states
/// name it), and the senders still missing.
fn answers<'a>(
    a: &Agent,
    senders: &[AgentId],
    st: &[StateMsg],
    got: Option<&'a Received>,
) -> (Vec<&'a GradientTerms>, Vec<AgentId>) {
    let mut answers = Vec::new();
    let mut missing = Vec::new();
    for id in senders {
        match answer_of(a, *id, st, got) {
            Some(m) => answers.push(m),
            None => missing.push(*id),
        }
    }
    (answers, missing)
}

/// Whether every sender's answer is in ([`answers`] without collecting them).
fn all_answered(a: &Agent, senders: &[AgentId], st: &[StateMsg], got: Option<&Received>) -> bool {
    senders
        .iter()
        .all(|id| answer_of(a, *id, st, got).is_some())
}

/// Sender `id`'s terms of the tick from its controller (as the tick's states name it).
fn answer_of<'a>(
    a: &Agent,
    id: AgentId,
    st: &[StateMsg],
    got: Option<&'a Received>,
) -> Option<&'a GradientTerms> {
    let j = a.s.index_of(id).unwrap_or(0);
    let c = st[j].controller;
    got?.iter()
        .find(|(source, w, _)| *source == id && (c == GuidPrefix::default() || *w == c))
        .map(|(_, _, m)| m)
}

/// Counts the terms samples of a finished tick that came from a process other than the
/// source's controller.
fn count_foreign_terms(a: &mut Agent, got: Option<&Received>, st: &[StateMsg]) {
    for (id, w, _) in got.into_iter().flatten() {
        let j = a.s.index_of(*id).unwrap_or(0);
        a.inbox.is_from_controller(w, &st[j].controller);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::testing::{agent, states, terms, ticks_of_u, ME, OTHER, T, WORLD};

    fn ms(t0: Instant, ms: u64) -> Instant {
        t0 + Duration::from_millis(ms)
    }

    /// The senders of agent 1 (index 0) at the initial poses.
    fn senders() -> Vec<AgentId> {
        let mut a = agent(0);
        let st = states(0).states;
        a.start(0, &st).senders
    }

    /// Agent 1 (index 0), a lockstep protocol started now, an empty outbox.
    fn start() -> (Agent, Instant, Lockstep, Vec<Action>) {
        let t0 = Instant::now();
        (agent(0), t0, Lockstep::new(T, t0), Vec::new())
    }

    #[test]
    fn a_states_sample_sent_again_replaces_the_first_and_one_of_mixed_ticks_is_refused() {
        let (mut a, t0, mut p, mut out) = start();
        let mut mixed = states(0);
        mixed.states[2].tick = 1;
        p.on_states(&mut a, mixed, WORLD);
        p.advance(&mut a, ms(t0, 1), &mut out).unwrap();
        assert!(out.is_empty(), "a tick never starts on part of its states");
        assert_eq!(a.inbox.counters.unknown_id, 1);
        p.on_states(&mut a, states(0), WORLD);
        let mut again = states(0);
        again.states[1].controller = OTHER;
        p.on_states(&mut a, again, WORLD);
        assert_eq!(p.states.len(), 1, "sent again: still one tick");
        assert_eq!(
            p.states[&0][1].controller, OTHER,
            "a copy sent again replaces the first"
        );
        p.advance(&mut a, ms(t0, 2), &mut out).unwrap();
        assert!(
            matches!(&out[..], [Action::Terms { tick: 0, .. }]),
            "{out:?}"
        );
    }

    #[test]
    fn a_tick_waits_for_every_sender_then_answers() {
        let mut a = agent(0);
        let from = senders();
        assert_eq!(from, vec![2, 3], "the test wants two senders");
        let t0 = Instant::now();
        let mut p = Lockstep::new(T, t0);
        let mut out = Vec::new();
        p.advance(&mut a, t0, &mut out).unwrap();
        assert!(out.is_empty(), "nothing before the states");
        p.on_states(&mut a, states(0), WORLD);
        p.advance(&mut a, ms(t0, 1), &mut out).unwrap();
        match &out[..] {
            [Action::Terms {
                tick: 0, to, all, ..
            }] => {
                let targets: Vec<usize> = to.iter().map(|(t, _)| *t).collect();
                assert_eq!(targets, vec![1, 2]);
                assert_eq!(all.source, 1);
            }
            other => panic!("{other:?}"),
        }
        out.clear();
        p.on_terms(&mut a, terms(2, 1, 0), OTHER);
        p.advance(&mut a, ms(t0, 2), &mut out).unwrap();
        assert!(ticks_of_u(&out).is_empty(), "agent 3's terms are missing");
        p.on_terms(&mut a, terms(3, 1, 0), OTHER);
        p.advance(&mut a, ms(t0, 3), &mut out).unwrap();
        assert_eq!(ticks_of_u(&out), vec![0]);
        assert_eq!((a.answered, a.last_tick), (1, 0));
        assert_eq!(a.inbox.counters.total(), 0);
    }

    #[test]
    fn missing_terms_are_left_out_after_the_timeout() {
        let (mut a, t0, mut p, mut out) = start();
        p.on_states(&mut a, states(0), WORLD);
        p.advance(&mut a, t0, &mut out).unwrap();
        p.on_terms(&mut a, terms(2, 1, 0), OTHER);
        // tick 0 waits the start-up timeout
        p.advance(&mut a, t0 + T.tick + Duration::from_secs(1), &mut out)
            .unwrap();
        assert!(ticks_of_u(&out).is_empty());
        p.advance(&mut a, t0 + T.startup + Duration::from_secs(1), &mut out)
            .unwrap();
        assert_eq!(ticks_of_u(&out), vec![0]);
        assert_eq!(a.inbox.counters.missing_terms, 1);
        // tick 1 waits the tick timeout
        out.clear();
        let t1 = t0 + T.startup + Duration::from_secs(2);
        p.on_states(&mut a, states(1), WORLD);
        p.advance(&mut a, t1, &mut out).unwrap();
        p.advance(&mut a, t1 + T.tick + Duration::from_millis(1), &mut out)
            .unwrap();
        assert_eq!(ticks_of_u(&out), vec![1]);
        assert_eq!(a.inbox.counters.missing_terms, 2);
    }

    #[test]
    fn terms_go_again_while_the_tick_stalls_and_u_when_the_world_asks_again() {
        let (mut a, t0, mut p, mut out) = start();
        p.on_states(&mut a, states(0), WORLD);
        let wait = p.advance(&mut a, t0, &mut out).unwrap();
        assert_eq!(
            wait,
            Resend::FIRST,
            "the first resend is due after {:?}",
            Resend::FIRST
        );
        out.clear();
        p.advance(&mut a, t0 + Resend::FIRST, &mut out).unwrap();
        match &out[..] {
            [Action::TermsAgain { tick: 0, to }] => assert_eq!(to.len(), 2),
            other => panic!("{other:?}"),
        }
        assert_eq!(p.terms_resent, 2);
        for id in [2, 3] {
            p.on_terms(&mut a, terms(id, 1, 0), OTHER);
        }
        out.clear();
        p.advance(&mut a, ms(t0, 150), &mut out).unwrap();
        assert_eq!(ticks_of_u(&out), vec![0]);
        // the world did not get my u: it sends tick 0 again
        out.clear();
        p.on_states(&mut a, states(0), WORLD);
        p.advance(&mut a, ms(t0, 300), &mut out).unwrap();
        assert_eq!(out[0], Action::UAgain { tick: 0 });
        // and my terms of tick 0 go on going again until tick 1 starts: a neighbour may still
        // wait for them
        assert!(
            matches!(out[1..], [Action::TermsAgain { tick: 0, .. }]),
            "{out:?}"
        );
        // a copy of tick 0's terms sent again is not stale; older samples are
        p.on_terms(&mut a, terms(2, 1, 0), OTHER);
        p.advance(&mut a, ms(t0, 301), &mut out).unwrap();
        assert_eq!(a.inbox.counters.stale, 0);
    }

    #[test]
    fn an_agent_the_world_moved_past_joins_the_newest_tick() {
        let (mut a, t0, mut p, mut out) = start();
        p.on_states(&mut a, states(0), WORLD);
        p.advance(&mut a, t0, &mut out).unwrap();
        p.on_states(&mut a, states(3), WORLD);
        out.clear();
        p.advance(&mut a, ms(t0, 5), &mut out).unwrap();
        assert!(
            matches!(out[..], [Action::Terms { tick: 3, .. }]),
            "{out:?}"
        );
        assert_eq!(a.inbox.counters.abandoned_ticks, 1);
        // samples of tick 1 are stale now
        p.on_terms(&mut a, terms(2, 1, 1), OTHER);
        p.advance(&mut a, ms(t0, 6), &mut out).unwrap();
        assert_eq!(a.inbox.counters.stale, 1);
    }

    #[test]
    fn only_the_named_controllers_terms_count() {
        let (mut a, t0, mut p, mut out) = start();
        let mut st = states(0);
        for m in &mut st.states {
            m.controller = [m.id as u8; 12];
        }
        st.states[0].controller = ME;
        p.on_states(&mut a, st, WORLD);
        p.advance(&mut a, t0, &mut out).unwrap();
        p.on_terms(&mut a, terms(2, 1, 0), [2; 12]);
        p.on_terms(&mut a, terms(3, 1, 0), OTHER); // a rogue speaking for agent 3
        p.advance(&mut a, ms(t0, 1), &mut out).unwrap();
        assert!(
            ticks_of_u(&out).is_empty(),
            "agent 3's controller did not answer"
        );
        p.on_terms(&mut a, terms(3, 1, 0), [3; 12]);
        p.advance(&mut a, ms(t0, 2), &mut out).unwrap();
        assert_eq!(ticks_of_u(&out), vec![0]);
        assert_eq!(a.inbox.counters.foreign_terms, 1);
        // states from another process than the world's are refused
        p.on_states(&mut a, states(1), OTHER);
        assert_eq!(a.inbox.counters.foreign_states, 1);
    }

    #[test]
    fn a_second_process_with_my_id_holds_back_then_gives_up() {
        let (mut a, t0, mut p, mut out) = start();
        let mut st = states(0);
        st.states[0].controller = OTHER; // the world accepts another process as agent 1
        p.on_states(&mut a, st.clone(), WORLD);
        p.advance(&mut a, t0, &mut out).unwrap();
        assert!(out.is_empty(), "{out:?}");
        let mut st1 = st;
        st1.tick = 1;
        for m in &mut st1.states {
            m.tick = 1;
        }
        p.on_states(&mut a, st1, WORLD);
        let late = t0 + T.tick + Duration::from_secs(3);
        match p.advance(&mut a, late, &mut out) {
            Err(Abort::BadInput(m)) => assert!(m.contains("two processes claim agent id 1"), "{m}"),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn without_states_the_world_counts_as_gone() {
        let (mut a, t0, mut p, mut out) = start();
        assert!(p.advance(&mut a, t0 + T.startup, &mut out).is_ok());
        match p.advance(&mut a, t0 + T.startup + Duration::from_secs(6), &mut out) {
            Err(Abort::Failed(m)) => assert!(m.contains("the world is gone"), "{m}"),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn non_finite_terms_count_as_an_empty_answer() {
        let (mut a, t0, mut p, mut out) = start();
        p.on_states(&mut a, states(0), WORLD);
        p.advance(&mut a, t0, &mut out).unwrap();
        let mut bad = terms(2, 1, 0);
        bad.terms[0].grad[2] = f64::NAN;
        p.on_terms(&mut a, bad, OTHER);
        p.on_terms(&mut a, terms(3, 1, 0), OTHER);
        out.clear();
        p.advance(&mut a, ms(t0, 1), &mut out).unwrap();
        match &out[..] {
            [Action::U { tick: 0, u }] => assert!(u.iter().all(|x| x.is_finite())),
            other => panic!("{other:?}"),
        }
        assert_eq!(a.inbox.counters.non_finite_terms, 1);
    }
}
