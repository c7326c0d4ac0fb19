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
    /// Override the scenario's control law: `safe` (Theorem 1 with the safety layer) or
    /// `paper` (Theorem 1 exactly as printed: the paper's figures).
    #[arg(long, value_parser = generate::parse_law)]
    law: Option<formation_core::scenario::Law>,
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
    let (w, log, recorded) = match &a.record {
        None => {
            let (w, log) = sim::run_with(&s, agents, on_tick);
            (w, log, None)
        }
        Some(path) => {
            use formation_record as rec;
            let r = rec::Recorder::create(path, &rec::Options::default())?;
            rec::sim::describe_run(&r, &s, "in_process", "lockstep")?;
            let (w, log) = rec::sim::simulate(&s, agents, &r, on_tick)?;
            (w, log, Some((path, r.finish()?)))
        }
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
