//! The start-up watchdog: a node whose main thread stops making progress while it starts is
//! stuck inside the DDS library, and says so and exits instead of hanging silently.
//!
//! Why: RustDDS 0.15 can deadlock while a participant creates endpoints during a discovery
//! flood (found with 32 agent processes started at once, about 1 start in 6, by a backtrace
//! of the hung process): its discovery thread holds the discovery database while it blocks on
//! a full notification channel (capacity 32); the event loop, the one consumer of that channel,
//! waits to read the database; the main thread, creating an endpoint, waits to write it. No
//! thread ever moves again, the node never says READY, and the whole run waits for its
//! `--startup-timeout`. With the watchdog the hung process exits with an error naming the
//! cause, the launcher reports it, and `formation launch --respawn N` starts it again.
//!
//! Progress is any [`beat`]: every [`crate::Shell::wait`] and every endpoint created. The
//! watchdog is armed from the first [`crate::Shell`] until its last endpoint is created
//! ([`disarm`]); a running node is never watched, so a long computation cannot trip it.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

/// How long a starting node may go without progress before it counts as stuck. A start-up
/// step that is legitimately slow (an endpoint created while RustDDS's event loop is full) is
/// retried with back-off of at most ~5 s, beating each time.
pub const STALL: Duration = Duration::from_secs(30);

struct State {
    t0: Instant,
    /// Milliseconds since `t0` of the last progress.
    beat_ms: AtomicU64,
    armed: AtomicBool,
}

static STATE: OnceLock<State> = OnceLock::new();

fn state() -> &'static State {
    STATE.get_or_init(|| State {
        t0: Instant::now(),
        beat_ms: AtomicU64::new(0),
        armed: AtomicBool::new(false),
    })
}

fn now_ms(s: &State) -> u64 {
    s.t0.elapsed().as_millis() as u64
}

/// Records progress of the main thread. Called by every [`crate::Shell::wait`], so once
/// the watchdog is disarmed it is one atomic load (no clock read on the tick loop).
pub fn beat() {
    let s = state();
    if s.armed.load(Ordering::Relaxed) {
        s.beat_ms.store(now_ms(s), Ordering::Relaxed);
    }
}

/// Stops watching (the node has created all its endpoints). The thread ends within a period.
pub fn disarm() {
    state().armed.store(false, Ordering::Relaxed);
}

/// Whether the watchdog is watching.
pub fn armed() -> bool {
    state().armed.load(Ordering::Relaxed)
}

/// Starts watching, once per process (later calls only beat): checks every `period` whether
/// the last beat is older than `stall`, and then calls `on_stall` with the time since it.
pub fn arm(stall: Duration, period: Duration, on_stall: fn(Duration)) {
    let s = state();
    s.beat_ms.store(now_ms(s), Ordering::Relaxed);
    if s.armed.swap(true, Ordering::Relaxed) {
        return;
    }
    let spawned = std::thread::Builder::new()
        .name("startup watchdog".into())
        .spawn(move || loop {
            std::thread::sleep(period);
            let s = state();
            if !s.armed.load(Ordering::Relaxed) {
                return;
            }
            let since = Duration::from_millis(now_ms(s) - s.beat_ms.load(Ordering::Relaxed));
            if since > stall {
                on_stall(since);
                return;
            }
        });
    if spawned.is_err() {
        // Without a thread there is no watchdog; the node works as before.
        s.armed.store(false, Ordering::Relaxed);
    }
}

/// What a stuck node does: says why on its log and exits with
/// [`crate::process::exit::RUN_FAILED`] (the main thread cannot be unwound from inside a
/// deadlock).
pub fn exit_stuck(since: Duration) {
    let msg = format!(
        "no progress for {:.0} s while starting: stuck inside the DDS library (RustDDS 0.15 can deadlock when a participant creates endpoints while many participants start at once; docs/distributed.md, \"Start-up at scale\"); exiting so that the launcher reports it (`formation launch --respawn N` starts it again)",
        since.as_secs_f64()
    );
    log::error!("{msg}");
    std::process::exit(crate::process::exit::RUN_FAILED);
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::AtomicU64;

    static STALLED_AFTER_MS: AtomicU64 = AtomicU64::new(0);

    fn record(since: Duration) {
        STALLED_AFTER_MS.store(since.as_millis() as u64, Ordering::Relaxed);
    }

    #[test]
    fn a_main_thread_without_progress_is_reported_and_beats_hold_it_off() {
        arm(
            Duration::from_millis(300),
            Duration::from_millis(20),
            record,
        );
        assert!(armed());
        // Beating faster than the stall bound: never reported.
        for _ in 0..20 {
            std::thread::sleep(Duration::from_millis(50));
            beat();
        }
        assert_eq!(STALLED_AFTER_MS.load(Ordering::Relaxed), 0);
        // No more beats: reported once the bound has passed.
        std::thread::sleep(Duration::from_millis(600));
        let after = STALLED_AFTER_MS.load(Ordering::Relaxed);
        assert!((300..600).contains(&after), "reported after {after} ms");
        disarm();
        assert!(!armed());
    }
}
