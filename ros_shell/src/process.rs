//! The process around a node or a CLI command: exit codes, signals, logging, the malloc arena,
//! the scenario loader and the run folder. The same for `world_node`, `agent_node` and
//! `formation`.

use anyhow::{Context as _, Result};
use formation_core::safety_log::SafetyLog;
use formation_core::summary::Summary;
use formation_core::validate::{self, Report};
use formation_core::{Scenario, World};
use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicI32, Ordering};

/// Exit codes of the node binaries and of `formation`, in one table (the launcher maps a
/// node's to its own).
pub mod exit {
    /// A node: the run completed (whether the specs held is in `summary.json`).
    /// `formation`: every spec held (and, for `campaign`, every run with the layer was safe).
    pub const OK: i32 = 0;
    /// A node: the run failed (a peer was lost or timed out, a protocol error).
    pub const RUN_FAILED: i32 = 1;
    /// `formation simulate|launch`: a spec was violated or the formation did not converge;
    /// `formation campaign`: a run with the safety layer violated a spec.
    pub const SPEC_VIOLATED: i32 = 1;
    /// Bad input: arguments, scenario file.
    pub const BAD_INPUT: i32 = 2;
    /// `formation launch|bench`: a process it started failed or was lost.
    pub const PROCESS_FAILED: i32 = 3;
    /// Stopped by SIGINT/SIGTERM (or SIGHUP for `formation launch|bench`).
    pub const INTERRUPTED: i32 = 130;
}

/// Why a node's run stopped early; each has its exit code ([`Abort::exit_code`]).
#[derive(Debug, Clone, PartialEq)]
pub enum Abort {
    /// Bad input from the user (a file, a flag, two processes with one id).
    BadInput(String),
    /// The run failed (a peer lost or timed out, a protocol error).
    Failed(String),
    /// Stopped by this signal.
    Interrupted(i32),
}

impl Abort {
    /// The node's exit code for it ([`exit`]).
    pub fn exit_code(&self) -> i32 {
        match self {
            Abort::BadInput(_) => exit::BAD_INPUT,
            Abort::Failed(_) => exit::RUN_FAILED,
            Abort::Interrupted(_) => exit::INTERRUPTED,
        }
    }
}

impl From<anyhow::Error> for Abort {
    fn from(e: anyhow::Error) -> Self {
        Abort::Failed(format!("{e:#}"))
    }
}

/// Reads and validates a scenario file: the scenario and its validation report. An invalid
/// scenario is an error (with the report and a pointer to `--allow-infeasible`) unless
/// `allow_invalid`; then the caller sees `!report.is_ok()` and should say it runs anyway.
pub fn load_scenario(path: &Path, allow_invalid: bool) -> Result<(Scenario, Report)> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read scenario file {}", path.display()))?;
    let origin = path.display().to_string();
    let (s, report) = validate::load(&text, &origin)?;
    if !report.is_ok() && !allow_invalid {
        anyhow::bail!(
            "{origin}: invalid scenario (run with --allow-infeasible to run it anyway):\n{report}"
        );
    }
    Ok((s, report))
}

/// The files of a run folder, written by `formation simulate` and by `world_node` alike:
/// `summary.json`, `summary.txt`, `trajectory.csv`, `safety.csv` and `scenario.yaml`
/// (the README, "The run summary", describes them).
pub fn write_run_folder(
    dir: &Path,
    s: &Scenario,
    w: &World,
    safety: &SafetyLog,
    summary: &Summary,
) -> Result<()> {
    std::fs::create_dir_all(dir)
        .with_context(|| format!("cannot create output folder {}", dir.display()))?;
    for (name, text) in [
        ("summary.json", summary.to_json_pretty()),
        ("summary.txt", summary.table()),
        ("trajectory.csv", w.trajectory_csv()),
        ("safety.csv", safety.csv(s)),
        ("scenario.yaml", s.to_yaml()),
    ] {
        let path = dir.join(name);
        std::fs::write(&path, text).with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(())
}

static STOP: AtomicBool = AtomicBool::new(false);
static STOP_SIGNAL: AtomicI32 = AtomicI32::new(0);

extern "C" fn on_stop_signal(sig: libc::c_int) {
    STOP_SIGNAL.store(sig, Ordering::SeqCst);
    STOP.store(true, Ordering::SeqCst);
}

/// SIGINT and SIGTERM set a flag ([`stop_requested`]) instead of killing the process, so the
/// loops can return and drop the DDS participant cleanly. A second signal of either kind
/// kills the process at once (the handler is installed with `SA_RESETHAND`).
pub fn install_signal_handlers() {
    unsafe {
        let mut sa: libc::sigaction = std::mem::zeroed();
        sa.sa_sigaction = on_stop_signal as *const () as usize;
        sa.sa_flags = libc::SA_RESETHAND;
        libc::sigemptyset(&mut sa.sa_mask);
        libc::sigaction(libc::SIGINT, &sa, std::ptr::null_mut());
        libc::sigaction(libc::SIGTERM, &sa, std::ptr::null_mut());
    }
}

/// One glibc malloc arena for the whole process, unless `MALLOC_ARENA_MAX` is set (then glibc
/// has applied that). Each of a node's three threads (the loop, RustDDS's event loop and its
/// discovery) would otherwise get an arena of its own, each holding freed memory: 1.5-2.5 MiB
/// of a paper agent's ~19.5 MiB RSS (docs/benchmarks.md). Call it first in `main`, before any
/// thread exists.
pub fn one_malloc_arena() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    if std::env::var_os("MALLOC_ARENA_MAX").is_none() {
        // SAFETY: mallopt only sets an allocator parameter; no other thread runs yet.
        unsafe {
            libc::mallopt(libc::M_ARENA_MAX, 1);
        }
    }
}

/// Whether SIGINT/SIGTERM arrived (after [`install_signal_handlers`]).
pub fn stop_requested() -> bool {
    STOP.load(Ordering::SeqCst)
}

/// The signal that set [`stop_requested`] (0 if none).
pub fn stop_signal() -> i32 {
    STOP_SIGNAL.load(Ordering::SeqCst)
}

/// Sets up logging: `RUST_LOG` if set, else our own crates at `info` and the DDS stack at
/// `error` (ros2-client warns about an unset `ROS_DISTRO` in every process). Lines are
/// `[seconds-since-start LEVEL target] message` on stderr.
pub fn init_logging() {
    use std::io::Write;
    let user_spec = std::env::var("RUST_LOG").ok();
    // Only with the default filter: `RUST_LOG` shows them all (docs/security.md, "Logs").
    let noise: &'static [(&'static str, &'static str)] = if user_spec.is_some() {
        &[]
    } else {
        SECURITY_NOISE
    };
    let spec = user_spec.unwrap_or_else(|| "info,rustdds=error,ros2_client=error".to_string());
    let start = std::time::Instant::now();
    let stderr = env_logger::Builder::new()
        .parse_filters(&spec)
        .format(move |buf, r| {
            if noise
                .iter()
                .any(|(t, m)| r.target().starts_with(t) && r.args().to_string().contains(m))
            {
                return Ok(());
            }
            let lvl = match r.level() {
                log::Level::Error => "ERROR",
                log::Level::Warn => "WARN ",
                log::Level::Info => "INFO ",
                log::Level::Debug => "DEBUG",
                log::Level::Trace => "TRACE",
            };
            let t = start.elapsed().as_secs_f64();
            writeln!(buf, "[{t:9.3} {lvl} {}] {}", r.target(), r.args())
        })
        .build();
    let max = stderr.filter().max(crate::rosout::max_level());
    if log::set_boxed_logger(Box::new(Tee { stderr })).is_ok() {
        log::set_max_level(max);
    }
}

/// The process logger: stderr through the `RUST_LOG` filter, and `/rosout` through the node's
/// log level ([`crate::rosout`]), each with its own filter.
struct Tee {
    stderr: env_logger::Logger,
}

impl log::Log for Tee {
    fn enabled(&self, m: &log::Metadata) -> bool {
        self.stderr.enabled(m) || crate::rosout::wanted(m.level(), m.target())
    }

    fn log(&self, r: &log::Record) {
        if self.stderr.matches(r) {
            self.stderr.log(r);
        }
        crate::rosout::forward(r);
    }

    fn flush(&self) {
        self.stderr.flush();
    }
}

/// Records dropped by (target prefix, message substring): the harmless errors RustDDS logs in
/// every DDS Security run while the keys are exchanged (thousands of them when many
/// participants start).
const SECURITY_NOISE: &[(&str, &str)] = &[
    ("rustdds::rtps::message_receiver", "SecurityError"),
    ("rustdds", "Could not find a remote EndpointCryptoHandle"),
];

/// The world's progress, one line on its stderr about once a second
/// (`PROGRESS tick ticks t max_edge_error ticks_per_s`), which `formation launch` follows in the
/// world's log to show the run's progress and to say when an agent died.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Progress {
    /// Ticks stepped so far.
    pub tick: u64,
    /// Ticks of the whole run.
    pub ticks: u64,
    /// Simulation time [s].
    pub t: f64,
    /// The largest edge error now [m].
    pub max_edge_error: f64,
    /// Ticks per second of wall time since tick 0.
    pub ticks_per_s: f64,
}

impl Progress {
    const PREFIX: &'static str = "PROGRESS ";

    /// The progress a log line reports, if it is a progress line.
    pub fn parse(line: &str) -> Option<Progress> {
        let v: Vec<&str> = line
            .trim()
            .strip_prefix(Self::PREFIX)?
            .split_whitespace()
            .collect();
        let [tick, ticks, t, err, rate] = v.as_slice() else {
            return None;
        };
        Some(Progress {
            tick: tick.parse().ok()?,
            ticks: ticks.parse().ok()?,
            t: t.parse().ok()?,
            max_edge_error: err.parse().ok()?,
            ticks_per_s: rate.parse().ok()?,
        })
    }
}

impl Progress {
    /// The progress of world `w`, `elapsed` after its tick 0.
    pub fn of(w: &formation_core::World, elapsed: std::time::Duration) -> Progress {
        Progress {
            tick: w.tick(),
            ticks: w.scenario().ticks(),
            t: w.time(),
            max_edge_error: w.edge_errors().into_iter().fold(0.0, f64::max),
            ticks_per_s: w.tick() as f64 / elapsed.as_secs_f64().max(1e-9),
        }
    }
}

impl std::fmt::Display for Progress {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}{} {} {:.3} {:.3e} {:.0}",
            Self::PREFIX,
            self.tick,
            self.ticks,
            self.t,
            self.max_edge_error,
            self.ticks_per_s
        )
    }
}

#[cfg(test)]
mod tests {
    use super::Progress;

    #[test]
    fn a_progress_line_reads_back_as_written() {
        let p = Progress {
            tick: 120,
            ticks: 3000,
            t: 1.2,
            max_edge_error: 0.0123,
            ticks_per_s: 1500.0,
        };
        let line = p.to_string();
        assert_eq!(line, "PROGRESS 120 3000 1.200 1.230e-2 1500");
        assert_eq!(Progress::parse(&format!("{line}\n")), Some(p));
    }

    #[test]
    fn other_lines_are_not_progress() {
        for line in [
            "",
            "[    0.1 INFO  world_node] PROGRESS 1 2 3 4 5",
            "PROGRESS 1 2 3 4",
            "PROGRESS 1 2 3 4 5 6",
            "PROGRESS one 2 3 4 5",
            "PROGRESS -1 2 3 4 5",
        ] {
            assert_eq!(Progress::parse(line), None, "{line:?}");
        }
    }
}
