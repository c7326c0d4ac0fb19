//! Lockstep: publish tick k, wait for the u_i stamped with tick k of every active agent, step,
//! repeat. An active agent without a u within the timeout is lost: its body is held on the
//! fail-safe wrench and the run goes on; a valid u from it (or from a restarted process with its
//! id) brings it back. The tick's states go again while it does not advance (the agents read
//! them best-effort).

use super::{Abort, Action, Outbox, Session, Status, Timeouts};
use crate::roster::Offer;
use nalgebra::Vector6;
use ros_shell::Resend;
use std::time::{Duration, Instant};

/// The longest wait between two looks at the wire.
const IDLE: Duration = Duration::from_millis(100);

/// How often the DDS graph is searched for a second process claiming an agent.
const SCAN_EVERY: Duration = Duration::from_secs(2);

enum Phase {
    /// The next tick is to be published.
    Next,
    /// Tick k is published; waiting for the u of every active agent.
    Waiting {
        sent: Instant,
        sent_at: Instant,
        deadline: Instant,
        timeout: Duration,
    },
    Done,
}

/// The world's lockstep protocol.
pub struct Lockstep {
    timeouts: Timeouts,
    /// `max_rate` [ticks/s]: hold tick k until k / max_rate seconds after tick 0 (0: no hold).
    max_rate: f64,
    t0: Instant,
    phase: Phase,
    /// Per agent: None = nothing yet, Some(Some(u)) valid, Some(None) unusable.
    u: Vec<Option<Option<Vector6<f64>>>>,
    /// Per agent: a process answered again for it (a late u).
    revived: Vec<bool>,
    /// Agents whose process is gone, to be lost where the protocol looks.
    pub(super) gone: Vec<(usize, String)>,
    resend: Resend,
    last_scan: Instant,
    /// The middle tick, and when it was published.
    half: u64,
    half_at: Option<Instant>,
    /// Start of the current phase-timing lap.
    lap: Instant,
    /// `/world/states` samples sent again.
    pub states_resent: u64,
    /// The ticks from the middle one to the last, and their wall time [s] (the `STATS` line's
    /// `second_half_ticks` and `second_half_s`: the rate once start-up transients are over).
    pub second_half: Option<(u64, f64)>,
}

impl Lockstep {
    pub fn new(timeouts: Timeouts, max_rate: f64, s: &Session, now: Instant) -> Lockstep {
        let n = s.ids.len();
        Lockstep {
            timeouts,
            max_rate,
            t0: now,
            phase: Phase::Next,
            u: vec![None; n],
            revived: vec![false; n],
            gone: Vec::new(),
            resend: Resend::default(),
            last_scan: now,
            half: s.w.scenario().ticks() / 2,
            half_at: None,
            lap: now,
            states_resent: 0,
            second_half: None,
        }
    }

    /// Whether wrenches are read now: while a tick waits for them.
    pub fn listening(&self) -> bool {
        matches!(self.phase, Phase::Waiting { .. })
    }

    /// The roster's verdict on a wrench sample for agent i of the tick in progress.
    pub fn on_offer(&mut self, i: usize, offer: Offer) {
        match offer {
            Offer::Accept(x) | Offer::Adopt(x) => self.u[i] = Some(Some(x)),
            Offer::Unusable(_) => self.u[i] = Some(None),
            Offer::Revive => self.revived[i] = true,
            Offer::Dropped(_) | Offer::Repeat => {}
        }
    }

    /// Moves as far as the inputs allow at `now`.
    pub fn advance(
        &mut self,
        s: &mut Session,
        now: Instant,
        out: &mut impl Outbox,
    ) -> Result<Status, Abort> {
        loop {
            match self.phase {
                Phase::Done => return Ok(Status::Done),
                Phase::Next => {
                    let k = s.w.tick();
                    if self.max_rate > 0.0 {
                        let due = self.t0 + Duration::from_secs_f64(k as f64 / self.max_rate);
                        if now < due {
                            return Ok(Status::Running { wake: due });
                        }
                    }
                    self.publish(s, now, out)?;
                }
                Phase::Waiting {
                    sent,
                    deadline,
                    timeout,
                    ..
                } => {
                    let k = s.w.tick();
                    let waiting = |me: &Self, s: &Session| {
                        (0..s.ids.len()).any(|i| s.roster.is_active(i) && me.u[i].is_none())
                    };
                    if waiting(self, s) {
                        for (i, why) in std::mem::take(&mut self.gone) {
                            s.lose(i, why)?;
                        }
                        if now < deadline {
                            return Ok(Status::Running {
                                wake: self.resend_due(now, out, s)?.min(deadline).min(now + IDLE),
                            });
                        }
                        for i in 0..s.ids.len() {
                            if s.roster.is_active(i) && self.u[i].is_none() {
                                let why = format!(
                                    "no u for tick {k} within {:.1} s (process lost or stuck)",
                                    timeout.as_secs_f64()
                                );
                                s.lose(i, why)?;
                            }
                        }
                    }
                    self.resend.note_cycle(now.saturating_duration_since(sent));
                    s.phases.lap(1, &mut self.lap);
                    self.step(s)?;
                    s.phases.lap(2, &mut self.lap);
                    self.phase = Phase::Next;
                }
            }
        }
    }

    /// Publishes the current tick, and starts waiting for its u (or ends the run).
    fn publish(
        &mut self,
        s: &mut Session,
        now: Instant,
        out: &mut impl Outbox,
    ) -> Result<(), Abort> {
        let k = s.w.tick();
        self.lap = Instant::now();
        out.act(Action::Publish, s)?;
        s.phases.lap(0, &mut self.lap);
        if k == self.half {
            self.half_at = Some(self.lap);
        }
        if s.w.done() {
            self.second_half = self
                .half_at
                .map(|h| (k - self.half, h.elapsed().as_secs_f64()));
            self.phase = Phase::Done;
            return Ok(());
        }
        // The first tick also covers the agents' last discovery steps. One second more than
        // the agents wait for each other's terms: when an agent is lost the others go on
        // without its terms first, and then the world stops waiting for it.
        let timeout = if k == 0 {
            self.timeouts.startup
        } else {
            self.timeouts.tick
        } + Duration::from_secs(1);
        self.u.iter_mut().for_each(|x| *x = None);
        self.revived.iter_mut().for_each(|x| *x = false);
        // (Publishing took time: the wall clock now, or `now` where a test drives the
        // protocol in its own time.)
        let now = Instant::now().max(now);
        if now.saturating_duration_since(self.last_scan) > SCAN_EVERY {
            self.last_scan = now;
            out.act(Action::ScanDuplicates, s)?;
        }
        self.phase = Phase::Waiting {
            sent: now,
            sent_at: now,
            deadline: now + timeout,
            timeout,
        };
        Ok(())
    }

    /// Sends the tick's states again once [`Resend::after`] has passed since the last send.
    /// Returns when the next is due.
    fn resend_due(
        &mut self,
        now: Instant,
        out: &mut impl Outbox,
        s: &mut Session,
    ) -> Result<Instant, Abort> {
        let after = self.resend.after();
        if let Phase::Waiting { sent_at, .. } = &mut self.phase {
            if now.saturating_duration_since(*sent_at) >= after {
                out.act(Action::StatesAgain, s)?;
                self.states_resent += 1;
                *sent_at = now;
            }
            return Ok(*sent_at + after);
        }
        Ok(now + after)
    }

    /// The tick's wrenches (the fail-safe one where none is usable), after bringing back the
    /// agents that answered again; one control period of physics.
    fn step(&mut self, s: &mut Session) -> Result<(), Abort> {
        let k = s.w.tick();
        for i in 0..s.ids.len() {
            if matches!(self.u[i], Some(Some(_))) && !s.roster.is_active(i) {
                s.rejoin(i, &format!("a valid u for tick {k} arrived"));
            } else if self.revived[i] && !s.roster.is_active(i) {
                s.rejoin(
                    i,
                    &format!(
                        "a process answers again (a late u); in the loop from tick {}",
                        k + 1
                    ),
                );
            }
        }
        let u: Vec<Vector6<f64>> = (0..s.ids.len())
            .map(|i| match self.u[i] {
                Some(Some(x)) => x,
                _ => s.fail_safe(i),
            })
            .collect();
        s.step(&u)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::testing::{fail_safe_ticks, session, T, U};
    use crate::roster::Reject;

    /// The test session, a lockstep protocol started now at `max_rate`, an empty outbox.
    fn start(max_rate: f64) -> (Session, Instant, Lockstep, Vec<Action>) {
        let s = session();
        let t0 = Instant::now();
        let p = Lockstep::new(T, max_rate, &s, t0);
        (s, t0, p, Vec::new())
    }

    #[test]
    fn each_tick_waits_for_every_u_then_steps() {
        let (mut s, t0, mut p, mut out) = start(0.0);
        assert!(!p.listening());
        let st = p.advance(&mut s, t0, &mut out).unwrap();
        assert_eq!(out, vec![Action::Publish]);
        assert!(matches!(st, Status::Running { .. }));
        assert!(p.listening());
        p.on_offer(0, Offer::Accept(U));
        p.on_offer(1, Offer::Accept(U));
        p.advance(&mut s, t0, &mut out).unwrap();
        assert_eq!(s.w.tick(), 0, "agent 3's u is missing");
        p.on_offer(2, Offer::Dropped(Reject::ForeignWriter));
        p.advance(&mut s, t0, &mut out).unwrap();
        assert_eq!(s.w.tick(), 0, "a dropped sample is no answer");
        p.on_offer(2, Offer::Accept(U));
        p.advance(&mut s, t0, &mut out).unwrap();
        assert_eq!(s.w.tick(), 1);
        assert_eq!(out, vec![Action::Publish, Action::Publish]);
        assert_eq!(fail_safe_ticks(&s), vec![0, 0, 0]);
    }

    #[test]
    fn an_unusable_u_answers_the_tick_with_the_fail_safe_wrench() {
        let (mut s, t0, mut p, mut out) = start(0.0);
        p.advance(&mut s, t0, &mut out).unwrap();
        p.on_offer(0, Offer::Accept(U));
        p.on_offer(1, Offer::Unusable(Reject::NonFinite));
        p.on_offer(2, Offer::Accept(U));
        p.advance(&mut s, t0, &mut out).unwrap();
        assert_eq!(s.w.tick(), 1);
        assert_eq!(fail_safe_ticks(&s), vec![0, 1, 0]);
        assert!(
            s.roster.is_active(1),
            "an unusable u does not lose the agent"
        );
    }

    #[test]
    fn an_agent_without_u_is_lost_at_the_deadline_and_rejoins_with_a_valid_one() {
        let (mut s, t0, mut p, mut out) = start(0.0);
        p.advance(&mut s, t0, &mut out).unwrap();
        p.on_offer(0, Offer::Accept(U));
        p.on_offer(1, Offer::Accept(U));
        // tick 0 waits the start-up timeout and one second
        p.advance(&mut s, t0 + T.startup, &mut out).unwrap();
        assert_eq!(s.w.tick(), 0);
        let t1 = t0 + T.startup + Duration::from_secs(2);
        p.advance(&mut s, t1, &mut out).unwrap();
        assert_eq!(s.w.tick(), 1);
        assert!(!s.roster.is_active(2));
        let lost = s.roster.faults().lost;
        assert_eq!((lost.len(), lost[0].id, lost[0].tick), (1, 3, 0));
        assert!(
            lost[0].reason.contains("no u for tick 0 within 61.0 s"),
            "{}",
            lost[0].reason
        );
        // tick 1 does not wait for the lost agent
        p.on_offer(0, Offer::Accept(U));
        p.on_offer(1, Offer::Accept(U));
        p.advance(&mut s, t1, &mut out).unwrap();
        assert_eq!(s.w.tick(), 2);
        assert_eq!(fail_safe_ticks(&s), vec![0, 0, 2]);
        // a valid u of tick 2 brings it back
        for i in 0..3 {
            p.on_offer(i, Offer::Adopt(U));
        }
        p.advance(&mut s, t1, &mut out).unwrap();
        assert_eq!(s.w.tick(), 3);
        assert!(s.roster.is_active(2));
        assert_eq!(s.roster.faults().rejoined.len(), 1);
        assert_eq!(fail_safe_ticks(&s), vec![0, 0, 2]);
    }

    #[test]
    fn a_gone_process_is_lost_at_once_and_every_agent_lost_ends_the_run() {
        let (mut s, t0, mut p, mut out) = start(0.0);
        p.advance(&mut s, t0, &mut out).unwrap();
        p.gone.push((2, "it reported FAILED".into()));
        p.on_offer(0, Offer::Accept(U));
        p.on_offer(1, Offer::Accept(U));
        p.advance(&mut s, t0, &mut out).unwrap();
        // lost while the tick waited; the next look steps without it
        p.advance(&mut s, t0, &mut out).unwrap();
        assert_eq!(s.w.tick(), 1);
        p.gone.push((0, "gone".into()));
        p.gone.push((1, "gone too".into()));
        match p.advance(&mut s, t0, &mut out) {
            Err(Abort::Failed(m)) => assert!(m.contains("every agent is lost"), "{m}"),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn the_states_go_again_while_a_tick_stalls() {
        let (mut s, t0, mut p, mut out) = start(0.0);
        let Status::Running { wake } = p.advance(&mut s, t0, &mut out).unwrap() else {
            panic!("running");
        };
        assert!(wake <= t0 + Duration::from_secs(1) + Resend::FIRST);
        out.clear();
        let later = Instant::now().max(t0) + Resend::FIRST;
        p.advance(&mut s, later, &mut out).unwrap();
        assert_eq!(out, vec![Action::StatesAgain]);
        assert_eq!(p.states_resent, 1);
    }

    /// A tick whose states went again still counts towards the mean cycle: counting only the
    /// ticks without a resend froze the waits once every tick needed one (a resend storm).
    #[test]
    fn a_tick_that_needed_its_states_again_lengthens_the_waits() {
        let (mut s, t0, mut p, mut out) = start(0.0);
        // driven in its own time, past the wall clock of the test
        let base = t0 + Duration::from_secs(10);
        p.advance(&mut s, base, &mut out).unwrap();
        let again = base + Resend::FIRST;
        p.advance(&mut s, again, &mut out).unwrap();
        assert_eq!(p.states_resent, 1);
        for i in 0..3 {
            p.on_offer(i, Offer::Accept(U));
        }
        p.advance(&mut s, again + Duration::from_millis(50), &mut out)
            .unwrap();
        assert_eq!(s.w.tick(), 1);
        // the 150-ms cycle counted (as the first wait, 100 ms): four of that, within the bounds
        assert_eq!(p.resend.after(), Resend::MAX);
    }

    #[test]
    fn every_tick_is_stepped_then_the_run_is_done() {
        let mut s = session();
        let ticks = s.w.scenario().ticks();
        let t0 = Instant::now();
        let mut p = Lockstep::new(T, 0.0, &s, t0);
        let mut out = Vec::new();
        let mut status = p.advance(&mut s, t0, &mut out).unwrap();
        while status != Status::Done {
            for i in 0..3 {
                p.on_offer(i, Offer::Accept(U));
            }
            status = p.advance(&mut s, t0, &mut out).unwrap();
        }
        assert_eq!(s.w.tick(), ticks);
        let published = out.iter().filter(|a| **a == Action::Publish).count() as u64;
        assert_eq!(published, ticks + 1, "every tick and the final states");
        assert!(!p.listening());
    }

    #[test]
    fn max_rate_holds_each_tick_until_its_time() {
        let (mut s, t0, mut p, mut out) = start(100.0);
        p.advance(&mut s, t0, &mut out).unwrap();
        for i in 0..3 {
            p.on_offer(i, Offer::Accept(U));
        }
        let status = p.advance(&mut s, t0, &mut out).unwrap();
        assert_eq!(
            status,
            Status::Running {
                wake: t0 + Duration::from_millis(10)
            }
        );
        assert_eq!(out, vec![Action::Publish], "tick 1 waits 10 ms");
        p.advance(&mut s, t0 + Duration::from_millis(10), &mut out)
            .unwrap();
        assert_eq!(out, vec![Action::Publish, Action::Publish]);
    }
}
