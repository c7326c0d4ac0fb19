//! The progress bar of a run: simulated time, ticks per second, the largest formation-edge
//! error and the smallest spec margin. Shared by `simulate` and `launch`.
//!
//! Hidden with `--quiet` and when stderr is not a terminal; it appears only once a run has
//! lasted a second (short runs print nothing). Cheap to call every tick: ask [`RunProgress::due`]
//! before computing the values, and [`RunProgress::update`] redraws at most ten times a second.

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::time::{Duration, Instant};

/// How long a run goes before the bar appears.
const SHOW_AFTER: Duration = Duration::from_secs(1);
/// Least time between two redraws.
const REDRAW: Duration = Duration::from_millis(100);

/// A progress bar over the control ticks of one run.
pub struct RunProgress {
    bar: Option<ProgressBar>,
    total: u64,
    start: Instant,
    last: Option<Instant>,
    shown: bool,
}

impl RunProgress {
    /// A bar over `total_ticks` ticks; inert when `quiet` or when stderr is not a terminal.
    pub fn new(total_ticks: u64, quiet: bool) -> Self {
        let active = !quiet && std::io::stderr().is_terminal();
        Self::with_bar(total_ticks, active)
    }

    fn with_bar(total_ticks: u64, active: bool) -> Self {
        let bar = active.then(|| {
            let bar =
                ProgressBar::with_draw_target(Some(total_ticks), ProgressDrawTarget::hidden());
            bar.set_style(
                ProgressStyle::with_template(
                    "{prefix} [{bar:28.cyan/blue}] {percent:>3}%  eta {eta:<3}  {msg}",
                )
                .expect("valid template")
                .progress_chars("=> "),
            );
            bar
        });
        RunProgress {
            bar,
            total: total_ticks,
            start: Instant::now(),
            last: None,
            shown: false,
        }
    }

    /// Whether an [`update`](Self::update) now would be drawn; false when hidden. Lets the
    /// caller skip computing edge errors and margins on most ticks.
    pub fn due(&self) -> bool {
        self.bar.is_some()
            && self.start.elapsed() >= SHOW_AFTER
            && self.last.is_none_or(|l| l.elapsed() >= REDRAW)
    }

    /// Reports tick `tick` at simulated time `t` [s], the largest edge error
    /// ||x_i - x_j - x_ij,des|| and the smallest spec margin (`margin_name`, e.g. the spec key).
    pub fn update(
        &mut self,
        tick: u64,
        t: f64,
        max_edge_error: f64,
        smallest_margin: f64,
        margin_name: &str,
    ) {
        let Some(bar) = &self.bar else {
            return;
        };
        if self.start.elapsed() < SHOW_AFTER {
            return;
        }
        if !self.shown {
            self.shown = true;
            bar.set_draw_target(ProgressDrawTarget::stderr_with_hz(10));
            bar.reset_elapsed();
        }
        self.last = Some(Instant::now());
        bar.set_position(tick.min(self.total));
        bar.set_prefix(format!("t = {t:7.2} s"));
        let rate = tick as f64 / self.start.elapsed().as_secs_f64().max(1e-9);
        bar.set_message(message(rate, max_edge_error, smallest_margin, margin_name));
    }

    /// Ends the bar, leaving its last line on screen if it was shown.
    pub fn finish(&mut self) {
        if let Some(bar) = self.bar.take() {
            if self.shown {
                let secs = self.start.elapsed().as_secs_f64();
                bar.set_prefix(format!("done in {secs:.1} s"));
                bar.set_position(self.total);
                bar.finish();
            } else {
                bar.finish_and_clear();
            }
        }
    }
}

impl Drop for RunProgress {
    fn drop(&mut self) {
        if let Some(bar) = self.bar.take() {
            bar.abandon();
        }
    }
}

/// The message part of the bar.
fn message(
    ticks_per_s: f64,
    max_edge_error: f64,
    smallest_margin: f64,
    margin_name: &str,
) -> String {
    format!(
        "{ticks_per_s:.0} ticks/s  max edge error {max_edge_error:.2e}  smallest margin {smallest_margin:.3} ({margin_name})"
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hidden_bar_is_inert() {
        let mut p = RunProgress::with_bar(100, false);
        assert!(!p.due());
        p.update(5, 0.05, 1.0, 0.3, "connectivity");
        p.finish();
    }

    #[test]
    fn active_bar_waits_a_second_then_throttles() {
        let mut p = RunProgress::with_bar(100, true);
        assert!(!p.due(), "nothing before a second has passed");
        p.start -= SHOW_AFTER;
        assert!(p.due());
        p.update(50, 0.5, 1e-3, 0.41, "obstacle_collision");
        assert!(p.shown);
        assert!(!p.due(), "throttled right after a redraw");
        p.finish();
    }

    #[test]
    fn message_format() {
        assert_eq!(
            message(1523.4, 1.5e-3, 0.4142, "obstacle_collision"),
            "1523 ticks/s  max edge error 1.50e-3  smallest margin 0.414 (obstacle_collision)"
        );
    }
}
