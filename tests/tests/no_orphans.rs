//! Failure handling of the distributed runtime: no process outlives a run, however it ends,
//! and a process lost in lockstep is reported by name (never a silent hang).
//!
//! * Ctrl-C (SIGINT) to `formation launch`: every child is stopped, exit 130;
//! * an agent killed with SIGKILL mid-run (realtime, `--respawn 1`): the launcher names it, the
//!   world holds its body on the fail-safe wrench, the launcher restarts it, it rejoins, the
//!   run converges with all six specs, and no process is left;
//! * the world killed with SIGKILL: the launcher names it, stops everyone, exit 3;
//! * the launcher itself killed with SIGKILL (no chance to clean up): the children die through
//!   `PR_SET_PDEATHSIG`;
//! * an invalid scenario is refused before any process starts.
//!
//! The faults of processes started by hand are in `process_faults.rs`.

use formation_tests::*;
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Stdio};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// A `formation launch` running in the background (realtime paper run: 30 s of wall time,
/// long enough to interfere with), its stderr collected as it comes.
struct Running {
    _cpu: std::sync::MutexGuard<'static, ()>,
    child: Child,
    stderr: Arc<Mutex<String>>,
    out: std::path::PathBuf,
}

/// One run at a time: a realtime run that must converge needs the cores (2 here).
static CPU: Mutex<()> = Mutex::new(());

fn start_realtime(name: &str, extra: &[&str]) -> Running {
    let cpu = CPU.lock().unwrap_or_else(|e| e.into_inner());
    let out = scratch(name);
    let mut c = netns(&bin("formation"));
    c.arg("launch")
        .arg(config("paper.yaml"))
        .arg("--out")
        .arg(&out)
        .args(["--clock", "realtime"])
        .args(extra)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    let mut child = c.spawn().expect("start formation launch");
    let stderr = Arc::new(Mutex::new(String::new()));
    let pipe = child.stderr.take().unwrap();
    let sink = Arc::clone(&stderr);
    std::thread::spawn(move || {
        for line in BufReader::new(pipe).lines().map_while(Result::ok) {
            let mut s = sink.lock().unwrap();
            s.push_str(&line);
            s.push('\n');
        }
    });
    Running {
        _cpu: cpu,
        child,
        stderr,
        out,
    }
}

impl Running {
    fn stderr(&self) -> String {
        self.stderr.lock().unwrap().clone()
    }
    /// Waits until the world steps (its log shows progress); returns the launched PIDs.
    fn wait_running(&self) -> Vec<(String, i32)> {
        let log = self.out.join("logs").join("world.log");
        let ok = eventually(Duration::from_secs(30), || {
            std::fs::read_to_string(&log).is_ok_and(|t| t.contains("PROGRESS"))
        });
        assert!(ok, "the run did not start stepping:\n{}", self.stderr());
        let pids = launched_pids(&self.stderr());
        assert_eq!(pids.len(), 5, "launch line: {}", self.stderr());
        for (name, pid) in &pids {
            assert!(alive(*pid), "{name} (pid {pid}) is not running");
        }
        pids
    }
}

impl Drop for Running {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn assert_all_gone(pids: &[(String, i32)], within: Duration) {
    let gone = eventually(within, || pids.iter().all(|(_, p)| !alive(*p)));
    let left: Vec<String> = pids
        .iter()
        .filter(|(_, p)| alive(*p))
        .map(|(n, p)| format!("{n} (pid {p})"))
        .collect();
    assert!(gone, "orphan processes left: {}", left.join(", "));
}

#[test]
fn ctrl_c_stops_every_process() {
    let mut r = start_realtime("ctrl-c", &[]);
    let pids = r.wait_running();
    unsafe {
        libc::kill(r.child.id() as i32, libc::SIGINT);
    }
    let st = wait_bounded(
        &mut r.child,
        Duration::from_secs(20),
        "launcher after SIGINT",
    );
    assert_eq!(
        st.code(),
        Some(130),
        "exit status after Ctrl-C:\n{}",
        r.stderr()
    );
    // The launcher reaps its children before it exits.
    assert_all_gone(&pids, Duration::from_millis(200));
    assert!(r.stderr().contains("interrupted"), "{}", r.stderr());
}

#[test]
fn a_killed_agent_is_held_safe_restarted_and_rejoins() {
    let mut r = start_realtime("kill-agent", &["--respawn", "1", "--tick-timeout", "1"]);
    let pids = r.wait_running();
    let (_, victim) = pids.iter().find(|(n, _)| n == "/agent_2").unwrap();
    unsafe {
        libc::kill(*victim, libc::SIGKILL);
    }
    let st = wait_bounded(
        &mut r.child,
        Duration::from_secs(90),
        "launcher after an agent died",
    );
    let err = r.stderr();
    assert!(err.contains("/agent_2 killed by signal 9"), "{err}");
    assert!(err.contains("restarted /agent_2"), "{err}");
    let s = summary(&r.out);
    let f = &s["faults"];
    assert_eq!(f["lost"][0]["id"], 2, "{f}");
    assert_eq!(f["rejoined"][0]["id"], 2, "{f}");
    assert!(
        f["lost"][0]["tick"].as_u64() < f["rejoined"][0]["tick"].as_u64(),
        "{f}"
    );
    let held = f["fail_safe_ticks"][1]["ticks"].as_u64().unwrap();
    assert!(held > 0, "{f}");
    assert_converged(&s, 1e-3);
    assert_eq!(st.code(), Some(0), "{err}");
    // The restarted process (not in the first launch line) is gone too.
    let restarted: Vec<(String, i32)> = err
        .lines()
        .filter_map(|l| {
            let pid = l
                .strip_prefix("restarted /agent_2 ")?
                .split("pid ")
                .nth(1)?;
            Some((
                "/agent_2 (restarted)".to_string(),
                pid.split(',').next()?.parse().ok()?,
            ))
        })
        .collect();
    assert_eq!(restarted.len(), 1, "{err}");
    assert_all_gone(&pids, Duration::from_millis(200));
    assert_all_gone(&restarted, Duration::from_millis(200));
}

#[test]
fn a_killed_world_is_named_and_every_process_stops() {
    let mut r = start_realtime("kill-world", &[]);
    let pids = r.wait_running();
    let (_, world) = pids.iter().find(|(n, _)| n == "/world").unwrap();
    unsafe {
        libc::kill(*world, libc::SIGKILL);
    }
    let st = wait_bounded(
        &mut r.child,
        Duration::from_secs(30),
        "launcher after the world died",
    );
    let err = r.stderr();
    assert_eq!(st.code(), Some(3), "{err}");
    assert!(err.contains("/world killed by signal 9"), "{err}");
    assert_all_gone(&pids, Duration::from_millis(200));
    assert!(!r.out.join("summary.json").exists());
}

#[test]
fn killing_the_launcher_leaves_no_orphans() {
    let mut r = start_realtime("kill-launcher", &[]);
    let pids = r.wait_running();
    unsafe {
        libc::kill(r.child.id() as i32, libc::SIGKILL);
    }
    let _ = wait_bounded(&mut r.child, Duration::from_secs(5), "killed launcher");
    // PR_SET_PDEATHSIG sends SIGTERM to every child; they leave the DDS graph and exit.
    assert_all_gone(&pids, Duration::from_secs(10));
}

#[test]
fn an_invalid_scenario_is_refused_before_anything_starts() {
    let out = scratch("invalid");
    let o = launch(
        &config("paper_as_printed.yaml"),
        &out,
        &[],
        Duration::from_secs(30),
    );
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("--allow-infeasible"), "{err}");
    assert!(!err.contains("launched"), "processes were started: {err}");
    assert!(!Path::new(&out.join("logs")).exists());
}
