//! Simulation time on the wire (tick stamps, exact in integer nanoseconds) and the resend
//! timing of the lockstep protocols.

use anyhow::{bail, Result};
use std::borrow::Cow;

/// Simulation time of control ticks, exact in integer nanoseconds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TickClock {
    /// Control period [ns].
    pub period_ns: u64,
}

impl TickClock {
    /// The clock of a control period in seconds; it must be a whole number of nanoseconds,
    /// so that a stamp maps back to its tick exactly.
    pub fn new(control_period_s: f64) -> Result<TickClock> {
        let ns = control_period_s * 1e9;
        let rounded = ns.round();
        if rounded.is_nan() || rounded < 1.0 || (ns - rounded).abs() > 1e-3 {
            bail!("control period {control_period_s} s is not a whole number of nanoseconds");
        }
        Ok(TickClock {
            period_ns: rounded as u64,
        })
    }
    /// The stamp of tick `k`: `k * period`.
    pub fn stamp(&self, tick: u64) -> formation_msgs::builtin_interfaces::Time {
        formation_msgs::builtin_interfaces::Time::from_nanos(tick * self.period_ns)
    }
    /// The tick of a stamp made by [`TickClock::stamp`]; `None` if it falls between ticks.
    pub fn tick_of(&self, t: formation_msgs::builtin_interfaces::Time) -> Option<u64> {
        let ns = t.to_nanos()?;
        (ns % self.period_ns == 0).then_some(ns / self.period_ns)
    }
}

/// A header stamped with simulation time in frame `frame` (a `&'static str` such as
/// [`formation_msgs::std_msgs::WORLD`] is not copied).
pub fn header(
    stamp: formation_msgs::builtin_interfaces::Time,
    frame: impl Into<Cow<'static, str>>,
) -> formation_msgs::std_msgs::Header {
    formation_msgs::std_msgs::Header {
        stamp,
        frame_id: frame.into(),
    }
}

/// When a lockstep node sends a tick's samples again while that tick does not advance (the
/// best-effort topics, [`crate::qos::best_effort`]): four mean cycles, so that a busy
/// machine's ordinary waits do not double the traffic, within [`Resend::MIN`]..=[`Resend::MAX`].
#[derive(Debug, Clone, Default)]
pub struct Resend {
    /// Running mean of a lockstep cycle [s] (0: none measured yet).
    cycle_s: f64,
}

impl Resend {
    /// The shortest wait.
    pub const MIN: std::time::Duration = std::time::Duration::from_millis(10);
    /// The wait before the first tick's samples go again (no cycle measured yet; its wait
    /// includes the start of the others).
    pub const FIRST: std::time::Duration = std::time::Duration::from_millis(100);
    /// The longest wait: over a lossy link the reliable topics' repairs make cycles of a
    /// second and more, and four of those would let a lost sample hold its tick for seconds
    /// (past `--tick-timeout`).
    pub const MAX: std::time::Duration = std::time::Duration::from_millis(250);

    /// Folds one measured cycle (from the first send of a tick's samples to the next tick)
    /// into the running mean, counted at most as the wait in force ([`Resend::after`]).
    ///
    /// Every cycle counts. Counting only those that needed no resend (as before) kept the
    /// cycles shorter than the wait and dropped the longer ones, so the mean could only fall,
    /// and once every cycle needed a resend it never moved again: a 128-agent run resent its
    /// states 18 times per tick, every 16 ms against cycles of 290 ms, and ran 3.4 ticks/s
    /// instead of 14. Capped at the wait, a cycle that needed a resend lifts the mean by at
    /// most 30 %, so the waits grow until they cover the cycles, while a resend's own wait
    /// does not feed back into the next: with a share `p` of lost samples the mean settles
    /// at `0.1 (1 - p) / (0.1 - 0.4 p)` times the true cycle (1.5 at 10 %).
    pub fn note_cycle(&mut self, cycle: std::time::Duration) {
        let c = cycle.min(self.after()).as_secs_f64();
        self.cycle_s = if self.cycle_s == 0.0 {
            c
        } else {
            0.9 * self.cycle_s + 0.1 * c
        };
    }

    /// How long a tick's samples may go unanswered before they go again.
    pub fn after(&self) -> std::time::Duration {
        if self.cycle_s == 0.0 {
            return Self::FIRST;
        }
        std::time::Duration::from_secs_f64(4.0 * self.cycle_s).clamp(Self::MIN, Self::MAX)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tick_clock_is_exact() {
        let c = TickClock::new(0.01).unwrap();
        assert_eq!(c.period_ns, 10_000_000);
        for k in [0u64, 1, 99, 100, 2999, 3000, 1_000_000] {
            assert_eq!(c.tick_of(c.stamp(k)), Some(k));
        }
        assert!(TickClock::new(1e-10).is_err());
        assert!(TickClock::new(0.0).is_err());
        assert_eq!(
            c.tick_of(formation_msgs::builtin_interfaces::Time { sec: 0, nanosec: 5 }),
            None
        );
    }

    #[test]
    fn resend_waits_four_mean_cycles_within_its_bounds() {
        use std::time::Duration;
        let mut r = Resend::default();
        assert_eq!(r.after(), Resend::FIRST);
        r.note_cycle(Duration::from_millis(5));
        assert_eq!(r.after(), Duration::from_millis(20));
        r.note_cycle(Duration::from_millis(15)); // mean 6 ms
        assert!((r.after().as_secs_f64() - 0.024).abs() < 1e-9);
        r.note_cycle(Duration::from_secs(100)); // counted as the wait, 24 ms: mean 7.8 ms
        assert!((r.after().as_secs_f64() - 0.0312).abs() < 1e-9);
        for _ in 0..20 {
            r.note_cycle(Duration::from_secs(100));
        }
        assert_eq!(r.after(), Resend::MAX);
        let mut fast = Resend::default();
        fast.note_cycle(Duration::from_micros(100));
        assert_eq!(fast.after(), Resend::MIN);
    }

    /// Cycles that all need a resend (the machine got slower than the waits) lengthen the
    /// waits until they cover the cycles; then the resends stop.
    #[test]
    fn resend_waits_catch_up_with_cycles_that_all_needed_a_resend() {
        use std::time::Duration;
        let mut r = Resend::default();
        r.note_cycle(Duration::from_millis(4)); // a quick start: waits of 16 ms
        let cycle = Duration::from_millis(200);
        let mut resent = 0;
        for _ in 0..40 {
            if r.after() < cycle {
                resent += 1;
            }
            r.note_cycle(cycle);
        }
        assert!(r.after() >= cycle, "waits {:?}", r.after());
        assert!(resent < 30, "{resent} of 40 cycles needed a resend");
    }

    /// Over a lossy link (one cycle in ten lost and resent after the wait) the waits stay
    /// near the true cycle rather than growing to the maximum.
    #[test]
    fn resend_waits_stay_near_the_cycle_under_loss() {
        use std::time::Duration;
        let mut r = Resend::default();
        let cycle = Duration::from_millis(5);
        for i in 0..2000 {
            let measured = if i % 10 == 9 {
                r.after() + cycle
            } else {
                cycle
            };
            r.note_cycle(measured);
        }
        let mean = r.after().as_secs_f64() / 4.0;
        assert!(mean < 2.0 * cycle.as_secs_f64(), "mean cycle {mean} s");
    }
}
