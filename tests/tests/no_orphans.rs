//! Failure handling of the distributed runtime: no process outlives a run, however it ends,
//! and a process lost in lockstep is reported by name (never a silent hang).
//!
//! * Ctrl-C (SIGINT) to `formation launch`: every child is stopped, exit 130;
//! * an agent killed with SIGKILL mid-run: the launcher notices, stops everyone, exit 3 and
//!   names the dead agent;
//! * the launcher itself killed with SIGKILL (no chance to clean up): the children die through
//!   `PR_SET_PDEATHSIG`;
//! * processes started by hand (no launcher), lockstep, one agent SIGKILLed: the world stops
//!   within the tick timeout and names the lost agent;
//! * an invalid scenario is refused before any process starts.

use formation_tests::*;
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Stdio};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// A `formation launch` running in the background (realtime paper run: 30 s of wall time,
/// long enough to interfere with), its stderr collected as it comes.
struct Running {
    child: Child,
    stderr: Arc<Mutex<String>>,
    out: std::path::PathBuf,
}

fn start_realtime(name: &str) -> Running {
    let out = scratch(name);
    let mut c = netns(&bin("formation"));
    c.arg("launch")
        .arg(config("paper.yaml"))
        .arg("--out")
        .arg(&out)
        .args(["--clock", "realtime"])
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
    Running { child, stderr, out }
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
    let mut r = start_realtime("ctrl-c");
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
fn a_killed_agent_stops_the_run_and_every_process() {
    let mut r = start_realtime("kill-agent");
    let pids = r.wait_running();
    let (_, victim) = pids.iter().find(|(n, _)| n == "/agent_2").unwrap();
    unsafe {
        libc::kill(*victim, libc::SIGKILL);
    }
    let st = wait_bounded(
        &mut r.child,
        Duration::from_secs(30),
        "launcher after an agent died",
    );
    let err = r.stderr();
    assert_eq!(
        st.code(),
        Some(3),
        "exit status after an agent died:\n{err}"
    );
    assert!(err.contains("/agent_2 killed by signal 9"), "{err}");
    assert_all_gone(&pids, Duration::from_millis(200));
    assert!(
        !r.out.join("summary.json").exists(),
        "a failed run wrote a summary"
    );
}

#[test]
fn killing_the_launcher_leaves_no_orphans() {
    let mut r = start_realtime("kill-launcher");
    let pids = r.wait_running();
    unsafe {
        libc::kill(r.child.id() as i32, libc::SIGKILL);
    }
    let _ = wait_bounded(&mut r.child, Duration::from_secs(5), "killed launcher");
    // PR_SET_PDEATHSIG sends SIGTERM to every child; they leave the DDS graph and exit.
    assert_all_gone(&pids, Duration::from_secs(10));
}

#[test]
fn a_lost_agent_is_reported_by_name_in_lockstep() {
    // The paper's scenario, long enough (300 s of simulated time) to kill an agent mid-run.
    let yaml = std::fs::read_to_string(config("paper.yaml")).unwrap();
    let (mut s, report) = formation_core::validate::load(&yaml, "paper.yaml").unwrap();
    assert!(report.is_ok());
    s.t_final = 300.0;
    let dir = scratch("lost-agent");
    let scenario = dir.join("long.yaml");
    std::fs::write(&scenario, s.to_yaml()).unwrap();
    let script = format!(
        r#"S="{sc}"; O="{out}"
for id in 1 2 3 4; do
  "$B/agent_node" --scenario "$S" --id $id --tick-timeout 2 2>"$O/agent_$id.log" &
  eval "A$id=\$!"
done
"$B/world_node" --scenario "$S" --out "$O" --tick-timeout 2 >"$O/world.out" 2>"$O/world.log" &
W=$!
i=0
until grep -q PROGRESS "$O/world.log" || [ $i -ge 600 ]; do sleep 0.05; i=$((i+1)); done
kill -9 $A3
wait $W; echo "world_exit=$?"
for id in 1 2 4; do eval "wait \$A$id"; echo "agent_${{id}}_exit=$?"; done
"#,
        sc = scenario.display(),
        out = dir.display()
    );
    let o = run_bounded(
        &mut netns_script(&script),
        Duration::from_secs(60),
        "hand-started nodes",
    );
    let stdout = String::from_utf8_lossy(&o.stdout);
    let world_log = std::fs::read_to_string(dir.join("world.log")).unwrap();
    assert!(
        stdout.contains("world_exit=1"),
        "{}\n--- world.log\n{world_log}",
        text(&o)
    );
    assert!(
        world_log.contains("/agent_3"),
        "the world's log does not name the lost agent:\n{world_log}"
    );
    assert!(!dir.join("summary.json").exists());
    // The surviving agents stop too, reporting either the lost peer or the world's failure.
    for id in [1, 2, 4] {
        assert!(stdout.contains(&format!("agent_{id}_exit=1")), "{stdout}");
    }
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
