//! `formation`: the front door. `check` validates a scenario, `simulate` runs it in-process,
//! `launch` runs it as N + 1 ROS 2 processes.

mod affinity;
mod bench;
mod campaign;
mod generate;
mod launch;
mod plant;
mod plot;
mod progress;

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};
use formation_core::run::{ClockMode, Mode, RunMeta};
use formation_core::summary::Summary;
use formation_core::{sim, Scenario};
use ros_shell::process::exit;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

#[derive(Parser)]
#[command(
    name = "formation",
    version,
    about = "Distributed position and orientation formation control of rigid bodies (Verginis, Nikou, Dimarogonas)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Check a scenario file against the paper's assumptions; exit 2 if it is invalid.
    Check {
        /// Scenario file (YAML).
        scenario: PathBuf,
        /// Also write the resolved scenario to FILE: every default filled in per agent, angles
        /// in radians (what a plant outside this project reads, e.g. plants/mujoco_plant.py).
        #[arg(long, value_name = "FILE")]
        resolved: Option<PathBuf>,
    },
    /// Run a scenario in-process (no middleware) and write summary.json and trajectory.csv.
    Simulate(SimulateArgs),
    /// Run a scenario as one world process and one process per agent over ROS 2 / DDS.
    Launch(launch::LaunchArgs),
    /// Benchmark: in-process and distributed lockstep ticks per second, latency split, traffic,
    /// CPU and memory per process, against a 3-hop DDS reference (docs/benchmarks.md).
    Bench(bench::BenchArgs),
    /// Draw the figures of a finished run (paper Fig. 2-6 and the spec margins) into DIR/figures/.
    Plot(plot::PlotArgs),
    /// Write a random scenario that passes `check` (reproducible from its seed).
    Generate(generate::GenerateArgs),
    /// Run many generated scenarios in several configurations (continuous-time reference,
    /// sampled paper law, safety layer, delay, actuator bounds) and compare them.
    Campaign(campaign::CampaignArgs),
}

#[derive(Args)]
struct SimulateArgs {
    /// Scenario file (YAML).
    scenario: PathBuf,
    /// Output folder (created if missing).
    #[arg(long, default_value = "out/simulate")]
    out: PathBuf,
    /// Run even if validation finds errors (e.g. an infeasible formation).
    #[arg(long)]
    allow_infeasible: bool,
    /// No progress output.
    #[arg(long, short)]
    quiet: bool,
    /// Ablation study: switch the inter-agent collision barriers off.
    #[arg(long, hide = true)]
    no_agent_barrier: bool,
    /// Record every topic the distributed run would carry (states, odometry, wrenches,
    /// gradient terms, clock) into FILE (MCAP, ROS 2 CDR; docs/recording.md).
    #[arg(long, value_name = "FILE.mcap")]
    record: Option<PathBuf>,
    /// Serve the run live on the Foxglove WebSocket protocol (Foxglove, Lichtblick,
    /// PlotJuggler) at HOST:PORT, default 127.0.0.1:8765: the recorded topics plus /tf,
    /// /world/markers and /diagnostics (docs/live.md).
    #[arg(long, value_name = "HOST:PORT", num_args = 0..=1,
          default_missing_value = formation_record::live::DEFAULT_ADDR,
          value_parser = parse_live_addr)]
    live: Option<String>,
    /// With `--live`: the real-time factor the run is held to (simulated time <= X * wall
    /// time since the start), so that a viewer can follow it; 0 = as fast as possible.
    #[arg(long, value_name = "X", default_value_t = formation_record::live::DEFAULT_RATE,
          value_parser = parse_live_rate)]
    live_rate: f64,
    /// Override the scenario's control law: `safe` (Theorem 1 with the safety layer) or
    /// `paper` (Theorem 1 exactly as printed: the paper's figures).
    #[arg(long, value_parser = generate::parse_law)]
    law: Option<formation_core::scenario::Law>,
}

/// `--live HOST:PORT`, checked.
pub(crate) fn parse_live_addr(s: &str) -> Result<String, String> {
    formation_record::live::parse_addr(s)
        .map(|_| s.trim().to_string())
        .map_err(|e| e.to_string())
}

/// `--live-rate X`, checked.
pub(crate) fn parse_live_rate(s: &str) -> Result<f64, String> {
    let x: f64 = s
        .parse()
        .map_err(|_| format!("{s:?} is not a number (a real-time factor, 0 = off)"))?;
    formation_record::live::check_rate(x).map_err(|e| e.to_string())
}

/// Exit status: 0 all specs held, 1 a spec was violated or the formation did not converge,
/// 2 bad input (unreadable or invalid scenario, bad arguments).
fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Check { scenario, resolved } => check(&scenario, resolved.as_deref()),
        Command::Simulate(a) => simulate(a),
        Command::Launch(a) => launch::run(a),
        Command::Bench(a) => bench::run(a),
        Command::Plot(a) => plot::run(a),
        Command::Generate(a) => generate::run(a),
        Command::Campaign(a) => campaign::run(a),
    };
    match result {
        Ok(code) => ExitCode::from(code as u8),
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(exit::BAD_INPUT as u8)
        }
    }
}

/// Reads and validates a scenario and prints its findings; an invalid one is an error unless
/// `allow_invalid` (then a warning says it runs anyway).
pub fn load_scenario(path: &Path, allow_invalid: bool) -> Result<Scenario> {
    let (scenario, report) = ros_shell::process::load_scenario(path, allow_invalid)?;
    let origin = path.display();
    if !report.findings.is_empty() {
        eprintln!("{origin}:\n{report}");
    }
    if !report.is_ok() {
        eprintln!("warning: {origin} is invalid; running it anyway (--allow-infeasible)");
    }
    Ok(scenario)
}

fn check(path: &Path, resolved: Option<&Path>) -> Result<i32> {
    let s = load_scenario(path, false)?;
    println!("{}: OK, {s}", path.display());
    if let Some(d) = &s.description {
        println!("{}", d.trim());
    }
    if let Some(out) = resolved {
        std::fs::write(out, s.to_yaml())
            .with_context(|| format!("cannot write the resolved scenario {}", out.display()))?;
        println!("resolved scenario written to {}", out.display());
    }
    Ok(0)
}

fn simulate(a: SimulateArgs) -> Result<i32> {
    let mut s = load_scenario(&a.scenario, a.allow_infeasible)?;
    if a.no_agent_barrier {
        s.barriers.agent = false;
        eprintln!("warning: inter-agent collision barriers are OFF (ablation study)");
    }
    if let Some(law) = a.law {
        s.law = law;
    }
    let start = Instant::now();
    let mut bar = progress::RunProgress::new(s.ticks(), a.quiet);
    let on_tick = |w: &formation_core::World| {
        if bar.due() {
            let err = w.edge_errors().into_iter().fold(0.0, f64::max);
            let (spec, m) = w.monitor().worst.smallest();
            bar.update(w.tick(), w.time(), err, m.value, spec.key());
        }
    };
    let agents = sim::Agents::new(&s);
    let (w, log, recorded) = if a.record.is_none() && a.live.is_none() {
        let (w, log) = sim::run_with(&s, agents, on_tick);
        (w, log, None)
    } else {
        use formation_record as rec;
        let mut sinks: Vec<Box<dyn rec::Sink>> = Vec::new();
        if let Some(path) = &a.record {
            // The file holds what `simulate --record` always held (docs/recording.md): the
            // tool topics go to the live view only.
            let opts = rec::Options {
                exclude_topics: rec::tools::TOPICS.iter().map(|t| t.to_string()).collect(),
                ..rec::Options::default()
            };
            sinks.push(Box::new(rec::McapSink::create(path, &opts)?));
        }
        if let Some(addr) = &a.live {
            let live = rec::live::LiveSink::start(addr, "formation simulate")?;
            eprintln!(
                "live view on ws://{} (Foxglove WebSocket protocol; docs/live.md), {}",
                live.addr(),
                if a.live_rate > 0.0 {
                    format!("{} x real time", a.live_rate)
                } else {
                    "not paced".to_string()
                }
            );
            sinks.push(Box::new(live));
        }
        let r = rec::Recorder::new(sinks);
        rec::sim::describe_run(&r, &s, "in_process", "lockstep")?;
        let extras = rec::sim::Extras {
            tools: a.live.is_some(),
            pacer: match a.live {
                Some(_) => Some(rec::live::Pacer::new(a.live_rate)?),
                None => None,
            },
        };
        let (w, log) = rec::sim::simulate_with(&s, agents, &r, extras, on_tick)?;
        let stats = r.finish()?;
        (w, log, a.record.as_ref().map(|p| (p, stats)))
    };
    bar.finish();
    let mut summary = Summary::of(
        &w,
        RunMeta {
            mode: Mode::InProcess,
            clock: ClockMode::Lockstep,
            wall_s: start.elapsed().as_secs_f64(),
            processes: 1,
        },
    );
    summary.safety = Some(log.summary(&s));
    ros_shell::process::write_run_folder(&a.out, &s, &w, &log, &summary)?;
    if !a.quiet {
        println!("{}", summary.table());
        println!(
            "wrote {0}/summary.json, {0}/summary.txt, {0}/trajectory.csv, {0}/safety.csv and {0}/scenario.yaml",
            a.out.display()
        );
        if let Some((path, stats)) = &recorded {
            println!("recorded {stats} to {}", path.display());
        }
    }
    plot::after_run(&a.out, a.quiet);
    Ok(if summary.all_specs_held {
        exit::OK
    } else {
        exit::SPEC_VIOLATED
    })
}
