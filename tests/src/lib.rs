//! Helpers for the end-to-end tests: the built binaries, private network namespaces, bounded
//! waits, process liveness, summaries.
//!
//! The DDS tests start every process inside its own network namespace (`unshare -n`, loopback
//! up with multicast and a multicast route), so their DDS traffic never leaves the namespace:
//! concurrent test runs, and other DDS programs on the machine, cannot see each other. That
//! needs root (CI runs as root).

pub mod netns;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Output, Stdio};
use std::time::{Duration, Instant};

/// The workspace root.
pub fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

/// A shipped scenario file, `config/<name>`.
pub fn config(name: &str) -> PathBuf {
    workspace().join("config").join(name)
}

/// Folder of the built binaries: `FORMATION_BIN_DIR`, else the profile folder this test
/// binary was built into (`target/<profile>/deps/..`).
pub fn bin_dir() -> PathBuf {
    if let Ok(d) = std::env::var("FORMATION_BIN_DIR") {
        return PathBuf::from(d);
    }
    let exe = std::env::current_exe().unwrap();
    let mut dir = exe.parent().unwrap().to_path_buf();
    if dir.ends_with("deps") {
        dir.pop();
    }
    dir
}

/// A built binary of the workspace (`formation`, `world_node`, `agent_node`).
pub fn bin(name: &str) -> PathBuf {
    let p = bin_dir().join(name);
    assert!(
        p.is_file(),
        "{} is not built: build every binary first (`cargo build --release --workspace` before \
         `cargo test --release`, as tests/run.sh does)",
        p.display()
    );
    p
}

/// A fresh, empty scratch folder for one test. Registered for the independent checker (see
/// [`register_for_check`]): every run folder a test makes inside it is checked afterwards.
pub fn scratch(name: &str) -> PathBuf {
    let d = workspace()
        .join("target")
        .join("e2e")
        .join(format!("{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    register_for_check("dir", &d);
    d
}

/// When `FORMATION_CHECK_RUNS=<dir>` is set (tests/run.sh sets it), appends `kind<TAB>path` to
/// `<dir>/runs.txt`, so that `tests/checker/check_run.py --registry <dir>/runs.txt` recomputes
/// every registered run's margins from its trajectory after the tests (docs/checker.md). `kind`
/// is `run` (a run's out folder) or `dir` (a scratch folder: every run folder below it counts).
/// The tests never delete their folders, so the runs are still there; a run without
/// `summary.json` (a test made it fail) is counted as skipped. One `write` per line, with
/// `O_APPEND`: lines of concurrent tests and test processes do not interleave.
pub fn register_for_check(kind: &str, dir: &Path) {
    let Some(reg) = std::env::var_os("FORMATION_CHECK_RUNS") else {
        return;
    };
    let reg = PathBuf::from(reg);
    let dir = std::path::absolute(dir).unwrap_or_else(|_| dir.to_path_buf());
    let line = format!("{kind}\t{}\n", dir.display());
    let written = std::fs::create_dir_all(&reg).and_then(|()| {
        let mut f = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(reg.join("runs.txt"))?;
        std::io::Write::write_all(&mut f, line.as_bytes())
    });
    if let Err(e) = written {
        panic!(
            "FORMATION_CHECK_RUNS={}: cannot register {}: {e}",
            reg.display(),
            dir.display()
        );
    }
}

const NETNS_SETUP: &str = "ip link set lo up && ip link set lo multicast on && \
     ip route add 224.0.0.0/4 dev lo && exec \"$0\" \"$@\"";

/// `program args...` inside a new private network namespace with loopback multicast. The
/// program replaces the shell (`exec`), so the returned command's child PID is the program's.
pub fn netns(program: &Path) -> Command {
    let mut c = Command::new("unshare");
    c.arg("-n")
        .arg("sh")
        .arg("-c")
        .arg(NETNS_SETUP)
        .arg(program);
    c
}

/// Like [`netns`] but runs a shell script (with `$B` = the binary folder) in the namespace.
pub fn netns_script(script: &str) -> Command {
    let mut c = Command::new("unshare");
    c.arg("-n")
        .arg("sh")
        .arg("-c")
        .arg(format!(
            "ip link set lo up && ip link set lo multicast on && ip route add 224.0.0.0/4 dev lo && {script}"
        ))
        .env("B", bin_dir());
    c
}

/// Waits for a child at most `limit`; kills it (and fails the test) past that.
pub fn wait_bounded(child: &mut Child, limit: Duration, what: &str) -> ExitStatus {
    let t0 = Instant::now();
    loop {
        if let Some(st) = child.try_wait().unwrap() {
            return st;
        }
        if t0.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            panic!("{what} did not finish within {:.0} s", limit.as_secs_f64());
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Runs a command to completion within `limit`, capturing stdout and stderr.
pub fn run_bounded(cmd: &mut Command, limit: Duration, what: &str) -> Output {
    let mut child = cmd
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("cannot start {what}: {e}"));
    // Read the pipes on threads so a chatty child cannot block on a full pipe.
    let mut out = child.stdout.take().unwrap();
    let mut err = child.stderr.take().unwrap();
    let to = std::thread::spawn(move || {
        let mut v = Vec::new();
        std::io::Read::read_to_end(&mut out, &mut v).ok();
        v
    });
    let te = std::thread::spawn(move || {
        let mut v = Vec::new();
        std::io::Read::read_to_end(&mut err, &mut v).ok();
        v
    });
    let status = wait_bounded(&mut child, limit, what);
    Output {
        status,
        stdout: to.join().unwrap(),
        stderr: te.join().unwrap(),
    }
}

/// `formation launch SCENARIO --out OUT EXTRA...` in a private network namespace.
pub fn launch(scenario: &Path, out: &Path, extra: &[&str], limit: Duration) -> Output {
    launch_with(netns(&bin("formation")), scenario, out, extra, limit)
}

/// [`launch`] in the network namespace of `host` (which a test has prepared, e.g. with
/// sockets of its own) instead of a new one.
pub fn launch_on(
    host: &netns::Host,
    scenario: &Path,
    out: &Path,
    extra: &[&str],
    limit: Duration,
) -> Output {
    launch_with(host.command(bin("formation")), scenario, out, extra, limit)
}

fn launch_with(
    mut c: Command,
    scenario: &Path,
    out: &Path,
    extra: &[&str],
    limit: Duration,
) -> Output {
    register_for_check("run", out);
    c.arg("launch")
        .arg(scenario)
        .arg("--out")
        .arg(out)
        .args(extra);
    run_bounded(&mut c, limit, "formation launch")
}

/// Text of an output, for assertion messages.
pub fn text(o: &Output) -> String {
    format!(
        "status {:?}\n--- stdout\n{}\n--- stderr\n{}",
        o.status,
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// `summary.json` of a run folder.
pub fn summary(out: &Path) -> serde_json::Value {
    register_for_check("run", out);
    let p = out.join("summary.json");
    let t = std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    serde_json::from_str(&t).unwrap()
}

/// The `extra` object of the `STATS` line a node printed at the end of its log (an agent's
/// inbox counters, resends, lines opened); panics with the log when there is none.
pub fn stats_extra(log: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(log).unwrap_or_else(|e| panic!("{}: {e}", log.display()));
    let line = text
        .lines()
        .find_map(|l| l.strip_prefix("STATS "))
        .unwrap_or_else(|| panic!("no STATS line in {}:\n{text}", log.display()));
    serde_json::from_str::<serde_json::Value>(line).unwrap()["extra"].clone()
}

/// `formation simulate SCENARIO` into the scratch folder `simulate-<name>`: the in-process
/// reference a lockstep run reproduces bit for bit. `codes` are the exit codes accepted (0:
/// converged; a shortened run may end 1, not converged); panics with the output otherwise.
pub fn simulate(scenario: &Path, name: &str, codes: &[i32]) -> PathBuf {
    let out = scratch(&format!("simulate-{name}"));
    register_for_check("run", &out);
    let o = run_bounded(
        Command::new(bin("formation"))
            .arg("simulate")
            .arg(scenario)
            .arg("--out")
            .arg(&out)
            .arg("--quiet"),
        Duration::from_secs(120),
        "formation simulate",
    );
    assert!(
        o.status.code().is_some_and(|c| codes.contains(&c)) && out.join("trajectory.csv").is_file(),
        "formation simulate {} (accepted exit codes {codes:?}):\n{}",
        scenario.display(),
        text(&o)
    );
    out
}

/// Whether two run folders hold the same `trajectory.csv` and `safety.csv`, byte for byte; the
/// error names the file and the first row that differs.
pub fn same_trajectory(a: &Path, b: &Path) -> Result<(), String> {
    same_file(a, b, "trajectory.csv")?;
    // What the safety layer did at every tick is part of the run too.
    same_file(a, b, "safety.csv")
}

/// `name` in run folders `a` and `b` is byte-identical; else the first row that differs.
pub fn same_file(a: &Path, b: &Path, name: &str) -> Result<(), String> {
    let read = |d: &Path| {
        std::fs::read_to_string(d.join(name)).map_err(|e| format!("{}/{name}: {e}", d.display()))
    };
    let (x, y) = (read(a)?, read(b)?);
    if x == y {
        return Ok(());
    }
    let (lx, ly): (Vec<&str>, Vec<&str>) = (x.lines().collect(), y.lines().collect());
    let row = lx.iter().zip(&ly).position(|(p, q)| p != q);
    let show = |l: &[&str]| {
        row.and_then(|r| l.get(r))
            .copied()
            .unwrap_or("-")
            .to_string()
    };
    Err(format!(
        "{name} of {} and {} differ: {} vs {} rows, first different row {row:?}:\n  {}\n  {}",
        a.display(),
        b.display(),
        lx.len(),
        ly.len(),
        show(&lx),
        show(&ly)
    ))
}

/// `config/paper.yaml` with another `t_final`, written into `dir`.
pub fn paper_with_t_final(dir: &Path, t_final: f64) -> PathBuf {
    let yaml = std::fs::read_to_string(config("paper.yaml")).unwrap();
    let (mut s, report) = formation_core::validate::load(&yaml, "paper.yaml").unwrap();
    assert!(report.is_ok());
    s.t_final = t_final;
    let p = dir.join(format!("paper_t{t_final}.yaml"));
    std::fs::write(&p, s.to_yaml()).unwrap();
    p
}

/// Asserts the six specs held and every edge converged below `max_edge_error`.
pub fn assert_converged(s: &serde_json::Value, max_edge_error: f64) {
    assert_eq!(s["all_specs_held"], true, "not all specs held: {s:#}");
    for k in [
        "formation",
        "agent_collision",
        "obstacle_collision",
        "workspace_boundary",
        "connectivity",
        "singularity",
    ] {
        assert_eq!(s["specs"][k]["held"], true, "spec {k} not held: {s:#}");
    }
    let edges = s["edges"].as_array().unwrap();
    assert!(!edges.is_empty());
    for e in edges {
        let err = e["final_error"].as_f64().unwrap();
        assert!(
            err < max_edge_error,
            "edge {}-{} final error {err}",
            e["i"],
            e["j"]
        );
    }
}

/// Whether a process exists and is not a zombie.
pub fn alive(pid: i32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Err(_) => false,
        Ok(stat) => {
            // The state is the first field after the parenthesised command name.
            let state = stat
                .rsplit(')')
                .next()
                .unwrap_or("")
                .split_whitespace()
                .next();
            !matches!(state, Some("Z") | Some("X"))
        }
    }
}

/// The PIDs `formation launch` reports on its first line
/// (`launched 5 processes ...: /world (pid 123), /agent_1 (pid 124), ...`), by node name.
pub fn launched_pids(stderr: &str) -> Vec<(String, i32)> {
    let Some(line) = stderr.lines().find(|l| l.starts_with("launched ")) else {
        return Vec::new();
    };
    let list = line.split_once(": ").map(|x| x.1).unwrap_or("");
    list.split(", ")
        .filter_map(|item| {
            let (name, rest) = item.split_once(" (pid ")?;
            let pid = rest.trim_end_matches(')').parse().ok()?;
            Some((name.to_string(), pid))
        })
        .collect()
}

/// Polls `cond` every 20 ms for at most `limit`.
pub fn eventually(limit: Duration, mut cond: impl FnMut() -> bool) -> bool {
    let t0 = Instant::now();
    while t0.elapsed() < limit {
        if cond() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    cond()
}
