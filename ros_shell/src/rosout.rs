//! `/rosout`: every node's log records as `rcl_interfaces/msg/Log`, as rclcpp nodes publish
//! them, so `ros2 topic echo /rosout` and `rqt_console` show what `OUT/logs` holds.
//!
//! The process logger ([`crate::process::init_logging`]) writes every record to stderr (the
//! `RUST_LOG` filter) and hands it to [`forward`]. Once the node exists, [`attach`] gives this
//! module the node's rosout writer (rcl's QoS, [`crate::qos::rosout`]: reliable,
//! transient-local, keep-last 1000, 10 s lifespan; ros2-client's own keeps only 1), the logger
//! name and the node's log level (`--ros-args --log-level`, default INFO); from then on every
//! record of the project's own crates at or above that level is published. Records logged
//! before the node existed (scenario loading, argument checks) are kept (at most
//! [`EARLY_CAPACITY`]) and published at [`attach`], so nothing a node said at start is missing
//! from `/rosout`. Records of the DDS stack (RustDDS, ros2-client) are not published unless
//! `--enable-external-lib-logs` is given (rcl's flag of the same meaning): publishing one
//! would log again inside the writer.
//!
//! Fields as rcutils fills them: `stamp` wall-clock time of the record, `level` 10/20/30/40
//! (log's `Trace` and `Debug` are both DEBUG), `name` the logger name (`ns.node`, rcl's form),
//! `msg`, `file`, `function` (Rust has no function name at run time: the module path, e.g.
//! `world_node::publish`), `line`.

use ros2_client::builtin_interfaces::Time;
use ros2_client::log::{Log, LogLevel};
use ros2_client::Publisher;
use std::cell::Cell;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

/// Records kept from before [`attach`]; later ones are counted, not kept.
pub const EARLY_CAPACITY: usize = 256;

/// The node's logging settings for `/rosout`, from `--ros-args`.
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    /// Records below this are not published (`--log-level`, default INFO).
    pub level: log::LevelFilter,
    /// `--disable-rosout-logs` turns this off.
    pub enabled: bool,
    /// `--enable-external-lib-logs`: also the DDS stack's records.
    pub external: bool,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            level: log::LevelFilter::Info,
            enabled: true,
            external: false,
        }
    }
}

/// One record, owned (what the writer needs).
#[derive(Debug, Clone)]
struct Entry {
    stamp: Time,
    level: log::Level,
    target: String,
    msg: String,
    file: String,
    function: String,
    line: u32,
}

enum State {
    /// Before [`attach`]: records kept for it.
    Early { kept: Vec<Entry>, dropped: usize },
    /// Publishing.
    Attached {
        writer: Arc<Publisher<Log>>,
        name: Arc<str>,
    },
    /// `--disable-rosout-logs`, or the process has no node.
    Off,
}

static STATE: Mutex<State> = Mutex::new(State::Early {
    kept: Vec::new(),
    dropped: 0,
});

/// `--enable-external-lib-logs`, readable without the lock.
static EXTERNAL: AtomicBool = AtomicBool::new(false);

thread_local! {
    /// Set while this thread is inside [`forward`] or [`attach`]: the writer's own logging
    /// (RustDDS logs inside `publish`) must not come back here and publish inside itself.
    static BUSY: Cell<bool> = const { Cell::new(false) };
}

/// Marks this thread busy until dropped, also when a publish panics.
struct Busy;

impl Busy {
    fn enter() -> Option<Busy> {
        (!BUSY.with(|b| b.replace(true))).then_some(Busy)
    }
}

impl Drop for Busy {
    fn drop(&mut self) {
        BUSY.with(|b| b.set(false));
    }
}

/// Whether a record's target is the DDS stack (rcl's "external library").
fn is_external(target: &str) -> bool {
    const EXTERNAL_CRATES: &[&str] = &["rustdds", "ros2_client", "mio", "speedy", "cdr_encoding"];
    let krate = target.split("::").next().unwrap_or(target);
    EXTERNAL_CRATES.contains(&krate)
}

/// rcl's logger name of a node: its fully qualified name without the leading `/`, `/` → `.`
/// (`/fleet/agent_1` → `fleet.agent_1`).
pub fn logger_name(fully_qualified: &str) -> String {
    fully_qualified.trim_start_matches('/').replace('/', ".")
}

/// The `rcl_interfaces/msg/Log` level of a record (rcutils' severities).
pub fn ros_level(level: log::Level) -> LogLevel {
    match level {
        log::Level::Error => LogLevel::Error,
        log::Level::Warn => LogLevel::Warn,
        log::Level::Info => LogLevel::Info,
        log::Level::Debug | log::Level::Trace => LogLevel::Debug,
    }
}

/// The most verbose level `/rosout` may need: the logger must not drop such records before
/// [`forward`] sees them.
pub fn max_level() -> log::LevelFilter {
    // Lock-free: the logger asks for every record of every thread.
    match MAX_LEVEL.load(Ordering::Relaxed) {
        0 => log::LevelFilter::Off,
        1 => log::LevelFilter::Error,
        2 => log::LevelFilter::Warn,
        3 => log::LevelFilter::Info,
        4 => log::LevelFilter::Debug,
        _ => log::LevelFilter::Trace,
    }
}

/// [`max_level`] as `LevelFilter as usize`; INFO until [`attach`].
static MAX_LEVEL: AtomicUsize = AtomicUsize::new(log::LevelFilter::Info as usize);

fn lock() -> std::sync::MutexGuard<'static, State> {
    // A panic while keeping a record must not take logging down with it.
    STATE.lock().unwrap_or_else(|p| p.into_inner())
}

fn publish(writer: &Publisher<Log>, name: &str, e: &Entry) {
    // A full send window (a reader that stopped acknowledging) loses the record on /rosout;
    // it is still in the log file, and the node must not wait for a log reader.
    let _ = writer.publish(Log {
        stamp: e.stamp,
        level: ros_level(e.level) as u8,
        name: name.to_string(),
        msg: e.msg.clone(),
        file: e.file.clone(),
        function: e.function.clone(),
        line: e.line,
    });
}

/// Whether a record goes to `/rosout` at all, from the atomics alone (no lock, no formatting):
/// the logger asks this for every record of every thread.
pub fn wanted(level: log::Level, target: &str) -> bool {
    passes(level, target, max_level(), EXTERNAL.load(Ordering::Relaxed))
}

/// A record at `level` from `target` under the level filter `max` and `--enable-external-lib-logs`.
fn passes(level: log::Level, target: &str, max: log::LevelFilter, external: bool) -> bool {
    level <= max && (external || !is_external(target))
}

/// Hands one record to `/rosout` (called by the process logger for every record it logs).
///
/// The state's lock is held only to keep a record or to take the writer; `publish` runs
/// without it. RustDDS's event loop logs while it holds a writer's send-buffer lock, and
/// `publish` takes that lock: publishing under ours would order the two locks both ways.
pub fn forward(record: &log::Record) {
    if !wanted(record.level(), record.target()) {
        return;
    }
    let Some(_busy) = Busy::enter() else {
        return;
    };
    let entry = Entry {
        stamp: Time::now(),
        level: record.level(),
        target: record.target().to_string(),
        msg: record.args().to_string(),
        file: record.file().unwrap_or("").to_string(),
        function: record.module_path().unwrap_or(record.target()).to_string(),
        line: record.line().unwrap_or(0),
    };
    let to = match &mut *lock() {
        State::Early { kept, dropped } => {
            if kept.len() < EARLY_CAPACITY {
                kept.push(entry);
            } else {
                *dropped += 1;
            }
            return;
        }
        State::Attached { writer, name } => (Arc::clone(writer), Arc::clone(name)),
        State::Off => return,
    };
    publish(&to.0, &to.1, &entry);
}

/// Starts publishing to the node's rosout writer: the records kept since the process started
/// first (those the settings let through), then every new one. Called once, when the node
/// exists ([`crate::Shell`]); `settings.enabled` is the caller's to check (else [`off`]).
pub fn attach(writer: Publisher<Log>, name: String, settings: Settings) {
    let _busy = Busy::enter();
    let writer = Arc::new(writer);
    let name: Arc<str> = name.into();
    let previous = std::mem::replace(
        &mut *lock(),
        State::Attached {
            writer: Arc::clone(&writer),
            name: Arc::clone(&name),
        },
    );
    EXTERNAL.store(settings.external, Ordering::Relaxed);
    MAX_LEVEL.store(settings.level as usize, Ordering::Relaxed);
    // The logger's own filter must let the records of `--log-level debug` through.
    if settings.level > log::max_level() {
        log::set_max_level(settings.level);
    }
    let State::Early { kept, dropped } = previous else {
        return;
    };
    for e in kept
        .iter()
        .filter(|e| passes(e.level, &e.target, settings.level, settings.external))
    {
        publish(&writer, &name, e);
    }
    if dropped > 0 {
        let e = Entry {
            stamp: Time::now(),
            level: log::Level::Warn,
            target: module_path!().to_string(),
            msg: format!(
                "{dropped} log records from before the node existed are not on /rosout (see \
                 the log file)"
            ),
            file: file!().to_string(),
            function: module_path!().to_string(),
            line: line!(),
        };
        publish(&writer, &name, &e);
    }
}

/// Nothing goes to `/rosout` (`--disable-rosout-logs`, the writer could not be made, or the
/// node is gone: [`crate::Shell`]'s drop): the records kept from the start and the writer are
/// let go.
pub fn off() {
    *lock() = State::Off;
    MAX_LEVEL.store(0, Ordering::Relaxed);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn logger_names_are_rcl_style() {
        assert_eq!(logger_name("/world"), "world");
        assert_eq!(logger_name("/fleet/agent_1"), "fleet.agent_1");
    }

    #[test]
    fn dds_stack_is_external() {
        assert!(is_external("rustdds::rtps::writer"));
        assert!(is_external("ros2_client"));
        assert!(!is_external("world_node::publish"));
        assert!(!is_external("ros_shell::shell"));
    }

    #[test]
    fn levels_map_to_rcutils_severities() {
        assert_eq!(ros_level(log::Level::Error) as u8, 40);
        assert_eq!(ros_level(log::Level::Warn) as u8, 30);
        assert_eq!(ros_level(log::Level::Info) as u8, 20);
        assert_eq!(ros_level(log::Level::Debug) as u8, 10);
        assert_eq!(ros_level(log::Level::Trace) as u8, 10);
    }
}
