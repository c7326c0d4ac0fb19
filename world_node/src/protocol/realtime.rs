//! Realtime: wait for one u from every agent, then step on the wall clock every control period
//! holding the newest u_i of each agent (for at most `max_u_age` ticks, then the fail-safe
//! wrench). An agent without a new u for the tick timeout is lost (its body stays on the
//! fail-safe wrench) until a valid u comes again. When the world itself falls behind by more
//! than a period it slips the clock instead of stepping a burst of ticks with no new inputs.

use super::{Abort, Action, Outbox, Session, Status, Timeouts};
use crate::roster::Offer;
use log::{info, warn};
use nalgebra::Vector6;
use ros_shell::Resend;
use std::ops::RangeInclusive;
use std::time::{Duration, Instant};

/// How often (in ticks) the DDS graph is searched for a second process claiming an agent.
const SCAN_EVERY: u64 = 200;

/// The wait between two looks at the wire while the first u's come.
const START_POLL: Duration = Duration::from_millis(50);

enum Phase {
    /// Tick 0 is to be published.
    Begin,
    /// Tick 0 is out; waiting for a first u from everyone.
    Starting {
        deadline: Instant,
        sent_at: Instant,
    },
    /// Stepping: the next step is due at `deadline`.
    Running {
        deadline: Instant,
    },
    Done,
}

/// The world's realtime protocol.
pub struct Realtime {
    timeouts: Timeouts,
    max_u_age: u64,
    period: Duration,
    phase: Phase,
    /// The newest valid u of each agent, with its tick.
    u: Vec<Option<(u64, Vector6<f64>)>>,
    /// When each agent's newest u came.
    last_new: Vec<Instant>,
    /// Agents whose process is gone, to be lost at the next step.
    pub(super) gone: Vec<(usize, String)>,
    /// Start of the current phase-timing lap.
    lap: Instant,
    /// Times the world fell behind the wall clock, and by how much in all.
    slips: u64,
    slipped: Duration,
    /// Per agent: ticks its u was more than `max_u_age` ticks old.
    late_ticks: Vec<u64>,
    /// `/world/states` samples of tick 0 sent again.
    pub states_resent: u64,
}

impl Realtime {
    pub fn new(timeouts: Timeouts, max_u_age: u64, s: &Session, now: Instant) -> Realtime {
        let n = s.ids.len();
        Realtime {
            timeouts,
            max_u_age,
            period: Duration::from_secs_f64(s.w.scenario().control_period),
            phase: Phase::Begin,
            u: vec![None; n],
            last_new: vec![now; n],
            gone: Vec::new(),
            lap: now,
            slips: 0,
            slipped: Duration::ZERO,
            late_ticks: vec![0; n],
            states_resent: 0,
        }
    }

    /// Whether the first u's are still awaited.
    pub fn starting(&self) -> bool {
        matches!(self.phase, Phase::Begin | Phase::Starting { .. })
    }

    /// Per agent, the ticks whose u is usable now: from the newest one held to the world's.
    pub fn wants(&self, s: &Session) -> Vec<RangeInclusive<u64>> {
        let k = s.w.tick();
        self.u.iter().map(|x| x.map_or(0, |(t, _)| t)..=k).collect()
    }

    /// The roster's verdict on a wrench sample for agent i stamped `tick`: the newest valid u
    /// is kept; a valid u from a lost agent brings it back.
    pub fn on_offer(&mut self, s: &mut Session, i: usize, offer: Offer, tick: u64, now: Instant) {
        match offer {
            Offer::Revive => {
                self.last_new[i] = now;
                s.rejoin(i, "a process answers again (a late u)");
            }
            Offer::Accept(x) | Offer::Adopt(x) => {
                if self.u[i].is_some_and(|(t, _)| t > tick) {
                    return;
                }
                self.u[i] = Some((tick, x));
                self.last_new[i] = now;
                if !s.roster.is_active(i) {
                    s.rejoin(i, "a valid u arrived");
                }
            }
            Offer::Unusable(_) | Offer::Dropped(_) | Offer::Repeat => {}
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
                Phase::Begin => {
                    out.act(Action::Publish, s)?;
                    self.last_new.iter_mut().for_each(|t| *t = now);
                    self.phase = Phase::Starting {
                        deadline: now + self.timeouts.startup,
                        sent_at: now,
                    };
                }
                Phase::Starting { deadline, sent_at } => {
                    if self.u.iter().all(Option::is_some) {
                        self.lap = Instant::now();
                        self.phase = Phase::Running {
                            deadline: now + self.period,
                        };
                        continue;
                    }
                    // Tick 0's states go again while a u does not come (a lost state or u:
                    // both are read best-effort).
                    if now.saturating_duration_since(sent_at) >= Resend::FIRST {
                        out.act(Action::StatesAgain, s)?;
                        self.states_resent += 1;
                        self.phase = Phase::Starting {
                            deadline,
                            sent_at: now,
                        };
                    }
                    if now >= deadline {
                        let missing: Vec<String> = s
                            .ids
                            .iter()
                            .zip(&self.u)
                            .filter(|(_, x)| x.is_none())
                            .map(|(id, _)| format!("/agent_{id}"))
                            .collect();
                        return Err(Abort::Failed(format!(
                            "realtime start: no u from {} within {:.1} s",
                            missing.join(", "),
                            self.timeouts.startup.as_secs_f64()
                        )));
                    }
                    return Ok(Status::Running {
                        wake: (now + START_POLL).min(deadline),
                    });
                }
                Phase::Running { deadline } => {
                    if now < deadline {
                        return Ok(Status::Running { wake: deadline });
                    }
                    s.phases.lap(1, &mut self.lap);
                    self.step(s, now, out)?;
                    s.phases.lap(2, &mut self.lap);
                    out.act(Action::Publish, s)?;
                    s.phases.lap(0, &mut self.lap);
                    let mut next = deadline + self.period;
                    // (The step and the publishing took time: the wall clock now, or `now`
                    // where a test drives the protocol in its own time.)
                    let after = Instant::now().max(now);
                    if after > next {
                        // Behind the wall clock: slip rather than catch up in a burst.
                        self.slips += 1;
                        self.slipped += after - next;
                        next = after + self.period;
                    }
                    self.phase = if s.w.done() {
                        Phase::Done
                    } else {
                        Phase::Running { deadline: next }
                    };
                }
            }
        }
    }

    /// One tick: the gone and the silent agents lost, then the newest u of each active agent
    /// (the fail-safe wrench where it is too old or the agent is lost), one period of physics.
    fn step(&mut self, s: &mut Session, now: Instant, out: &mut impl Outbox) -> Result<(), Abort> {
        let k = s.w.tick();
        for (i, why) in std::mem::take(&mut self.gone) {
            s.lose(i, why)?;
        }
        if k.is_multiple_of(SCAN_EVERY) {
            out.act(Action::ScanDuplicates, s)?;
        }
        for i in 0..s.ids.len() {
            let silent = now.saturating_duration_since(self.last_new[i]);
            if s.roster.is_active(i) && silent > self.timeouts.tick {
                let why = format!(
                    "no new u for {:.1} s (process lost or stuck)",
                    silent.as_secs_f64()
                );
                s.lose(i, why)?;
            }
        }
        let u: Vec<Vector6<f64>> = (0..s.ids.len())
            .map(|i| match self.u[i] {
                Some((tick, ui))
                    if s.roster.is_active(i) && k.saturating_sub(tick) <= self.max_u_age =>
                {
                    ui
                }
                _ => {
                    if s.roster.is_active(i) {
                        self.late_ticks[i] += 1;
                    }
                    s.fail_safe(i)
                }
            })
            .collect();
        s.step(&u)
    }

    /// Logs how the run kept up with the wall clock.
    pub fn report(&self, s: &Session) {
        info!(
            "/world: realtime: the world slipped {} times ({:.3} s in all) behind the wall clock",
            self.slips,
            self.slipped.as_secs_f64()
        );
        for (i, c) in self.late_ticks.iter().enumerate() {
            if *c > 0 {
                warn!(
                    "/world: realtime: /agent_{} was more than {} ticks late on {c} ticks (fail-safe wrench applied)",
                    s.ids[i], self.max_u_age
                );
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::testing::{fail_safe_ticks, session, T, U};

    /// A protocol past its start: everyone sent a u of tick 0 at `t0`.
    fn running(s: &mut Session, t0: Instant, max_u_age: u64) -> (Realtime, Vec<Action>) {
        let mut p = Realtime::new(T, max_u_age, s, t0);
        let mut out = Vec::new();
        p.advance(s, t0, &mut out).unwrap();
        for i in 0..3 {
            p.on_offer(s, i, Offer::Accept(U), 0, t0);
        }
        p.advance(s, t0, &mut out).unwrap();
        assert!(!p.starting());
        (p, out)
    }

    #[test]
    fn it_steps_on_the_clock_once_everyone_answered() {
        let mut s = session();
        let t0 = Instant::now();
        let (mut p, mut out) = running(&mut s, t0, 5);
        assert_eq!(out, vec![Action::Publish]);
        let period = Duration::from_secs_f64(s.w.scenario().control_period);
        let far = t0 + Duration::from_secs(5);
        assert_eq!(s.w.tick(), 0);
        // one step per call once the deadline has passed (a slow world slips, no burst)
        p.advance(&mut s, far, &mut out).unwrap();
        assert_eq!(s.w.tick(), 1);
        assert_eq!(p.slips, 1);
        let st = p.advance(&mut s, far, &mut out).unwrap();
        assert_eq!(st, Status::Running { wake: far + period });
        p.advance(&mut s, far + period, &mut out).unwrap();
        assert_eq!(s.w.tick(), 2);
        assert_eq!(out.iter().filter(|a| **a == Action::Publish).count(), 3);
    }

    #[test]
    fn the_start_sends_tick_0_again_and_times_out_naming_who_is_missing() {
        let mut s = session();
        let t0 = Instant::now();
        let mut p = Realtime::new(T, 5, &s, t0);
        let mut out = Vec::new();
        p.advance(&mut s, t0, &mut out).unwrap();
        p.on_offer(&mut s, 0, Offer::Accept(U), 0, t0);
        p.on_offer(&mut s, 1, Offer::Accept(U), 0, t0);
        p.advance(&mut s, t0 + Resend::FIRST, &mut out).unwrap();
        assert_eq!(out, vec![Action::Publish, Action::StatesAgain]);
        assert!(p.starting());
        match p.advance(&mut s, t0 + T.startup, &mut out) {
            Err(Abort::Failed(m)) => {
                assert!(m.contains("no u from /agent_3 within 60.0 s"), "{m}")
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn a_u_older_than_max_u_age_gives_the_fail_safe_wrench() {
        let mut s = session();
        let t0 = Instant::now();
        let (mut p, mut out) = running(&mut s, t0, 2);
        for k in 1..=5u64 {
            // agents 1 and 2 answer every tick, agent 3 never again
            let tick = s.w.tick();
            for i in 0..2 {
                p.on_offer(&mut s, i, Offer::Accept(U), tick, t0);
            }
            p.advance(&mut s, t0 + Duration::from_secs(k), &mut out)
                .unwrap();
        }
        assert_eq!(s.w.tick(), 5);
        // ticks 0, 1, 2 use agent 3's u of tick 0; ticks 3 and 4 are too late
        assert_eq!(p.late_ticks, vec![0, 0, 2]);
        assert_eq!(fail_safe_ticks(&s), vec![0, 0, 2]);
        assert!(
            s.roster.is_active(2),
            "5 s without a u is within the tick timeout"
        );
    }

    #[test]
    fn a_silent_agent_is_lost_and_a_valid_u_brings_it_back() {
        let mut s = session();
        let t0 = Instant::now();
        let (mut p, mut out) = running(&mut s, t0, 5);
        for i in 0..2 {
            p.on_offer(&mut s, i, Offer::Accept(U), 0, t0 + Duration::from_secs(11));
        }
        p.advance(&mut s, t0 + Duration::from_secs(11), &mut out)
            .unwrap();
        assert!(!s.roster.is_active(2));
        assert!(s.roster.faults().lost[0]
            .reason
            .contains("no new u for 11.0 s"));
        p.on_offer(&mut s, 2, Offer::Adopt(U), 1, t0 + Duration::from_secs(12));
        assert!(s.roster.is_active(2));
        assert_eq!(s.roster.faults().rejoined.len(), 1);
    }

    #[test]
    fn only_a_newer_u_replaces_the_one_held() {
        let mut s = session();
        let t0 = Instant::now();
        let (mut p, _) = running(&mut s, t0, 5);
        p.on_offer(&mut s, 1, Offer::Accept(2.0 * U), 7, t0);
        p.on_offer(&mut s, 1, Offer::Accept(3.0 * U), 4, t0);
        assert_eq!(p.u[1], Some((7, 2.0 * U)));
        // what the roster accepts next for agent 2: from tick 7 on
        assert_eq!(*p.wants(&s)[1].start(), 7);
        assert_eq!(p.wants(&s)[0], 0..=0);
    }
}
