//! `formation launch FILE --out DIR`: the distributed runtime launcher.
//!
//! Validates the scenario, then starts the plant (`world_node`, or with `--plant mujoco` the
//! MuJoCo plant `plants/mujoco_plant.py` and `monitor_node` to judge it) and one `agent_node`
//! per agent as separate OS processes (the binaries next to the running `formation`
//! executable), each with its log in `DIR/logs/<node>.log`, shows the run's progress (from the
//! world, or the monitor), and stops every child when the run ends,
//! when any child fails, and on Ctrl-C / SIGTERM / SIGHUP. No orphans: every child runs in its
//! own process group (the launcher signals the whole group) and carries
//! `PR_SET_PDEATHSIG = SIGTERM`, so it is stopped even if the launcher itself is killed.
//!
//! Exit status: 0 all specs held; 1 a spec was violated (or the formation did not converge);
//! 2 bad input; 3 a process failed or was lost; 130 interrupted.
//!
//! Why one file of this size: the launcher is one sequence (spawn, watch, reap, report) whose
//! steps share the child table; cutting it would scatter that one state.

use crate::affinity::{self, Affinity, Placement};
use crate::plant::{MujocoPlant, PlantKind};
use anyhow::{bail, Context, Result};
use clap::Args;
use formation_core::run::ClockMode;
use ros_shell::node::StateSource;
use ros_shell::process::{exit, Progress};
use std::fs::{File, OpenOptions};
use std::io::{IsTerminal, Read, Seek, SeekFrom, Write};
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicI32, Ordering};
use std::time::{Duration, Instant};

/// Arguments of `formation launch`.
#[derive(Debug, Args)]
pub struct LaunchArgs {
    /// Scenario file (YAML).
    pub scenario: PathBuf,
    /// Output folder: summary.json, summary.txt, trajectory.csv, safety.csv, logs/ (created if
    /// missing).
    #[arg(long, default_value = "out/launch")]
    pub out: PathBuf,
    /// Clock mode: lockstep (the world waits for every u_i of tick k before stepping;
    /// reproducible; as fast as possible) or realtime (the world steps on the wall clock holding
    /// the last u_i; agents run on their own timers). Default: lockstep with the world plant,
    /// realtime with MuJoCo (the only mode it has).
    #[arg(long)]
    pub clock: Option<ClockMode>,
    /// DDS domain id for every process (default: ROS_DOMAIN_ID, else 0). Runs on different
    /// domains do not see each other.
    #[arg(long)]
    pub domain: Option<u16>,
    /// Run even if validation finds errors (e.g. an infeasible formation).
    #[arg(long)]
    pub allow_infeasible: bool,
    /// Seconds the nodes wait at start-up for discovery.
    #[arg(long, default_value_t = 60.0)]
    pub startup_timeout: f64,
    /// Seconds without an awaited message before a process counts as lost.
    #[arg(long, default_value_t = 10.0)]
    pub tick_timeout: f64,
    /// No progress output and no summary table.
    #[arg(long, short)]
    pub quiet: bool,
    /// Folder holding world_node and agent_node (default: next to this executable).
    #[arg(long, hide = true)]
    pub bin_dir: Option<PathBuf>,
    /// Record every topic of the run into FILE (MCAP, ROS 2 CDR; the world node records what it
    /// publishes and receives; docs/recording.md).
    #[arg(long, value_name = "FILE.mcap")]
    pub record: Option<PathBuf>,
    /// Serve the run live on the Foxglove WebSocket protocol (Foxglove, Lichtblick,
    /// PlotJuggler) at HOST:PORT, default 127.0.0.1:8765; world_node serves it: states,
    /// odometry, wrenches, /clock, /tf, markers, diagnostics, statuses (docs/live.md).
    #[arg(long, value_name = "HOST:PORT", num_args = 0..=1,
          default_missing_value = formation_record::live::DEFAULT_ADDR,
          value_parser = crate::parse_live_addr)]
    pub live: Option<String>,
    /// With `--live`, lockstep: the real-time factor the world holds the run to (simulated
    /// time <= X * wall time), so that a viewer can follow it; 0 = as fast as possible.
    #[arg(long, value_name = "X", default_value_t = formation_record::live::DEFAULT_RATE,
          value_parser = crate::parse_live_rate)]
    pub live_rate: f64,
    /// A ROS 2 parameter for the nodes, `[NODE:]NAME:=VALUE` (repeatable), passed as
    /// `--ros-args -p NAME:=VALUE`; NODE is `world`, `agents` or `agent_<id>` (default: every
    /// node; a node without that parameter ignores it). E.g. `--param world:markers_rate:=2`.
    #[arg(long = "param", value_name = "[NODE:]NAME:=VALUE")]
    pub params: Vec<String>,
    /// Restart an agent process that dies, up to N times per agent (1 s after it died); the
    /// restarted agent rejoins the run (docs/faults.md). Without it the run goes on with that
    /// body held on the fail-safe wrench.
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub respawn: u32,
    /// Where the processes run: `spread` pins each one to one CPU, round-robin over the CPUs
    /// this launcher may use (the world on the first); `none` leaves them to the kernel.
    #[arg(long, value_enum, default_value_t = Affinity::Spread)]
    pub affinity: Affinity,
    /// Override the scenario's control law: `safe` (Theorem 1 with the safety layer) or
    /// `paper` (Theorem 1 exactly as printed). The nodes then run on OUT/scenario.input.yaml.
    #[arg(long, value_parser = crate::generate::parse_law)]
    pub law: Option<formation_core::scenario::Law>,
    /// Where the agents take the bodies' states from: `world` (`/world/states`), `odometry`
    /// (`nav_msgs/Odometry` per body on `/agent_<j>/odom`, which needs `--clock realtime`) or
    /// `pose` (`geometry_msgs/PoseStamped` per body on `/agent_<j>/pose`, velocities estimated;
    /// `--plant mujoco` only); docs/distributed.md, "State sources". Default: world with the
    /// world plant, odometry with MuJoCo.
    #[arg(long, value_enum)]
    pub state_source: Option<StateSource>,
    /// Which process integrates the bodies: `world` (world_node) or `mujoco` (MuJoCo, an rclpy
    /// node; realtime, agents on odometry, judged by monitor_node into OUT; docs/plants.md).
    #[arg(long, value_enum, default_value_t = PlantKind::World)]
    pub plant: PlantKind,
    /// The Python that runs the MuJoCo plant (needs mujoco and the ROS 2 Jazzy wheels).
    /// Default: FORMATION_PYTHON, else the repository's .venv/bin/python (tests/setup_venv.sh).
    #[arg(long, value_name = "PYTHON")]
    pub python: Option<PathBuf>,
    /// Also run monitor_node beside world_node: a second opinion judged from the odometry
    /// topics alone, written to OUT/monitor/ (with `--plant mujoco` the monitor always runs and
    /// writes OUT itself).
    #[arg(long)]
    pub monitor: bool,
    /// Testing only: one more argument for the MuJoCo plant (repeatable), e.g.
    /// `--plant-arg=--inject-fault=silent:3@400+30`.
    #[arg(long, hide = true, allow_hyphen_values = true)]
    pub plant_arg: Vec<String>,
}

/// The `--ros-args -p ...` arguments of `--param` for the node `name` (`world`, `agent_<id>`).
fn ros_params_for(params: &[(Option<String>, String)], name: &str) -> Vec<String> {
    let mut out = Vec::new();
    for (node, p) in params {
        let ok = match node.as_deref() {
            None => true,
            Some("agents") => name.starts_with("agent_"),
            Some(n) => n.trim_start_matches('/') == name,
        };
        if ok {
            out.extend(["-p".to_string(), p.clone()]);
        }
    }
    if !out.is_empty() {
        out.insert(0, "--ros-args".into());
    }
    out
}

/// Splits `--param` values into (node, `NAME:=VALUE`); an error names a malformed one.
fn parse_params(params: &[String]) -> Result<Vec<(Option<String>, String)>> {
    let mut out = Vec::new();
    for p in params {
        let Some((lhs, _)) = p.split_once(":=") else {
            bail!("--param {p:?}: expected [NODE:]NAME:=VALUE");
        };
        let (node, name, rest) = match lhs.split_once(':') {
            Some((node, name)) => (Some(node.to_string()), name, &p[node.len() + 1..]),
            None => (None, lhs, p.as_str()),
        };
        if name.is_empty() {
            bail!("--param {p:?}: empty parameter name");
        }
        out.push((node, rest.to_string()));
    }
    Ok(out)
}

pub(crate) static SIGNALLED: AtomicI32 = AtomicI32::new(0);

extern "C" fn on_signal(sig: libc::c_int) {
    SIGNALLED.store(sig, Ordering::SeqCst);
}

pub(crate) fn install_signal_handlers() {
    unsafe {
        let mut sa: libc::sigaction = std::mem::zeroed();
        sa.sa_sigaction = on_signal as *const () as usize;
        libc::sigemptyset(&mut sa.sa_mask);
        for sig in [libc::SIGINT, libc::SIGTERM, libc::SIGHUP] {
            libc::sigaction(sig, &sa, std::ptr::null_mut());
        }
    }
}

/// One started node.
pub(crate) struct Proc {
    pub(crate) name: String,
    pub(crate) child: Child,
    pub(crate) log: PathBuf,
    pub(crate) status: Option<ExitStatus>,
}

impl Proc {
    pub(crate) fn pid(&self) -> i32 {
        self.child.id() as i32
    }
    fn poll(&mut self) -> Option<ExitStatus> {
        if self.status.is_none() {
            if let Ok(Some(st)) = self.child.try_wait() {
                self.status = Some(st);
            }
        }
        self.status
    }
    /// Signals the process group of this child (the child and anything it started).
    pub(crate) fn signal_group(&self, sig: i32) {
        if self.status.is_none() {
            unsafe {
                libc::kill(-self.pid(), sig);
            }
        }
    }
}

pub(crate) fn describe(st: &ExitStatus) -> String {
    match (st.code(), st.signal()) {
        (Some(c), _) => format!("exited with code {c}"),
        (None, Some(s)) => format!("killed by signal {s}"),
        _ => "ended".into(),
    }
}

/// The last lines of a log that look like errors (or just the last lines).
pub(crate) fn log_tail(path: &Path, lines: usize) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let errors: Vec<&str> = text
        .lines()
        .filter(|l| l.contains("ERROR") || l.contains("panicked"))
        .collect();
    let pick: Vec<&str> = if errors.is_empty() {
        text.lines()
            .rev()
            .take(lines)
            .collect::<Vec<_>>()
            .into_iter()
            .rev()
            .collect()
    } else {
        errors.iter().rev().take(lines).rev().copied().collect()
    };
    pick.iter()
        .map(|l| format!("    {l}"))
        .collect::<Vec<_>>()
        .join("\n")
}

pub(crate) fn spawn(
    name: &str,
    program: &Path,
    args: &[String],
    log: &Path,
    domain: u16,
    cpu: Option<usize>,
) -> Result<Proc> {
    let file = OpenOptions::new()
        .create(true)
        .write(true)
        .truncate(true)
        .open(log)
        .with_context(|| format!("cannot create log {}", log.display()))?;
    drop(file);
    // Append mode for both streams, so stdout and stderr interleave without clobbering.
    let out = OpenOptions::new().append(true).open(log)?;
    let err = out.try_clone()?;
    let parent = std::process::id() as libc::pid_t;
    let mut cmd = Command::new(program);
    cmd.args(args)
        .env("ROS_DOMAIN_ID", domain.to_string())
        .stdin(Stdio::null())
        .stdout(Stdio::from(out))
        .stderr(Stdio::from(err))
        .process_group(0);
    unsafe {
        cmd.pre_exec(move || {
            // Stopped when the launcher dies, however it dies. (The death signal is tied to
            // the thread that forked: children are only spawned from the main thread.)
            if libc::prctl(
                libc::PR_SET_PDEATHSIG,
                libc::SIGTERM as libc::c_ulong,
                0,
                0,
                0,
            ) != 0
            {
                return Err(std::io::Error::last_os_error());
            }
            // The launcher may have died before the prctl: then nobody would ever stop us.
            if libc::getppid() != parent {
                libc::_exit(exit::INTERRUPTED);
            }
            if let Some(c) = cpu {
                affinity::pin_current_thread(c);
            }
            Ok(())
        });
    }
    let child = cmd
        .spawn()
        .with_context(|| format!("cannot start {}", program.display()))?;
    Ok(Proc {
        name: name.to_string(),
        child,
        log: log.to_path_buf(),
        status: None,
    })
}

/// SIGTERM to every group still running, then SIGKILL after `grace`; reaps every child.
fn stop_all(procs: &mut [Proc], grace: Duration) {
    for p in procs.iter_mut() {
        if p.poll().is_none() {
            p.signal_group(libc::SIGTERM);
        }
    }
    let deadline = Instant::now() + grace;
    while Instant::now() < deadline && procs.iter_mut().any(|p| p.poll().is_none()) {
        std::thread::sleep(Duration::from_millis(20));
    }
    for p in procs.iter_mut() {
        if p.poll().is_none() {
            p.signal_group(libc::SIGKILL);
            if let Ok(st) = p.child.wait() {
                p.status = Some(st);
            }
        }
        // Anything else left in the group (nothing should be) goes too.
        unsafe {
            libc::kill(-p.pid(), libc::SIGKILL);
        }
    }
}

/// Follows the world's log for its progress lines ([`Progress`]).
struct ProgressLog {
    file: Option<File>,
    pos: u64,
    partial: String,
    last: Option<Progress>,
}

impl ProgressLog {
    fn update(&mut self, path: &Path) {
        if self.file.is_none() {
            self.file = File::open(path).ok();
        }
        let Some(f) = self.file.as_mut() else { return };
        if f.seek(SeekFrom::Start(self.pos)).is_err() {
            return;
        }
        let mut buf = String::new();
        if let Ok(n) = f.read_to_string(&mut buf) {
            self.pos += n as u64;
        }
        self.partial.push_str(&buf);
        while let Some(nl) = self.partial.find('\n') {
            let line: String = self.partial.drain(..=nl).collect();
            if let Some(p) = Progress::parse(&line) {
                self.last = Some(p);
            }
        }
    }
}

/// Runs the distributed system; returns the process exit code.
pub fn run(args: LaunchArgs) -> anyhow::Result<i32> {
    let s = crate::load_scenario(&args.scenario, args.allow_infeasible)?;
    let domain = match args.domain {
        Some(d) => d,
        None => match std::env::var("ROS_DOMAIN_ID") {
            Ok(v) if !v.trim().is_empty() => v
                .trim()
                .parse()
                .with_context(|| format!("ROS_DOMAIN_ID={v:?} is not a number"))?,
            _ => 0,
        },
    };
    if domain > 232 {
        bail!("domain {domain} is out of range (0..=232)");
    }
    let bin_dir = match &args.bin_dir {
        Some(d) => d.clone(),
        None => std::env::current_exe()
            .context("cannot locate the formation executable")?
            .parent()
            .context("the formation executable has no folder")?
            .to_path_buf(),
    };
    let mujoco = args.plant == PlantKind::Mujoco;
    let clock = args.clock.unwrap_or(if mujoco {
        ClockMode::Realtime
    } else {
        ClockMode::Lockstep
    });
    let source = args.state_source.unwrap_or(if mujoco {
        StateSource::Odometry
    } else {
        StateSource::World
    });
    if mujoco {
        if clock != ClockMode::Realtime {
            bail!("--plant mujoco runs realtime only (MuJoCo steps on the wall clock): drop --clock lockstep");
        }
        if source == StateSource::World {
            bail!("--plant mujoco publishes odometry and poses, not /world/states: drop --state-source world");
        }
        if args.record.is_some() {
            bail!("--record is written by world_node: it is not available with --plant mujoco");
        }
        if args.live.is_some() {
            bail!("--live is served by world_node, which --plant mujoco does not run: drop --live (or use the world plant)");
        }
    }
    if source == StateSource::Pose && !mujoco {
        bail!("--state-source pose: world_node publishes no /agent_<j>/pose; use it with --plant mujoco (or --state-source odometry)");
    }
    if source != StateSource::World && clock != ClockMode::Realtime {
        bail!(
            "--state-source {} runs realtime only (a per-body source has no lockstep tick): add --clock realtime",
            source.as_str()
        );
    }
    let monitor = args.monitor || mujoco;
    let world_bin = bin_dir.join("world_node");
    let agent_bin = bin_dir.join("agent_node");
    let monitor_bin = bin_dir.join("monitor_node");
    let mut needed = vec![&agent_bin];
    if !mujoco {
        needed.push(&world_bin);
    }
    if monitor {
        needed.push(&monitor_bin);
    }
    for b in needed {
        if !b.is_file() {
            bail!(
                "{} not found (build every binary of the workspace: cargo build --release)",
                b.display()
            );
        }
    }
    let mujoco_plant = if mujoco {
        let p = MujocoPlant::find(args.python.as_deref(), &bin_dir)?;
        p.check()?;
        Some(p)
    } else {
        None
    };
    let logs = args.out.join("logs");
    std::fs::create_dir_all(&logs).with_context(|| format!("cannot create {}", logs.display()))?;
    // A summary left from an earlier run in the same folder must not pass for this one.
    for f in [
        "summary.json",
        "summary.txt",
        "trajectory.csv",
        "safety.csv",
    ] {
        let _ = std::fs::remove_file(args.out.join(f));
    }
    if let Some(r) = &args.record {
        let _ = std::fs::remove_file(r);
    }
    let mut s = s;
    let input = match args.law {
        Some(law) if law != s.law => {
            s.law = law;
            let path = args.out.join("scenario.input.yaml");
            std::fs::write(&path, s.to_yaml())
                .with_context(|| format!("cannot write {}", path.display()))?;
            path
        }
        _ => args.scenario.clone(),
    };
    // What a plant outside this project reads: every default filled in (formation check
    // --resolved).
    let resolved = args.out.join("scenario.resolved.yaml");
    if mujoco {
        std::fs::write(&resolved, s.to_yaml())
            .with_context(|| format!("cannot write {}", resolved.display()))?;
    }
    let scenario = std::fs::canonicalize(&input).unwrap_or(input);
    let scenario = scenario.display().to_string();
    let mut common = vec![
        "--scenario".to_string(),
        scenario,
        "--clock".into(),
        clock.as_str().into(),
        "--domain".into(),
        domain.to_string(),
        "--startup-timeout".into(),
        args.startup_timeout.to_string(),
        "--tick-timeout".into(),
        args.tick_timeout.to_string(),
    ];
    if args.allow_infeasible {
        common.push("--allow-infeasible".into());
    }

    install_signal_handlers();
    if let Some(addr) = &args.live {
        eprintln!(
            "live view on ws://{addr} (Foxglove WebSocket protocol, served by /world; docs/live.md), {}",
            match (clock, args.live_rate) {
                (ClockMode::Realtime, _) => "real time".to_string(),
                (_, x) if x > 0.0 => format!("{x} x real time"),
                _ => "not paced".to_string(),
            }
        );
    }
    let n = s.agents.len();
    // procs[0] is the plant (world_node or MuJoCo), procs[1..=n] the agents, then the monitor.
    let mut procs: Vec<Proc> = Vec::with_capacity(n + 2);
    let started = Instant::now();
    let ros_params = parse_params(&args.params)?;
    let placement = Placement::new(args.affinity);
    let agent_args = |id: u32| {
        let mut aargs = common.clone();
        aargs.extend(["--id".to_string(), id.to_string()]);
        if source != StateSource::World {
            aargs.extend(["--state-source".to_string(), source.as_str().to_string()]);
        }
        aargs.extend(ros_params_for(&ros_params, &format!("agent_{id}")));
        aargs
    };
    let processes = n + 1 + usize::from(monitor);
    let mut spawn_all = || -> Result<()> {
        match &mujoco_plant {
            Some(p) => procs.push(spawn(
                "/mujoco_plant",
                &p.python,
                &[
                    // the monitor reads odometry; the agents read their source
                    if source == StateSource::Pose {
                        p.args(&resolved, domain, 1, n, args.startup_timeout)
                    } else {
                        p.args(&resolved, domain, n + 1, 0, args.startup_timeout)
                    },
                    args.plant_arg.clone(),
                ]
                .concat(),
                &logs.join("mujoco_plant.log"),
                domain,
                placement.cpu(0),
            )?),
            None => {
                let mut wargs = common.clone();
                wargs.extend(["--out".to_string(), args.out.display().to_string()]);
                if let Some(r) = &args.record {
                    wargs.extend(["--record".to_string(), r.display().to_string()]);
                }
                if let Some(addr) = &args.live {
                    wargs.extend(["--live".to_string(), addr.clone()]);
                    wargs.extend(["--live-rate".to_string(), args.live_rate.to_string()]);
                }
                wargs.extend(ros_params_for(&ros_params, "world"));
                procs.push(spawn(
                    "/world",
                    &world_bin,
                    &wargs,
                    &logs.join("world.log"),
                    domain,
                    placement.cpu(0),
                )?);
            }
        }
        for (i, a) in s.agents.iter().enumerate() {
            let name = format!("agent_{}", a.id);
            procs.push(spawn(
                &format!("/{name}"),
                &agent_bin,
                &agent_args(a.id),
                &logs.join(format!("{name}.log")),
                domain,
                placement.cpu(i + 1),
            )?);
        }
        if monitor {
            let mut margs = common.clone();
            let out = if mujoco {
                args.out.clone()
            } else {
                args.out.join("monitor")
            };
            margs.extend([
                "--out".to_string(),
                out.display().to_string(),
                "--processes".to_string(),
                processes.to_string(),
            ]);
            procs.push(spawn(
                "/monitor",
                &monitor_bin,
                &margs,
                &logs.join("monitor.log"),
                domain,
                placement.cpu(n + 1),
            )?);
        }
        Ok(())
    };
    if let Err(e) = spawn_all() {
        stop_all(&mut procs, Duration::from_secs(2));
        return Err(e);
    }
    if !args.quiet {
        let list: Vec<String> = procs
            .iter()
            .map(|p| format!("{} (pid {})", p.name, p.pid()))
            .collect();
        eprintln!(
            "launched {} processes on ROS domain {domain}, clock {}, {}: {}",
            procs.len(),
            clock.as_str(),
            placement.describe(),
            list.join(", ")
        );
        eprintln!("logs in {}", logs.display());
    }

    let tty = std::io::stderr().is_terminal();
    let mut progress = ProgressLog {
        file: None,
        pos: 0,
        partial: String::new(),
        last: None,
    };
    let mut last_print = Instant::now();
    let mut failures: Vec<String> = Vec::new();
    // Agents that died while the run went on, and the restarts (--respawn).
    let mut lost_agents: Vec<String> = Vec::new();
    let mut died: Vec<Option<Instant>> = vec![None; n];
    let mut respawned: Vec<u32> = vec![0; n];
    let mut interrupted = 0;
    // When something ended that ends the run: give the others a moment to finish on their own.
    let mut ending: Option<Instant> = None;
    loop {
        std::thread::sleep(Duration::from_millis(50));
        let sig = SIGNALLED.load(Ordering::SeqCst);
        if sig != 0 {
            interrupted = sig;
            break;
        }
        let world_status = procs[0].poll();
        for i in 1..=n {
            let Some(st) = procs[i].poll() else { continue };
            if st.success() {
                continue;
            }
            if ending.is_some() || world_status.is_some() {
                // The run is ending anyway: an agent failing now is reported with it.
                let name = format!("{} ", procs[i].name);
                if !failures.iter().any(|f| f.starts_with(&name)) && died[i - 1].is_none() {
                    failures.push(format!("{} {}", procs[i].name, describe(&st)));
                }
                continue;
            }
            // An agent died mid-run: the world holds its body on the fail-safe wrench and the
            // others go on; with --respawn it is started again and rejoins.
            if died[i - 1].is_none() {
                let at = progress.last.map_or(String::new(), |p| {
                    format!(" after tick {} (t = {:.2} s)", p.tick, p.t)
                });
                let msg = format!("{} {}{at}", procs[i].name, describe(&st));
                eprintln!(
                    "{}!! {msg}: the world holds its body on the fail-safe wrench; the run goes on",
                    if tty { "\n" } else { "" }
                );
                lost_agents.push(msg);
                died[i - 1] = Some(Instant::now());
            }
            let restarts = respawned[i - 1];
            if restarts < args.respawn
                && died[i - 1].is_some_and(|t| t.elapsed() > Duration::from_secs(1))
            {
                let a = &s.agents[i - 1];
                let name = format!("agent_{}", a.id);
                let log = logs.join(format!("{name}.restart{}.log", restarts + 1));
                let p = spawn(
                    &format!("/{name}"),
                    &agent_bin,
                    &agent_args(a.id),
                    &log,
                    domain,
                    placement.cpu(i),
                )?;
                eprintln!(
                    "restarted /{name} (restart {} of {}, pid {}, log {})",
                    restarts + 1,
                    args.respawn,
                    p.pid(),
                    log.display()
                );
                procs[i] = p;
                respawned[i - 1] += 1;
                died[i - 1] = None;
            }
        }
        if monitor {
            // The monitor ends on the run's last tick; failing, it is reported with the run.
            if let Some(st) = procs[n + 1].poll() {
                if !st.success() && !failures.iter().any(|f| f.starts_with("/monitor ")) {
                    failures.push(format!("/monitor {}", describe(&st)));
                }
            }
        }
        if let Some(st) = world_status {
            let name = format!("{} ", procs[0].name);
            if !st.success() && !failures.iter().any(|f| f.starts_with(&name)) {
                failures.insert(0, format!("{name}{}", describe(&st)));
            }
            ending.get_or_insert_with(Instant::now);
        }
        if procs.iter_mut().all(|p| p.poll().is_some()) {
            break;
        }
        if let Some(t) = ending {
            if t.elapsed() > Duration::from_secs(2) {
                break;
            }
        }
        if !args.quiet {
            // MuJoCo says nothing about the formation: its judge, the monitor, does.
            progress.update(&procs[if mujoco { n + 1 } else { 0 }].log);
            let every = if tty {
                Duration::from_millis(200)
            } else {
                Duration::from_secs(2)
            };
            if let Some(Progress {
                tick: k,
                ticks,
                t,
                max_edge_error: err,
                ticks_per_s: rate,
            }) = progress.last
            {
                if last_print.elapsed() >= every && ending.is_none() {
                    last_print = Instant::now();
                    let line = format!(
                        "  t = {t:6.2} s  tick {k}/{ticks}  max edge error {err:.2e}  {rate:.0} ticks/s  ({:.1} s)",
                        started.elapsed().as_secs_f64()
                    );
                    if tty {
                        eprint!("\r{line}   ");
                    } else {
                        eprintln!("{line}");
                    }
                }
            }
        }
    }
    if tty && !args.quiet && progress.last.is_some() {
        eprintln!();
    }
    // Children still running now are stopped (a failed peer, a signal, or a straggler).
    let stragglers: Vec<String> = procs
        .iter_mut()
        .filter_map(|p| p.poll().is_none().then(|| p.name.clone()))
        .collect();
    stop_all(&mut procs, Duration::from_secs(3));
    if interrupted != 0 {
        eprintln!(
            "interrupted by signal {interrupted}: stopped {} process(es); logs in {}",
            stragglers.len(),
            logs.display()
        );
        return Ok(exit::INTERRUPTED);
    }
    let world_ok = procs[0].status.is_some_and(|s| s.success());
    if world_ok && failures.is_empty() && !stragglers.is_empty() {
        // The world finished but an agent did not exit on the world's DONE.
        failures.push(format!(
            "{} did not exit after the run ended",
            stragglers.join(", ")
        ));
    }
    if !failures.is_empty() || !world_ok {
        let mut out = std::io::stderr().lock();
        let _ = writeln!(out, "distributed run FAILED:");
        for f in &failures {
            let _ = writeln!(out, "  {f}");
        }
        for p in &procs {
            if p.status.is_some_and(|s| !s.success()) {
                let tail = log_tail(&p.log, 4);
                if !tail.is_empty() {
                    let _ = writeln!(out, "  {} ({}):\n{tail}", p.name, p.log.display());
                }
            }
        }
        return Ok(exit::PROCESS_FAILED);
    }
    let summary_path = args.out.join("summary.json");
    let writer = if mujoco { "monitor" } else { "world" };
    let text = std::fs::read_to_string(&summary_path).with_context(|| {
        format!(
            "the {writer} finished but wrote no {}",
            summary_path.display()
        )
    })?;
    let summary: serde_json::Value =
        serde_json::from_str(&text).context("summary.json is not JSON")?;
    let held = summary["all_specs_held"].as_bool().unwrap_or(false);
    if !args.quiet {
        if let Ok(table) = std::fs::read_to_string(args.out.join("summary.txt")) {
            println!("{table}");
        }
        for l in &lost_agents {
            println!("!! agent process lost during the run: {l} (see summary.json \"faults\")");
        }
        println!(
            "distributed run{}: {} processes, {} ticks in {:.2} s; wrote {}/summary.json, trajectory.csv, {}logs/",
            if mujoco {
                " (MuJoCo plant, judged by monitor_node)"
            } else {
                ""
            },
            summary["processes"],
            summary["ticks"],
            summary["wall_s"].as_f64().unwrap_or(f64::NAN),
            args.out.display(),
            if mujoco { "" } else { "safety.csv, " }
        );
        if monitor && !mujoco {
            second_opinion(&args.out.join("monitor"), held);
        }
        if let Some(r) = &args.record {
            println!("recorded every topic to {}", r.display());
        }
    }
    // The same figures as `simulate`, drawn from the world's files.
    crate::plot::after_run(&args.out, args.quiet);
    Ok(if held { exit::OK } else { exit::SPEC_VIOLATED })
}

/// With `--monitor`: the monitor's verdict beside the world's, loudly if they differ.
fn second_opinion(dir: &Path, world_held: bool) {
    let read = std::fs::read_to_string(dir.join("summary.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok());
    match read.and_then(|v| v["all_specs_held"].as_bool()) {
        Some(h) if h == world_held => println!(
            "monitor_node (judged from the odometry topics alone) agrees: all specs held: {h}; wrote {}",
            dir.display()
        ),
        Some(h) => println!(
            "!! monitor_node DISAGREES with the world: all specs held: {h} (world: {world_held}); see {}",
            dir.display()
        ),
        None => println!(
            "!! monitor_node wrote no readable summary.json in {}",
            dir.display()
        ),
    }
}

#[cfg(test)]
mod param_tests {
    use super::*;

    #[test]
    fn params_go_to_the_nodes_they_name() {
        let p = parse_params(&[
            "use_sim_time:=true".into(),
            "world:markers_rate:=2.0".into(),
            "agents:tick_timeout:=5".into(),
            "agent_2:max_terms_age:=3".into(),
        ])
        .unwrap();
        assert_eq!(
            ros_params_for(&p, "world"),
            [
                "--ros-args",
                "-p",
                "use_sim_time:=true",
                "-p",
                "markers_rate:=2.0"
            ]
        );
        assert_eq!(
            ros_params_for(&p, "agent_2"),
            [
                "--ros-args",
                "-p",
                "use_sim_time:=true",
                "-p",
                "tick_timeout:=5",
                "-p",
                "max_terms_age:=3"
            ]
        );
        assert!(ros_params_for(&[], "world").is_empty());
        for bad in ["k=1", "world::=1", ":=1"] {
            assert!(parse_params(&[bad.into()]).is_err(), "{bad}");
        }
    }
}

#[cfg(test)]
mod spawn_tests {
    use super::*;

    /// What the kernel says a started child may run on.
    fn allowed_list_of_child(cpu: Option<usize>, dir: &Path) -> String {
        let log = dir.join(format!("cpus-{cpu:?}.log"));
        let args = [
            "-c".to_string(),
            "grep Cpus_allowed_list /proc/self/status".into(),
        ];
        let mut p = spawn("probe", Path::new("/bin/sh"), &args, &log, 0, cpu).unwrap();
        let st = p.child.wait().unwrap();
        assert!(st.success(), "{st:?}");
        let text = std::fs::read_to_string(&log).unwrap();
        text.split(':')
            .nth(1)
            .unwrap_or_default()
            .trim()
            .to_string()
    }

    #[test]
    fn a_child_runs_on_the_cpu_it_was_given_and_anywhere_without_one() {
        let dir = std::env::temp_dir().join(format!("formation-spawn-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let free = allowed_list_of_child(None, &dir);
        let p = Placement::new(Affinity::Spread);
        if let Some(last) = p.cpu(1) {
            assert_eq!(allowed_list_of_child(Some(last), &dir), last.to_string());
            assert_ne!(free, last.to_string(), "the unpinned child is not pinned");
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}
