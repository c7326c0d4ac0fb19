//! One distributed run for the bench (lockstep; realtime for the realtime check): `world_node`
//! and one `agent_node` per agent on the bench's private ROS domain, the scenario as a temp
//! YAML, then what the run left behind: `summary.json` (ticks, `wall_s` of the ticks only), the
//! world's start-up time, every node's `STATS` line, and each process's CPU time and peak RSS.

use super::procs::{self, Child, Usage};
use super::stats::{self, NodeStats, RunStats};
use crate::affinity::Placement;
use crate::launch::{self, SIGNALLED};
use anyhow::{Context, Result};
use formation_core::run::ClockMode;
use formation_core::Scenario;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

/// How the bench starts the nodes.
pub struct Setup {
    pub world_bin: PathBuf,
    pub agent_bin: PathBuf,
    pub domain: u16,
    pub startup_timeout: f64,
    pub tick_timeout: f64,
    /// The whole run (start-up included) is stopped after this long.
    pub run_timeout: Duration,
    /// Where each process runs (slot 0 the world, i the i-th agent).
    pub placement: Placement,
    /// More arguments for `world_node` (the live-view comparison: `--live ...`).
    pub world_args: Vec<String>,
}

/// What one completed run measured.
#[derive(Debug, Clone)]
pub struct Measured {
    pub ticks: u64,
    /// The world's `all_specs_held` (`None`: summary.json has no such key).
    pub specs_held: Option<bool>,
    /// The ticks only (the world's `wall_s`).
    pub wall_s: f64,
    /// The world's handshake ("every agent is READY and discovered after X s").
    pub startup_s: Option<f64>,
    /// From the first spawn to the last exit.
    pub total_s: f64,
    pub stats: RunStats,
    pub world: Option<Usage>,
    /// One per agent (`None`: not reaped normally, which does not happen in a completed run).
    pub agents: Vec<Option<Usage>>,
}

impl Measured {
    pub fn ticks_per_s(&self) -> f64 {
        self.ticks as f64 / self.wall_s
    }
    pub fn us_per_tick(&self) -> f64 {
        1e6 * self.wall_s / self.ticks as f64
    }
}

pub enum Outcome {
    Done(Box<Measured>),
    /// A process failed or the run timed out: what happened, with the error lines of the logs.
    Failed(String),
    Interrupted,
}

/// Runs `s` distributed with `clock` in `dir` (scenario.yaml, summary.json, logs/); `label`
/// names it in the progress lines.
pub fn run(
    label: &str,
    s: &Scenario,
    dir: &Path,
    setup: &Setup,
    clock: ClockMode,
) -> Result<Outcome> {
    let logs = dir.join("logs");
    std::fs::create_dir_all(&logs).with_context(|| format!("cannot create {}", logs.display()))?;
    let _ = std::fs::remove_file(dir.join("summary.json"));
    let scenario = dir.join("bench_scenario.yaml");
    std::fs::write(&scenario, s.to_yaml())
        .with_context(|| format!("cannot write {}", scenario.display()))?;
    let scenario = std::fs::canonicalize(&scenario)?;
    let common = vec![
        "--scenario".to_string(),
        scenario.display().to_string(),
        "--clock".into(),
        clock.as_str().into(),
        "--domain".into(),
        setup.domain.to_string(),
        "--startup-timeout".into(),
        setup.startup_timeout.to_string(),
        "--tick-timeout".into(),
        setup.tick_timeout.to_string(),
    ];
    let world_log = logs.join("world.log");
    let mut children: Vec<Child> = Vec::with_capacity(s.agents.len() + 1);
    let started = Instant::now();
    let spawned = (|| -> Result<()> {
        let mut wargs = common.clone();
        wargs.extend(["--out".to_string(), dir.display().to_string()]);
        wargs.extend(setup.world_args.iter().cloned());
        children.push(Child::new(launch::spawn(
            "/world",
            &setup.world_bin,
            &wargs,
            &world_log,
            setup.domain,
            setup.placement.cpu(0),
        )?));
        for (i, a) in s.agents.iter().enumerate() {
            let mut aargs = common.clone();
            aargs.extend(["--id".to_string(), a.id.to_string()]);
            let name = format!("agent_{}", a.id);
            children.push(Child::new(launch::spawn(
                &format!("/{name}"),
                &setup.agent_bin,
                &aargs,
                &logs.join(format!("{name}.log")),
                setup.domain,
                setup.placement.cpu(i + 1),
            )?));
        }
        Ok(())
    })();
    if let Err(e) = spawned {
        procs::stop_all(&mut children, Duration::from_secs(2));
        return Err(e);
    }

    let tty = std::io::stderr().is_terminal();
    let every = Duration::from_millis(if tty { 250 } else { 2000 });
    let mut last_print = Instant::now();
    let mut printed = false;
    let mut failures: Vec<String> = Vec::new();
    // Indices of the children that failed on their own (not stopped by the bench).
    let mut failed: Vec<usize> = Vec::new();
    let mut ending: Option<Instant> = None;
    let mut timed_out = false;
    loop {
        std::thread::sleep(Duration::from_millis(20));
        if SIGNALLED.load(Ordering::SeqCst) != 0 {
            if printed && tty {
                eprintln!();
            }
            procs::stop_all(&mut children, Duration::from_secs(3));
            return Ok(Outcome::Interrupted);
        }
        for (i, c) in children.iter_mut().enumerate() {
            if let Some(st) = c.reap(false) {
                if !st.success() && !failed.contains(&i) {
                    failures.push(format!("{} {}", c.p.name, launch::describe(&st)));
                    failed.push(i);
                    ending.get_or_insert_with(Instant::now);
                }
            }
        }
        if children[0].p.status.is_some() {
            ending.get_or_insert_with(Instant::now);
        }
        if children.iter().all(|c| c.p.status.is_some()) {
            break;
        }
        // The agents exit on the world's DONE; the world waits up to 3 s for them.
        if ending.is_some_and(|t| t.elapsed() > Duration::from_secs(5)) {
            break;
        }
        if started.elapsed() > setup.run_timeout {
            timed_out = true;
            break;
        }
        if last_print.elapsed() >= every {
            last_print = Instant::now();
            let log = std::fs::read_to_string(&world_log).unwrap_or_default();
            let line = match stats::last_progress(&log) {
                Some(p) => format!("tick {}/{}", p.tick, p.ticks),
                None => "start-up (spawn, DDS discovery, handshake)".into(),
            };
            let line = format!(
                "  {label}: {line}  ({:.1} s)",
                started.elapsed().as_secs_f64()
            );
            if tty {
                eprint!("\r{line:<70}");
            } else {
                eprintln!("{line}");
            }
            printed = true;
        }
    }
    if printed && tty {
        eprintln!();
    }
    let stragglers: Vec<String> = children
        .iter_mut()
        .filter_map(|c| c.running().then(|| c.p.name.clone()))
        .collect();
    procs::stop_all(&mut children, Duration::from_secs(3));
    let total_s = started.elapsed().as_secs_f64();
    if timed_out {
        failures.insert(
            0,
            format!(
                "the run took longer than {:.0} s",
                setup.run_timeout.as_secs_f64()
            ),
        );
    } else if failures.is_empty() && !stragglers.is_empty() {
        failures.push(format!(
            "{} did not exit after the run ended",
            stragglers.join(", ")
        ));
    }
    if !failures.is_empty() {
        const SHOWN: usize = 3;
        let mut msg = failures[..failures.len().min(SHOWN)].join("; ");
        if failures.len() > SHOWN {
            msg.push_str(&format!(" (and {} more)", failures.len() - SHOWN));
        }
        for &i in failed.iter().take(SHOWN) {
            let c = &children[i];
            let tail = error_tail(&c.p.log);
            if !tail.is_empty() {
                msg.push_str(&format!(
                    "\n  {} ({}):\n{tail}",
                    c.p.name,
                    c.p.log.display()
                ));
            }
        }
        return Ok(Outcome::Failed(msg));
    }
    let summary_path = dir.join("summary.json");
    let text = std::fs::read_to_string(&summary_path)
        .with_context(|| format!("the world finished but wrote no {}", summary_path.display()))?;
    let summary: serde_json::Value =
        serde_json::from_str(&text).context("summary.json is not JSON")?;
    let ticks = summary["ticks"]
        .as_u64()
        .context("summary.json: no ticks")?;
    let wall_s = summary["wall_s"]
        .as_f64()
        .context("summary.json: no wall_s")?;
    let read = |c: &Child| std::fs::read_to_string(&c.p.log).unwrap_or_default();
    let world_text = read(&children[0]);
    let world_stats = stats::stats_in_log(&world_text);
    let agent_stats: Vec<Option<NodeStats>> = children[1..]
        .iter()
        .map(|c| stats::stats_in_log(&read(c)))
        .collect();
    Ok(Outcome::Done(Box::new(Measured {
        ticks,
        specs_held: summary["all_specs_held"].as_bool(),
        wall_s,
        startup_s: stats::startup_s(&world_text),
        total_s,
        stats: stats::aggregate(world_stats.as_ref(), &agent_stats, ticks),
        world: children[0].usage,
        agents: children[1..].iter().map(|c| c.usage).collect(),
    })))
}

/// The node's own error lines of a log (RustDDS's teardown noise left out), else the
/// launcher's choice of lines.
fn error_tail(log: &Path) -> String {
    let text = std::fs::read_to_string(log).unwrap_or_default();
    let own: Vec<&str> = text
        .lines()
        .filter(|l| {
            l.contains("ERROR world_node")
                || l.contains("ERROR agent_node")
                || l.contains("panicked")
        })
        .collect();
    if own.is_empty() {
        return launch::log_tail(log, 3);
    }
    own[own.len().saturating_sub(3)..]
        .iter()
        .map(|l| format!("    {l}"))
        .collect::<Vec<_>>()
        .join("\n")
}
