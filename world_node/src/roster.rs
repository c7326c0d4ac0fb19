//! Who is in the loop: per agent, whether its controller is active, which process (DDS
//! participant) is its accepted controller, and every wrench sample that was rejected.
//!
//! The world accepts a wrench for agent i only from one process, the *controller* of i: the
//! one participant that wrote `/agent_i/wrench` at the start, or, while i is lost, the first
//! process that sends a valid u_i for a recent tick (a restarted agent, or the old one back
//! on the wire: at most [`REVIVE_WINDOW`] ticks behind). Samples from any
//! other process (a duplicate agent with the same id, a rogue publisher, another run on the same
//! domain) are dropped and counted, as are non-finite values, values above the actuator bound
//! (`max_wrench`), stale and future ticks and stamps that are not a tick time. A rejected wrench
//! is never integrated: the body gets the last valid one (realtime, while fresh) or the
//! fail-safe wrench. The state messages carry `active` and `controller`, so the agents know
//! whose terms to wait for and whether they are the accepted process (docs/faults.md).
//!
//! Pure bookkeeping: no I/O, unit-tested below.

use formation_core::summary::{AgentCount, Duplicate, FaultEvent, Faults};
use formation_core::AgentId;
use nalgebra::Vector6;
use ros_shell::{hex, GuidPrefix};
use std::collections::BTreeSet;
use std::ops::RangeInclusive;

/// Default actuator bound [N, N m]: two orders of magnitude above the paper scenario's peak
/// |u| (8.5e3 N in its first second), so it only catches corrupt numbers.
pub const DEFAULT_MAX_WRENCH: f64 = 1e6;

/// How far behind the world's tick a late u of a lost agent may be and still bring it back
/// [ticks]. A process cut off for seconds comes back with a backlog of states (reliable DDS
/// delivers every one, in order) and answers old ticks first; were it back in the loop on the
/// first of those answers, the world would wait for the current tick while it is still working
/// through the backlog, and count it lost again. Within this window its backlog is a few
/// samples, drained well inside the world's deadline.
pub const REVIVE_WINDOW: u64 = 50;

/// Why a wrench sample was dropped (the keys of `faults.rejected_wrenches`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reject {
    NonFinite,
    OverBound,
    ForeignWriter,
    StaleTick,
    FutureTick,
    BadStamp,
}

impl Reject {
    pub const ALL: [Reject; 6] = [
        Reject::NonFinite,
        Reject::OverBound,
        Reject::ForeignWriter,
        Reject::StaleTick,
        Reject::FutureTick,
        Reject::BadStamp,
    ];
    pub fn key(self) -> &'static str {
        match self {
            Reject::NonFinite => "non_finite",
            Reject::OverBound => "over_bound",
            Reject::ForeignWriter => "foreign_writer",
            Reject::StaleTick => "stale_tick",
            Reject::FutureTick => "future_tick",
            Reject::BadStamp => "bad_stamp",
        }
    }
    fn index(self) -> usize {
        Reject::ALL.iter().position(|r| *r == self).unwrap_or(0)
    }
}

/// The verdict on one wrench sample.
#[derive(Debug, Clone, PartialEq)]
pub enum Offer {
    /// A valid u_i from the agent's controller.
    Accept(Vector6<f64>),
    /// A valid u_i from a new process while the agent was lost: it becomes the controller.
    Adopt(Vector6<f64>),
    /// A valid but stale u from a process answering for a lost agent: it is back in the loop
    /// from the next tick (its u for this tick came too late to use).
    Revive,
    /// From the controller, for the right tick, but unusable (NaN, inf, above the bound): the
    /// body gets the fail-safe wrench for this tick.
    Unusable(Reject),
    /// Dropped without effect (another process, a wrong tick).
    Dropped(Reject),
    /// From the controller, a copy of an answer already taken: for the tick whose u was
    /// accepted last, or the tick just before the ones usable now. Agents send their u again
    /// when the world sends a tick's states again (lockstep, the realtime start;
    /// `qos::best_effort`). Dropped, and neither a rejection nor a second answer (the
    /// recording keeps one).
    Repeat,
}

struct Slot {
    id: AgentId,
    active: bool,
    controller: Option<GuidPrefix>,
    fail_safe_ticks: u64,
    /// Other processes seen writing this agent's wrench (reported once each).
    others: BTreeSet<GuidPrefix>,
    /// The tick of the last u accepted from the controller.
    answered: Option<u64>,
}

/// The world's roster of agents.
pub struct Roster {
    slots: Vec<Slot>,
    max_wrench: f64,
    rejected: [u64; 6],
    faults: Faults,
    /// (agent index, process) of the claims recorded since the last [`Roster::take_new_claims`].
    new_claims: Vec<(usize, GuidPrefix)>,
}

impl Roster {
    /// Every agent active, no controller known yet.
    pub fn new(ids: &[AgentId], max_wrench: f64) -> Roster {
        Roster {
            slots: ids
                .iter()
                .map(|&id| Slot {
                    id,
                    active: true,
                    controller: None,
                    fail_safe_ticks: 0,
                    others: BTreeSet::new(),
                    answered: None,
                })
                .collect(),
            max_wrench,
            rejected: [0; 6],
            faults: Faults {
                max_wrench,
                ..Faults::default()
            },
            new_claims: Vec::new(),
        }
    }

    pub fn is_active(&self, i: usize) -> bool {
        self.slots[i].active
    }
    pub fn active_count(&self) -> usize {
        self.slots.iter().filter(|s| s.active).count()
    }
    /// The accepted process of agent i, all zero when none yet.
    pub fn controller(&self, i: usize) -> GuidPrefix {
        self.slots[i].controller.unwrap_or_default()
    }
    pub fn has_controller(&self, i: usize, p: &GuidPrefix) -> bool {
        self.slots[i].controller.as_ref() == Some(p)
    }

    /// At start-up: the one process that writes agent i's wrench topic is its controller.
    pub fn pin(&mut self, i: usize, p: GuidPrefix) {
        self.slots[i].controller = Some(p);
    }

    /// Judges a wrench sample for agent i written by `writer`, stamped `tick` (None: the stamp
    /// is not a tick time), at the world's tick `now`. `want` is the range of ticks usable now:
    /// lockstep wants exactly `now..=now`; realtime anything from the newest u_i it holds up to
    /// `now`.
    pub fn offer(
        &mut self,
        i: usize,
        writer: GuidPrefix,
        tick: Option<u64>,
        want: RangeInclusive<u64>,
        u: Vector6<f64>,
        now: u64,
    ) -> Offer {
        let verdict = self.judge(i, writer, tick, want, &u, now);
        match &verdict {
            Offer::Dropped(r) | Offer::Unusable(r) => self.rejected[r.index()] += 1,
            Offer::Adopt(_) | Offer::Accept(_) | Offer::Revive | Offer::Repeat => {}
        }
        if matches!(verdict, Offer::Accept(_) | Offer::Adopt(_)) {
            self.slots[i].answered = tick;
        }
        verdict
    }

    fn judge(
        &mut self,
        i: usize,
        writer: GuidPrefix,
        tick: Option<u64>,
        want: RangeInclusive<u64>,
        u: &Vector6<f64>,
        now: u64,
    ) -> Offer {
        let Some(tick) = tick else {
            return Offer::Dropped(Reject::BadStamp);
        };
        let valid = self.value_ok(u);
        let slot = &mut self.slots[i];
        let from_controller = slot.controller.is_none_or(|c| c == writer);
        if !slot.active {
            // A lost agent: the first process that answers with a valid u, the old one or a
            // restarted one, is its controller again and brings it back.
            if let Err(r) = valid {
                return Offer::Dropped(r);
            }
            if tick > *want.end() {
                return Offer::Dropped(Reject::FutureTick);
            }
            if tick + REVIVE_WINDOW < now {
                // Still catching up on a backlog: not back yet.
                return Offer::Dropped(Reject::StaleTick);
            }
            // The process it replaces is not a duplicate (a killed one lingers in the graph).
            if let Some(old) = slot.controller.replace(writer) {
                if old != writer {
                    slot.others.insert(old);
                }
            }
            return if tick >= *want.start() {
                Offer::Adopt(*u)
            } else {
                Offer::Revive
            };
        }
        if !from_controller {
            self.claim(i, writer, now);
            return Offer::Dropped(Reject::ForeignWriter);
        }
        if slot.answered == Some(tick) || tick + 1 == *want.start() {
            return Offer::Repeat;
        }
        if tick < *want.start() {
            return Offer::Dropped(Reject::StaleTick);
        }
        if tick > *want.end() {
            return Offer::Dropped(Reject::FutureTick);
        }
        if slot.controller.is_none() {
            slot.controller = Some(writer);
        }
        match valid {
            Ok(()) => Offer::Accept(*u),
            Err(r) => Offer::Unusable(r),
        }
    }

    /// Records a process seen in the DDS graph writing agent i's wrench beside its controller
    /// (reported once per process). False when already known.
    pub fn note_other_writer(&mut self, i: usize, p: GuidPrefix, now: u64) -> bool {
        self.slots[i].controller != Some(p) && self.claim(i, p, now)
    }

    /// Records process `p` claiming agent i beside its controller, once per process: in the
    /// faults, and for [`Roster::take_new_claims`]. False when already known.
    fn claim(&mut self, i: usize, p: GuidPrefix, now: u64) -> bool {
        let slot = &mut self.slots[i];
        if !slot.others.insert(p) {
            return false;
        }
        self.faults.duplicate_controllers.push(Duplicate {
            id: slot.id,
            participant: hex(&p),
            tick: now,
        });
        self.new_claims.push((i, p));
        true
    }

    /// The claims (agent index, process) recorded since the last call, by a wrench sample or
    /// the DDS graph: the world names each one once.
    pub fn take_new_claims(&mut self) -> Vec<(usize, GuidPrefix)> {
        std::mem::take(&mut self.new_claims)
    }

    fn value_ok(&self, u: &Vector6<f64>) -> Result<(), Reject> {
        if u.iter().any(|x| !x.is_finite()) {
            Err(Reject::NonFinite)
        } else if u.iter().any(|x| x.abs() > self.max_wrench) {
            Err(Reject::OverBound)
        } else {
            Ok(())
        }
    }

    /// Agent i is lost from tick `tick` on: its body goes on the fail-safe wrench and the
    /// others stop waiting for it. False when it was already lost.
    pub fn lose(&mut self, i: usize, tick: u64, t: f64, reason: String) -> bool {
        let slot = &mut self.slots[i];
        if !slot.active {
            return false;
        }
        slot.active = false;
        self.faults.lost.push(FaultEvent {
            id: slot.id,
            tick,
            t,
            reason,
        });
        true
    }

    /// Agent i is back in the loop (it sent a valid u while lost). False when it was active.
    pub fn rejoin(&mut self, i: usize, tick: u64, t: f64, reason: String) -> bool {
        let slot = &mut self.slots[i];
        if slot.active {
            return false;
        }
        slot.active = true;
        self.faults.rejoined.push(FaultEvent {
            id: slot.id,
            tick,
            t,
            reason,
        });
        true
    }

    /// One tick of agent i's body on the fail-safe wrench.
    pub fn count_fail_safe(&mut self, i: usize) {
        self.slots[i].fail_safe_ticks += 1;
    }

    /// Wrench samples rejected so far, of one kind.
    pub fn rejected(&self, r: Reject) -> u64 {
        self.rejected[r.index()]
    }

    /// Total rejected samples.
    pub fn rejected_total(&self) -> u64 {
        self.rejected.iter().sum()
    }

    /// The `faults` section of summary.json.
    pub fn faults(&self) -> Faults {
        let mut f = self.faults.clone();
        f.fail_safe_ticks = self
            .slots
            .iter()
            .map(|s| AgentCount {
                id: s.id,
                ticks: s.fail_safe_ticks,
            })
            .collect();
        f.rejected_wrenches = Reject::ALL
            .iter()
            .map(|r| (r.key().to_string(), self.rejected(*r)))
            .collect();
        f
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const A: GuidPrefix = [1; 12];
    const B: GuidPrefix = [2; 12];

    fn u(x: f64) -> Vector6<f64> {
        Vector6::from_element(x)
    }

    #[test]
    fn the_pinned_controller_is_accepted_and_others_dropped() {
        let mut r = Roster::new(&[1, 2], 1e3);
        r.pin(0, A);
        assert_eq!(
            r.offer(0, A, Some(5), 5..=5, u(1.0), 5),
            Offer::Accept(u(1.0))
        );
        assert_eq!(
            r.offer(0, B, Some(5), 5..=5, u(1.0), 5),
            Offer::Dropped(Reject::ForeignWriter)
        );
        // reported once per process, counted every time
        r.offer(0, B, Some(6), 6..=6, u(1.0), 6);
        let f = r.faults();
        assert_eq!(f.duplicate_controllers.len(), 1);
        assert_eq!(f.duplicate_controllers[0].participant, "02".repeat(12));
        assert_eq!(f.rejected_wrenches["foreign_writer"], 2);
    }

    #[test]
    fn bad_values_and_ticks_are_rejected() {
        let mut r = Roster::new(&[1], 1e3);
        r.pin(0, A);
        assert_eq!(
            r.offer(0, A, Some(3), 3..=3, u(f64::NAN), 3),
            Offer::Unusable(Reject::NonFinite)
        );
        assert_eq!(
            r.offer(0, A, Some(3), 3..=3, u(f64::NEG_INFINITY), 3),
            Offer::Unusable(Reject::NonFinite)
        );
        assert_eq!(
            r.offer(0, A, Some(3), 3..=3, u(1001.0), 3),
            Offer::Unusable(Reject::OverBound)
        );
        assert_eq!(
            r.offer(0, A, Some(3), 3..=3, u(1000.0), 3),
            Offer::Accept(u(1000.0))
        );
        assert_eq!(
            r.offer(0, A, Some(1), 3..=3, u(1.0), 3),
            Offer::Dropped(Reject::StaleTick)
        );
        // The u of the tick before, sent again: a copy, not a rejection.
        assert_eq!(r.offer(0, A, Some(2), 3..=3, u(1.0), 3), Offer::Repeat);
        // A copy of the answer of this tick, judged already: not a second answer.
        assert_eq!(r.offer(0, A, Some(3), 3..=3, u(1.0), 3), Offer::Repeat);
        assert_eq!(
            r.offer(0, A, Some(9), 3..=3, u(1.0), 3),
            Offer::Dropped(Reject::FutureTick)
        );
        assert_eq!(
            r.offer(0, A, None, 3..=3, u(1.0), 3),
            Offer::Dropped(Reject::BadStamp)
        );
        assert_eq!(r.rejected_total(), 6);
    }

    #[test]
    fn the_first_writer_is_pinned_when_none_was_known() {
        let mut r = Roster::new(&[1], 1e3);
        assert_eq!(
            r.offer(0, B, Some(0), 0..=0, u(1.0), 0),
            Offer::Accept(u(1.0))
        );
        assert_eq!(r.controller(0), B);
        assert_eq!(
            r.offer(0, A, Some(0), 0..=0, u(1.0), 0),
            Offer::Dropped(Reject::ForeignWriter)
        );
    }

    #[test]
    fn a_lost_agent_answering_from_far_behind_is_not_back_until_it_has_caught_up() {
        let mut r = Roster::new(&[1], 1e3);
        r.pin(0, A);
        assert!(r.lose(0, 10, 0.1, "no u".into()));
        let now = 10 + 2 * REVIVE_WINDOW;
        // the old process back on the wire, answering its backlog of states in order
        assert_eq!(
            r.offer(0, A, Some(now - REVIVE_WINDOW - 1), now..=now, u(1.0), now),
            Offer::Dropped(Reject::StaleTick)
        );
        assert!(!r.is_active(0));
        assert_eq!(
            r.offer(0, A, Some(now - REVIVE_WINDOW), now..=now, u(1.0), now),
            Offer::Revive
        );
        // realtime: the window counts from the world's tick, not from the newest u it holds
        assert_eq!(
            r.offer(0, A, Some(now - REVIVE_WINDOW - 1), 10..=now, u(1.0), now),
            Offer::Dropped(Reject::StaleTick)
        );
    }

    #[test]
    fn a_new_process_takes_over_only_a_lost_agent_with_a_valid_current_u() {
        let mut r = Roster::new(&[1], 1e3);
        r.pin(0, A);
        assert!(r.lose(0, 10, 0.1, "no u".into()));
        assert!(!r.lose(0, 11, 0.11, "again".into()));
        assert!(!r.is_active(0));
        // a NaN from the newcomer does not take over; a valid late u does, from the next tick
        assert_eq!(
            r.offer(0, B, Some(20), 20..=20, u(f64::NAN), 20),
            Offer::Dropped(Reject::NonFinite)
        );
        assert_eq!(r.controller(0), A);
        assert_eq!(r.offer(0, B, Some(19), 20..=20, u(1.0), 20), Offer::Revive);
        assert_eq!(r.controller(0), B);
        assert_eq!(
            r.offer(0, B, Some(20), 20..=20, u(1.0), 20),
            Offer::Adopt(u(1.0))
        );
        assert!(r.rejoin(0, 21, 0.21, "restarted".into()));
        assert!(r.is_active(0));
        // the old process, should it come back, is now the foreign one, but not reported as a
        // second controller (a killed process lingers in the DDS graph for its lease)
        assert_eq!(
            r.offer(0, A, Some(21), 21..=21, u(1.0), 21),
            Offer::Dropped(Reject::ForeignWriter)
        );
        let f = r.faults();
        assert_eq!(f.lost.len(), 1);
        assert_eq!(f.rejoined.len(), 1);
        assert!(f.duplicate_controllers.is_empty());
        assert!(!r.note_other_writer(0, A, 22));
        assert!(!r.note_other_writer(0, B, 22));
        assert!(r.note_other_writer(0, [3; 12], 22));
        assert!(!r.note_other_writer(0, [3; 12], 23));
    }

    #[test]
    fn fail_safe_ticks_are_counted_per_agent() {
        let mut r = Roster::new(&[4, 7], 1e3);
        r.count_fail_safe(1);
        r.count_fail_safe(1);
        let f = r.faults();
        assert_eq!(f.fail_safe_ticks[0].ticks, 0);
        assert_eq!(f.fail_safe_ticks[1].id, 7);
        assert_eq!(f.fail_safe_ticks[1].ticks, 2);
        assert!(!f.is_clean());
        assert!(Roster::new(&[1], 1.0).faults().is_clean());
    }
}
