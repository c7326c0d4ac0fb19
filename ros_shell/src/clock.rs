//! Simulation time on the wire (tick stamps, exact in integer nanoseconds) and the resend
//! timing of the lockstep protocols.

use anyhow::{bail, Result};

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

/// A header stamped with simulation time in frame `frame`.
pub fn header(
    stamp: formation_msgs::builtin_interfaces::Time,
    frame: &str,
) -> formation_msgs::std_msgs::Header {
    formation_msgs::std_msgs::Header {
        stamp,
        frame_id: frame.to_string(),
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

    /// Folds one measured cycle into the running mean. Only cycles that needed no resend
    /// count: a resend's wait would otherwise lengthen the next one, and over a lossy link
    /// every wait would grow to [`Resend::MAX`].
    pub fn note_cycle(&mut self, cycle: std::time::Duration) {
        let c = cycle.as_secs_f64();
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
        r.note_cycle(Duration::from_secs(100));
        assert_eq!(r.after(), Resend::MAX);
        let mut fast = Resend::default();
        fast.note_cycle(Duration::from_micros(100));
        assert_eq!(fast.after(), Resend::MIN);
    }
}
